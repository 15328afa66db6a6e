"""Learning quality: the paper's law (27) against an Arimoto-type PD ILC, same harness.

All methods run the tracking experiment of ``config/tracking.yaml`` (§4.1) in the offline
twin's loop: the same RK4 plant from rest at the origin, the same reference and cost (26), the
same rest rule ‖(q, q̇)‖ < b with ū ≡ 0 between periods (``SampledPlant.rest_until``) and the
same Δt / t0 bookkeeping. Compared, over ``--periods`` periods (default 120):

1. ``paper``: law (27), constant K (``gain`` of the config), ``stop_rule: paper`` (eq. 10);
2. ``safeguarded``: the same law with ``stop_rule: safeguarded`` (K halved and retried);
3. ``Arimoto PD``: ū ← ū + Γ_p e_{k+1} + Γ_d ė_{k+1}, e = y_d − y of the last period, ė by
   central differences on the sample grid, one sample ahead (relative degree on the ZOH grid),
   every period a learning period, frozen on the first cost increase as the paper's rule does
   (``ham_rc_learner.core.baselines.simulate_arimoto``); the gains are the best of a grid search
   printed first, ranked by periods to 100× reduction, then to 1000×, then best cost;
4. ``Arimoto PD, no freeze``: the same gains, learning in every period whatever the cost;
5. ``Arimoto PD, lead 0``: the same gains without the one-sample shift, with and without the
   freeze.

For fairness the paper's K is swept too (``--k-grid``, both stop rules), printed as a second
table; the main table keeps the config's K. Periods to 10×/100×/1000× reduction of period 1's
cost count ALL periods (perturbed ones included: they cost robot time); only base and frozen
periods' costs can reach a level (a perturbed period's cost is that of a deliberately perturbed
input). "robot s" is the time at the end of that period, rests included. The plot of the cost
of every non-perturbed period against the period number (log y) goes to
``bench/out/learning_quality.png``.

Run with ``make bench``, or directly with the project's venv: ``.venv/bin/python
bench/learning_quality.py [--periods N] [--grid-p 25,50,...] [--grid-d 5,10,...]
[--k-grid 2500,...|''] [--out DIR]``. Takes about 2 min on 2 cores; the exit code is 0.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from ham_rc_learner.core.baselines import ArimotoGains, simulate_arimoto
from ham_rc_learner.core.config import ExperimentConfig, config_from_parameters, load_config
from ham_rc_learner.core.procedure import Phase
from ham_rc_learner.twin import ExperimentResult, RestTimeout, simulate

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "config" / "tracking.yaml"
OUT_DIR = Path(__file__).resolve().parent / "out"
FACTORS = (10, 100, 1000)


@dataclass(frozen=True)
class Metrics:
    """What the tables report about one run."""

    reach: dict[int, int | None]  # factor -> first period whose cost <= c1 / factor
    reach_time: dict[int, float | None]  # factor -> robot time at the end of that period [s]
    final: float
    best: float
    frozen_at: int | None
    dt_end: float

    def key(self) -> tuple[float, float, float]:
        """Ranking of the grid search: periods to 100x, then to 1000x, then best cost."""
        def n(p: int | None) -> float:
            return math.inf if p is None else float(p)
        return n(self.reach[100]), n(self.reach[1000]), self.best


@dataclass
class Run:
    """One method's run: its label, its gains as text, the result and the wall time."""

    name: str
    gains: str
    result: ExperimentResult | None
    wall_s: float
    error: str = ""

    def metrics(self, first_cost: float) -> Metrics | None:
        return None if self.result is None else measure(self.result, first_cost)


def measure(result: ExperimentResult, first_cost: float) -> Metrics:
    """Return the metrics of ``result`` relative to ``first_cost`` (period 1, ū ≡ 0)."""
    period_s = result.config.period_s
    judged = [r for r in result.reports if r.phase is not Phase.PERTURBED]
    reach: dict[int, int | None] = {}
    reach_time: dict[int, float | None] = {}
    for factor in FACTORS:
        hit = next((r for r in judged if r.cost <= first_cost / factor), None)
        reach[factor] = None if hit is None else hit.period
        reach_time[factor] = None if hit is None else hit.t0_s + period_s
    return Metrics(reach, reach_time, judged[-1].cost, min(r.cost for r in judged),
                   result.frozen_at, result.reports[-1].excess_time_s)


def variant(base: ExperimentConfig, **overrides: object) -> ExperimentConfig:
    """Return ``base`` with some parameters replaced, validated again against the schema."""
    return config_from_parameters({**base.values, **overrides}, base.source)


def timed(name: str, gains: str, job: Callable[[], ExperimentResult]) -> Run:
    """Run ``job`` and time it; a rest timeout or a non-finite cost is recorded, not raised."""
    start = time.perf_counter()
    try:
        result = job()
        error = "" if all(math.isfinite(r.cost) for r in result.reports) else "non-finite cost"
    except (RestTimeout, ValueError) as exc:
        result, error = None, f"{type(exc).__name__}: {exc}"
    return Run(name, gains, result if not error else None, time.perf_counter() - start, error)


