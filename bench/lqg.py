"""LQG from the observer against the simulator's SISO velocity loops (issue 14, point 3).

Run by hand (not a test): ``OPENBLAS_NUM_THREADS=1 .venv/bin/python bench/lqg.py``.
On the nominal plant and family members (``superattenuator_plant(seed, variation=1)``)
it designs, from two models of each plant,

- ``exact``: the plant's own discrete model with the steady-state Kalman gain of its
  ground motion and LVDT noise (a baseline: what an ideal identification would give);
- ``n4sid``: ``observer.n4sid`` (order 30) on the three simulated open-loop experiments
  that bench/detection.py identifies from (1800 s each, seeds 1-3),

an LQG regulator with :func:`observer.tune_lqg` (target damping on the three IP modes)
and prints per IP mode the target, the damping the LQG reaches on its model and the
damping the SISO loops (``damping_loops(plant)``) reach as the simulator operates them,
the disk margins (on the model, and on the true plant), and the RMS displacement of the
top ring (inertial, ``C_y x``) per degree of freedom in the 0.05-0.5 Hz microseism band
from one closed-loop simulation with ground motion and LVDT noise (the same draw for open
loop, SISO and LQG). Then the floor: every IP mode within 10 % of its target, disk margin
>= 0.5, and each IP degree of freedom's band RMS below the SISO loops'. Seeds 0-3 are the
plants the targets were tuned on; ``--holdout`` (default 301-305) are reported apart.

Why yaw misses (measured with a frequency-domain twin of ``band_rms`` on the exact models,
which agrees with the time-domain figures to a few %): the excess ring yaw sits at
0.15-0.26 Hz, on the microseismic peak, and it is the *observer's* error, not the
regulator's: the yaw RMS is driven by ground yaw through ``A - K C`` (an estimator pole near
chain-ty1, 0.228 Hz, damping 0.14 on the nominal plant), which no state feedback sees.
Regulator-side levers saturate: twice the SISO damping on the in-band chain modes takes
LQG/SISO from 1.28 to 1.15 (nominal) and 1.18 to 1.04 (seed 1); adding an output weight on
the ring's yaw up to 1e6 times the modal weights reaches 1.01, never below 1. Observer-side
levers (a K that trusts the LVDTs more: 10x the ground variance in the Kalman design, or the
ground's colour as states) would remove the error but take the disk margin to 0.38 and 0.09,
below the floor's 0.5, where the collocated SISO damper has 1.3-1.5. So within "the
identified K" and "disk margin >= 0.5" the yaw floor is not reachable on these plants.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import scipy.linalg as la
import scipy.signal as sig
from scipy.optimize import linear_sum_assignment

from observer import (
    ControllerDesignError,
    LqgController,
    ObserverError,
    StateSpaceModel,
    modal_form,
    n4sid,
    steady_state_kalman,
    tune_lqg,
)
from observer._lqg_loop import disk_margin, robustness_grid, sensitivities
from recordings.sim import (
    INPUT_NAMES,
    Plant,
    closed_loop_modes,
    damping_loops,
    simulate_experiment,
    superattenuator_plant,
)
from recordings.sim.loops import closed_loop_system
from recordings.sim.timedomain import ground_motion, run_modal

DOFS = ("x", "z", "ty")
BAND_HZ = (0.05, 0.5)
EFFORT = (1.0, 1.0, 1.0)  # N, N, N m: the coils' drive budget (Bryson's rule)


def exact_model(plant: Plant) -> StateSpaceModel:
    """The plant's model with the Kalman gain of white ground motion and LVDT noise."""
    ss = plant.state_space()
    pr = plant.params
    Sg = np.diag(np.array([pr.ground_microseism_m, pr.ground_microseism_m, pr.ground_yaw_rad]) ** 2)
    Q = plant.G_d @ Sg @ plant.G_d.T
    R = plant.S_g @ Sg @ plant.S_g.T + np.diag(plant.lvdt_noise**2)
    S = -plant.G_d @ Sg @ plant.S_g.T  # y = C x - S_g g + n: the ground is in both
    c = 1.0 / float(np.max(np.diag(R)))  # K does not change with a common scale
    Q, R, S = Q * c, R * c, S * c
    Q = Q + 1e-10 * float(np.abs(Q).max()) * np.eye(Q.shape[0])
    g = steady_state_kalman(ss, process_noise=Q, measurement_noise=R, cross_covariance=S)
    return StateSpaceModel(
        ss.A, ss.B, ss.C, ss.D, ss.dt_s, K=g.predictor_gain,
        noise_covariance=g.innovation_covariance / c,
        input_names=ss.input_names, output_names=ss.output_names, name="exact",
    )  # fmt: skip


