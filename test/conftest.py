"""Session-wide test setup: DDS isolation and child-process hygiene.

The ROS variables are set at import time, before any test module can import
rclpy, so every participant of this run (in-process or in a child started with
the ``ros_env`` environment) only ever meets the other participants of the run:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: no discovery beyond this host;
* ``ROS_DOMAIN_ID``: ``$HAM_RC_TEST_DOMAIN_ID`` if set, else a domain reserved with a
  file lock (``ros_domain.reserve_domains``), so two concurrent test runs on one machine
  (e.g. CI and a developer) never share one;
* ``RMW_IMPLEMENTATION=rmw_fastrtps_cpp``: the RMW that requirements.lock installs.

Child processes go through the ``spawn`` fixture: each starts in its own
session (so its own process group) and at teardown the whole group gets
SIGINT, then SIGKILL after a grace period, so no test leaves processes behind
(and PR_SET_PDEATHSIG kills a direct child should pytest itself be killed).
``start_process``/``stop_process_group`` do the same outside a fixture.
"""

import ctypes
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest
from ros_domain import reserve_domains

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ['ROS_DOMAIN_ID'] = os.environ.get('HAM_RC_TEST_DOMAIN_ID') or str(reserve_domains()[0])
os.environ['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
for _var in ('ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS'):  # would widen or warn
    os.environ.pop(_var, None)


@pytest.fixture
def ros_env():
    """A copy of the isolated environment, to pass to subprocesses (and edit)."""
    return dict(os.environ)


_prctl = ctypes.CDLL(None, use_errno=True).prctl  # looked up before any fork
_PR_SET_PDEATHSIG = 1


def _die_with_parent():
    """preexec_fn: SIGKILL the child if pytest dies without a teardown."""
    _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)


def _group_alive(pgid):
    """Whether any non-zombie process is in group ``pgid`` (reads /proc)."""
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rpartition(')')[2].split()
        except OSError:  # exited meanwhile
            continue
        if fields[0] != 'Z' and int(fields[2]) == pgid:  # state, ppid, pgrp
            return True
    return False


def stop_process_group(proc, grace=10.0):
    """SIGINT the process group led by ``proc``; SIGKILL what is left after ``grace`` s.

    Returns the leader's exit code.
    """
    pgid = proc.pid  # start_new_session=True made the child its group leader
    for sig in (signal.SIGINT, signal.SIGKILL):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            break
        deadline = time.monotonic() + grace
        while _group_alive(pgid) and time.monotonic() < deadline:
            time.sleep(0.05)
        if not _group_alive(pgid):
            break
    return proc.wait()


def start_process(cmd, env, **kwargs):
    """Popen ``cmd`` in a new session/process group (stdin from /dev/null)."""
    kwargs.setdefault('stdin', subprocess.DEVNULL)
    return subprocess.Popen(
        cmd,
        env=env,
        start_new_session=True,
        # PR_SET_PDEATHSIG can only be set in the child; _die_with_parent makes one syscall.
        preexec_fn=_die_with_parent,  # noqa: PLW1509
        **kwargs,
    )


@pytest.fixture
def spawn(ros_env):
    """``spawn(cmd, **popen_kwargs) -> Popen``; every group is stopped at teardown.

    ``env`` defaults to ``ros_env``; ``grace`` (s) is how long SIGINT may take.
    """
    started = []

    def _spawn(cmd, env=None, grace=10.0, **kwargs):
        proc = start_process(cmd, ros_env if env is None else env, **kwargs)
        started.append((proc, grace))
        return proc

    yield _spawn
    for proc, grace in reversed(started):
        stop_process_group(proc, grace)
        for stream in (proc.stdin, proc.stdout, proc.stderr):
            if stream is not None:
                stream.close()


@pytest.fixture(scope="session")
def colcon_install(tmp_path_factory):
    """Install base of one colcon build of src/, shared by every test of the session."""
    from test_packaging import colcon_build

    return colcon_build(tmp_path_factory.mktemp("colcon_ws"))
