"""Average alarm rate of the demo and of stationary data, through the real server.

Run by hand (not a test)::

    nice .venv/bin/python bench/alarm_rate.py --data-dir data/bench-alarm-rate

It builds the demo set in ``--data-dir`` (once: the demo's own :class:`DemoRunner`, three
900 s excitations, N4SID order 30, the 2 h ambient session with its drift and chain step)
and a 2 h stationary ambient session of the same plant (other noise seed, no drift, no
step), replays each through the demo model with a real app (``TestClient``, thread worker,
speed 0, no loop) and prints what ``GET /api/sessions/{id}/alarm-stats`` says: alarms that
fired per hour of session time, per 10 min (mean, peak), chattering and stale alarms, the
bad actors, and the pending episodes that never became an alarm row.

``--dump FILE`` also writes every input the session's :class:`AlarmEngine` received (JSON
lines); ``--inputs FILE`` feeds such a file to a fresh engine instead (seconds, not
minutes: for tuning the alarm management without the tracker).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from fastapi.testclient import TestClient

from recordings.sim import simulate_ambient, superattenuator_plant, write_simulation
from server.app import create_app
from server.services.alarms import AlarmDB, AlarmEngine
from server.settings import Settings

STATIONARY_SEED = 4242  # noise seed of the stationary session (the demo's plant, seed 0)
_LOG: list[dict[str, Any]] = []


def _record() -> None:
    """Wrap the engine's three inputs so that every call is logged in :data:`_LOG`."""
    for name in ("observe_mode", "observe_health", "observe_data"):
        orig = getattr(AlarmEngine, name)

        def wrapped(self: AlarmEngine, *a: Any, _o: Any = orig, _n: str = name, **k: Any) -> Any:
            _LOG.append({"f": _n, "a": list(a), "k": k})
            return _o(self, *a, **k)

        setattr(AlarmEngine, name, wrapped)


def _stationary(path: Path, seed: int) -> None:
    sim = simulate_ambient(superattenuator_plant(0), 7200.0, seed=seed, excitation_rms=0.02)
    write_simulation(sim, path, suspension="WE", description="stationary", chunk_duration_s=10.0)


def _replay(client: TestClient, recording: str, model: str, speed: float) -> dict[str, Any]:
    body = {"recording": recording, "models": [model], "speed": speed, "loop": False}
    r = client.post("/api/sessions", json=body)
    r.raise_for_status()
    sid = r.json()["id"]
    t0 = time.monotonic()
    while (st := client.get(f"/api/sessions/{sid}").json())["state"] not in ("finished", "failed"):
        time.sleep(2.0)
    print(f"  replayed {st['position_s']:.0f} s in {time.monotonic() - t0:.0f} s ({st['state']})")
    r = client.get(f"/api/sessions/{sid}/alarm-stats")
    stats: dict[str, Any] = r.json() if r.status_code == 200 else _rows_only()
    stats["rows"] = len(client.get(f"/api/sessions/{sid}/alarms").json())
    return stats


def _rows_only() -> dict[str, Any]:
    """Before the endpoint existed: only the history rows are counted."""
    keys = ("per_hour", "per_10min_mean", "observed_s", "alarms", "per_10min_peak", "episodes")
    return {**dict.fromkeys(keys, 0), "chattering": [], "stale": [], "bad_actors": []}


def _show(name: str, s: dict[str, Any]) -> None:
    print(
        f"{name}: {s['alarms']} alarms fired in {s['observed_s'] / 3600:.2f} h of session time"
        f" = {s['per_hour']:.2f} per hour; per 10 min mean {s['per_10min_mean']:.2f}, peak"
        f" {s['per_10min_peak']}; chattering {len(s['chattering'])}, stale {len(s['stale'])};"
        f" {s['rows']} history rows, {s['episodes']} pending episodes"
    )
    for b in s["bad_actors"][:5]:
        print(f"    {b['model']}/{b['mode']}/{b['kind']}: {b['count']} fired, {b['episodes']} ep.")


def _offline(path: Path) -> None:
    from server.services.alarms import alarm_stats

    with tempfile.TemporaryDirectory() as tmp:
        eng = AlarmEngine(AlarmDB(Path(tmp) / "a.sqlite"), "offline")
        for line in path.read_text().splitlines():
            d = json.loads(line)
            getattr(eng, d["f"])(*d["a"], **d["k"])
        rows = eng.list()
        s = alarm_stats(rows, eng.observed(), position_s=0.0).as_dict()
        s["rows"] = len(rows)
        _show(path.name, s)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--data-dir", type=Path, default=Path("data/bench-alarm-rate"))
    p.add_argument("--dump", type=Path, help="write the engine's inputs here (JSON lines)")
    p.add_argument("--inputs", type=Path, nargs="*", help="replay logged inputs, no server")
    p.add_argument("--seed", type=int, default=STATIONARY_SEED, help="stationary noise seed")
    p.add_argument("--speed", type=float, default=0.0, help="replay speed (0: fastest)")
    p.add_argument("--only", choices=("demo", "stationary"), help="one of the two sessions")
    args = p.parse_args()
    if args.inputs:
        for f in args.inputs:
            _offline(f)
        return
    _record()
    settings = Settings(data_dir=args.data_dir, demo=False, worker="thread")
    with TestClient(create_app(settings)) as client:
        hub = client.app.state.hub  # type: ignore[attr-defined]
        t0 = time.monotonic()
        info = client.portal.call(hub.demo.ensure_built)
        print(f"demo set ready in {time.monotonic() - t0:.0f} s")
        name = f"stationary-{args.seed}"
        if f"demo-{name}" not in {r["id"] for r in client.get("/api/recordings").json()}:
            path = args.data_dir / f"{name}.mcap"
            _stationary(path, args.seed)
            hub.demo._register(name, str(path))  # beside the demo's recordings
        runs = {"demo": info["ambient_id"], "stationary": f"demo-{name}"}
        for name, rec in runs.items():
            if args.only and name != args.only:
                continue
            _LOG.clear()
            s = _replay(client, rec, info["model_id"], args.speed)
            _show(name, s)
            if args.dump:
                out = args.dump.with_name(f"{args.dump.stem}-{name}-{args.speed:g}.jsonl")
                out.write_text("\n".join(json.dumps(d) for d in _LOG) + "\n")
                print(f"  {len(_LOG)} engine inputs -> {out}")


if __name__ == "__main__":
    main()
