"""The paper's two experiments in the offline twin, judged by the acceptance criteria.

Tracking (§4.1): base-period cost strictly decreasing until the freeze, ≤ 1/100 of period 1's
within 60 periods, and after the freeze Δt settles (Theorem 3: an (L + Δt∞)-periodic orbit).
Optimal (§4.2): base cost decreasing until the freeze, ending ≤ ½ of period 1's, with a
time-symmetric final output.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ham_rc_learner.cli import main
from ham_rc_learner.core.config import load_config
from ham_rc_learner.core.procedure import Phase
from ham_rc_learner.core.results import PERIODS_HEADER, read_periods_csv
from ham_rc_learner.twin import simulate

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


def base_costs_before_freeze(result) -> list[float]:
    return [r.cost for r in result.reports if r.phase is Phase.BASE
            and (result.frozen_at is None or r.period < result.frozen_at)]


@pytest.fixture(scope="module")
def tracking():
    return simulate(load_config(CONFIG_DIR / "tracking.yaml"))


@pytest.fixture(scope="module")
def optimal():
    return simulate(load_config(CONFIG_DIR / "optimal.yaml"))


def test_tracking_cost_monotone_until_freeze(tracking) -> None:
    costs = base_costs_before_freeze(tracking)
    assert len(costs) >= 5
    assert all(b < a for a, b in zip(costs, costs[1:]))


def test_tracking_reaches_one_hundredth_within_60_periods(tracking) -> None:
    first = tracking.reports[0].cost
    judged = [r.cost for r in tracking.reports[:60] if r.phase is not Phase.PERTURBED]
    assert min(judged) <= first / 100
    assert judged[-1] <= first / 100  # and it stays there after the freeze


def test_tracking_excess_time_settles_after_freeze(tracking) -> None:
    assert tracking.frozen_at is not None and tracking.frozen_at <= 50
    last = [r.excess_time_s for r in tracking.reports[-10:]]
    assert all(r.phase is Phase.FROZEN for r in tracking.reports[-10:])
    assert max(last) - min(last) <= 1e-3


def test_tracking_periods_are_sample_exact(tracking) -> None:
    rate = tracking.config.rate_hz
    for a, b in zip(tracking.reports, tracking.reports[1:]):
        assert b.t0_s == pytest.approx(a.t0_s + tracking.config.period_s + a.excess_time_s, abs=1e-9)
        assert abs(b.t0_s * rate - round(b.t0_s * rate)) < 1e-6


def test_optimal_cost_decreases_and_halves(optimal) -> None:
    costs = base_costs_before_freeze(optimal)
    assert all(b < a for a, b in zip(costs, costs[1:]))
    judged = [r.cost for r in optimal.reports if r.phase is not Phase.PERTURBED]
    assert judged[-1] <= 0.5 * judged[0]


def test_optimal_final_output_is_time_symmetric(optimal) -> None:
    last_judged = max(r.period for r in optimal.reports if r.phase is not Phase.PERTURBED)
    y = optimal.outputs[last_judged]
    assert np.max(np.abs(y - y[::-1])) <= 0.05
    mid = y[len(y) // 2]
    assert np.all(np.abs(mid - 1.0) < 0.2)  # it does pass near the intermediate pose


def test_simulate_command_writes_outputs(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["simulate", str(CONFIG_DIR / "tracking.yaml"), "--out", str(out), "--quiet"]) == 0
    header = (out / "periods.csv").read_text().splitlines()[0]
    assert header == ",".join(PERIODS_HEADER)
    reports = read_periods_csv(out / "periods.csv")
    assert [r.period for r in reports] == list(range(1, 61))
    summary = json.loads((out / "summary.json").read_text())
    assert summary["periods"] == 60 and summary["frozen_at"] == reports[-1].period - sum(
        r.phase is Phase.FROZEN for r in reports)
    assert summary["initial_cost"] == reports[0].cost
    with np.load(out / "trajectories.npz") as data:
        assert data["y_1"].shape == (4000, 2) and data["reference"].shape == (4000, 2)


def test_simulate_command_bad_config_is_one_line_error(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    mode: tracking\n    period_s: -1.0\n")
    assert main(["simulate", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "period_s" in err and len(err.splitlines()) == 1


def test_simulate_command_fault_exits_1_and_keeps_results(tmp_path: Path, capsys) -> None:
    """A gain far too large trips the plant's watchdog in the twin too: exit 1, results kept."""
    import yaml

    tree = yaml.safe_load((CONFIG_DIR / "tracking.yaml").read_text())
    tree["supervisor"]["ros__parameters"]["gain"] = 5e6
    tree["plant"]["ros__parameters"]["max_position"] = 1.5
    path = tmp_path / "wild.yaml"
    path.write_text(yaml.safe_dump(tree))
    out = tmp_path / "o"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err.strip()
    assert "watchdog" in err or "beyond" in err, err
    assert len(err.splitlines()) == 1
    reports = read_periods_csv(out / "periods.csv")
    assert reports and reports[0].cost == pytest.approx(0.9375)
    assert json.loads((out / "summary.json").read_text())["fault"]
