"""Work spread over forked copies of the learning process (Linux).

A forked worker starts at once with the parent's imports and state (fitted
models, caches): the pairs' model selection (:mod:`vision_artic.learning.learn`) and
the loop search's scoring rounds (:mod:`vision_artic.learning.structure`) use them.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any


def fork_workers() -> bool:
    """Whether pair workers are forked from this process (Linux, where ``fork`` is safe
    for this library: no rerun or GUI state is used by a worker) rather than started by
    loky (macOS, Windows)."""
    return sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods()


def forked_processes(n_jobs: int | None) -> int:
    """Processes a forked pool of ``n_jobs`` (joblib's meaning, -1 = every CPU; None:
    min(2, CPUs)) has: 1 (work in this process) where workers are not forked or this
    process may not have children (a daemonic worker of a multiprocessing pool)."""
    if not fork_workers() or mp.current_process().daemon:
        return 1
    cpus = os.cpu_count() or 1
    if n_jobs is None:
        return max(1, min(2, cpus))
    return max(1, cpus + 1 + n_jobs if n_jobs < 0 else n_jobs)


class ForkedPool:
    """A pool of ``n`` forked workers, started at the first :meth:`map` of more than one
    item, each a copy of this process at that moment; :meth:`restart` lets the next map
    fork fresh copies (after this process's state changed). Use as a context manager.

    With ``n`` <= 1 every map runs here, in order.
    """

    def __init__(self, n: int) -> None:
        self.n = int(n)
        self._pool: ProcessPoolExecutor | None = None

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        """``[fn(x) for x in items]``, spread over the workers (``fn`` a module-level
        function: it is pickled by name)."""
        if self.n <= 1 or len(items) <= 1:
            return [fn(x) for x in items]
        if self._pool is None:
            self._pool = ProcessPoolExecutor(self.n, mp_context=mp.get_context("fork"))
        return list(self._pool.map(fn, items))

    def restart(self) -> None:
        """Stop the workers; the next map forks new ones."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def __enter__(self) -> ForkedPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.restart()
