"""The sessions of ``bench/detection.py``: plants, models, scenarios, replays, the bound.

Kept apart from the table so each replay can run in its own process (they are plain
functions of picklable arguments).
"""

from __future__ import annotations

import json
import math
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from observer import cusum_threshold, cusum_update
from observer.changepoint import glr_buffer_length, glr_scan, glr_table_threshold, pipeline_step
from recordings.sim import (
    INPUT_NAMES,
    Plant,
    closed_loop_modes,
    damping_loops,
    scenario_named,
    simulate_ambient,
    simulate_experiment,
    superattenuator_plant,
    write_simulation,
)
from server.services.alarms import AlarmDB, AlarmEngine, Thresholds
from server.services.events import BlockEvent, NoDataEvent, TrackEvent
from server.services.identification import default_signals, identify_recordings
from server.services.pipeline import Pipeline, PipelineConfig
from server.services.sources import open_source
from server.settings import Settings

CACHE_DIR = Path(__file__).resolve().parent / "results" / "detection_models"
T_ON = 1800.0  # onset of every change: after the 900 s reference period and a margin
EXPERIMENT_S = 1800.0
IP_DRIFT = -0.03  # IP-x over the ramp
RAMP_S = 1800.0
MATCH = 0.03  # a plant mode and a model mode within 3 % are the same mode


@dataclass(frozen=True)
class Case:
    """One session: plant seed, loop condition, scenario kind, length."""

    seed: int
    loops: str
    kind: str
    duration_s: float
    statistic: str = "cusum"
    onset_s: float = T_ON


def plant_of(seed: int) -> Plant:
    """Seed 0: the nominal demo plant; any other: that member of the family."""
    return superattenuator_plant(seed, variation=0.0 if seed == 0 else 1.0)


def identify(seed: int, cache_dir: Path) -> dict[str, Any]:
    """The seed's model from three 1800 s open-loop excitations, cached per seed."""
    cache = cache_dir / f"seed{seed}_v{0 if seed == 0 else 1}_e{EXPERIMENT_S:.0f}.json"
    if cache.is_file():
        doc: dict[str, Any] = json.loads(cache.read_text())
        return doc
    plant = plant_of(seed)
    with tempfile.TemporaryDirectory() as d:
        paths = []
        for j, drive in enumerate(INPUT_NAMES):
            sim = simulate_experiment(plant, drive, EXPERIMENT_S, seed=1 + j)
            path, _ = write_simulation(sim, Path(d) / f"exc_{drive}.mcap", chunk_duration_s=10.0)
            paths.append(str(path))
        ins, outs = default_signals(open_source(Path(paths[0])).signals)
        doc = identify_recordings(paths, ins, outs, order=30).document
    cache_dir.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(doc))
    print(f"identified seed {seed} and cached it in {cache}", flush=True)
    return doc


def case_plan(
    seed: int, loops: str, *, quick: bool, statistic: str = "cusum", drift_onset_s: float = T_ON
) -> list[Case]:
    """The three sessions of one plant and loop condition.

    ``drift_onset_s``: the IP drift's onset (the GLR's baseline is the data before it; in
    operation the mode has been watched for hours).
    """
    drift_s = {"open": 90 * 60.0, "closed": 6 * 3600.0}[loops]
    if quick:
        drift_s = {"open": 60 * 60.0, "closed": 3.25 * 3600.0}[loops]
    return [
        Case(seed, loops, "drift", drift_onset_s + drift_s, statistic, drift_onset_s),
        Case(seed, loops, "step", T_ON + 15 * 60.0, statistic),
        Case(seed, loops, "stationary", (2.0 if quick else 8.0) * 3600.0, statistic),
    ]


def _operated(plant: Plant, loops: str) -> list[tuple[float, float]]:
    """Each plant mode's (frequency, damping) as operated."""
    if loops == "closed":
        return [(float(f), float(z)) for f, z in closed_loop_modes(plant, damping_loops(plant))]
    return [(m.frequency_hz, m.damping_ratio) for m in plant.modes]


