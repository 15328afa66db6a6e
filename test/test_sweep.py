"""``ham-rc sweep``: a grid of offline-twin runs, locally and on a Dask cluster.

The rows are checked against the twin itself (a direct ``simulate`` of the same merged config
gives the same final cost, bit for bit), the Dask run against the local one, and the failure
paths (bad keys and values, a point whose run faults, Ctrl-C, ``--resume``) by what they leave
on disk.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pytest

from ham_rc_learner.cli import main
from ham_rc_learner.experiment.config import config_from_parameters, load_config
from ham_rc_learner.sweep import (
    ROW_FIELDS,
    InlineExecutor,
    SweepError,
    expand,
    plan_sweep,
    point_id,
    run_points,
)
from ham_rc_learner.sweep.grid import parse_grid_option
from ham_rc_learner.twin import simulate

ROOT = Path(__file__).resolve().parent.parent
TRACKING = ROOT / "config" / "tracking.yaml"
DASK = Path(sys.executable).parent / "dask"
GRID = ["--grid", "supervisor:gain=2000,5000", "--grid", "supervisor:error_bound=0.01,0.02"]
SMALL = ["--set", "supervisor:max_periods=4"]


def rows_of(out: Path) -> list[dict[str, str]]:
    with (out / "sweep.csv").open(newline="") as fh:
        return list(csv.DictReader(fh))


def header_of(out: Path) -> list[str]:
    return (out / "sweep.csv").read_text().splitlines()[0].split(",")


def sweep(out: Path, *extra: str, grid: list[str] = GRID, settings: list[str] = SMALL) -> int:
    return main(["sweep", str(TRACKING), *grid, *settings, "--out", str(out), *extra])


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "local"
    assert sweep(out, "--workers", "2") == 0
    return out


def test_local_sweep_rows_are_the_twins_results(local_sweep: Path) -> None:
    assert header_of(local_sweep) == ["supervisor:gain", "supervisor:error_bound", *ROW_FIELDS]
    rows = rows_of(local_sweep)
    assert [(r["supervisor:gain"], r["supervisor:error_bound"]) for r in rows] == [
        ("2000.0", "0.01"),
        ("2000.0", "0.02"),
        ("5000.0", "0.01"),
        ("5000.0", "0.02"),
    ]
    base = load_config(TRACKING)
    for row in rows:
        assert row["status"] == "ok"
        direct = simulate(
            config_from_parameters(
                {
                    **base.values,
                    "gain": float(row["supervisor:gain"]),
                    "error_bound": float(row["supervisor:error_bound"]),
                    "max_periods": 4,
                }
            )
        )
        summary = direct.summary()
        assert row["final_cost"] == repr(summary["final_cost"])  # bit for bit
        assert row["initial_cost"] == repr(summary["initial_cost"])
        assert row["periods"] == "4" and row["frozen_at"] == ""
        assert row["excess_time_s"] == repr(direct.reports[-1].excess_time_s)
        assert float(row["reduction"]) == summary["initial_cost"] / summary["final_cost"]
        assert float(row["wall_s"]) > 0


def test_local_sweep_point_folders_rerun_to_the_same_result(local_sweep: Path) -> None:
    folders = sorted((local_sweep / "points").iterdir())
    assert len(folders) == 4
    finals = {r["final_cost"] for r in rows_of(local_sweep)}
    for folder in folders:
        assert {p.name for p in folder.iterdir()} >= {
            "parameters.yaml",
            "periods.csv",
            "summary.json",
            "trajectories.npz",
            "point.json",
        }
        again = simulate(load_config(folder / "parameters.yaml"))
        assert repr(again.summary()["final_cost"]) in finals
        stored = json.loads((folder / "point.json").read_text())
        assert stored["id"] == folder.name == point_id(again.config.values)


def test_local_sweep_report_ranks_best_first(local_sweep: Path) -> None:
    text = (local_sweep / "sweep.md").read_text()
    table = [line for line in text.splitlines() if line.startswith("| ") and "rank" not in line]
    ranked_ids = [line.rsplit("[", 1)[1].split("]")[0] for line in table]
    assert sorted(ranked_ids) == sorted(p.name for p in (local_sweep / "points").iterdir())
    costs = [
        json.loads((local_sweep / "points" / i / "point.json").read_text())["row"]["final_cost"]
        for i in ranked_ids
    ]
    assert costs == sorted(costs) and len(set(costs)) > 1
    figure = local_sweep / "sweep_final_cost.png"
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "sweep_final_cost.png" in text


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.1)


@pytest.mark.timeout(240)
def test_dask_sweep_equals_local(local_sweep: Path, spawn, tmp_path: Path) -> None:
    """A scheduler and two single-threaded workers on localhost (ports chosen by the OS,
    the address read from the scheduler file); the spawn fixture always stops them."""
    from distributed import Client

    info = tmp_path / "scheduler.json"
    logs = (tmp_path / "scheduler.log").open("w"), (tmp_path / "workers.log").open("w")
    spawn(
        [
            str(DASK),
            "scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(info),
        ],
        stdout=logs[0],
        stderr=subprocess.STDOUT,
    )
    wait_for(lambda: info.exists() and "address" in info.read_text(), 60, "the scheduler")
    address = json.loads(info.read_text())["address"]
    spawn(
        [
            str(DASK),
            "worker",
            "--scheduler-file",
            str(info),
            "--nworkers",
            "2",
            "--nthreads",
            "1",
            "--no-dashboard",
            "--local-directory",
            str(tmp_path / "workers"),
        ],
        stdout=logs[1],
        stderr=subprocess.STDOUT,
    )
    with Client(address, timeout=30, set_as_default=False) as client:
        client.wait_for_workers(2, timeout=90)
    out = tmp_path / "dask"
    assert sweep(out, "--scheduler", address) == 0
    assert header_of(out) == header_of(local_sweep)
    local, remote = rows_of(local_sweep), rows_of(out)
    assert [r["final_cost"] for r in remote] == [r["final_cost"] for r in local]
    for a, b in zip(local, remote, strict=True):
        assert {k: v for k, v in a.items() if k != "wall_s"} == {
            k: v for k, v in b.items() if k != "wall_s"
        }
    assert sorted(p.name for p in (out / "points").iterdir()) == sorted(
        p.name for p in (local_sweep / "points").iterdir()
    )
    for log in logs:
        log.close()


BAD = [
    (["--grid", "supervisor:gian=1"], "supervisor:gian: unknown parameter"),
    (["--grid", "plant:gain=1"], "plant:gain: belongs to node supervisor"),
    (["--grid", "gain=1"], "gain: belongs to node supervisor"),
    (["--grid", "supervisor:optimal.k_d=1"], "supervisor:optimal.k_d: a /** parameter"),
    (["--grid", "robot:gain=1"], "robot:gain: unknown node"),
    (["--grid", "optimal.k_d=1,2"], "optimal.k_d: not used in mode tracking"),
    (["--grid", "supervisor:gain=-1,5000"], "supervisor:gain: must be > 0"),
    (["--grid", "supervisor:gain=fast"], "supervisor:gain: must be a number"),
    (["--grid", "supervisor:max_periods=2.5"], "supervisor:max_periods: must be a whole number"),
    (["--grid", "supervisor:stop_rule=paper,fast"], "supervisor:stop_rule: must be one of"),
    (["--grid", "plant:kp=100,200"], "plant:kp: must be a list"),
    (["--grid", "plant:kp=[100,100],[200]"], "plant:kp: must have 2 elements"),
    (["--grid", "supervisor:gain=[1"], "supervisor:gain=[1: not a comma-separated list"),
    (["--grid", "supervisor:gain="], "supervisor:gain: no values"),
    (["--grid", "supervisor:gain"], "expected KEY=VALUES"),
    (["--grid", "supervisor:gain=1,1.0"], "supervisor:gain: value 1.0 given twice"),
    (["--grid", "supervisor:gain=1", "--grid", "supervisor:gain=2"], "given twice"),
    (
        ["--grid", "supervisor:gain=1", "--set", "supervisor:error_bound=0"],
        "supervisor:error_bound: must be > 0",
    ),
    (["--grid", "supervisor:gain=1", "--set", "supervisor:gain=2"], "supervisor:gain: given twice"),
    # each value valid alone, the second point's config is not: refused before the first runs
    (["--grid", "period_s=4.0,0.0015"], "point period_s=0.0015: period_s"),
    ([], "--grid: at least one"),
]


@pytest.mark.parametrize(("args", "message"), BAD, ids=[m for _, m in BAD])
def test_bad_key_or_value_is_refused_before_anything_runs(
    args: list[str], message: str, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    assert main(["sweep", str(TRACKING), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("ham-rc sweep: error: "), err
    assert message in err, err
    assert not out.exists()


def test_keys_and_values_syntax() -> None:
    kp = parse_grid_option("plant:kp=[100,100],[200, 2e2]")
    assert kp.key.section == "plant" and kp.values == ([100.0, 100.0], [200.0, 200.0])
    shared = parse_grid_option("/**:reference.theta2_amplitude=0.5,1e0")
    assert shared.key.name == "reference.theta2_amplitude" and shared.values == (0.5, 1.0)
    assert parse_grid_option("plant:arm.b1=2.0").key.param.owner == "plant"
    rules = parse_grid_option("supervisor:stop_rule=paper,safeguarded")
    assert rules.values == ("paper", "safeguarded")


def test_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path: Path, capsys) -> None:
    """A gain valid for the schema but far too large trips the plant's watchdog."""
    out = tmp_path / "out"
    grid = ["--grid", "supervisor:gain=5e6,5000"]
    settings = ["--set", "supervisor:max_periods=4", "--set", "plant:max_position=1.5"]
    assert sweep(out, "--workers", "1", grid=grid, settings=settings) == 0
    wild, tame = rows_of(out)
    assert wild["supervisor:gain"] == "5000000.0" and wild["status"].startswith("fault: ")
    assert "beyond" in wild["status"], wild["status"]
    assert wild["initial_cost"] == repr(0.9375000000000001)  # period 1 ran before the fault
    assert tame["status"] == "ok" and float(tame["final_cost"]) < float(tame["initial_cost"])
    assert "1 ok, 1 failed" in capsys.readouterr().out
    md = (out / "sweep.md").read_text().splitlines()
    assert [line for line in md if line.startswith("| ")][-1].count("fault: ") == 1


