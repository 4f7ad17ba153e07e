"""single_blas_thread: one BLAS/OpenMP thread inside, the pools as before after, the
libraries' pools found again once modules were imported."""

import sys
import types

from threadpoolctl import threadpool_info

from vision_artic.learning import threads
from vision_artic.learning.threads import single_blas_thread


def _threads() -> list[int]:
    return [p["num_threads"] for p in threadpool_info()]


def test_one_thread_inside_and_restored_after():
    before = _threads()
    with single_blas_thread():
        assert all(n == 1 for n in _threads())
        with single_blas_thread():  # nested: still one, and the outer block restores
            assert all(n == 1 for n in _threads())
        assert all(n == 1 for n in _threads())
    assert _threads() == before


def test_pools_found_again_after_an_import(monkeypatch):
    with single_blas_thread():
        pass
    first = threads._CONTROLLER
    with single_blas_thread():
        pass
    assert threads._CONTROLLER is first  # nothing imported: the same pools
    monkeypatch.setitem(sys.modules, "_va_test_new_module", types.ModuleType("x"))
    with single_blas_thread():
        assert all(n == 1 for n in _threads())
    assert threads._CONTROLLER is not first
