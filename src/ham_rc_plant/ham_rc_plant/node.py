"""The plant-simulator node: the arm with PD pre-feedback, one JointState per sample.

A managed (lifecycle) node, as hardware components are in ros2_control: it publishes joint
states in every state; only when *active* does it play feed-forward, otherwise it holds the arm
at rest with ū = 0. Deactivation lets the current period play to its end, then rests; a fault
(the watchdog) deactivates it, and it refuses every input until it is activated again.
With ``auto_activate`` (the default) it configures and activates itself at start; ``ham-rc
run`` instead drives the transitions through the standard lifecycle services.

The arm is the config's ``model`` (the paper's two-link arm, or a URDF arm through Pinocchio:
:mod:`ham_rc_plant.factory`); its URDF goes out once on ``/robot_description`` (latched), in
every lifecycle state, like the joint states.

It plays the feed-forward it is given through :class:`~ham_rc_plant.player.PeriodPlayer` (all
the logic; this is the ROS adapter), and refuses one made for other joints, another period
length or another rate like any malformed one (an INPUT_REJECTED plant event). Real time: a
thread produces sample n at the monotonic deadline ``start + n / rate`` (late samples are late,
never dropped). Sim time: the node is the clock; it runs as fast as its consumers acknowledge
samples and, at the end of a rest, waits for the next period's input, so the run is the offline
twin's, sample for sample.
"""

from __future__ import annotations

import functools
import gc
import json
import os
import sys
import threading
import time
from pathlib import Path
from typing import Any

import rclpy
from rclpy.clock import Clock as RclClock
from rclpy.clock import ClockType
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import String, UInt64

from ham_rc_msgs.msg import Feedforward, PlantEvent
from ham_rc_msgs_py import names, qos
from ham_rc_msgs_py.conversions import (
    MessageError,
    feedforward_from_msg,
    joint_state_msg,
    record_to_msg,
    sample_stamp_ns,
    time_msg,
)
from ham_rc_msgs_py.params import ConfigError, params_for, samples_per_period, validate_parameters
from ham_rc_msgs_py.ros_params import declare_schema_parameters, schema_validator
from ham_rc_msgs_py.runtime import guarded, log_limited, run_node
from ham_rc_plant.factory import player_from_parameters, robot_description
from ham_rc_plant.player import Command
from ham_rc_plant.realtime import DeadlineClock

__all__ = ["PlantNode", "main"]

MATCH_WAIT_S = 5.0  # sim time: how long an unmatched foreign subscriber may hold the start