def _match(refs: dict[int, Any], f_hz: float) -> int | None:
    """The model mode within :data:`MATCH` of ``f_hz``, if any."""
    k = min(refs, key=lambda j: abs(math.log(refs[j]["frequency_hz"] / f_hz)))
    return k if abs(math.log(refs[k]["frequency_hz"] / f_hz)) <= MATCH else None


def _scenario(plant: Plant, case: Case) -> tuple[Any, dict[int, float]]:
    """The case's scenario and each moving plant mode's relative change."""
    if case.kind == "drift":
        ix = next(m.index for m in plant.modes if m.name == "IP-x")
        warm = plant.rebuilt(ip_temperature_k=1.0).modes[ix].frequency_hz
        dk = abs(IP_DRIFT) / abs(1 - warm / plant.modes[ix].frequency_hz)
        hot = plant.rebuilt(ip_temperature_k=dk)
        moved = {m.index: hot.modes[m.index].frequency_hz / m.frequency_hz - 1 for m in plant.modes}
        sc = scenario_named(
            "temperature_drift", start_s=case.onset_s, ramp_s=RAMP_S, temperature_k=dk
        )
        return sc, {k: v for k, v in moved.items() if abs(v) > 1e-3}
    if case.kind == "step":
        pm = chain_mode(plant)
        sc = scenario_named(
            "frequency_step", start_s=T_ON, ramp_s=0.0, mode=pm, frequency_factor=1.01
        )
        return sc, {pm: 0.01}
    return scenario_named("stationary"), {}


def chain_mode(plant: Plant) -> int:
    """The chain mode above 0.3 Hz the ground drives hardest (the largest modal response)."""
    best, score = -1, -math.inf
    for m in plant.modes:
        if m.name.startswith("chain") and m.frequency_hz > 0.3:
            # ground drive ~ 1/f^2 above the microseism, resonant gain ~ 1 / zeta
            s = -2 * math.log(m.frequency_hz) - math.log(m.damping_ratio)
            if s > score:
                best, score = m.index, s
    return best


def _replay(case: Case, doc: dict[str, Any], tmp: Path, scenario: Any) -> dict[str, Any]:
    """Replay one session through Pipeline + AlarmEngine; the alarms and the tracks."""
    plant = plant_of(case.seed)
    sim = simulate_ambient(
        plant,
        case.duration_s,
        scenario=scenario,
        seed=case.seed * 10 + {"drift": 1, "step": 2, "stationary": 3}[case.kind],
        excitation_rms=0.0,
        loops=case.loops,
    )
    path, _ = write_simulation(sim, tmp / "amb.mcap", chunk_duration_s=10.0)
    del sim
    st = Settings()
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
    refs = {r["index"]: r for r in pipe.info()["models"][0]["modes"]}
    eng = AlarmEngine(
        AlarmDB(tmp / "alarms.sqlite"),
        "bench",
        Thresholds(reference_period_s=st.reference_period_s, frequency_statistic=case.statistic),  # type: ignore[arg-type]
    )
    tracks: dict[int, list[tuple[float, float, float]]] = {}
    t = 0.0
    while t < case.duration_s:  # in pieces: the events of 8 h at once would not fit
        t = min(case.duration_s, t + 1800.0)
        for ev in pipe.advance(t, fast=True):
            if isinstance(ev, BlockEvent):
                eng.observe_data(ev.t, True)
                eng.observe_sensors(ev.t, ev.sensor_faults)
                eng.observe_health(ev.t, ev.model, ev.nis / max(1, ev.p))
            elif isinstance(ev, NoDataEvent):
                eng.observe_data(ev.t, False)
            elif isinstance(ev, TrackEvent):
                r = refs[ev.mode]
                tracks.setdefault(ev.mode, []).append((ev.t, ev.frequency_hz, ev.window_s))
                eng.observe_mode(
                    ev.t, "m", ev.mode, "frequency", ev.frequency_hz, r["frequency_hz"],
                    ev.frequency_sigma_hz, ev.window_s, fit_sigma=ev.fit_frequency_sigma_hz,
                )  # fmt: skip
                eng.observe_mode(
                    ev.t, "m", ev.mode, "damping", ev.damping_ratio, r["damping_ratio"],
                    ev.damping_sigma, ev.window_s,
                )  # fmt: skip
    fired = [
        {"t": a.fired_s, "mode": a.mode, "kind": a.kind, "message": a.message}
        for a in eng.list()
        if a.fired_s is not None and a.kind in ("frequency", "damping")
    ]
    status = {k: eng.tracking_status("m", k) for k in refs}
    # a sound simulated readout must never be taken for a faulty one (it would gate)
    sensor = sum(1 for a in eng.list() if a.model == "*" and a.kind == "observer_health")
    eng.db.close()
    return {"fired": fired, "tracks": tracks, "refs": refs, "status": status, "sensor": sensor}


