"""A session's worker process dies: it is restarted where it was, alarms intact, clients told."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import time
from pathlib import Path

import pytest
from srv_helpers import model_document, run_async, simulate_plant

from server.services.alarms import Thresholds
from server.services.hub import Hub
from server.services.models import parse_document
from server.services.pipeline import PipelineConfig
from server.services.worker import WorkerHandle, WorkerPool
from server.settings import Settings


@pytest.mark.slow
def test_dead_worker_is_restarted_and_the_session_resumes(tmp_path: Path) -> None:
    async def main() -> None:
        s = Settings(data_dir=tmp_path, demo=False, worker="process", block_s=1.0)
        hub = Hub(s)
        rec = hub.recordings.add_arrays(
            suspension="WE", sample_rate_hz=10.0, data=simulate_plant(900, seed=4)
        )
        mid = hub.models.add(parse_document(model_document())).id
        th = Thresholds(
            reference_period_s=0.0,
            min_reference_points=1,
            set_sigma=0.0,
            max_excess=math.inf,  # every mode alarms: there must be alarms to keep
            max_damping_ratio_error=math.inf,
            false_alarms_per_day=None,
            frequency_statistic="median",  # set_sigma 0: every estimate alarms
        )
        sess = await hub.sessions.create_replay(rec["id"], [mid], speed=0, thresholds=th)
        client = sess.fanout.add()
        while sess.position_s < 300:
            await asyncio.sleep(0.05)
        before = {a.id: a for a in sess.alarms.list()}
        assert before
        await sess.control("pause")
        pos = sess.position_s
        await sess.crash_worker()
        assert sess.worker.restarts == 1
        assert sess.position_s == pytest.approx(pos)
        await sess.control("play")
        while sess.state != "finished":
            await asyncio.sleep(0.05)
        assert sess.position_s == pytest.approx(900)
        after = {a.id: a for a in sess.alarms.list()}
        assert set(before) <= set(after)  # nothing lost with the worker
        frames = [json.loads(t) for t in client.take(sess.id, sess.position_s)]
        told = [f for f in frames if f["type"] == "status" and f["worker_restarts"] == 1]
        assert told
        assert "restarted" in (told[0]["detail"] or "")
        await hub.stop()

    run_async(main)


def test_a_closed_worker_is_terminated_even_in_the_middle_of_a_call() -> None:
    # A session stopped while its worker is busy (a long block at 100x or speed 0): the
    # worker process must not run the call to its end (it did, for minutes of CPU after its
    # server had exited, under the next benchmark).
    async def main() -> tuple[bool, bool]:
        handle = WorkerHandle(
            PipelineConfig(session_id="w", source_path=None, models=()),
            pool=WorkerPool(mode="process", size=2),
        )
        await handle.started()
        ex = handle._slot.executor()
        busy = asyncio.ensure_future(handle._submit(time.sleep, 120.0))  # a long block
        procs = list(getattr(ex, "_processes", {}).values())
        assert procs
        await asyncio.sleep(0.2)
        started = all(p.is_alive() for p in procs)
        busy.cancel()  # as a session's stop cancels its driver: the call runs on in the worker
        with contextlib.suppress(BaseException):
            await busy
        await handle.close()
        for p in procs:
            p.join(timeout=10)
        return started, any(p.is_alive() for p in procs)

    assert run_async(main) == (True, False)


def test_the_pool_gives_each_session_a_worker_while_it_has_room_then_shares() -> None:
    pool = WorkerPool(mode="thread", size=2)
    a, b, c = (pool.assign(s) for s in ("a", "b", "c"))
    assert a is not b  # a worker each while there is room
    assert c in (a, b)  # then the least loaded is shared
    assert sorted(len(s.sessions) for s in (a, b)) == [1, 2]
    pool.release("a", a)
    pool.release("b", b)
    pool.release("c", c)
    d = pool.assign("d")  # an idle worker is used again, none started beside it
    assert d in (a, b)
    assert not d.sessions - {"d"}
    pool.close()
    with pytest.raises(ValueError, match="at least one worker"):
        WorkerPool(mode="thread", size=0)


@pytest.mark.slow
def test_a_worker_shared_by_two_sessions_dies_and_both_are_rebuilt(tmp_path: Path) -> None:
    async def main() -> None:
        s = Settings(
            data_dir=tmp_path, demo=False, worker="process", worker_processes=1, block_s=1.0
        )
        hub = Hub(s)
        rec = hub.recordings.add_arrays(
            suspension="WE", sample_rate_hz=10.0, data=simulate_plant(300, seed=4)
        )
        mid = hub.models.add(parse_document(model_document())).id
        one = await hub.sessions.create_replay(rec["id"], [mid], speed=0)
        two = await hub.sessions.create_replay(rec["id"], [mid], speed=0)
        assert one.worker.shared_with == two.worker.shared_with == 1
        await one.control("pause")
        await two.control("pause")
        await one.crash_worker()
        assert one.worker.restarts == 1
        await one.control("play")
        await two.control("play")  # its pipeline died with the worker: rebuilt, it goes on
        for sess in (one, two):
            while sess.state != "finished":
                await asyncio.sleep(0.05)
            assert sess.position_s == pytest.approx(300)
        assert two.worker.restarts == 1
        assert "restarted" in (two.detail or "")
        await hub.stop()

    run_async(main)