def identified_model(plant: Plant, experiment_s: float) -> StateSpaceModel:
    us, ys = [], []
    for j, drive in enumerate(INPUT_NAMES):
        sim = simulate_experiment(plant, drive, experiment_s, seed=1 + j)
        us.append(sim.u)
        ys.append(sim.y)
    return n4sid(us, ys, dt_s=plant.dt_s, order=30).model


def targeted(
    plant: Plant, args: argparse.Namespace, siso: list[tuple[float, float]]
) -> dict[str, float]:
    """Target damping by plant mode: the IP modes, and the chain's modes in the band.

    A chain mode in the band gets ``--chain-target`` or ``--siso-factor`` times the
    damping the SISO loops give it, whichever is larger (the yaw loop damps the chain's
    first torsion modes, which sit on the microseismic peak).
    """
    out = {m.name: args.target for m in plant.modes if m.name.startswith("IP-")}
    out.update(
        (m.name, max(args.chain_target, args.siso_factor * siso[m.index][1]))
        for m in plant.modes
        if not m.name.startswith("IP-") and BAND_HZ[0] <= m.frequency_hz <= BAND_HZ[1]
    )
    return out


def model_modes(plant: Plant, model: StateSpaceModel, names: list[str]) -> dict[str, int]:
    """The model's mode index of each named plant mode (frequency match, resonances only)."""
    modes = [m for m in modal_form(model).modes if m.damping_ratio < 0.3 and not m.is_real]
    pm = [m for m in plant.modes if m.name in names]
    cost = np.array([[abs(np.log(md.frequency_hz / m.frequency_hz)) for md in modes] for m in pm])
    r, c = linear_sum_assignment(cost)
    return {pm[i].name: modes[j].index for i, j in zip(r, c, strict=True)}


def closed_loop(plant: Plant, ctrl: StateSpaceModel) -> tuple[np.ndarray, np.ndarray]:
    """The true plant under ``u = ctrl(y_m)``, ``y_m = C_y x - S_g g + n``; inputs [g, n]."""
    A, B, G, C, S = plant.A_d, plant.B_d, plant.G_d, plant.C_y, plant.S_g
    Ak, Bk, Ck, Dk = ctrl.A, ctrl.B, ctrl.C, ctrl.D
    A_cl = np.block([[A + B @ Dk @ C, B @ Ck], [Bk @ C, Ak]])
    B_cl = np.block([[G - B @ Dk @ S, B @ Dk], [-Bk @ S, Bk]])
    return A_cl, B_cl


def band_rms(
    plant: Plant, ctrl: StateSpaceModel | None, g: np.ndarray, n: np.ndarray, warm: int
) -> np.ndarray:
    """Band RMS of the ring's inertial displacement per dof (m, m, rad)."""
    if ctrl is None:
        x, _ = run_modal(plant.A_d, plant.G_d @ g, np.zeros(plant.n_states))
    else:
        A_cl, B_cl = closed_loop(plant, ctrl)
        z, _ = run_modal(A_cl, B_cl @ np.vstack([g, n]), np.zeros(A_cl.shape[0]))
        x = z[: plant.n_states]
    ring = plant.C_y @ x
    sos = sig.butter(4, BAND_HZ, btype="bandpass", fs=plant.sample_rate_hz, output="sos")
    out = sig.sosfiltfilt(sos, ring, axis=1)[:, warm:]
    return np.sqrt(np.mean(out**2, axis=1))


