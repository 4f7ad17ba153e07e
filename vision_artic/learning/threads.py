"""BLAS and OpenMP on one thread for the small matrices of the link models."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext

from threadpoolctl import ThreadpoolController

#: Depth of nested :func:`single_blas_thread` blocks in this process.
_SINGLE_THREAD_DEPTH = 0
#: The thread pools of the loaded BLAS and OpenMP libraries and the number of modules
#: loaded when they were found (see :func:`_controller`).
_CONTROLLER: tuple[ThreadpoolController, int] | None = None


def _controller() -> ThreadpoolController:
    """The loaded libraries' thread pools, found again only after modules were imported
    (a new library comes with an import; finding them scans every loaded library, which
    costs more than a small fit). A forked worker inherits them with the libraries."""
    global _CONTROLLER
    if _CONTROLLER is None or _CONTROLLER[1] != len(sys.modules):
        _CONTROLLER = (ThreadpoolController(), len(sys.modules))
    return _CONTROLLER[0]


@contextmanager
def single_blas_thread() -> Iterator[None]:
    """Run the block (or the decorated function) with BLAS and OpenMP on one thread.

    The link models' matrices are small (a few hundred rows), where multi-threaded BLAS
    costs more than it saves; results do not depend on the thread count. Inside such a
    block a nested one changes nothing.
    """
    global _SINGLE_THREAD_DEPTH
    with _controller().limit(limits=1) if _SINGLE_THREAD_DEPTH == 0 else nullcontext():
        _SINGLE_THREAD_DEPTH += 1
        try:
            yield
        finally:
            _SINGLE_THREAD_DEPTH -= 1