class PlantNode(LifecycleNode):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(names.PLANT_NODE, **kwargs)
        params = params_for(names.PLANT_NODE)
        raw = declare_schema_parameters(self, params)
        self.values = validate_parameters(raw, params)
        self.add_on_set_parameters_callback(schema_validator(params))
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        v = self.values
        self.rate_hz = float(v["rate_hz"])
        self.joint_names = list(v["joint_names"])
        n_samples = samples_per_period(v["period_s"], self.rate_hz)
        self.player = player_from_parameters(v, n_samples)
        self._drops = _drop_ranges(v["drop_samples"])
        self.epoch_ns = 0 if self.sim_time else self.get_clock().now().nanoseconds
        self._lock = threading.Condition()
        self._acks: dict[str, int] = {}
        self._last_ack: dict[str, int] = {}  # the last ack as received (before any re-basing)
        self._absent: set[str] = set()
        self._stop = threading.Event()

        self.pub_js = self.create_publisher(JointState, names.JOINT_STATES, qos.SAMPLES)
        self.pub_events = self.create_publisher(PlantEvent, names.PLANT_EVENTS, qos.CONTROL)
        # The arm's URDF, latched as robot_state_publisher does: Foxglove/RViz draw it.
        self.pub_description = self.create_publisher(String, names.ROBOT_DESCRIPTION, qos.LATCHED)
        self.pub_description.publish(String(data=robot_description(v)))
        self.pub_clock = (
            self.create_publisher(Clock, names.CLOCK, qos.CLOCK) if self.sim_time else None
        )
        self.n_samples = n_samples
        self.create_subscription(
            Feedforward,
            names.FEEDFORWARD,
            guarded(self, self._on_feedforward, "feed-forward"),
            qos.CONTROL,
        )
        self.clock_every = int(v["clock_every"])
        self.consumers = list(v["sim_time_consumers"]) if self.sim_time else []
        for consumer in self.consumers:
            self.create_subscription(
                UInt64,
                names.ack_topic(consumer),
                guarded(self, functools.partial(self._on_ack, consumer), f"{consumer} ack"),
                qos.ACKS,
            )
        self.clock_rt: DeadlineClock | None = None
        self._thread = threading.Thread(target=self._run, name="plant-loop", daemon=True)
        mode = "sim time" if self.sim_time else "real time"
        self.get_logger().info(
            f"{n_samples} samples per period at {self.rate_hz:g} Hz, {mode}"
            + (f", waiting for acks of {', '.join(self.consumers)}" if self.consumers else "")
        )
        # The player starts inactive: the node's lifecycle state is "unconfigured".
        self.player.deactivate()
        self.lifecycle_state = "unconfigured"
        self._fault_pending = False  # set by the sample loop, handled on the executor thread
        self.create_timer(
            0.05, self._deactivate_on_fault, clock=RclClock(clock_type=ClockType.STEADY_TIME)
        )
        self._thread.start()
        if v["auto_activate"]:
            self.trigger_configure()
            self.trigger_activate()

    # -- lifecycle (executor thread) ---------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.lifecycle_state = "inactive"
        self.get_logger().info("configured (inactive: ū = 0 until activated)")
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._switch(True, "active: playing feed-forward")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._switch(False, "inactive: the current period plays to its end, then ū = 0")
        return super().on_deactivate(state)

    def _switch(self, active: bool, text: str) -> None:
        with self._lock:
            if active:
                self.player.activate()
            else:
                self.player.deactivate()
            self._lock.notify_all()
        self.lifecycle_state = "active" if active else "inactive"
        self.get_logger().info(text)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.lifecycle_state = "unconfigured"
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.lifecycle_state = "finalized"
        return TransitionCallbackReturn.SUCCESS

    def _deactivate_on_fault(self) -> None:
        """A fault deactivates the plant (the transition runs here, on the executor thread)."""
        if self._fault_pending:
            self._fault_pending = False
            if self.lifecycle_state == "active":
                self.get_logger().error("fault: deactivated; activate again to play inputs")
                self.trigger_deactivate()

    # -- callbacks (executor thread) --------------------------------------------------------
    def _on_feedforward(self, msg: Feedforward) -> None:
        try:
            ff = feedforward_from_msg(msg, self.joint_names, self.n_samples, self.rate_hz)
        except MessageError as exc:
            self.get_logger().error(f"feed-forward refused: {exc}")
            self._publish_event("input_rejected", {"period": 0, "reason": str(exc)})
            return
        with self._lock:
            accepted = self.player.offer(Command(ff.period, ff.error_bound, ff.u))
            self._publish_events_locked()
            self._lock.notify_all()
        if accepted:
            self.get_logger().debug(f"feed-forward for period {ff.period} queued")

    def _on_ack(self, consumer: str, msg: UInt64) -> None:
        if int(msg.data) > self.player.plant.index + 1:  # no consumer can ack a future sample
            log_limited(
                self,
                "warning",
                f"{consumer} ack beyond the samples published: dropped",
            )
            return
        with self._lock:
            # Back after a restart: counted from now on. A restart before its loss was noticed
            # shows as acks going backwards (the acks of one consumer process only grow).
            restarted = int(msg.data) < self._last_ack.get(consumer, 0)
            self._last_ack[consumer] = int(msg.data)
            if consumer in self._absent or restarted:
                self._absent.discard(consumer)
                self.get_logger().info(f"{consumer} is back")
                self._acks[consumer] = max(int(msg.data), self.player.plant.index)
            self._acks[consumer] = max(self._acks.get(consumer, 0), int(msg.data))
            self._lock.notify_all()

    # -- the sample loop (own thread) -------------------------------------------------------
    def _run(self) -> None:
        try:
            if self.sim_time:
                self._wait_for_consumers()
            else:
                self._realtime_setup()
                self.clock_rt = DeadlineClock(self.rate_hz)
            while not self._stop.is_set() and rclpy.ok(context=self.context):
                self._one_sample()
        except Exception as exc:  # noqa: BLE001 - report and stop, never hang
            self.get_logger().fatal(f"plant loop failed: {exc!r}")
            self._stop.set()

    def _realtime_setup(self) -> None:
        """Real time: a short GIL switch interval, and SCHED_FIFO for this thread if asked."""
        # The executor thread (feed-forward decoding, parameter services) must not hold the GIL
        # for the default 5 ms while a sample is due.
        sys.setswitchinterval(0.0002)
        # Everything allocated so far is long-lived: keep the cyclic GC from walking it (a full
        # collection over the plant's arrays and ROS objects stalls a sample for milliseconds).
        gc.collect()
        gc.freeze()
        priority = int(self.values["realtime_priority"])
        if priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
                self.get_logger().info(f"sample thread at SCHED_FIFO priority {priority}")
            except (PermissionError, OSError) as exc:
                self.get_logger().warning(f"realtime_priority {priority} not granted ({exc})")

    def _wait_for_consumers(self) -> None:
        """Sim time: start once every consumer has acked and the samples and the clock reach
        it. A consumer's subscription can be in the graph before it is matched to this node's
        publisher (and anyone else's subscription can be matched first), so the wait is for
        each consumer among the subscribers and for every subscriber in the graph to be
        matched; after :data:`MATCH_WAIT_S` a subscriber that never matches (incompatible
        QoS, someone else's) no longer holds the start, and what is still missing is logged."""
        since = time.monotonic()
        warned = False
        with self._lock:
            while not self._stop.is_set():
                late = time.monotonic() - since >= MATCH_WAIT_S
                missing = self._consumers_missing(strict=not late)
                if missing is None:
                    return
                if late and not warned:
                    warned = True
                    self.get_logger().warning(f"sim time: still waiting for {missing}")
                self._lock.wait(0.05)

    def _consumers_missing(self, strict: bool) -> str | None:
        """What the start still waits for (None: nothing)."""
        silent = [c for c in self.consumers if c not in self._acks]
        if silent:
            return f"acks of {', '.join(silent)}"
        for pub in (self.pub_js, self.pub_clock):
            if pub is None:
                continue
            readers = self.get_subscriptions_info_by_topic(pub.topic_name)
            absent = sorted(set(self.consumers) - {r.node_name for r in readers})
            if absent:
                return f"{', '.join(absent)} to subscribe to {pub.topic_name} (use_sim_time set?)"
            matched = pub.get_subscription_count()
            if matched < len(self.consumers) or (strict and matched < len(readers)):
                return f"{len(readers) - matched} subscriber(s) of {pub.topic_name} to match"
        return None

    def _one_sample(self) -> None:
        with self._lock:
            due = self.player.tick(wait_for_command=self.sim_time)
            while not due and not self._stop.is_set():
                self._publish_events_locked()
                self._lock.wait(0.05)
                due = self.player.tick(wait_for_command=True)
            if not due:
                return
            sample = self.player.sample()
            n = sample.index
            if self.consumers:
                self._flow_control(n)
            self._publish_events_locked()
        stamp_ns = sample_stamp_ns(n, self.epoch_ns, self.rate_hz)
        if self.pub_clock is not None and n % self.clock_every == 0:
            self.pub_clock.publish(Clock(clock=time_msg(stamp_ns)))
        if not any(first <= n < first + count for first, count in self._drops):
            self.pub_js.publish(
                joint_state_msg(
                    stamp_ns, self.joint_names, sample.position, sample.velocity, sample.effort
                )
            )
        with self._lock:
            self.player.advance()
        if self.clock_rt is not None:
            self.clock_rt.wait_next()

    def _flow_control(self, n: int) -> None:
        """Sim time: wait (lock held) until every present consumer has acked up to n − window.

        A consumer whose ack publisher has gone (it died) is not waited for, so the plant keeps
        the arm safe and the others going; when it comes back it is counted from sample n on.
        """
        window = qos.SIM_TIME_WINDOW
        while not self._stop.is_set():
            behind = [c for c in self.consumers if self._acks.get(c, 0) + window <= n]
            if not behind:
                return
            for c in behind:
                present = self.count_publishers(names.ack_topic(c)) > 0
                if not present and c not in self._absent:
                    self._absent.add(c)
                    self.get_logger().warning(f"{c} is gone: not waiting for its acks")
            if all(c in self._absent for c in behind):
                return
            self._lock.wait(0.05)

    def _drain(self) -> list[tuple[str, dict[str, Any]]]:
        events, self.player.outbox = self.player.outbox, []
        return events

    def _publish_events_locked(self) -> None:
        """Publish the player's events in the order it made them (call with the lock held:
        the sample loop and the feed-forward callback both make events)."""
        for kind, fields in self._drain():
            if kind == "watchdog":
                self.get_logger().error(f"watchdog: {fields['reason']}")
                self._fault_pending = True
            elif kind in ("input_rejected", "input_refused", "input_clipped"):
                self.get_logger().warning(f"period {fields['period']}: {fields['reason']}")
            self._publish_event(kind, fields)

    def _publish_event(self, kind: str, fields: dict[str, Any]) -> None:
        if kind in ("period_started", "rest_ended"):
            fields = dict(fields, epoch_ns=self.epoch_ns, rate_hz=self.rate_hz)
        self.pub_events.publish(record_to_msg(kind, fields))

    # -- shutdown ---------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Stop the sample loop and write the timing report if one was asked for."""
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        self._thread.join(timeout=2.0)
        # Let reliable subscribers receive what is still in flight before the node goes (only
        # possible while the context lives: after SIGINT/SIGTERM rclpy has shut it down).
        if rclpy.ok(context=self.context):
            for pub in (self.pub_js, self.pub_events, self.pub_clock):
                if pub is not None:
                    try:
                        pub.wait_for_all_acked(Duration(seconds=1.0))
                    except Exception:  # noqa: BLE001 - the context went away meanwhile
                        break
        path = self.values["timing_report"]
        if path and self.clock_rt is not None and (stats := self.clock_rt.stats()) is not None:
            # The first 2 s (DDS discovery, first matches, imports on first use) apart as well.
            steady = self.clock_rt.stats(skip=int(2 * self.rate_hz))
            report = {**stats.__dict__, "after_warmup_2s": steady.__dict__ if steady else None}
            Path(path).write_text(json.dumps(report, indent=2) + "\n")


def _drop_ranges(values: list[float]) -> list[tuple[int, int]]:
    if len(values) % 2:
        raise ConfigError(f"drop_samples: needs [first, count] pairs, got {values!r}")
    return [(int(values[i]), int(values[i + 1])) for i in range(0, len(values), 2)]


def main(args: list[str] | None = None) -> int:
    """Entry point of ``ros2 run ham_rc_plant plant``."""
    return run_node(names.PLANT_NODE, PlantNode, args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