def arimoto_grid_search(base: ExperimentConfig, grid_p: Sequence[float], grid_d: Sequence[float],
                        lead: int) -> list[tuple[ArimotoGains, Run]]:
    """Run Arimoto PD on every (Γ_p, Γ_d) of the grid through the sweep code (ham-rc sweep's:
    ``ham_rc_learner.sweep``), one local worker process per core; failures recorded as timed()."""
    from functools import partial

    from ham_rc_learner.sweep import expand, open_executor, run_points

    points = expand({"gamma_p": grid_p, "gamma_d": grid_d})
    gains = [ArimotoGains(p["gamma_p"], p["gamma_d"], lead) for p in points]
    with open_executor() as (executor, _):
        outcomes = run_points(partial(simulate_arimoto, base, keep_signals=False), gains, executor)
    grid: list[tuple[ArimotoGains, Run]] = []
    for g, outcome in zip(gains, outcomes):
        result, error = outcome.value, outcome.error or ""
        if result is not None and not all(math.isfinite(r.cost) for r in result.reports):
            error = "non-finite cost"
        grid.append((g, Run("Arimoto PD", f"Γp = {g.proportional:g}, Γd = {g.derivative:g}",
                            result if not error else None, outcome.wall_s, error)))
    return grid


def cell(value: int | float | None, fmt: str = "d") -> str:
    return "—" if value is None else format(value, fmt)


