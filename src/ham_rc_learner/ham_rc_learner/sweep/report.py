"""Presenting a sweep: ``sweep.md`` (best points first) and the figure of the final cost.

A heatmap of the final cost over two grid keys (first key down, second across), a line over
one; no figure for three keys or more. Matplotlib's Figure API, no pyplot (no global state).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ham_rc_learner.sweep.grid import format_value
from ham_rc_learner.sweep.plan import TwinPoint, TwinSweep

__all__ = ["FIGURE", "ranked", "sweep_markdown", "write_figure"]

FIGURE = "sweep_final_cost.png"

Entry = tuple[TwinPoint, dict[str, Any]]


def _rank_key(entry: Entry) -> tuple[int, float]:
    row = entry[1]
    status, final = row.get("status") or "", row.get("final_cost")
    group = 0 if status == "ok" else 1 if status.startswith("fault") else 2
    return group, final if isinstance(final, float) else math.inf


def ranked(entries: Sequence[Entry]) -> list[Entry]:
    """Points by final cost, lowest first; faults after the good points, errors last."""
    return sorted(entries, key=_rank_key)


def _num(value: Any, fmt: str) -> str:
    return (
        "—"
        if value is None or (isinstance(value, float) and math.isnan(value))
        else (format(value, fmt))
    )


def sweep_markdown(
    sweep: TwinSweep, entries: Sequence[Entry], command: str, figure: str | None
) -> str:
    """The text of ``sweep.md``: what was swept, then every finished point, best first."""
    failed = sum(row["status"] != "ok" for _, row in entries)
    fixed = ", ".join(f"{k.text}={format_value(v)}" for k, v in sweep.settings) or "none"
    lines = [
        f"# Sweep of {sweep.config}",
        "",
        f"`{command}`",
        "",
        f"- grid: {' × '.join(f'{a.key.text} ({len(a.values)})' for a in sweep.axes)} = "
        f"{len(sweep.points)} points; fixed: {fixed}",
        f"- finished: {len(entries)} of {len(sweep.points)}; {len(entries) - failed} ok, "
        f"{failed} failed",
        "- ranked by final cost, lowest first (failed points last); reduction = initial / final "
        "cost; Δt = the last period's excess time",
        "",
        "| rank | " + " | ".join(sweep.keys) + " | final cost | initial cost | reduction | "
        "frozen at | periods | Δt [s] | wall [s] | status | point |",
        "|---:|" + "---|" * len(sweep.keys) + "---:|---:|---:|---:|---:|---:|---:|---|---|",
    ]
    for rank, (point, row) in enumerate(ranked(entries), 1):
        values = " | ".join(format_value(point.grid[k]) for k in sweep.keys)
        lines.append(
            f"| {rank} | {values} | {_num(row['final_cost'], '.6g')} | "
            f"{_num(row['initial_cost'], '.6g')} | {_num(row['reduction'], '.4g')} | "
            f"{_num(row['frozen_at'], 'd')} | {_num(row['periods'], 'd')} | "
            f"{_num(row['excess_time_s'], '.3f')} | {_num(row['wall_s'], '.2f')} | "
            f"{row['status'].replace('|', '/')} | [{point.id}](points/{point.id}/) |"
        )
    if figure is not None:
        lines += ["", f"![final cost]({figure})"]
    return "\n".join(lines) + "\n"


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)


def _final(row: dict[str, Any] | None) -> float:
    if row is None or row.get("status") != "ok" or row.get("final_cost") is None:
        return math.nan
    return float(row["final_cost"])


def _mark(row: dict[str, Any] | None) -> str:
    if row is None:
        return "not run"
    return row["status"].split(":")[0] if row["status"] != "ok" else f"{row['final_cost']:.3g}"


def write_figure(sweep: TwinSweep, entries: Sequence[Entry], out: Path) -> Path | None:
    """Draw the final cost over the grid into ``out/FIGURE``; None for 3+ keys."""
    if len(sweep.axes) not in (1, 2):
        return None
    from matplotlib.figure import Figure  # no pyplot: no global state, Agg canvas on save

    by_point = {point.id: row for point, row in entries}
    rows = [by_point.get(p.id) for p in sweep.points]  # grid order, None: not run (yet)
    fig = Figure(figsize=(7.5, 5.0), layout="constrained")
    ax = fig.subplots()
    if len(sweep.axes) == 1:
        _draw_line(ax, sweep, rows)
    else:
        _draw_heatmap(fig, ax, sweep, rows)
    path = Path(out) / FIGURE
    fig.savefig(path, dpi=110)
    return path


def _draw_line(ax: Any, sweep: TwinSweep, rows: list[dict[str, Any] | None]) -> None:
    axis = sweep.axes[0]
    numeric = _numeric(axis.values)
    xs = list(axis.values) if numeric else list(range(len(axis.values)))
    ys = [_final(r) for r in rows]
    ax.semilogy(xs, ys, "o-", color="C0")
    for x, y, row in zip(xs, ys, rows, strict=True):
        if math.isnan(y):
            ax.axvline(x, color="C3", ls=":", lw=1)
            ax.annotate(
                _mark(row),
                (x, 0.5),
                xycoords=("data", "axes fraction"),
                color="C3",
                rotation=90,
                ha="right",
                va="center",
                fontsize=8,
            )
    if not numeric:
        ax.set_xticks(xs, [format_value(v) for v in axis.values])
    elif min(xs) > 0 and max(xs) >= 100 * min(xs):
        ax.set_xscale("log")
    ax.set_xlabel(axis.key.text)
    ax.set_ylabel("final cost")
    ax.set_title(f"{sweep.config.name}: final cost over {axis.key.text}")
    ax.grid(True, which="both", alpha=0.3)


def _draw_heatmap(fig: Any, ax: Any, sweep: TwinSweep, rows: list[dict[str, Any] | None]) -> None:
    import numpy as np
    from matplotlib import colormaps

    first, second = sweep.axes
    shape = (len(first.values), len(second.values))
    final = np.array([_final(r) for r in rows]).reshape(shape)
    grid = np.log10(np.where(final > 0, final, np.nan))
    cmap = colormaps["viridis"].with_extremes(bad="0.85")
    finite = grid[np.isfinite(grid)]
    image = ax.imshow(
        np.ma.masked_invalid(grid),
        cmap=cmap,
        aspect="auto",
        origin="lower",
        vmin=finite.min() if finite.size else None,
        vmax=finite.max() if finite.size else None,
    )
    fig.colorbar(image, ax=ax, label="log10 final cost")
    low, span = (finite.min(), np.ptp(finite)) if finite.size else (0.0, 0.0)
    for (i, j), row in zip(np.ndindex(*shape), rows, strict=True):
        light = not np.isfinite(grid[i, j]) or (span > 0 and (grid[i, j] - low) / span > 0.6)
        ax.text(
            j,
            i,
            _mark(row),
            ha="center",
            va="center",
            fontsize=8,
            color="black" if light else "white",
        )
    ax.set_xticks(range(shape[1]), [format_value(v) for v in second.values])
    ax.set_yticks(range(shape[0]), [format_value(v) for v in first.values])
    ax.set_xlabel(second.key.text)
    ax.set_ylabel(first.key.text)
    ax.set_title(f"{sweep.config.name}: final cost over {first.key.text} × {second.key.text}")
