"""The shared one-thread BLAS limit: limits, restores, and rescans only when needed."""

from __future__ import annotations

import sys
import types

from threadpoolctl import threadpool_info, threadpool_limits

from observer import _blas


def blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_limit_holds_one_thread_and_restores_the_callers_count() -> None:
    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        assert before
        assert max(before) == 2
        for _ in range(2):  # the second time from the cached scan
            with _blas.one_blas_thread():
                assert blas_threads() == [1] * len(before)
                with _blas.one_blas_thread():  # nested: still one, no early restore
                    assert blas_threads() == [1] * len(before)
                assert blas_threads() == [1] * len(before)
            assert blas_threads() == before


def test_the_library_scan_is_reused_until_a_module_is_imported() -> None:
    with _blas.one_blas_thread():
        pass
    first = _blas._STATE["controller"]
    with _blas.one_blas_thread():
        pass
    assert _blas._STATE["controller"] is first
    name = "_modescope_test_fresh_module"
    sys.modules[name] = types.ModuleType(name)  # what importing a new extension does
    try:
        with _blas.one_blas_thread():
            pass
        assert _blas._STATE["controller"] is not first
    finally:
        del sys.modules[name]


def test_inactive_limit_changes_nothing() -> None:
    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        with _blas.one_blas_thread(active=False):
            assert blas_threads() == before
