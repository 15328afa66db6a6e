"""Running points through an executor: local worker processes, a Dask cluster, or in-process.

:func:`run_points` calls ``func(arg)`` for every argument on any
:class:`concurrent.futures.Executor` and hands each :class:`Outcome` (value or error, and the
point's own wall time, measured where it ran) to a callback as soon as it is known, so a caller
can record it at once. An exception of ``func`` is an outcome, not an abort: the other points
go on. The executors: :func:`local_executor` (worker processes of this machine, one BLAS thread
each) and :func:`dask_executor` (an existing ``dask scheduler``'s workers, through
``distributed``'s own executor: no scheduling of ours). :func:`open_executor` picks one and
shuts it down on the way out; on an interrupt it cancels what has not started and stops the
local workers at once.
"""

from __future__ import annotations

import math
import multiprocessing
import os
import signal
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from ham_rc_learner.sweep.grid import SweepError

__all__ = [
    "THREAD_VARIABLES",
    "InlineExecutor",
    "Outcome",
    "dask_executor",
    "local_executor",
    "open_executor",
    "run_points",
]

A = TypeVar("A")
R = TypeVar("R")

#: Pinned to one thread in local workers (Dask's nanny pins the same by default), so that no
#: result depends on how many threads a BLAS call happened to use.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class Outcome(Generic[R]):
    """What became of one point: its index among the arguments, value or error, wall time."""

    index: int
    value: R | None
    error: str | None
    wall_s: float

    @property
    def ok(self) -> bool:
        return self.error is None


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def timed_call(func: Callable[[A], R], arg: A) -> tuple[R | None, str | None, float]:
    """Run ``func(arg)`` where the executor put it: (value, None, s) or (None, error, s)."""
    start = time.perf_counter()
    try:
        value, error = func(arg), None
    except Exception as exc:  # noqa: BLE001 - a failing point is an outcome; the sweep goes on
        value, error = None, _one_line(exc)
    return value, error, time.perf_counter() - start


def run_points(
    func: Callable[[A], R],
    args: Sequence[A],
    executor: Executor | None = None,
    on_outcome: Callable[[Outcome[R]], None] | None = None,
) -> list[Outcome[R]]:
    """Run ``func`` on every argument; return the outcomes in the order of ``args``.

    Without an executor the points run here, one after the other. ``on_outcome`` sees each
    outcome as it completes (in completion order). An error of the executor itself (a worker
    lost) is that point's error. If this is interrupted (or ``on_outcome`` raises), the points
    not yet started are cancelled and the exception goes on.
    """
    outcomes: dict[int, Outcome[R]] = {}

    def done(outcome: Outcome[R]) -> None:
        outcomes[outcome.index] = outcome
        if on_outcome is not None:
            on_outcome(outcome)

    if executor is None:
        for i, arg in enumerate(args):
            done(Outcome(i, *timed_call(func, arg)))
        return [outcomes[i] for i in sorted(outcomes)]
    futures: dict[Future, int] = {
        executor.submit(timed_call, func, arg): i for i, arg in enumerate(args)
    }
    try:
        for future in as_completed(futures):
            index = futures[future]
            try:
                value, error, wall_s = future.result()
            except Exception as exc:  # noqa: BLE001 - the executor's own failure (a worker died)
                value, error, wall_s = None, _one_line(exc), math.nan
            done(Outcome(index, value, error, wall_s))
    except BaseException:
        _cancel(executor, futures)
        raise
    return [outcomes[i] for i in sorted(outcomes)]


def _cancel(executor: Executor, futures: Iterable[Future]) -> None:
    """Cancel the calls not started. A process pool cancels its own (shut down): on CPython
    3.11 a pool future cancelled from outside breaks its manager thread if a worker dies."""
    if isinstance(executor, ProcessPoolExecutor):
        executor.shutdown(wait=False, cancel_futures=True)
        return
    for future in futures:
        future.cancel()


class InlineExecutor(Executor):
    """An executor that runs each call at once, in this process (for tests and small grids)."""

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:  # noqa: BLE001 - handed over in the future, as a pool does
            future.set_exception(exc)
        return future


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is the sweep's to handle, not the workers'."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def local_executor(workers: int | None = None) -> ProcessPoolExecutor:
    """``workers`` worker processes (default: one per core), one BLAS thread each.

    The thread variables are set (unless already set) in this process's environment before
    the first worker starts: a forkserver's workers import numpy afresh and inherit them.
    """
    count = workers if workers is not None else (os.cpu_count() or 1)
    if count < 1:
        raise SweepError(f"--workers: must be >= 1, got {count}")
    for name in THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    context = multiprocessing.get_context("forkserver")
    return ProcessPoolExecutor(count, mp_context=context, initializer=_ignore_sigint)


def dask_executor(address: str, timeout_s: float = 30.0) -> tuple[Executor, Any]:
    """Connect to the Dask scheduler at ``address``; return its executor and the client.

    SweepError if it cannot be reached or no worker joins within ``timeout_s``.
    """
    try:
        from distributed import Client
    except ImportError:  # pragma: no cover - the lock installs it
        raise SweepError("--scheduler: needs the 'distributed' package") from None
    try:
        client = Client(address, timeout=timeout_s, set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError (bad address)
        raise SweepError(f"--scheduler {address}: cannot connect ({_one_line(exc)})") from None
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except TimeoutError:
        client.close()
        raise SweepError(
            f"--scheduler {address}: no worker joined within {timeout_s:g} s"
        ) from None
    # pure=False: every point runs, even one equal to a point the cluster still holds.
    return client.get_executor(pure=False), client


def _stop_local(executor: ProcessPoolExecutor, processes: dict[int, Any]) -> None:
    """Cancel what has not started and stop the workers now (SIGTERM): their points are lost
    anyway, and waiting for them would hold Ctrl-C up for a whole point."""
    pids = list(processes)
    executor.shutdown(wait=False, cancel_futures=True)
    for pid in pids:
        with suppress(ProcessLookupError):
            os.kill(pid, signal.SIGTERM)


@contextmanager
def open_executor(
    workers: int | None = None, scheduler: str | None = None
) -> Iterator[tuple[Executor, str]]:
    """Yield an executor and its description: a Dask cluster's if ``scheduler``, else local.

    On the way out it is shut down; on an exception (Ctrl-C) the points not started are
    cancelled and the local workers stopped at once, so nothing half-done is reported.
    """
    if scheduler is not None:
        executor, client = dask_executor(scheduler)
        info = client.scheduler_info()
        threads = sum(w.get("nthreads", 0) for w in info.get("workers", {}).values())
        where = f"Dask cluster {scheduler} ({len(info.get('workers', {}))} workers, "
        where += f"{threads} threads)"
        try:
            yield executor, where
        except BaseException:
            executor.shutdown(wait=False)
            raise
        finally:
            client.close()
        return
    pool = local_executor(workers)
    count = workers if workers is not None else (os.cpu_count() or 1)
    # The pool's {pid: Process} of its workers (internal: no public way to stop running calls
    # before Python 3.14's terminate_workers()); the same dict the pool fills as they start.
    processes: dict[int, Any] = getattr(pool, "_processes", None) or {}
    try:
        yield pool, f"{count} local worker process{'es' if count > 1 else ''}"
    except BaseException:
        _stop_local(pool, processes)
        raise
    pool.shutdown(wait=True)
