"""A foreign node that publishes hypothesis-generated malformed messages on every project topic
a ham_rc node subscribes to (run as its own process by ``test_fuzz.py``).

Each message is a well-formed template with one defect drawn by hypothesis from a catalogue of
contract violations: what ``ham_rc_msgs/msg/*.msg``, ``checks.py`` and the nodes say an input must
not be (a joint missing or named twice, a non-finite value, a stamp off the sample grid, an
unknown enumeration code, period 0, a non-positive bound, an effort of the wrong size, an event
field its kind does not use, a rest that ends before its period, an ack of a future sample…).
A *well-formed* foreign message is another threat (a second publisher), which the nodes detect
in other ways; it is deliberately not generated here.

Usage: ``python fuzz_publisher.py SECONDS SEED N RATE_HZ JOINT [JOINT ...]``. It creates its
publishers, waits 2 s for discovery and prints ``ready``; it then waits for a line on stdin
(EOF: it exits without publishing), prints ``fuzzing`` and publishes for SECONDS, and on exit
prints how many messages it published per topic, as JSON. The test thus decides when the fuzz
starts (after the plant's first event: see test_fuzz.py), however slowly this process started.
"""

from __future__ import annotations

import contextlib
import json
import math
import sys
import time
from typing import Any

import rclpy
from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import UInt64

from ham_rc_msgs.msg import Feedforward, PeriodPlan, PeriodResult, PlantEvent
from ham_rc_msgs_py import names, qos

BAD_FLOATS = st.sampled_from([math.nan, math.inf, -math.inf])


def joint_states(joints: list[str], rate_hz: float) -> st.SearchStrategy[Any]:
    def build(n: int, q: list[float], defect: str, bad: float, offset: int) -> JointState:
        msg = JointState()
        stamp = round(n * 1e9 / rate_hz)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        msg.name = list(joints)
        msg.position = list(q)
        msg.velocity = [0.0] * len(joints)
        if defect == "missing joint":
            msg.name, msg.position = msg.name[1:], msg.position[1:]
        elif defect == "unknown joint":
            msg.name = ["elbow_of_someone_else", *msg.name[1:]]
        elif defect == "joint twice":
            msg.name = [msg.name[0]] * len(msg.name)
        elif defect == "length":
            msg.position = [*msg.position, 0.0]
        elif defect == "non-finite":
            msg.position = [bad, *msg.position[1:]]
        elif defect == "off the grid":
            msg.header.stamp.nanosec = (msg.header.stamp.nanosec + offset) % 1_000_000_000
        elif defect == "nanosec":
            msg.header.stamp.nanosec = 1_000_000_000 + offset
        elif defect == "before the epoch":
            msg.header.stamp.sec = -1 - n % 1000
        return msg

    return st.builds(
        build,
        st.integers(0, 10**6),
        st.lists(st.floats(-3, 3), min_size=len(joints), max_size=len(joints)),
        st.sampled_from(
            [
                "missing joint",
                "unknown joint",
                "joint twice",
                "length",
                "non-finite",
                "off the grid",
                "nanosec",
                "before the epoch",
            ]
        ),
        BAD_FLOATS,
        st.integers(2_000, 400_000),
    )


def feedforwards(joints: list[str], n_samples: int, rate_hz: float) -> st.SearchStrategy[Any]:
    def build(period: int, defect: str, bad: float, code: int) -> Feedforward:
        msg = Feedforward(
            period=period,
            phase=Feedforward.PHASE_BASE,
            error_bound=0.02,
            joint_names=list(joints),
            n_samples=n_samples,
            rate_hz=rate_hz,
        )
        effort = [0.0] * (n_samples * len(joints))
        if defect == "effort size":
            effort = effort[:-1]
        elif defect == "non-finite":
            effort[code % len(effort)] = bad
        elif defect == "phase":
            msg.phase = 4 + code % 250
        elif defect == "period 0":
            msg.period = 0
        elif defect == "bound":
            msg.error_bound = -0.02 if code % 2 else bad
        elif defect == "joints":
            msg.joint_names = [*joints, "extra"]
        elif defect == "n_samples":
            msg.n_samples = n_samples + 1 + code
        elif defect == "rate":
            msg.rate_hz = rate_hz / 2
        msg.effort = effort
        return msg

    return st.builds(
        build,
        st.integers(1, 200),
        st.sampled_from(
            [
                "effort size",
                "non-finite",
                "phase",
                "period 0",
                "bound",
                "joints",
                "n_samples",
                "rate",
            ]
        ),
        BAD_FLOATS,
        st.integers(0, 10**6),
    )


def plant_events(n_samples: int, rate_hz: float) -> st.SearchStrategy[Any]:
    def build(period: int, start: int, kind: int, defect: str, bad: float, k: int) -> PlantEvent:
        msg = PlantEvent(period=period, start_sample=start, epoch_ns=0, rate_hz=rate_hz)
        if kind == PlantEvent.PERIOD_STARTED:
            msg.kind, msg.n_samples = kind, n_samples
        else:
            msg.kind = PlantEvent.REST_ENDED
            msg.end_sample, msg.ready_sample = start + n_samples, start + n_samples + k
        if defect == "kind":
            msg.kind = 6 + k % 250
        elif defect == "rate":
            msg.rate_hz = bad if k % 2 else rate_hz + 1.0
        elif defect == "epoch":
            msg.epoch_ns = 1 + k
        elif defect == "unused field":
            msg.reason = "should be empty"
        elif defect == "order":
            msg.kind, msg.end_sample, msg.ready_sample = PlantEvent.REST_ENDED, start + 2, start + 1
        elif defect == "period 0":
            msg.period = 0
        elif defect == "n_samples":
            msg.kind, msg.n_samples = PlantEvent.PERIOD_STARTED, n_samples + 1 + k
        elif defect == "watchdog with a rate":  # a watchdog uses neither epoch nor rate
            msg.kind, msg.sample, msg.reason = PlantEvent.WATCHDOG, start, "diverged"
        elif defect == "refusal of period 0":
            msg = PlantEvent(kind=PlantEvent.INPUT_REFUSED, period=0, reason="refused")
        return msg

    return st.builds(
        build,
        st.integers(1, 200),
        st.integers(0, 10**6),
        st.sampled_from([PlantEvent.PERIOD_STARTED, PlantEvent.REST_ENDED]),
        st.sampled_from(
            [
                "kind",
                "rate",
                "epoch",
                "unused field",
                "order",
                "period 0",
                "n_samples",
                "watchdog with a rate",
                "refusal of period 0",
            ]
        ),
        BAD_FLOATS,
        st.integers(0, 10**6),
    )


