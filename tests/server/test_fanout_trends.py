"""Fan-out with a stalled client, and second/minute trends against numpy."""

from __future__ import annotations

import asyncio
import json

import numpy as np
import pytest
from srv_helpers import run_async

from server.messages import HsvMessage, dump, message_adapter
from server.services.errors import LimitError
from server.services.fanout import Fanout
from server.services.trends import TrendStore


def test_stalled_client_loses_oldest_and_is_told() -> None:
    async def main() -> tuple[list[str], list[str]]:
        fan = Fanout("s", max_clients=3, queue_frames=10)
        healthy = fan.add()
        stalled = fan.add()
        got: list[str] = []

        async def send(text: str) -> None:
            got.append(text)

        pump = asyncio.create_task(fan.pump(healthy, send))
        for i in range(100):
            seq = fan.next_seq()
            fan.publish_text(dump(HsvMessage(seq=seq, t=float(i), model="m", values=[1.0])))
            await asyncio.sleep(0)
        await asyncio.sleep(0)
        fan.remove(healthy)
        healthy.ready.set()
        await pump
        return got, stalled.take("s", 99.0)

    got, late = run_async(main)
    seqs = [json.loads(t)["seq"] for t in got]
    assert seqs == list(range(1, 101))
    first = message_adapter.validate_json(late[0])
    assert first.type == "dropped"
    assert (first.count, first.first_seq, first.last_seq) == (90, 1, 90)
    assert [json.loads(t)["seq"] for t in late[1:]] == list(range(91, 101))


def test_client_limit() -> None:
    fan = Fanout("s", max_clients=1, queue_frames=4)
    fan.add()
    with pytest.raises(LimitError, match="already has 1 clients"):
        fan.add()


def test_trend_bins_match_numpy() -> None:
    rng = np.random.default_rng(0)
    t = np.sort(rng.uniform(0, 300, 3000))
    v = rng.standard_normal(t.size)
    ts = TrendStore()
    for ti, vi in zip(t, v, strict=True):
        ts.add("x", float(ti), float(vi))
    ts.add("x", 300.5, float("nan"))  # closes every bin before 300 s
    for res, width in (("1s", 1.0), ("1m", 60.0)):
        bins = ts.history(res)["x"][:-1]
        for b in bins:
            sel = (t >= b.t_s) & (t < b.t_s + width)
            assert b.n == sel.sum()
            assert b.mean == pytest.approx(v[sel].mean())
            assert b.min == pytest.approx(v[sel].min())
            assert b.max == pytest.approx(v[sel].max())
    assert len(ts.history("1m")["x"]) == 6
    assert len(ts.history("1s", max_points=50)["x"]) == 50
    fresh = ts.take_fresh("1m")["x"]
    assert [b.t_s for b in fresh] == [0, 60, 120, 180, 240]
    assert ts.take_fresh("1m") == {}


def test_messages_never_emit_bare_nan() -> None:
    text = dump(HsvMessage(t=float("nan"), model="m", values=[float("inf"), 1.0]))
    assert "NaN" not in text
    assert "Infinity" not in text
    assert json.loads(text)["t"] is None
