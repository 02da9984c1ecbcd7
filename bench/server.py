"""Server benchmarks (run by hand; CPU-heavy, do not run in parallel with other work).

1. replay: a 2-hour recording (the demo's ambient session with the IP temperature drift,
   or a fresh ``simulate_ambient``) replayed at speed 0 through the observer, tracking and
   alarms, end to end in a worker process. Floor: under 20 s. Also prints when the drift
   alarms fired against the drift's onset (the detection floors of issue 4).
2. fanout: 50 websocket clients on one session at real time against a real uvicorn; every
   healthy client must get every frame, p95 latency from sample time to client under
   100 ms; one stalled client (never reads) must change nothing for the others.

    .venv/bin/python bench/server.py [--only replay|fanout] [--data-dir DIR] [--fanout-s 30]

``--data-dir`` reuses a data dir where the demo was built (``modescope serve``); without it
the demo set is generated and the model identified first (several minutes).
"""

from __future__ import annotations

import argparse
import asyncio
import atexit
import json
import shutil
import socket
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from server.services.hub import Hub  # noqa: E402
from server.settings import Settings  # noqa: E402

_SCRATCH: list[Path] = []  # removed at exit: a bench run leaves no data folders behind
atexit.register(lambda: [shutil.rmtree(d, ignore_errors=True) for d in _SCRATCH])


def _scratch(prefix: str) -> Path:
    d = Path(tempfile.mkdtemp(prefix=prefix))
    _SCRATCH.append(d)
    return d


def _demo_assets(data_dir: Path | None) -> tuple[Path, dict[str, Any], dict[str, Any]]:
    """The ambient recording path, the model document and its summary."""
    if data_dir is None:
        data_dir = _scratch("msbench-")
        print(f"building the demo in {data_dir} (first time: minutes)", flush=True)

        async def build() -> None:
            hub = Hub(Settings(data_dir=data_dir, demo=False))
            await hub.demo.ensure_built()

        asyncio.run(build())
    ready = json.loads((data_dir / "demo" / "ready.json").read_text())
    rec = data_dir / "recordings" / f"{ready['ambient_id']}.mcap"
    stored = json.loads((data_dir / "models" / f"{ready['model_id']}.json").read_text())
    truth_p = data_dir / "demo" / "files" / "WE_ambient_temperature_drift.truth.json"
    truth = json.loads(truth_p.read_text()) if truth_p.exists() else {}
    return rec, stored, truth


