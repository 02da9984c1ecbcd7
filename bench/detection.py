"""Detection floors of the drift alarms, measured on the simulator's ambient sessions.

Run by hand (not a test): ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/detection.py``.
It identifies the demo model (N4SID, order 30) from three simulated excitations, then
replays ambient sessions through the server's own :class:`Pipeline` and
:class:`AlarmEngine` (as fast as possible, no server) and prints each floor of issue 4
with PASS/FAIL and the numbers:

- an IP frequency drift of 3 % spread over 30 minutes fires within 60 minutes of its onset;
- a 1 % frequency step of a well-excited chain mode above 0.3 Hz fires within 10 minutes;
- no alarm over 2 hours of stationary data (several seeds).

It also prints, for every tracked mode of the stationary runs, the observed scatter of
the tracked frequency against the physics limit ``sqrt(zeta / (2 pi f T))``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from recordings.sim import (
    INPUT_NAMES,
    Plant,
    Scenario,
    scenario_named,
    simulate_ambient,
    simulate_experiment,
    superattenuator_plant,
    write_simulation,
)
from server.services.alarms import AlarmDB, AlarmEngine, Thresholds
from server.services.events import TrackEvent
from server.services.identification import default_signals, identify_recordings
from server.services.pipeline import Pipeline, PipelineConfig
from server.services.sources import open_source
from server.settings import Settings

T_ON = 2700.0  # onset of every change: after the 1800 s reference period and a margin


def identify(
    tmp: Path, experiment_s: float, plant: Plant, cache: Path | None = None
) -> dict[str, Any]:
    if cache is not None and cache.is_file():
        cached: dict[str, Any] = json.loads(cache.read_text())
        print(f"the model from {cache} (identified earlier from 3 x {experiment_s:.0f} s)")
        return cached
    # the demo's three excitations (write_demo's seeds), of the plant under test
    paths = []
    for j, drive in enumerate(INPUT_NAMES):
        sim = simulate_experiment(plant, drive, experiment_s, seed=1 + j)
        path, _ = write_simulation(sim, tmp / f"exc_{drive}.mcap", chunk_duration_s=10.0)
        paths.append(str(path))
    ins, outs = default_signals(open_source(Path(paths[0])).signals)
    t = time.perf_counter()
    res = identify_recordings(paths, ins, outs, order=30)
    print(f"identified the model from 3 x {experiment_s:.0f} s in {time.perf_counter() - t:.1f} s")
    doc: dict[str, Any] = res.document
    if cache is not None:
        cache.write_text(json.dumps(doc))
    return doc


def replay(
    tmp: Path,
    doc: dict[str, Any],
    scenario: Scenario,
    duration_s: float,
    seed: int,
    excitation_rms: float = 0.02,
    plant: Plant | None = None,
    loops: str = "open",
) -> dict[str, Any]:
    """Replay one ambient session; return the alarms and the tracked estimates."""
    sim = simulate_ambient(
        plant or superattenuator_plant(0),
        duration_s,
        scenario=scenario,
        seed=seed,
        excitation_rms=excitation_rms,
        loops=loops,
    )
    path, _ = write_simulation(sim, tmp / f"amb_{scenario.name}_{seed}.mcap", chunk_duration_s=10.0)
    st = Settings()  # the server's own defaults, as SessionManager builds them
    cfg = PipelineConfig(
        session_id="bench",
        source_path=str(path),
        models=(("m", doc),),
        block_s=st.block_s,
        fast_block_s=max(st.block_s, 30.0),
        tracking_window_s=st.tracking_window_s,
        tracking_step_s=st.tracking_step_s,
    )
    pipe = Pipeline(cfg)
    info = pipe.info()
    refs = {r["index"]: r for r in info["models"][0]["modes"]}
    db = AlarmDB(tmp / f"alarms_{scenario.name}_{seed}.sqlite")
    eng = AlarmEngine(db, "bench", Thresholds(reference_period_s=st.reference_period_s))
    fired: list[dict[str, Any]] = []
    tracks: dict[int, list[tuple[float, float, float, float, float]]] = {}
    for ev in pipe.advance(duration_s, fast=True):
        if not isinstance(ev, TrackEvent):
            continue
        mode = ev.mode
        ref = refs[mode]
        t = ev.t
        f = ev.frequency_hz
        fit_sigma = ev.fit_frequency_sigma_hz
        tracks.setdefault(mode, []).append((t, f, ev.frequency_sigma_hz, ev.window_s, fit_sigma))
        for kind, value, refv, sig, fit in (
            (
                "frequency",
                f,
                ref["frequency_hz"],
                ev.frequency_sigma_hz,
                fit_sigma,
            ),
            ("damping", ev.damping_ratio, ref["damping_ratio"], ev.damping_sigma, math.nan),
        ):
            for a in eng.observe_mode(
                t, "m", mode, kind, float(value), refv, float(sig), ev.window_s, fit
            ):  # type: ignore[arg-type]
                if a.state == "firing":
                    fired.append(  # noqa: PERF401
                        {
                            "t": t,
                            "mode": mode,
                            "kind": kind,
                            "f_ref": ref["frequency_hz"],
                            "value": a.value,
                            "severity": a.severity,
                        }
                    )
    db.close()
    return {"fired": fired, "tracks": tracks, "refs": refs, "truth": sim.truth, "engine": eng}


def nearest(refs: dict[int, Any], f_hz: float) -> int:
    return min(refs, key=lambda k: abs(math.log(refs[k]["frequency_hz"] / f_hz)))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--experiment-s", type=float, default=900.0)
    ap.add_argument("--stationary-seeds", type=int, default=2)
    ap.add_argument("--only", choices=["ip", "chain", "stationary"], default=None)
    ap.add_argument(
        "--model-cache",
        type=Path,
        default=None,
        help="JSON file to keep the identified model in between runs (identified if absent)",
    )
    ap.add_argument(
        "--chain",
        default="4,7,8",
        help="plant modes to step by +1 %% (comma-separated indices), or 'all' above 0.3 Hz",
    )
    ap.add_argument(
        "--excitation-rms",
        type=float,
        default=0.02,
        help="rms of the sessions' calibration drive (0: pure ambient, outputs-only tracking)",
    )
    ap.add_argument(
        "--loops", choices=["open", "closed"], default="open", help="the IP damping loops"
    )
    ap.add_argument("--plant-seed", type=int, default=0, help="the plant's seed")
    ap.add_argument(
        "--variation",
        type=float,
        default=0.0,
        help="0: the nominal plant (the demo's); 1: the seed's member of the plant family "
        "(give it its own --model-cache)",
    )
    args = ap.parse_args()
    plant = superattenuator_plant(args.plant_seed, variation=args.variation)
    play = {"plant": plant, "loops": args.loops}
    print(f"plant seed {args.plant_seed}, variation {args.variation:g}, loops {args.loops}")
    results: list[tuple[str, bool | None, str]] = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        doc = identify(tmp, args.experiment_s, plant, args.model_cache)
        if args.only in (None, "ip"):
            # IP-x: -0.684 % per K, so 4.4 K is -3 %, spread over 30 minutes from t = 900 s
            ix = next(m.index for m in plant.modes if m.name == "IP-x")
            iz = next(m.index for m in plant.modes if m.name == "IP-z")
            coef = plant.modes[ix].frequency_hz
            warm = plant.rebuilt(ip_temperature_k=1.0).modes[ix].frequency_hz
            dk = 0.03 / abs(1 - warm / coef)
            sc = scenario_named("temperature_drift", start_s=T_ON, ramp_s=1800.0, temperature_k=dk)
            r = replay(tmp, doc, sc, 7200.0, 11, args.excitation_rms, **play)
            # each IP plant mode names the model mode within 2 % of it, if any (one-to-one:
            # a missing IP-ty must not relabel a neighbour, nor a spurious pole pair)
            ip: dict[int, str] = {}
            for m in plant.modes[:3]:
                k = nearest(r["refs"], m.frequency_hz)
                if abs(math.log(r["refs"][k]["frequency_hz"] / m.frequency_hz)) <= 0.02:
                    ip[k] = m.name
            hits = [a for a in r["fired"] if a["mode"] in ip and a["kind"] == "frequency"]
            first = {ip[a["mode"]]: a["t"] - T_ON for a in reversed(hits)}
            ok = "IP-x" in first and first["IP-x"] <= 3600.0
            others = [a for a in r["fired"] if a["mode"] not in ip]
            results.append(
                (
                    "IP-x -3 % over 30 min fires within 60 min of onset",
                    ok,
                    f"first firing after onset: {first or 'none'} s; "
                    f"IP-z (drifts {100 * (1 - plant.rebuilt(ip_temperature_k=dk).modes[iz].frequency_hz / plant.modes[iz].frequency_hz):.1f} %) too; "
                    f"{len(others)} alarms of non-IP modes",
                )
            )
        if args.only in (None, "chain"):
            # chain-ty2 (0.33 Hz), chain-x1 (0.62 Hz), chain-z1 (0.67 Hz) by default, or every
            # plant mode above 0.3 Hz: +1 % at T_ON, one run each
            chain = (
                [
                    m.index
                    for m in plant.modes
                    if m.frequency_hz > 0.3 and m.name.startswith("chain")
                ]
                if args.chain == "all"
                else [int(k) for k in args.chain.split(",")]
            )
            for pm in chain:
                sc = scenario_named(
                    "frequency_step", start_s=T_ON, ramp_s=0.0, mode=pm, frequency_factor=1.01
                )
                r = replay(tmp, doc, sc, T_ON + 900.0, 20 + pm, args.excitation_rms, **play)
                k = nearest(r["refs"], plant.modes[pm].frequency_hz)
                if (
                    abs(math.log(r["refs"][k]["frequency_hz"] / plant.modes[pm].frequency_hz))
                    > 0.02
                ):
                    results.append(
                        (
                            f"{plant.modes[pm].name} ({plant.modes[pm].frequency_hz:.3f} Hz): "
                            "not in the identified model",
                            None,
                            f"nearest model mode {k} at {r['refs'][k]['frequency_hz']:.3f} Hz",
                        )
                    )
                    continue
                gate = r["engine"].tracking_status("m", k)
                hits = [a for a in r["fired"] if a["mode"] == k and a["kind"] == "frequency"]
                dt = min((a["t"] - T_ON for a in hits if a["t"] >= T_ON), default=math.inf)
                false = [a for a in r["fired"] if a["mode"] != k or a["t"] < T_ON]
                for a in false:
                    print(f"  other alarm ({plant.modes[pm].name} run): {a}")
                results.append(
                    (
                        f"{plant.modes[pm].name} ({plant.modes[pm].frequency_hz:.3f} Hz) +1 % step fires within 10 min",
                        dt <= 600.0 if gate[0] else None,
                        f"fired {dt:.0f} s after the step; other alarms: {len(false)}"
                        + ("" if gate[0] else f"; not tracked: {gate[1]}"),
                    )
                )
        if args.only in (None, "stationary"):
            n_false = 0
            rows: dict[int, list[tuple[float, ...]]] = {}
            for s in range(args.stationary_seeds):
                r = replay(
                    tmp,
                    doc,
                    scenario_named("stationary"),
                    7200.0,
                    100 + s,
                    args.excitation_rms,
                    **play,
                )
                n_false += len(r["fired"])
                for a in r["fired"]:
                    print(f"  false alarm seed {100 + s}: {a}")
                for k, tr in r["tracks"].items():
                    arr = np.array(
                        [(f, fit, w) for t, f, _, w, fit in tr if t > 1800 and math.isfinite(f)]
                    )
                    if arr.shape[0] < 5:
                        continue
                    ref = r["refs"][k]
                    f0, z0 = ref["frequency_hz"], ref["damping_ratio"]
                    win = float(np.median(arr[:, 2]))
                    lim = math.sqrt(z0 / (2 * math.pi * f0 * win))  # sigma_f / f, issue 4
                    obs = float(np.std(arr[:, 0]) / f0)
                    fit = (
                        float(np.nanmedian(arr[:, 1]) / f0)
                        if np.isfinite(arr[:, 1]).any()
                        else math.nan
                    )
                    bias = float(np.mean(arr[:, 0]) / f0 - 1)
                    rows.setdefault(k, []).append((f0, z0, win, lim, obs, fit, bias))
            hours = 2.0 * args.stationary_seeds
            results.append(
                (
                    f"no alarm over 2 h of stationary data ({args.stationary_seeds} seeds)",
                    n_false == 0,
                    f"{n_false} firing alarms in {hours:.0f} h",
                )
            )
            print(
                "tracked frequency scatter against the physics limit sigma_f/f = sqrt(zeta/(2 pi f T))"
                f" (stationary, t > 30 min, mean of {args.stationary_seeds} seeds; drive rms"
                f" {args.excitation_rms:g}):"
            )
            print(
                f"  {'mode':>4} {'plant':>10} {'f_hz':>7} {'zeta':>7} {'T_s':>5} {'limit':>8}"
                f" {'scatter':>8} {'ratio':>6} {'fit_sig':>8} {'bias':>9}"
            )
            for k in sorted(rows):
                f0, z0, win, lim, obs, fit, bias = np.mean(np.array(rows[k]), axis=0)
                name = min(plant.modes, key=lambda m: abs(math.log(m.frequency_hz / f0))).name
                print(
                    f"  {k:>4} {name:>10} {f0:7.4f} {z0:7.4f} {win:5.0f} {100 * lim:7.3f}%"
                    f" {100 * obs:7.3f}% {obs / lim:6.3f} {100 * fit:7.3f}% {100 * bias:+8.3f}%"
                )
    print()
    for name, ok, detail in results:
        print(f"{'N/A ' if ok is None else 'PASS' if ok else 'FAIL'}  {name}: {detail}")
    return 0 if all(ok is not False for _, ok, _ in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