def plans() -> st.SearchStrategy[Any]:
    def build(period: int, defect: str, bad: float, k: int) -> PeriodPlan:
        msg = PeriodPlan(
            period=period,
            phase=PeriodPlan.PHASE_PERTURBED,
            action=PeriodPlan.ACTION_PERTURB,
            base=max(period - 1, 1),
            gain=0.0,
            epsilon=1.0,
            error_bound=0.02,
        )
        if defect == "phase":
            msg.phase = 4 + k % 250
        elif defect == "action":
            msg.action = 6 + k % 250
        elif defect == "period 0":
            msg.period = 0
        elif defect == "epsilon":
            msg.epsilon = -1.0 if k % 2 else bad
        elif defect == "bound":
            msg.error_bound = 0.0 if k % 2 else bad
        elif defect == "gain":
            msg.gain = -5000.0 if k % 2 else bad
        elif defect == "amplitude":
            msg.amplitude = [5.0, bad]
        return msg

    return st.builds(
        build,
        st.integers(1, 200),
        st.sampled_from(["phase", "action", "period 0", "epsilon", "bound", "gain", "amplitude"]),
        BAD_FLOATS,
        st.integers(0, 10**6),
    )


def results(n_samples: int) -> st.SearchStrategy[Any]:
    def build(period: int, defect: str, bad: float, k: int) -> PeriodResult:
        msg = PeriodResult(
            period=period,
            cost=0.5,
            complete=True,
            samples=n_samples,
            step=math.nan,
            epsilon=math.nan,
        )
        if defect == "nan cost when complete":
            msg.cost = math.nan
        elif defect == "cost when incomplete":
            msg.complete, msg.samples = False, n_samples - 1 - k % n_samples
        elif defect == "period 0":
            msg.period = 0
        elif defect == "too many samples":
            msg.samples = n_samples + 1 + k
        elif defect == "too few samples":
            msg.samples = n_samples - 1 - k % n_samples
        elif defect == "negative cost":
            msg.cost = -0.5
        elif defect == "infinite cost":
            msg.cost = math.inf
        elif defect == "step":
            msg.step = bad if not math.isnan(bad) else math.inf
        return msg

    return st.builds(
        build,
        st.integers(1, 200),
        st.sampled_from(
            [
                "nan cost when complete",
                "cost when incomplete",
                "period 0",
                "too many samples",
                "too few samples",
                "negative cost",
                "infinite cost",
                "step",
            ]
        ),
        BAD_FLOATS,
        st.integers(0, 10**6),
    )


def acks() -> st.SearchStrategy[Any]:
    return st.builds(lambda v: UInt64(data=v), st.integers(2**40, 2**63))


def main(argv: list[str]) -> int:
    seconds, chosen_seed = float(argv[0]), int(argv[1])
    n_samples, rate_hz, joints = int(argv[2]), float(argv[3]), list(argv[4:])
    rclpy.init()
    node = Node("ham_rc_fuzzer")
    topics = {
        names.JOINT_STATES: (JointState, qos.SAMPLES, joint_states(joints, rate_hz)),
        names.FEEDFORWARD: (Feedforward, qos.CONTROL, feedforwards(joints, n_samples, rate_hz)),
        names.PLANT_EVENTS: (PlantEvent, qos.CONTROL, plant_events(n_samples, rate_hz)),
        names.PLAN: (PeriodPlan, qos.CONTROL, plans()),
        names.PERIOD_RESULT: (PeriodResult, qos.CONTROL, results(n_samples)),
        names.ack_topic("learner"): (UInt64, qos.ACKS, acks()),
    }
    publishers = {
        t: node.create_publisher(cls, t, profile) for t, (cls, profile, _) in topics.items()
    }
    time.sleep(2.0)  # discovery
    print("ready", flush=True)
    if not sys.stdin.readline():  # the test went away before it said go
        node.destroy_node()
        rclpy.shutdown()
        return 0
    print("fuzzing", flush=True)
    sent = dict.fromkeys(topics, 0)
    ends = time.monotonic() + seconds
    strategy = st.one_of(*(st.tuples(st.just(t), s) for t, (_, _, s) in topics.items()))

    @seed(chosen_seed)
    @settings(
        max_examples=10**7,
        database=None,
        deadline=None,
        phases=[Phase.generate],
        suppress_health_check=list(HealthCheck),
    )
    @given(strategy)
    def publish(item: tuple[str, Any]) -> None:
        if time.monotonic() >= ends:
            raise _Done  # (generation only: hypothesis neither shrinks nor replays it)
        topic, msg = item
        publishers[topic].publish(msg)
        sent[topic] += 1
        time.sleep(0.002)

    with contextlib.suppress(_Done):
        publish()
    node.destroy_node()
    rclpy.shutdown()
    print(json.dumps(sent), flush=True)
    return 0


class _Done(Exception):
    pass


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
