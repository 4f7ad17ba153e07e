"""BLAS and OpenMP on one thread for the small matrices of the link models."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager, nullcontext

from threadpoolctl import threadpool_limits

#: Depth of nested :func:`single_blas_thread` blocks in this process.
_SINGLE_THREAD_DEPTH = 0


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the block (or the decorated function) with BLAS and OpenMP on one thread.

    The link models' matrices are small (a few hundred rows), where multi-threaded BLAS
    costs more than it saves; results do not depend on the thread count. Inside such a
    block a nested one changes nothing (``threadpool_limits`` scans the loaded
    libraries on every call).
    """
    global _SINGLE_THREAD_DEPTH
    with threadpool_limits(limits=1) if _SINGLE_THREAD_DEPTH == 0 else nullcontext():
        _SINGLE_THREAD_DEPTH += 1
        try:
            yield
        finally:
            _SINGLE_THREAD_DEPTH -= 1