def plant_margin(plant: Plant, ctrl: StateSpaceModel) -> float:
    """Disk margin of the loop on the true plant (coils and sensors, the smaller)."""
    ss = plant.state_space()
    z = la.eigvals(closed_loop(plant, ctrl)[0])
    if np.abs(z).max() >= 1:
        return float("nan")
    S_in, S_out = sensitivities(ss, ctrl, robustness_grid(ss.dt_s, z))
    return min(disk_margin(S_in)[0], disk_margin(S_out)[0])


def plant_damping(plant: Plant, res: LqgController, modes: list[int]) -> list[float]:
    """Damping on the true plant of each targeted mode: the true loop's pole nearest the
    pole the design predicts for it (Hungarian on ``|ln(s / s_predicted)|``), so a mode
    damped on the model but not on the plant shows as such."""
    z = la.eigvals(closed_loop(plant, res.controller)[0])
    s = np.log(z[z.imag >= 0].astype(complex)) * plant.sample_rate_hz
    pred = []
    for i in modes:
        md = res.modes[i]
        w = 2 * np.pi * md.closed_frequency_hz
        zeta = md.closed_damping_ratio
        pred.append(complex(-zeta * w, w * np.sqrt(max(1 - zeta * zeta, 0.0))))
    cost = np.abs(np.log(s[None, :] / np.array(pred)[:, None]))
    r, c = linear_sum_assignment(cost)
    out = [float("nan")] * len(modes)
    for a, b in zip(r, c, strict=True):
        out[a] = float(-s[b].real / abs(s[b]))
    return out


def siso_controller(plant: Plant) -> tuple[StateSpaceModel, list[tuple[float, float]]]:
    loops = damping_loops(plant)
    Ak, Bk, Ck, Dk = loops.state_space()
    ctrl = StateSpaceModel(Ak, Bk, Ck, Dk, plant.dt_s, name="SISO velocity loops")
    # the same loop as the simulator's own (recordings.sim.loops.closed_loop_system)
    A_sim, _ = closed_loop_system(plant, loops)
    A_ours, _ = closed_loop(plant, ctrl)
    assert np.allclose(A_sim, A_ours), "bench and simulator disagree on the SISO loop"
    return ctrl, closed_loop_modes(plant, loops)