def main_table(runs: Sequence[Run], first_cost: float) -> list[str]:
    lines = [
        "| method | gains | periods to 10× | 100× | 1000× | robot s to 100× | final cost | "
        "best cost | freeze period | Δt end [s] | wall [s] |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for run in runs:
        m = run.metrics(first_cost)
        if m is None:
            lines.append(f"| {run.name} | {run.gains} | failed: {run.error} |||||||| {run.wall_s:.1f} |")
            continue
        lines.append(
            f"| {run.name} | {run.gains} | {cell(m.reach[10])} | {cell(m.reach[100])} | "
            f"{cell(m.reach[1000])} | {cell(m.reach_time[100], '.1f')} | {m.final:.3e} | "
            f"{m.best:.3e} | {cell(m.frozen_at)} | {m.dt_end:.3f} | {run.wall_s:.1f} |"
        )
    return lines


def grid_table(runs: Sequence[Run], first_cost: float, label: str) -> list[str]:
    lines = [
        f"| {label} | periods to 10× | 100× | 1000× | best cost | final cost | freeze | Δt end [s] |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for run in runs:
        m = run.metrics(first_cost)
        if m is None:
            lines.append(f"| {run.gains} | failed: {run.error} |||||||")
            continue
        lines.append(
            f"| {run.gains} | {cell(m.reach[10])} | {cell(m.reach[100])} | {cell(m.reach[1000])} | "
            f"{m.best:.3e} | {m.final:.3e} | {cell(m.frozen_at)} | {m.dt_end:.3f} |"
        )
    return lines


def plot(runs: Sequence[Run], first_cost: float, path: Path) -> None:
    """Cost of every non-perturbed period against the period number, log y, all methods."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 5.5))
    for run in runs:
        if run.result is None:
            continue
        judged = [r for r in run.result.reports if r.phase is not Phase.PERTURBED]
        style = "--" if "no freeze" in run.name else "-"  # drawn over the frozen variant
        line, = ax.semilogy([r.period for r in judged], [r.cost for r in judged], ".", ls=style,
                            ms=3, lw=1.2, label=f"{run.name} ({run.gains})")
        if run.result.frozen_at is not None:
            frozen = next(r for r in run.result.reports if r.period == run.result.frozen_at)
            ax.semilogy([frozen.period], [frozen.cost], "x", color=line.get_color(), ms=8)
    for factor in FACTORS:
        ax.axhline(first_cost / factor, color="0.6", lw=0.8, ls=":")
        ax.text(ax.get_xlim()[1], first_cost / factor, f" ÷{factor}", va="center", fontsize=8,
                color="0.4")
    ax.set_xlabel("period (all periods counted; perturbed periods not drawn)")
    ax.set_ylabel("cost (26) of the period")
    ax.set_title("Tracking §4.1: learning curves in the same repetitive harness (× = freeze)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def floats(text: str) -> list[float]:
    return [float(v) for v in text.split(",") if v.strip()]


def header() -> str:
    now = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    load = "/".join(f"{v:.2f}" for v in os.getloadavg())
    return (f"learning quality benchmark  {now}  cpu {platform.processor() or '?'}/"
            f"{platform.machine()}  cores {os.cpu_count()}  load {load}  "
            f"python {platform.python_version()}  numpy {np.__version__}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", type=Path, default=CONFIG, help="tracking config (default %(default)s)")
    parser.add_argument("--periods", type=int, default=120, metavar="N", help="periods per run (default 120)")
    parser.add_argument("--grid-p", type=floats, default=floats("25,50,100,150,200"), metavar="LIST",
                        help="Γ_p values of the grid [N m/rad] (default 25,50,100,150,200)")
    parser.add_argument("--grid-d", type=floats, default=floats("5,10,20,30,40"), metavar="LIST",
                        help="Γ_d values of the grid [N m s/rad] (default 5,10,20,30,40)")
    parser.add_argument("--lead", type=int, default=1, help="samples ahead in the PD law (default 1)")
    parser.add_argument("--k-grid", type=floats, default=floats("2500,5000,10000,15000"), metavar="LIST",
                        help="K values swept for the paper's law ('' to skip; default 2500,5000,10000,15000)")
    parser.add_argument("--out", type=Path, default=OUT_DIR, help="output directory (default bench/out)")
    args = parser.parse_args(argv)
    started = time.perf_counter()

    base = variant(load_config(args.config), max_periods=args.periods)
    if base.mode != "tracking":
        parser.error(f"{args.config}: needs a tracking config, got mode {base.mode!r}")
    print(header())
    print(f"config {args.config.name}: L = {base.period_s:g} s at {base.rate_hz:g} Hz, "
          f"b = {base['error_bound']:g}, K = {base['gain']:g}, ε = {base['epsilon']:g}, "
          f"freeze_replay {base['freeze_replay']}, {args.periods} periods per run")

    paper = timed("paper (27), stop rule paper", f"K = {base['gain']:g}",
                  lambda: simulate(variant(base, stop_rule="paper"), keep_signals=False))
    assert paper.result is not None, paper.error
    first_cost = paper.result.reports[0].cost
    print(f"period 1 cost (ū ≡ 0): {first_cost:.6g}; levels ÷10 {first_cost / 10:.3g}, "
          f"÷100 {first_cost / 100:.3g}, ÷1000 {first_cost / 1000:.3g}")
    safeguarded = timed("paper (27), safeguarded", f"K = {base['gain']:g}",
                        lambda: simulate(variant(base, stop_rule="safeguarded"), keep_signals=False))

    print(f"\n## Grid search, Arimoto PD (lead {args.lead}, freeze on cost increase)\n")
    grid = arimoto_grid_search(base, args.grid_p, args.grid_d, args.lead)
    print("\n".join(grid_table([run for _, run in grid], first_cost, "Γ_p, Γ_d")))
    ranked = [(run.metrics(first_cost), gains, run) for gains, run in grid if run.result is not None]
    _, best_gains, arimoto = min(ranked, key=lambda item: item[0].key())
    kp, kd = best_gains.proportional, best_gains.derivative
    print(f"\nchosen: Γ_p = {kp:g} N m/rad, Γ_d = {kd:g} N m s/rad (both joints), lead {args.lead} sample "
          f"(best by periods to 100×, then 1000×, then best cost)")
    arimoto.name = "Arimoto PD, freeze (rule 10)"
    chosen = f"Γp = {kp:g}, Γd = {kd:g}"
    free = timed("Arimoto PD, no freeze", chosen,
                 lambda: simulate_arimoto(base, best_gains, freeze=False, keep_signals=False))
    other_lead = 0 if args.lead != 0 else 1
    shifted = timed(f"Arimoto PD, freeze, lead {other_lead}", chosen,
                    lambda: simulate_arimoto(base, ArimotoGains(kp, kd, other_lead), keep_signals=False))

    shifted_free = timed(f"Arimoto PD, no freeze, lead {other_lead}", chosen,
                         lambda: simulate_arimoto(base, ArimotoGains(kp, kd, other_lead), freeze=False,
                                                  keep_signals=False))

    sweep: list[Run] = []
    if args.k_grid:
        print("\n## Sweep of the paper law's K (fairness check; the main table keeps the config's K)\n")
        for rule in ("paper", "safeguarded"):
            for k in args.k_grid:
                sweep.append(timed(f"paper (27), {rule}", f"{rule}, K = {k:g}",
                                   lambda r=rule, g=k: simulate(variant(base, stop_rule=r, gain=g),
                                                                keep_signals=False)))
        print("\n".join(grid_table(sweep, first_cost, "stop rule, K")))

    runs = [paper, safeguarded, arimoto, free, shifted, shifted_free]
    print(f"\n## Comparison over {args.periods} periods (cost (26); period 1 = {first_cost:.4g})\n")
    print("\n".join(main_table(runs, first_cost)))
    path = args.out / "learning_quality.png"
    plot(runs, first_cost, path)
    print(f"\nplot: {path}")
    print(f"total wall time {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
