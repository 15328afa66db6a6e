"""Every node uses the project's Fast DDS profile: a killed node leaves the graph within ~2 s.

Fast DDS' default participant lease is 20 s; ham_rc's profile (``fastdds_ham_rc.xml``, applied
by the node runtime) sets 2 s, which is what lets the supervisor report a lost peer quickly and
the plant stop waiting for a lost consumer. Each node here is SIGKILLed (no goodbye message is
sent, only the lease can tell) and must be gone from the graph of a probe within 4 s.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "tracking.yaml"
GONE_WITHIN_S = 4.0
MODULES = {
    "plant": "ham_rc_plant.node",
    "learner": "ham_rc_learner.nodes.learner",
    "supervisor": "ham_rc_learner.nodes.supervisor",
    "recorder": "ham_rc_learner.nodes.recorder",
}


@pytest.fixture
def probe():
    context = Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = Node("ham_rc_lease_probe", context=context)
    yield node
    node.destroy_node()
    rclpy.try_shutdown(context=context)


def _present(probe: Node, name: str) -> bool:
    return name in probe.get_node_names()


@pytest.mark.ros
@pytest.mark.timeout(120)
@pytest.mark.parametrize("name", sorted(MODULES))
def test_a_killed_node_leaves_the_graph_within_the_lease(name, spawn, probe, tmp_path) -> None:
    cmd = [sys.executable, "-m", MODULES[name], "--ros-args", "--params-file", str(CONFIG)]
    if name == "recorder":
        cmd += ["-p", f"recorder:bag_path:={tmp_path / 'bag'}"]
    if name == "supervisor":
        cmd += ["-p", "supervisor:autostart:=false"]
    env = {k: v for k, v in os.environ.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    log = tmp_path / f"{name}.log"
    with log.open("w") as out:
        proc = spawn(cmd, env=env, stdout=out, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + 60.0
    while not _present(probe, name):
        assert proc.poll() is None, log.read_text()
        assert time.monotonic() < deadline, f"{name} never appeared: {log.read_text()}"
        time.sleep(0.1)
    time.sleep(1.0)  # fully matched
    os.kill(proc.pid, signal.SIGKILL)
    killed = time.monotonic()
    proc.wait()
    while _present(probe, name):
        gone_s = time.monotonic() - killed
        assert gone_s <= GONE_WITHIN_S, f"{name} still on the graph {gone_s:.1f} s after SIGKILL"
        time.sleep(0.1)