def run_plant(label: str, plant: Plant, args: argparse.Namespace) -> list[bool]:
    print(f"\n=== {label}: " + ", ".join(
        f"{m.name} {m.frequency_hz:.4f} Hz zeta {m.damping_ratio:.3f}"
        for m in plant.modes if m.name.startswith("IP-")))  # fmt: skip
    fs = plant.sample_rate_hz
    rng = np.random.default_rng(args.sim_seed)
    warm = round(300 * fs)
    N = round(args.duration_s * fs) + warm
    g = ground_motion(rng, N, plant)
    noise = plant.lvdt_noise[:, None] * rng.standard_normal((3, N))
    siso, siso_modes = siso_controller(plant)
    rms_open = band_rms(plant, None, g, noise, warm)
    rms_siso = band_rms(plant, siso, g, noise, warm)
    by_name = {m.name: m for m in plant.modes}
    ip = {k for k in by_name if k.startswith("IP-")}
    ok: list[bool] = []
    models: dict[str, StateSpaceModel] = {}
    try:
        models["exact"] = exact_model(plant)
    except ObserverError as exc:  # the DARE of a member can be too ill-conditioned
        print(f"-- exact model: NOT BUILT: {exc}")
        ok.append(False)
    if not args.exact_only:
        t = time.perf_counter()
        models["n4sid"] = identified_model(plant, args.experiment_s)
        print(f"n4sid: 3 x {args.experiment_s:.0f} s identified in {time.perf_counter() - t:.1f} s")
    for kind, model in models.items():
        tg = targeted(plant, args, siso_modes)
        idx = model_modes(plant, model, list(tg))
        t = time.perf_counter()
        try:
            res: LqgController = tune_lqg(model, {idx[k]: z for k, z in tg.items()}, EFFORT)
        except ControllerDesignError as exc:
            print(f"-- {kind} model: REFUSED: {exc}")
            ok.append(False)
            continue
        dt = time.perf_counter() - t
        rms_lqg = band_rms(plant, res.controller, g, noise, warm)
        pm = plant_margin(plant, res.controller)
        print(f"-- {kind} model: tuned in {res.iterations} iterations ({dt:.2f} s); disk margin "
              f"{res.disk_margin:.3f} on the model, {pm:.3f} on the true plant; "
              f"peak sigma(S_in) {res.sensitivity_peak:.2f}")  # fmt: skip
        print(f"   {'mode':9} {'f Hz':>7} {'open':>6} {'SISO':>6} {'target':>6} {'LQG':>6}  "
              "within 10 %  on the plant")  # fmt: skip
        order = sorted(idx.items(), key=lambda kv: kv[1])
        on_plant = dict(
            zip(
                [k for k, _ in order], plant_damping(plant, res, [i for _, i in order]), strict=True
            )
        )
        for name, i in order:
            md = res.modes[i]
            hit = abs(md.closed_damping_ratio / tg[name] - 1) <= 0.1
            if name in ip:
                ok.append(hit)
            print(f"   {name:9} {md.frequency_hz:7.4f} {md.damping_ratio:6.3f} "
                  f"{siso_modes[by_name[name].index][1]:6.3f} {tg[name]:6.3f} "
                  f"{md.closed_damping_ratio:6.3f}  {'yes' if hit else 'NO ':11}  {on_plant[name]:.3f}")  # fmt: skip
        ok.append(res.disk_margin >= 0.5)
        print(
            f"   band RMS {BAND_HZ[0]}-{BAND_HZ[1]} Hz   {'open':>9} {'SISO':>9} {'LQG':>9}  LQG/SISO"
        )
        for d, dof in enumerate(DOFS):
            unit = "nrad" if dof == "ty" else "nm"
            better = rms_lqg[d] < rms_siso[d]
            ok.append(bool(better))
            print(f"   {dof:3} ({unit:4})              {1e9 * rms_open[d]:9.2f} {1e9 * rms_siso[d]:9.2f} "
                  f"{1e9 * rms_lqg[d]:9.2f}  {rms_lqg[d] / rms_siso[d]:.3f}")  # fmt: skip
    return ok


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="*", default=[1, 2, 3], help="tuning members")
    ap.add_argument(
        "--holdout", type=int, nargs="*", default=[301, 302, 303, 304, 305],
        help="hold-out members (not tuned on; reported apart)",
    )  # fmt: skip
    ap.add_argument("--target", type=float, default=0.15, help="IP modes' target damping")
    ap.add_argument("--chain-target", type=float, default=0.0, help="in-band chain modes' floor")
    ap.add_argument("--siso-factor", type=float, default=1.2, help="chain modes vs SISO")
    ap.add_argument("--experiment-s", type=float, default=1800.0)
    ap.add_argument("--duration-s", type=float, default=3600.0, help="closed-loop simulation")
    ap.add_argument("--sim-seed", type=int, default=11)
    ap.add_argument("--exact-only", action="store_true", help="skip the n4sid models")
    args = ap.parse_args()
    t0 = time.perf_counter()
    ok = run_plant("tuning: nominal plant (seed 0)", superattenuator_plant(0), args)
    for s in args.seeds:
        ok += run_plant(f"tuning: member seed {s}", superattenuator_plant(s, variation=1.0), args)
    held: list[bool] = []
    for s in args.holdout:
        held += run_plant(
            f"hold-out: member seed {s}", superattenuator_plant(s, variation=1.0), args
        )
    for label, checks in (("tuning plants", ok), ("hold-out plants", held)):
        if not checks:
            continue
        verdict = "PASS" if all(checks) else "FAIL"
        print(f"\nfloor on the {label} (every IP mode within 10 % of its target, disk margin "
              f">= 0.5, band RMS of each IP dof below the SISO loops'): {verdict} "
              f"({sum(checks)}/{len(checks)} checks)")  # fmt: skip
    print(f"in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
