"""Process-wide thread settings and the worker pool of observer._threads.

The shared one-thread BLAS limit and the short switch interval (depth-counted, restored by
the last holder), the library scan reused until a module is imported, the live BLAS
probe, and the dependency-ordered task runner.
"""

from __future__ import annotations

import sys
import threading
import time
import types

import pytest
from threadpoolctl import ThreadpoolController, threadpool_info, threadpool_limits

from observer import _threads


def blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_limit_holds_one_thread_and_restores_the_callers_count() -> None:
    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        assert before
        assert max(before) == 2
        for _ in range(2):  # the second time from the cached scan
            with _threads.one_blas_thread():
                assert blas_threads() == [1] * len(before)
                with _threads.one_blas_thread():  # nested: still one, no early restore
                    assert blas_threads() == [1] * len(before)
                assert blas_threads() == [1] * len(before)
            assert blas_threads() == before


def test_the_library_scan_is_reused_until_a_module_is_imported() -> None:
    with _threads.one_blas_thread():
        pass
    first = _threads._SCAN["controller"]
    with _threads.one_blas_thread():
        pass
    assert _threads._SCAN["controller"] is first
    name = "_modescope_test_fresh_module"
    sys.modules[name] = types.ModuleType(name)  # what importing a new extension does
    try:
        with _threads.one_blas_thread():
            pass
        assert _threads._SCAN["controller"] is not first
    finally:
        del sys.modules[name]


def test_inactive_limit_changes_nothing() -> None:
    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        with _threads.one_blas_thread(active=False):
            assert blas_threads() == before


def test_blas_probe_reads_the_live_thread_count() -> None:
    ctl = ThreadpoolController()
    with ctl.limit(limits=1, user_api="blas"):
        assert not _threads.blas_needs_limit()  # already one thread: no limit to take
    with ctl.limit(limits=2, user_api="blas"):
        assert _threads.blas_needs_limit()  # two threads: the workers must limit them


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_task_runner_respects_dependencies_and_raises_from_any_thread(workers: int) -> None:
    pool = _threads.worker_pool(workers)
    lock = threading.Lock()
    log: list[int] = []

    def task(i: int, pause: float = 0.0):
        def run() -> None:
            time.sleep(pause)  # the slow first tasks make a helper reach the waits
            with lock:
                log.append(i)

        return run

    deps = [(), (), (0,), (0, 1), (1,), (2, 3), ()]
    tasks = [task(0, 0.02), task(1, 0.01), *(task(i) for i in range(2, 7))]
    _threads.run_tasks(pool, workers, tasks, deps)
    assert sorted(log) == list(range(7))  # every task ran exactly once
    for i, d in enumerate(deps):
        assert all(log.index(j) < log.index(i) for j in d)

    def boom() -> None:
        raise ValueError("task 3")

    ran: list[int] = []
    tasks = [task(0, 0.01), lambda: ran.append(1), lambda: ran.append(2), boom]
    tasks += [lambda: ran.append(4)]
    with pytest.raises(ValueError, match="task 3"):
        _threads.run_tasks(pool, workers, tasks, [(), (), (), (), (3,)])
    assert 4 not in ran  # its dependency failed: never started


def test_switch_interval_is_shared_and_restored_by_the_last_holder() -> None:
    before = sys.getswitchinterval()
    assert before > _threads.GIL_SWITCH_INTERVAL_S  # the interpreter's 5 ms default
    with _threads.short_switch_interval():
        assert sys.getswitchinterval() == pytest.approx(_threads.GIL_SWITCH_INTERVAL_S)
        with _threads.short_switch_interval():  # nested: no early restore
            pass
        assert sys.getswitchinterval() == pytest.approx(_threads.GIL_SWITCH_INTERVAL_S)
    assert sys.getswitchinterval() == before
    with _threads.short_switch_interval(active=False):
        assert sys.getswitchinterval() == before


def test_overlapping_holders_restore_the_setting_when_they_leave_out_of_order() -> None:
    """The first holder leaves while a second still holds: no restore until the second goes.

    Shown on the switch interval, which any thread may set: OpenBLAS 0.3.31 ignores a
    thread count set from another thread once the main thread has set one, so a BLAS
    limit released last by another thread stays (a speed matter, not a numbers one).
    """
    before = sys.getswitchinterval()
    second_in, first_out = threading.Event(), threading.Event()
    seen: list[float] = []

    def second() -> None:
        with _threads.short_switch_interval():
            second_in.set()
            first_out.wait(5)
            seen.append(sys.getswitchinterval())  # the first holder has left

    with _threads.short_switch_interval():
        t = threading.Thread(target=second)
        t.start()
        second_in.wait(5)
    first_out.set()
    t.join(5)
    assert seen == [pytest.approx(_threads.GIL_SWITCH_INTERVAL_S)]
    assert sys.getswitchinterval() == before


def test_a_second_thread_shares_the_blas_limit_of_the_first() -> None:
    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        seen: list[list[int]] = []

        def second() -> None:
            with _threads.one_blas_thread():
                seen.append(blas_threads())
            seen.append(blas_threads())  # left before the main thread: still limited

        with _threads.one_blas_thread():
            t = threading.Thread(target=second)
            t.start()
            t.join(5)
        assert seen == [[1] * len(before)] * 2
        assert blas_threads() == before