def run_case(case: Case, doc: dict[str, Any]) -> dict[str, Any]:
    """Run one session and judge it (module docstring of ``bench/detection.py``)."""
    plant = plant_of(case.seed)
    op = _operated(plant, case.loops)
    sc, moved = _scenario(plant, case)
    with tempfile.TemporaryDirectory() as d:
        r = _replay(case, doc, Path(d), sc)
    refs, fired = r["refs"], r["fired"]
    moving = {k for pm in moved if (k := _match(refs, plant.modes[pm].frequency_hz)) is not None}
    on = case.onset_s
    false = [a for a in fired if a["mode"] not in moving or (a["t"] or 0) < on]
    out: dict[str, Any] = {"false": false, "drifting": [], "stepped": None, "scatter": []}

    def judged(pm: int, rel: float) -> dict[str, Any]:
        k = _match(refs, plant.modes[pm].frequency_hz)
        f, z = op[pm]
        win = _window(r["tracks"].get(k, []), f) if k is not None else math.nan
        hits = [
            a["t"] - on
            for a in fired
            if a["mode"] == k and a["kind"] == "frequency" and a["t"] >= on
        ]
        ramp = RAMP_S if case.kind == "drift" else 0.0
        if case.statistic == "glr":
            bound = glr_bound_delay(f, z, win, rel, ramp, on)
        else:
            bound = bound_delay(f, z, win, rel, ramp)
        tracked = k is not None and bool(r["status"][k][0])
        return {
            "name": plant.modes[pm].name,
            "drift": rel,
            "delay_s": min(hits, default=math.inf),
            "bound_s": bound,
            "tracked": tracked,
            "why": None if k is None else r["status"][k][1],
        }

    if case.kind == "drift":
        out["drifting"] = [judged(pm, v) for pm, v in sorted(moved.items()) if abs(v) >= 0.025]
    elif case.kind == "step":
        out["stepped"] = judged(next(iter(moved)), 0.01)
    else:
        out["scatter"] = _scatter(plant, op, r)
    parts = [f"{len(false)} false alarms, {r['sensor']} readout-fault alarms"]
    parts += [f"{m['name']} {m['delay_s'] / 60:.0f} min" for m in out["drifting"]]
    if out["stepped"]:
        parts.append(f"{out['stepped']['name']} {out['stepped']['delay_s'] / 60:.1f} min")
    out["summary"] = ", ".join(parts)
    for a in false:
        print(f"    false alarm seed {case.seed} {case.loops} {case.kind}: {a['message']}")
    return out


def _window(track: list[tuple[float, float, float]], f_hz: float) -> float:
    """The mode's tracking window: the run's median, else the pipeline's rule."""
    w = [x[2] for x in track if math.isfinite(x[2])]
    if w:
        return float(np.median(w))
    st = Settings()
    return float(min(st.tracking_window_s, max(120.0, 100.0 / f_hz)))


def _scatter(
    plant: Plant, op: list[tuple[float, float]], r: dict[str, Any]
) -> list[dict[str, Any]]:
    """Window-to-window scatter over the bound, every tracked mode, after the reference."""
    out = []
    ref_s = Settings().reference_period_s
    for k, tr in sorted(r["tracks"].items()):
        if not r["status"].get(k, (False, None))[0]:
            continue
        arr = np.array([(f, w) for t, f, w in tr if t > ref_s and math.isfinite(f)])
        if arr.shape[0] < 10:
            continue
        f0 = r["refs"][k]["frequency_hz"]
        pm = min(range(len(plant.modes)), key=lambda j: abs(math.log(op[j][0] / f0)))
        f_op, z_op = op[pm]
        win = float(np.median(arr[:, 1]))
        bound = math.sqrt(z_op / (2 * math.pi * f_op * win))
        ratio = float(np.std(arr[:, 0]) / np.mean(arr[:, 0])) / bound
        out.append({"name": plant.modes[pm].name, "ratio": ratio, "bound": bound})
    return out