def test_resume_runs_nothing_new(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    grid = ["--grid", "supervisor:gain=3000,4000"]
    assert sweep(out, "--workers", "1", grid=grid) == 0
    before = {p: p.stat().st_mtime_ns for p in out.glob("points/*/*")}
    csv_before = (out / "sweep.csv").read_text()
    capsys.readouterr()
    assert sweep(out, "--workers", "1", "--resume", grid=grid) == 0
    assert "(0 run now, 2 done earlier)" in capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in out.glob("points/*/*")} == before
    assert (out / "sweep.csv").read_text() == csv_before
    assert sweep(out, grid=grid) == 2  # without --resume a sweep is never overwritten
    assert "holds a sweep already" in capsys.readouterr().err
    # a point that ended in an error (not a result) is run again; the others are kept
    victim = next(out.glob("points/*/point.json"))
    stored = json.loads(victim.read_text())
    stored["row"]["status"] = "error: KilledWorker: lost"
    victim.write_text(json.dumps(stored))
    assert sweep(out, "--workers", "1", "--resume", grid=grid) == 0
    assert "(1 run now, 1 done earlier)" in capsys.readouterr().out
    assert victim.stat().st_mtime_ns != before[victim]
    untimed = [{k: v for k, v in r.items() if k != "wall_s"} for r in rows_of(out)]
    earlier = csv.DictReader(csv_before.splitlines())
    assert untimed == [{k: v for k, v in r.items() if k != "wall_s"} for r in earlier]


