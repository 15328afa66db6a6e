"""No ``ham-rc`` input produces a traceback: every bad input is one line on stderr and exit 2.

Bad output paths in particular (an existing file, a path under a file, a directory that cannot
be written) are refused before anything runs: no simulation, no ROS process, no file written.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config" / "tracking.yaml"
FILE = REPO / "README.md"  # an existing file

BAD_OUT = {
    "an existing file": (FILE, "exists and is not a directory"),
    "under a file": (FILE / "out", "cannot be created, .* is not a directory"),
    "not writable": (Path("/proc/ham_rc_out"), "cannot write in /proc"),
}


def ham_rc(*args: str | Path, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "ham_rc_learner.cli", *map(str, args)],
        capture_output=True,
        text=True,
        check=False,  # the test reads the return code
        timeout=timeout,
        cwd=REPO,
    )


def assert_one_line_error(result: subprocess.CompletedProcess[str], pattern: str) -> None:
    import re

    assert "Traceback" not in result.stderr, result.stderr
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2 and len(lines) == 1, (result.returncode, result.stderr)
    assert re.search(pattern, lines[0]), lines[0]


@pytest.mark.parametrize("case", sorted(BAD_OUT))
@pytest.mark.parametrize("verb", ["simulate", "run", "analyze"])
def test_bad_out_is_refused_before_anything_starts(verb: str, case: str, tmp_path: Path) -> None:
    out, pattern = BAD_OUT[case]
    first = {"simulate": CONFIG, "run": CONFIG, "analyze": tmp_path / "bag"}[verb]
    extra = ["--sim-time", "--timeout", "20"] if verb == "run" else []
    result = ham_rc(verb, first, "--out", out, *extra)
    assert_one_line_error(result, f"--out {out}: {pattern}")
    assert not (tmp_path / "bag").exists()


@pytest.mark.parametrize("case", sorted(BAD_OUT))
def test_bad_record_path_is_refused(case: str, tmp_path: Path) -> None:
    bag, _pattern = BAD_OUT[case]
    if case != "an existing file":
        bag = bag / "bag" if case == "not writable" else bag
    result = ham_rc(
        "run", CONFIG, "--out", tmp_path / "run", "--sim-time", "--record", bag, "--timeout", "20"
    )
    assert "Traceback" not in result.stderr and result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert not (tmp_path / "run" / "logs").exists(), "no node was started"


@pytest.mark.parametrize(
    "args,pattern",
    [
        (["play", "/nowhere/bag"], "no such bag"),
        (["play", FILE], "not a bag"),
        (["bag", "info", FILE], "not a bag"),
        (["bag", "repair", "/nowhere/bag"], "no such bag"),
        (["simulate", "/nowhere.yaml", "--out", "/tmp/x"], "cannot read"),
        (["run", FILE, "--out", "/tmp/x"], "README.md"),
    ],
)
def test_other_bad_input_is_one_line(args: list, pattern: str) -> None:
    assert_one_line_error(ham_rc(*args), pattern)
