"""Fleet benchmark: many suspensions streamed live at real time into one server (run by hand).

Issue 14's floor: 20 suspensions, each 6 signals at 50 Hz (3 coil corrections, 3 LVDTs),
streamed at real time through ``/ws/ingest/{suspension}`` on a 2-core machine, with p95 of
the delay from sample to dashboard frame under 200 ms and no frame lost.

    .venv/bin/python bench/fleet.py [--suspensions 20] [--seconds 60] [--warmup-s 30] [--chunk-s 0.1]

What it does, all against a real ``modescope serve`` started in a child process (so that
its CPU use, worker processes included, is measured apart from the load generator's):

1. builds one plant of the simulator's family per suspension
   (``superattenuator_plant(1000 + i)``: no hold-out or tuning seed of the detection bench)
   and uploads its discrete model (the plant's own matrices, with process and measurement
   noise so that the server solves the Riccati equation for K) under the suspension's name;
2. simulates each suspension's ambient session (ground motion, LVDT noise, loops closed)
   and streams it at real time in frames of ``--chunk-s`` seconds, time-stamped in Unix
   time, each on its own websocket, checking every ``{"ok": true}`` answer (up to
   ``WINDOW`` frames ahead of their answers, as an acquisition streams);
3. one dashboard client per suspension subscribes to ``/ws/sessions/live-<suspension>``
   and records, for every ``modes`` frame, now minus the Unix time of the last sample the
   frame covers (the observer's block is ``MODESCOPE_BLOCK_S``, 1 s by default: a frame can
   only leave once its block's last sample has arrived, so the delay is counted from that
   sample), and the gaps in the frames' sequence numbers (frames lost).

It prints CPU use of the server (cores, from /proc), p50/p95/max delay, frames lost and
refused ingest frames, and PASS/FAIL against the floor. No anchor exists for this
measurement (no other tool ingests this stream), so the figures are absolute; the fan-out
benchmark (``bench/server.py --only fanout``) is the single-session counterpart.
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
import itertools
import json
import os
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import httpx  # noqa: E402
import numpy as np  # noqa: E402
from websockets.asyncio.client import connect  # noqa: E402

from observer import modal_form  # noqa: E402
from recordings.sim import INPUT_NAMES, OUTPUT_NAMES, simulate_ambient, superattenuator_plant  # noqa: E402

TOKEN = "fleet-bench"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
MICRO = 1e6  # LVDT readouts streamed in um and urad


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _model_document(name: str, seed: int) -> dict[str, Any]:
    """The plant's own discrete model, under suspension ``name``.

    The readouts are in micrometres and microradians (``MICRO``) and the model in the
    observer's balanced modal form, so that the Riccati equation is well conditioned
    with unit noise levels; the bench measures throughput, not the gain's optimality.
    """
    plant = superattenuator_plant(seed)
    ss = plant.state_space()
    model = modal_form(dataclasses.replace(ss, C=ss.C * MICRO)).model
    n = model.A.shape[0]
    return {
        "format": "modescope.model/1",
        "name": f"{name} plant model (fleet bench)",
        "suspension": name,
        "sample_rate_hz": plant.sample_rate_hz,
        "inputs": list(INPUT_NAMES),
        "outputs": list(OUTPUT_NAMES),
        "A": model.A.tolist(),
        "B": model.B.tolist(),
        "C": model.C.tolist(),
        "D": model.D.tolist(),
        "process_noise": (1e-3 * np.eye(n)).tolist(),
        "measurement_noise": np.eye(3).tolist(),
    }


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of ``pid`` and its children that have been waited for."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    tick = os.sysconf("SC_CLK_TCK")
    return sum(int(fields[i]) for i in (11, 12, 13, 14)) / tick


def _tree_cpu_s(pid: int) -> float:
    """CPU seconds of ``pid`` and every live descendant (the session workers)."""
    total = 0.0
    todo = [pid]
    while todo:
        p = todo.pop()
        try:
            total += _cpu_s(p)
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        todo += [int(k) for k in kids]
    return total


#: Ingest frames a streamer sends ahead of their answers (5 s of 0.1 s frames): a data
#: acquisition sends a frame when it is acquired, not when the previous one is answered;
#: waiting for each answer made the server's answer time part of every sample's delay and
#: left a session that started late catching up at one round trip per frame.
WINDOW = 50


async def _stream(
    port: int, name: str, sim: Any, seconds: float, chunk_s: float, t_start: float, out: dict
) -> None:
    fs = sim.sample_rate_hz
    n = max(1, round(chunk_s * fs))
    sig = {k: v * (MICRO if k in OUTPUT_NAMES else 1.0) for k, v in sim.signals().items()}
    total = int(seconds * fs)
    n_frames = len(range(0, total, n))
    window = asyncio.Semaphore(WINDOW)
    async with connect(
        f"ws://127.0.0.1:{port}/ws/ingest/{name}",
        additional_headers=AUTH,
        max_size=None,
        open_timeout=60,
    ) as ws:

        async def answers() -> None:
            refused = 0
            for _ in range(n_frames):
                ans = json.loads(await ws.recv())
                window.release()
                if not ans.get("ok"):
                    refused += 1
                    out.setdefault("refusals", []).append(ans.get("detail"))
            out["refused"] = refused

        reader = asyncio.create_task(answers())
        for k in range(0, total, n):
            t0 = t_start + k / fs
            # real time: a chunk is sent once its last sample has happened
            delay = t0 + n / fs - time.time()
            if delay > 0:
                await asyncio.sleep(delay)
            frame = {
                "t0": t0,
                "sample_rate_hz": fs,
                "signals": {s: [float(v) for v in sig[s][k : k + n]] for s in sig},
            }
            await window.acquire()
            await ws.send(json.dumps(frame))
        await reader


async def _watch(
    port: int, name: str, seconds: float, warmup_s: float, t_start: float, out: dict
) -> None:
    sid = f"live-{name}"
    deadline = time.time() + 30
    async with httpx.AsyncClient(base_url=f"http://127.0.0.1:{port}") as c:
        while (await c.get(f"/api/sessions/{sid}")).status_code != 200:
            if time.time() > deadline:
                out["error"] = "the live session never appeared"
                return
            await asyncio.sleep(0.2)
    seqs: list[int] = []
    delays: list[float] = []
    async with connect(
        f"ws://127.0.0.1:{port}/ws/sessions/{sid}", max_size=None, open_timeout=60
    ) as ws:
        t_end = t_start + seconds + 3.0
        while time.time() < t_end:
            try:
                text = await asyncio.wait_for(ws.recv(), timeout=1.0)
            except TimeoutError:
                continue
            now = time.time()
            m = json.loads(text)
            if "seq" in m:
                seqs.append(int(m["seq"]))
            if m.get("type") == "modes":
                out.setdefault("first_s", now - t_start)
                out["last"] = (round(now - t_start, 1), float(m["t"]))
                # the session's start (worker, observers) and its catching up are not the
                # steady state: only frames of samples after the warm-up count
                if float(m["t"]) >= warmup_s:
                    delays.append(now - (t_start + float(m["t"])))
    lost = sum(b - a - 1 for a, b in itertools.pairwise(seqs) if b > a + 1)
    out.update(seqs=len(seqs), lost=lost, delays=delays)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--suspensions", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--warmup-s", type=float, default=30.0, help="streamed before measuring")
    ap.add_argument("--chunk-s", type=float, default=0.1, help="seconds of data per ingest frame")
    a = ap.parse_args()

    names = [f"S{i:02d}" for i in range(a.suspensions)]
    print(f"simulating {len(names)} suspensions, {a.seconds:.0f} s each ...", flush=True)
    docs, sims = {}, {}
    for i, name in enumerate(names):
        docs[name] = _model_document(name, 1000 + i)
        plant = superattenuator_plant(1000 + i)
        sims[name] = simulate_ambient(plant, a.warmup_s + a.seconds + 5, seed=i, loops="closed")

    data = Path(tempfile.mkdtemp(prefix="msbench-fleet-"))
    port = _free_port()
    env = dict(
        os.environ,
        MODESCOPE_TOKEN=TOKEN,
        MODESCOPE_MAX_SESSIONS=str(a.suspensions + 2),
        MODESCOPE_DATA_DIR=str(data),
    )
    srv = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "serve", "--no-demo", "--port", str(port)],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        base = f"http://127.0.0.1:{port}"
        t0 = time.time()
        while True:
            try:
                if httpx.get(f"{base}/api/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if time.time() - t0 > 60 or srv.poll() is not None:
                print(
                    "the server did not start:",
                    srv.stderr.read().decode()[-2000:] if srv.stderr else "",
                )
                return 1
            time.sleep(0.2)
        for name in names:
            r = httpx.post(f"{base}/api/models", json=docs[name], headers=AUTH, timeout=60)
            if r.status_code != 201:
                print(f"the model of {name} was refused: {r.status_code} {r.text[:500]}")
                return 1

        async def run() -> tuple[list[dict], list[dict], float, float]:
            t_start = time.time() + 2.0
            streams: list[dict] = [{} for _ in names]
            watches: list[dict] = [{} for _ in names]
            cpu0 = _tree_cpu_s(srv.pid)
            w0 = time.time()
            await asyncio.gather(
                *(
                    _stream(
                        port, nm, sims[nm], a.warmup_s + a.seconds, a.chunk_s, t_start, streams[i]
                    )
                    for i, nm in enumerate(names)
                ),
                *(
                    _watch(port, nm, a.warmup_s + a.seconds, a.warmup_s, t_start, watches[i])
                    for i, nm in enumerate(names)
                ),
            )
            return streams, watches, _tree_cpu_s(srv.pid) - cpu0, time.time() - w0

        load0 = os.getloadavg()[0]
        streams, watches, cpu, wall = asyncio.run(run())
        load1 = os.getloadavg()[0]
    finally:
        srv.terminate()
        srv.wait(timeout=20)
        shutil.rmtree(data, ignore_errors=True)

    delays = sorted(d for w in watches for d in w.get("delays", []))
    lost = sum(w.get("lost", 0) for w in watches)
    refused = sum(s.get("refused", 0) for s in streams)
    errors = [w["error"] for w in watches if "error" in w]
    if not delays:
        print(
            "no modes frame after the warm-up arrived:",
            errors or "no error reported",
            "; first frame, last (wall s, t) per suspension:",
            [(w.get("first_s"), w.get("last")) for w in watches],
        )
        return 1
    p50 = statistics.median(delays)
    p95 = delays[int(0.95 * (len(delays) - 1))]
    firsts = sorted(w["first_s"] for w in watches if "first_s" in w)
    ok = p95 < 0.2 and lost == 0 and refused == 0 and not errors
    print(
        f"{len(names)} suspensions x 6 signals at 50 Hz, {a.seconds:.0f} s measured at real "
        f"time after {a.warmup_s:.0f} s of warm-up, "
        f"frames of {a.chunk_s:.2f} s"
    )
    print(
        f"  first modes frame after the first sample: median {statistics.median(firsts):.1f} s, "
        f"slowest {firsts[-1]:.1f} s (session start; then {a.warmup_s:.0f} s of warm-up)"
    )
    print(f"  server CPU (worker processes included): {cpu / wall:.2f} cores of {os.cpu_count()}")
    print(
        f"  machine load average (1 min) at the start and the end: {load0:.1f}, {load1:.1f} "
        "(the load generator runs on the same cores; compare runs at like loads)"
    )
    print(
        f"  delay from a block's last sample to its modes frame at the dashboard client: "
        f"p50 {p50 * 1e3:.0f} ms, p95 {p95 * 1e3:.0f} ms, max {delays[-1] * 1e3:.0f} ms "
        f"({len(delays)} frames)"
    )
    print(
        f"  frames lost (sequence gaps): {lost}; ingest frames refused: {refused}; {errors or ''}"
    )
    print(f"  floor p95 < 200 ms and nothing lost -> {'PASS' if ok else 'FAIL'}")
    for s in streams:
        for d in s.get("refusals", [])[:1]:
            print("  refused:", d)
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