def bound_delay(f_hz: float, zeta: float, window_s: float, shift: float, ramp_s: float) -> float:
    """Delay of an estimator at the physics bound through the server's CUSUM, s.

    Noise-free: each estimate (every ``max(30 s, W / 10)``) is the mean shift over its
    window ``W``, standardised by the bound ``sqrt(zeta / (2 pi f W))`` times the
    reference period's ``sqrt(1 + 1 / n_eff)``; the CUSUM's ``k`` and ``h`` are the
    detector's own (:class:`FrequencyCusum`), and the alarm fires one estimate after
    the sum passes ``h``.
    """
    if not (math.isfinite(window_s) and window_s > 0 and zeta > 0):
        return math.inf
    st = Settings()
    th = Thresholds(reference_period_s=st.reference_period_s)
    n_eff = max(1.0, th.reference_period_s / window_s)
    unit = max(math.sqrt(zeta / (2 * math.pi * f_hz * window_s)), th.min_unit)
    unit *= math.sqrt(1 + 1 / n_eff)
    step = max(st.tracking_step_s, window_s / 10)
    w = min(1.0, step / window_s)
    k = max(0.5, 0.5 * th.design_shift / unit)
    fa = th.false_alarms_per_day or 0.1
    h = max(th.cusum_min_h, cusum_threshold(k, 2.0 * (86400.0 / window_s) / fa))
    s_pos = s_neg = 0.0
    for j in range(1, 100_000):
        t = j * step
        tau = np.linspace(t - window_s, t, 64)
        level = np.clip(tau / ramp_s, 0.0, 1.0) if ramp_s > 0 else (tau >= 0).astype(float)
        z = abs(shift) * float(np.mean(level)) / unit
        c = k + 0.5 * h / w
        s_pos, s_neg = cusum_update(s_pos, s_neg, min(c, z), k, w)
        if s_pos > h:
            return t + step
        if t > 48 * 3600:
            break
    return math.inf


def glr_bound_delay(
    f_hz: float, zeta: float, window_s: float, shift: float, ramp_s: float, watched_s: float
) -> float:
    """Delay of an estimator at the physics bound through the GLR detector, s.

    Noise-free estimates every ``max(30 s, W / 10)`` (the mean shift over each window
    ``W``), after ``watched_s`` of stationary estimates; one estimate's sigma is the bound
    ``sqrt(zeta / (2 pi f W))`` (the detector's floor, :class:`FrequencyGlr`), the threshold
    the detector's own (:func:`observer.changepoint.glr_table_threshold`); the alarm fires one
    estimate after the statistic passes it.
    """
    if not (math.isfinite(window_s) and window_s > 0 and zeta > 0):
        return math.inf
    step = pipeline_step(window_s)
    r = window_s / step
    k = glr_buffer_length(r)
    sig = max(math.sqrt(zeta / (2 * math.pi * f_hz * window_s)), Thresholds().min_unit)
    h = glr_table_threshold(1.0 / 30.0, window_s, step)
    t_est = np.arange(-watched_s + window_s, 24 * 3600.0, step)
    level = np.empty(t_est.size)
    for j, t in enumerate(t_est):
        tau = np.linspace(t - window_s, t, 64)
        lv = np.clip(tau / ramp_s, 0.0, 1.0) if ramp_s > 0 else (tau >= 0).astype(float)
        level[j] = shift * float(np.mean(lv))
    for j in range(t_est.size):
        if t_est[j] <= 0:
            continue
        buf = level[max(0, j + 1 - k) : j + 1]
        if glr_scan(buf, r, floor=sig)[0] >= h:
            return float(t_est[j] + step)
    return math.inf