@pytest.mark.timeout(180)
def test_ctrl_c_keeps_finished_points_and_resume_finishes(tmp_path: Path, spawn, capsys) -> None:
    out = tmp_path / "out"
    grid = ["--grid", "supervisor:gain=2000,3000,4000,5000,6000,7000,8000,9000"]
    # Points long enough (about 0.7 s each here) that Ctrl-C after the first finds the others
    # unfinished: with 8 periods a point took milliseconds, and all 8 were done before the
    # signal came (seen in CI, 2026-12-17).
    settings = ["--set", "supervisor:max_periods=100"]
    cmd = [
        str(Path(sys.executable).parent / "ham-rc"),
        "sweep",
        str(TRACKING),
        *grid,
        *settings,
        "--out",
        str(out),
        "--workers",
        "1",
    ]
    proc = spawn(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    csv_path = out / "sweep.csv"
    wait_for(
        lambda: csv_path.exists() and len(csv_path.read_text().splitlines()) >= 2,
        120,
        "the first finished point",
    )
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C does: the sweep and its workers
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "--resume" in err.strip().splitlines()[-1]
    kept = rows_of(out)
    assert 1 <= len(kept) < 8 and all(r["status"] == "ok" for r in kept)
    done = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("points/*/point.json")}
    assert len(done) == len(kept)  # every row has its point, and no point is half-recorded
    assert sweep(out, "--workers", "2", "--resume", grid=grid, settings=settings) == 0
    assert f"({8 - len(kept)} run now, {len(kept)} done earlier)" in capsys.readouterr().out
    rows = rows_of(out)
    assert [r["supervisor:gain"] for r in rows] == [f"{g}.0" for g in range(2000, 10000, 1000)]
    assert all(r["status"] == "ok" for r in rows)
    assert {k: Path(out / "points" / k / "point.json").stat().st_mtime_ns for k in done} == done


