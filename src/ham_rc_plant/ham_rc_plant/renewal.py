"""A sample-rate writer that is made anew when one of its readers leaves (sim time).

Why: Fast DDS 2.14 (the Jazzy wheels' RMW) can keep samples in a reliable, volatile writer's
history for good, and every reader that matches the writer later is then told, one sequence
number at a time, that everything since is irrelevant. Measured in the soak (docs/faults.md#soak,
2026-12-17): a learner SIGKILLed with 400 samples in flight, a new learner matched while the
plant waited (flow control, sim time), then the dead reader was removed; the first of those 400
samples stayed in the plant's ``/joint_states`` history, and the learner restarted 231,000
samples later was sent a GAP from it (sequence numbers 993,947 to 1,225,033) and started 20 MiB
bigger. Each learner restarted later in the run starts bigger still: the reader records every
sequence number of the GAP in a node of a memory pool that it keeps.

The cause, in Fast DDS's ``StatefulWriter::check_acked_status``: when no matched reader has a
change pending, the writer moves the point up to which it tells its history "acknowledged by
all" to its next sequence number without handing over the samples below it. That happens when
the dead reader is removed while the only other reader has just matched (its low mark is still
the history's first sample, it is owed nothing) and the plant publishes nothing (it is waiting,
as it does in sim time). The samples below are then never removed (a KEEP_LAST history drops its
oldest only when full, and flow control keeps it far from full). In real time the plant never
waits, so a reader has a sample pending and the jump does not happen.

What this does: after a reader has left (the writer's matched count went down), the plant
lets the remaining readers acknowledge what the old writer sent, makes a new writer on the same
topic with the same QoS, waits until it is matched by as many readers as the old one, and then
publishes on the new one only and destroys the old one: nothing is lost, nothing is sent twice,
and the order is kept. It runs in the sample thread between two samples, which sim time
allows (the plant is the clock); it is not used in real time.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import QoSProfile

__all__ = ["LOOK_EVERY_S", "RENEW_WAIT_S", "RenewingPublisher"]

#: The matched count is looked at most this often (wall time; a look costs about 2 µs).
LOOK_EVERY_S = 0.005
#: At most this long for the remaining readers to acknowledge the old writer's samples, and as
#: long again for the new writer to be matched by them (then the plant goes on and says so).
RENEW_WAIT_S = 5.0


class RenewingPublisher:
    """A publisher on ``topic`` that :meth:`renew_if_a_reader_left` replaces by a new one."""

    def __init__(
        self,
        node: Node,
        msg_type: Any,
        topic: str,
        profile: QoSProfile,
        stopped: threading.Event,
    ) -> None:
        self.node = node
        self.msg_type = msg_type
        self.profile = profile
        self.stopped = stopped
        self.publisher = node.create_publisher(msg_type, topic, profile)
        self.topic_name: str = self.publisher.topic_name
        self._matched = 0  # the matched count at the last look
        self._left = False  # a reader left since the last renewal
        self._looked = -math.inf  # when (monotonic) the matched count was last looked at

    def publish(self, msg: Any) -> None:
        self.publisher.publish(msg)

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()

    def wait_for_all_acked(self, timeout: Duration) -> bool:
        return bool(self.publisher.wait_for_all_acked(timeout))

    def look(self) -> None:
        """Note whether a reader left since the last look (cheap: call it often, also while
        the plant waits, so that a reader leaving and another joining are both seen)."""
        now = time.monotonic()
        if now - self._looked < LOOK_EVERY_S:
            return
        self._looked = now
        matched = self.publisher.get_subscription_count()
        if matched < self._matched:
            self._left = True
        self._matched = matched

    def renew_if_a_reader_left(self) -> bool:
        """Replace the writer if a reader left since the last renewal (see the module doc);
        whether it did."""
        self.look()
        if not self._left or self.stopped.is_set():
            return False
        self._left = False
        old = self.publisher
        deadline = time.monotonic() + RENEW_WAIT_S
        acked = False
        while not acked and time.monotonic() < deadline:  # in slices: a shutdown stops it
            if self.stopped.is_set():
                return False  # shutting down: the node destroys the writer
            acked = bool(old.wait_for_all_acked(Duration(seconds=0.05)))
        readers = old.get_subscription_count()
        new = self.node.create_publisher(self.msg_type, self.topic_name, self.profile)
        deadline = time.monotonic() + RENEW_WAIT_S
        while new.get_subscription_count() < readers and time.monotonic() < deadline:
            if self.stopped.is_set():
                self.node.destroy_publisher(new)
                return False
            time.sleep(0.002)
        matched = new.get_subscription_count()
        self.publisher = new
        self.node.destroy_publisher(old)
        self._matched = matched
        logger = self.node.get_logger()
        if acked and matched >= readers:
            logger.info(
                f"a reader of {self.topic_name} left: writer renewed, {matched} reader(s) "
                "matched again (docs/faults.md#soak)"
            )
        else:
            logger.warning(
                f"a reader of {self.topic_name} left: writer renewed, but "
                f"{'not every sample was acknowledged, ' if not acked else ''}"
                f"{matched} of {readers} reader(s) matched again within {RENEW_WAIT_S:g} s"
            )
        return True

    def destroy(self) -> None:
        self.node.destroy_publisher(self.publisher)
