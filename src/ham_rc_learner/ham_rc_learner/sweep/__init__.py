"""Parameter sweeps: a grid of points, each one run, on this machine or a Dask cluster.

The parts, usable from Python with any point function:

* :mod:`~ham_rc_learner.sweep.grid`: keys and values checked against the schema, the
  cartesian product (:func:`expand`), deterministic point ids (:func:`point_id`);
* :mod:`~ham_rc_learner.sweep.execute`: :func:`run_points` on any executor (local worker
  processes, a Dask cluster's, or in-process), each outcome handed over as it completes;
* :mod:`~ham_rc_learner.sweep.plan`: a sweep of the offline twin over a config file
  (:func:`plan_sweep`), its point function and rows;
* :mod:`~ham_rc_learner.sweep.store`, :mod:`~ham_rc_learner.sweep.report`: the directory of a
  sweep (``sweep.csv``, ``points/<id>/``), ``sweep.md`` and the figure;
* :mod:`~ham_rc_learner.sweep.session`: :func:`run_sweep`, all of it (``ham-rc sweep``).
"""

from ham_rc_learner.sweep.execute import (
    InlineExecutor,
    Outcome,
    dask_executor,
    local_executor,
    open_executor,
    run_points,
)
from ham_rc_learner.sweep.grid import SweepError, expand, point_id
from ham_rc_learner.sweep.plan import ROW_FIELDS, TwinPoint, TwinSweep, plan_sweep
from ham_rc_learner.sweep.session import Progress, SweepOutcome, run_sweep

__all__ = [
    "ROW_FIELDS",
    "InlineExecutor",
    "Outcome",
    "Progress",
    "SweepError",
    "SweepOutcome",
    "TwinPoint",
    "TwinSweep",
    "dask_executor",
    "expand",
    "local_executor",
    "open_executor",
    "plan_sweep",
    "point_id",
    "run_points",
    "run_sweep",
]