def bench_replay(data_dir: Path | None) -> dict[str, Any]:
    rec, stored, truth = _demo_assets(data_dir)
    work = _scratch("msbench-replay-")

    async def main() -> dict[str, Any]:
        hub = Hub(Settings(data_dir=work, demo=False, worker="process"))
        (hub.recordings.root / "amb.mcap").parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(rec, hub.recordings.root / "amb.mcap")
        hub.recordings.add_file(hub.recordings.root / "amb.mcap", name="amb", demo=False, rid="amb")
        from server.services.models import parse_document

        mid = hub.models.add(parse_document(stored["document"])).id
        t0 = time.perf_counter()
        sess = await hub.sessions.create_replay("amb", [mid], speed=0)
        t_open = time.perf_counter() - t0
        while sess.state not in ("finished", "failed"):
            await asyncio.sleep(0.05)
        wall = time.perf_counter() - t0
        alarms = [a.model_dump() for a in sess.alarms.list()]
        await hub.stop()
        return {
            "wall_s": wall,
            "open_s": t_open,
            "duration_s": sess.duration_s,
            "state": sess.state,
            "alarms": alarms,
            "summary": stored["summary"],
        }

    out = asyncio.run(main())
    print(
        f"replay of {out['duration_s']:.0f} s at speed 0: {out['wall_s']:.1f} s wall "
        f"(worker start {out['open_s']:.1f} s), state {out['state']}; floor 20 s -> "
        f"{'PASS' if out['wall_s'] < 20 else 'FAIL'}; {out['duration_s'] / out['wall_s']:.0f}x real time"
    )
    modes = {m["index"]: m for m in out["summary"]["modes"]}
    print(f"scenario truth: {json.dumps({k: v for k, v in truth.items() if k != 'modes'})[:400]}")
    fired = [a for a in out["alarms"] if a["fired_s"] is not None]
    print(f"{len(out['alarms'])} alarms, {len(fired)} fired:")
    for a in sorted(out["alarms"], key=lambda a: a["since_s"]):
        f = modes.get(a["mode"], {}).get("frequency_hz")
        print(
            f"  {a['kind']:15s} mode {a['mode']} ({f if f is None else round(f, 4)} Hz) "
            f"{a['state']:8s} {a['severity']:7s} fired_s={a['fired_s']} since_s={a['since_s']:.0f} "
            f"value={a['value']} ref={a['reference']}"
        )
    return out


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bench_fanout(data_dir: Path | None, seconds: float, n_clients: int = 50) -> None:
    import uvicorn
    from websockets.asyncio.client import connect

    from server.app import create_app

    rec, stored, _ = _demo_assets(data_dir)
    work = _scratch("msbench-fan-")
    port = _free_port()
    settings = Settings(
        data_dir=work,
        demo=False,
        worker="process",
        tick_s=0.05,
        max_clients_per_session=n_clients + 5,
        port=port,
    )
    app = create_app(settings)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    th = threading.Thread(target=server.run, daemon=True)
    th.start()
    while not server.started:
        time.sleep(0.05)
    hub: Hub = app.state.hub
    shutil.copy(rec, hub.recordings.root / "amb.mcap")
    hub.recordings.add_file(hub.recordings.root / "amb.mcap", name="amb", demo=False, rid="amb")
    from server.services.models import parse_document

    mid = hub.models.add(parse_document(stored["document"])).id

    async def run() -> None:
        import httpx

        # the session's worker process can take over httpx's 5 s default to start on a
        # loaded machine (12-14 s measured at a load average of 20 on 2 cores)
        async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}", timeout=60.0) as c:
            r = await c.post(
                "/api/sessions", json={"recording": "amb", "models": [mid], "speed": 1}
            )
            sid = r.json()["id"]
            w0 = time.time() - r.json()["position_s"]
        results: list[dict[str, Any]] = []
        # latency counts once every client is connected and has had its greeting
        t_settled = time.time() + 5.0
        worst_drop = [0]

        async def watch() -> None:
            sess = hub.sessions.get(sid)
            while True:
                drops = [c.total_dropped for c in sess.fanout.clients]
                worst_drop[0] = max([worst_drop[0], *drops])
                await asyncio.sleep(0.5)

        watcher = asyncio.create_task(watch())

        async def client(k: int, stalled: bool) -> None:
            seqs: list[int] = []
            lat: list[float] = []
            # the stalled client's library stops reading the socket once 1 frame is queued
            async with connect(
                f"ws://127.0.0.1:{port}/ws/sessions/{sid}",
                max_queue=1 if stalled else None,
                max_size=None,
            ) as ws:
                t_end = time.time() + seconds
                if stalled:
                    await asyncio.sleep(seconds)
                    return
                while time.time() < t_end:
                    try:
                        text = await asyncio.wait_for(ws.recv(), timeout=1.0)
                    except TimeoutError:
                        continue
                    now = time.time()
                    m = json.loads(text)
                    seqs.append(m["seq"])
                    if m["type"] == "modes" and now > t_settled:
                        lat.append(now - (w0 + m["t"]))
            results.append({"k": k, "seqs": seqs, "lat": lat})

        await asyncio.gather(*(client(k, k == 0) for k in range(n_clients + 1)))
        healthy = list(results)
        # frames every healthy client should have: the stream from the largest first seq
        start = max(r["seqs"][0] for r in healthy if r["seqs"])
        stop = min(r["seqs"][-1] for r in healthy if r["seqs"])
        complete = sum(1 for r in healthy if set(range(start, stop + 1)) <= set(r["seqs"]))
        lat = sorted(x for r in healthy for x in r["lat"])
        p95 = lat[int(0.95 * (len(lat) - 1))]
        print(
            f"fan-out: {len(healthy)} healthy clients + 1 stalled, {seconds:.0f} s at real time, "
            f"{stop - start + 1} frames in the common window"
        )
        print(f"  clients with every frame: {complete}/{len(healthy)}")
        print(
            f"  latency from the block's last sample to the client (modes frames, after 5 s): "
            f"median {statistics.median(lat) * 1e3:.0f} ms, p95 {p95 * 1e3:.0f} ms, "
            f"max {lat[-1] * 1e3:.0f} ms; floor p95 < 100 ms -> {'PASS' if p95 < 0.1 else 'FAIL'}"
        )
        watcher.cancel()
        print(f"  most frames dropped for one client (the stalled one): {worst_drop[0]}")

    asyncio.run(run())
    server.should_exit = True
    th.join(timeout=10)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", choices=["replay", "fanout"])
    ap.add_argument("--data-dir", type=Path)
    ap.add_argument("--fanout-s", type=float, default=30.0)
    a = ap.parse_args()
    if a.only in (None, "replay"):
        bench_replay(a.data_dir)
    if a.only in (None, "fanout"):
        bench_fanout(a.data_dir, a.fanout_s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