def test_run_points_with_any_function_and_executor() -> None:
    args = [4.0, -1.0, 9.0]
    for executor in (None, InlineExecutor(), ProcessPoolExecutor(2)):
        outcomes = run_points(math.sqrt, args, executor)
        assert [o.index for o in outcomes] == [0, 1, 2]
        assert [o.value for o in outcomes] == [2.0, None, 3.0]
        assert outcomes[1].error == "ValueError: math domain error" and not outcomes[1].ok
        assert all(o.wall_s >= 0 for o in outcomes)
        if executor is not None:
            executor.shutdown()


def test_expand_and_point_ids() -> None:
    assert expand({"a": [1, 2], "b": ["x", "y"]}) == [
        {"a": 1, "b": "x"},
        {"a": 1, "b": "y"},
        {"a": 2, "b": "x"},
        {"a": 2, "b": "y"},
    ]
    values = {"gain": 5000.0, "kp": [100.0, 100.0]}
    assert point_id(values) == point_id(dict(reversed(values.items())))
    assert point_id(values) != point_id({**values, "gain": math.nextafter(5000.0, 1e9)})
    code = (
        "from ham_rc_learner.sweep import point_id; "
        "print(point_id({'kp': [100.0, 100.0], 'gain': 5000.0}))"
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert other.stdout.strip() == point_id(values)


def test_plan_puts_node_values_in_their_section(tmp_path: Path) -> None:
    """A node's own section overrides /** as in ROS: a grid value must land where it wins."""
    config = tmp_path / "c.yaml"
    text = TRACKING.read_text().replace("    mode: tracking", "    mode: tracking\n    gain: 1.0")
    config.write_text(text.replace("    gain: 5000.0               #", "    #"))
    plan = plan_sweep(config, ["supervisor:gain=2000,3000"])
    assert [p.values["gain"] for p in plan.points] == [2000.0, 3000.0]
    with pytest.raises(SweepError, match="gain: belongs to node supervisor"):
        plan_sweep(config, ["gain=2000"])
