"""``ham-rc run``: the distributed experiment, each node a separate process.

:func:`run_experiment` (in :mod:`~ham_rc_learner.launch.experiment`) starts the children
(:mod:`~ham_rc_learner.launch.children`), follows the supervisor through a listener node
(:mod:`~ham_rc_learner.launch.listener`) and writes ``periods.csv`` and ``summary.json``.
"""

from ham_rc_learner.launch.children import NODE_MODULES, parse_nodes
from ham_rc_learner.launch.experiment import run_experiment
from ham_rc_learner.launch.options import RunError, RunInterrupted, RunOptions, SupervisorFault

__all__ = [
    "NODE_MODULES",
    "RunError",
    "RunInterrupted",
    "RunOptions",
    "SupervisorFault",
    "parse_nodes",
    "run_experiment",
]
