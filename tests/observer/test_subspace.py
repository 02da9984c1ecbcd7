"""n4sid: known systems, invariants of the returned model, and every bad-input error."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la
import scipy.signal as sig
from plants import match, modal_plant, poles_hz, simulate

from observer import DimensionError, IdentificationError, IdentificationResult, n4sid
from observer.types import StateSpaceModel

# --------------------------------------------------------------------------- helpers


def markov(model: StateSpaceModel, k: int) -> np.ndarray:
    """D, CB, CAB, ... (k terms), stacked (k, p, m)."""
    out = [model.D]
    x = model.B
    for _ in range(k - 1):
        out.append(model.C @ x)
        x = model.A @ x
    return np.array(out)


F3, Z3 = [0.4, 1.1, 2.3], [0.02, 0.01, 0.015]


@pytest.fixture(scope="module")
def noisy_case() -> tuple[StateSpaceModel, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    plant = modal_plant(rng, F3, Z3, n_outputs=2)
    u = rng.standard_normal((1, 8000))
    y = simulate(plant, u, rng, process_std=0.1, noise_rel=0.01)
    return plant, u, y


# --------------------------------------------------------------------------- known systems


def test_noise_free_data_recovers_the_markov_parameters() -> None:
    rng = np.random.default_rng(1)
    plant = modal_plant(rng, F3, Z3, n_outputs=2)
    u = rng.standard_normal((1, 3000))
    y = simulate(plant, u, rng)
    res = n4sid(u, y, dt_s=plant.dt_s, order=6)
    h_true = markov(plant, 60)
    h_id = markov(res.model, 60)
    assert np.max(np.abs(h_id - h_true)) < 1e-7 * np.max(np.abs(h_true))


@pytest.mark.parametrize("weighting", ["N4SID", "MOESP", "CVA"])
def test_every_weighting_finds_the_modes_of_a_noisy_system(
    noisy_case: tuple[StateSpaceModel, np.ndarray, np.ndarray], weighting: str
) -> None:
    plant, u, y = noisy_case
    res = n4sid(u, y, dt_s=plant.dt_s, order=6, weighting=weighting)  # type: ignore[arg-type]
    assert isinstance(res, IdentificationResult)
    assert res.weighting == weighting
    fe, ze = match(F3, Z3, res.model)
    # 1 % output noise, 8000 samples: frequencies to 0.3 %, damping to 15 %
    assert np.all(fe < 3e-3), fe
    assert np.all(ze < 0.15), ze


def test_the_subspace_step_alone_is_already_close(
    noisy_case: tuple[StateSpaceModel, np.ndarray, np.ndarray],
) -> None:
    plant, u, y = noisy_case
    res = n4sid(u, y, dt_s=plant.dt_s, order=6, refine=False)
    assert res.refinement_iterations == 0
    fe, ze = match(F3, Z3, res.model)
    assert np.all(fe < 1e-2), fe
    assert np.all(ze < 0.5), ze


def test_returned_model_is_stable_and_carries_a_stable_predictor(
    noisy_case: tuple[StateSpaceModel, np.ndarray, np.ndarray],
) -> None:
    plant, u, y = noisy_case
    m = n4sid(u, y, dt_s=plant.dt_s, order=6).model
    assert m.K is not None
    assert m.noise_covariance is not None
    assert np.max(np.abs(la.eigvals(m.A))) < 1.0
    assert np.max(np.abs(la.eigvals(m.A - m.K @ m.C))) < 1.0
    assert np.all(la.eigvalsh(m.noise_covariance) > 0)
    assert m.dt_s == plant.dt_s


@pytest.mark.parametrize("order", [8, 10])
def test_a_mode_the_input_does_not_drive_is_never_damped_below_the_record_resolution(
    order: int,
) -> None:
    """The 1.7 Hz mode sees only the disturbance: without a floor it fit a noise line."""
    rng = np.random.default_rng(0)
    f, z = [0.4, 1.1, 1.7, 2.3], [0.02, 0.01, 0.01, 0.015]
    plant = modal_plant(rng, f, z, n_inputs=2, n_outputs=2)
    B = plant.B.copy()
    B[4:6, 0] = 0.0  # the excitation does not reach the 1.7 Hz mode
    B[:, 1] *= 0.3  # the disturbance input
    plant = StateSpaceModel(A=plant.A, B=B, C=plant.C, D=plant.D, dt_s=plant.dt_s)
    n = 8000
    u = rng.standard_normal((1, n))
    y = simulate(plant, np.vstack([u, rng.standard_normal((1, n))]), rng, noise_rel=0.01)
    m = n4sid(u, y, dt_s=plant.dt_s, order=order).model
    f_id, z_id = poles_hz(m)
    T = n * plant.dt_s
    # half-power bandwidth 2 zeta f at least the record's resolution 1 / T
    assert np.all(2.0 * z_id * f_id * T >= 1.0 - 1e-6), (f_id, z_id)
    fe, ze = match([0.4, 1.1, 2.3], [0.02, 0.01, 0.015], m)
    assert np.all(fe < 0.01)
    assert np.all(ze < 0.3)


def test_innovation_covariance_matches_a_kalman_predictor_on_validation_data() -> None:
    rng = np.random.default_rng(3)
    plant = modal_plant(rng, F3, Z3, n_outputs=2)
    u = rng.standard_normal((1, 8000))
    y = simulate(plant, u, rng, process_std=0.3, noise_rel=0.02)
    m = n4sid(u, y, dt_s=plant.dt_s, order=6).model
    assert m.K is not None
    assert m.noise_covariance is not None
    uv = rng.standard_normal((1, 6000))
    yv = simulate(plant, uv, rng, process_std=0.3, noise_rel=0.02)
    x = np.zeros(m.n_states)
    e = np.empty_like(yv)
    for k in range(yv.shape[1]):
        e[:, k] = yv[:, k] - m.C @ x - m.D @ uv[:, k]
        x = m.A @ x + m.B @ uv[:, k] + m.K @ e[:, k]
    E = e[:, 1000:]  # past the initial transient
    S = E @ E.T / E.shape[1]
    ratio = np.diag(S) / np.diag(m.noise_covariance)
    assert np.all((ratio > 0.7) & (ratio < 1.4)), ratio
    # and the predictor does better than the deterministic simulation alone
    _, ysim, _ = sig.dlsim((m.A, m.B, m.C, m.D, m.dt_s), uv.T)
    sim_err = (yv - np.asarray(ysim).T)[:, 1000:]
    assert np.all(np.diag(S) < np.mean(sim_err**2, axis=1))


def test_segments_give_the_model_of_the_concatenated_record_for_a_system_at_rest() -> None:
    rng = np.random.default_rng(11)
    plant = modal_plant(rng, F3, Z3, n_outputs=2)
    segs_u = [rng.standard_normal((1, 4000)) for _ in range(2)]
    segs_y = [simulate(plant, s, rng, noise_rel=0.005) for s in segs_u]
    a = n4sid(segs_u, segs_y, dt_s=plant.dt_s, order=6).model
    b = n4sid(np.hstack(segs_u), np.hstack(segs_y), dt_s=plant.dt_s, order=6).model
    fa, za = poles_hz(a)
    fb, zb = poles_hz(b)
    fe_a, ze_a = match(F3, Z3, a)
    fe_b, ze_b = match(F3, Z3, b)
    assert np.all(fe_a < 2e-3)
    assert np.all(fe_b < 2e-3)
    # the concatenation pretends the second record continues the first: a jump
    assert np.all(ze_a < 0.1)
    assert np.all(ze_b < 0.25)
    assert np.allclose(np.sort(fa), np.sort(fb), rtol=2e-3)
    assert np.allclose(np.sort(za), np.sort(zb), rtol=0.25)


def test_merged_one_input_experiments_give_one_multi_input_model() -> None:
    rng = np.random.default_rng(5)
    plant = modal_plant(rng, F3, Z3, n_inputs=2, n_outputs=3)
    us, ys = [], []
    for j in range(2):
        u = np.zeros((2, 5000))
        u[j] = rng.standard_normal(5000)
        us.append(u)
        ys.append(simulate(plant, u, rng, process_std=0.05, noise_rel=0.01))
    res = n4sid(us, ys, dt_s=plant.dt_s, order=6, input_names=["a", "b"])
    assert res.model.n_inputs == 2
    assert res.model.input_names == ("a", "b")
    fe, ze = match(F3, Z3, res.model)
    assert np.all(fe < 3e-3), fe
    assert np.all(ze < 0.15), ze
    # each input's frequency response is the plant's, in the band
    w = np.exp(2j * np.pi * np.array([0.2, 0.8, 1.6]) * plant.dt_s)

    def frf(m: StateSpaceModel) -> np.ndarray:
        return np.array([m.C @ la.solve(z * np.eye(m.n_states) - m.A, m.B) + m.D for z in w])

    assert np.allclose(frf(res.model), frf(plant), rtol=0.05, atol=0.05 * np.abs(frf(plant)).max())


def test_order_none_picks_the_true_order_and_says_why() -> None:
    rng = np.random.default_rng(2)
    plant = modal_plant(rng, [0.7, 1.9], [0.02, 0.01], n_outputs=2)
    u = rng.standard_normal((1, 4000))
    # 1 % sensor noise: the canonical correlations are scale-free, so on nearly
    # noise-free data (1e-4) a drift component 2e-4 below the modes counts as a state
    y = simulate(plant, u, rng, noise_rel=1e-2)
    res = n4sid(u, y, dt_s=plant.dt_s)
    assert res.order == 4
    assert res.model.n_states == 4
    assert "Bauer" in res.order_reason
    assert "minimum at order 4" in res.order_reason
    crit, cc = res.order_criterion, res.canonical_correlations
    assert crit is not None
    assert cc is not None
    assert int(np.argmin(crit)) == 4
    assert np.all(np.diff(cc) <= 1e-12)  # canonical correlations, largest first
    assert 0.0 <= cc.min() <= cc.max() <= 1.0 + 1e-12
    fe, _ = match([0.7, 1.9], [0.02, 0.01], res.model)
    assert np.all(fe < 0.01)
    given = n4sid(u, y, dt_s=plant.dt_s, order=4)
    assert given.order_criterion is None
    assert given.order_reason == "given by the caller"


@pytest.mark.parametrize("f_hz", [[0.6], [0.4, 1.1, 2.3]])
def test_order_none_follows_the_number_of_modes_under_process_noise(f_hz: list[float]) -> None:
    """Two states per lightly damped mode, with process noise and 1 % sensor noise."""
    rng = np.random.default_rng(11)
    plant = modal_plant(rng, f_hz, [0.01] * len(f_hz), n_outputs=2)
    u = rng.standard_normal((1, 8000))
    y = simulate(plant, u, rng, process_std=0.1, noise_rel=0.01)
    res = n4sid(u, y, dt_s=plant.dt_s)
    assert res.order == 2 * len(f_hz), res.order_reason
    fe, ze = match(f_hz, [0.01] * len(f_hz), res.model)
    assert np.all(fe < 0.01)
    assert np.all(ze < 0.3)


def test_decimation_follows_the_resonances_not_a_coherent_mass_line() -> None:
    """Low noise keeps the coherence high up to Nyquist; the modes end at 0.5 Hz."""
    rng = np.random.default_rng(8)
    f, z = [0.05, 0.2, 0.5], [0.03, 0.01, 0.005]
    plant = modal_plant(rng, f, z, n_outputs=2, dt_s=0.02)
    # a direct term: the response above the modes stays coherent (the mass line)
    plant = StateSpaceModel(
        A=plant.A, B=plant.B, C=plant.C, D=np.array([[0.02], [-0.01]]), dt_s=0.02
    )
    u = rng.standard_normal((1, 30000))
    y = simulate(plant, u, rng, noise_rel=1e-3)
    res = n4sid(u, y, dt_s=0.02, order=6)
    assert res.band_hz > 10.0  # coherent far above the last mode ...
    assert res.decimation >= 8  # ... but decimated for the resonances, below 1 Hz
    assert res.model.dt_s == 0.02
    fe, ze = match(f, z, res.model)
    assert np.all(fe < 0.01), fe
    assert np.all(ze < 0.3), ze


def test_oversampled_slow_modes_are_identified_decimated_and_returned_at_the_data_rate() -> None:
    rng = np.random.default_rng(4)
    f, z = [0.05, 0.3, 0.9], [0.04, 0.01, 0.005]
    plant = modal_plant(rng, f, z, n_outputs=2, dt_s=0.02)
    b, a = sig.butter(4, 2.0, fs=50.0)
    u = sig.lfilter(b, a, rng.standard_normal(30000))[None, :]
    y = simulate(plant, u, rng, process_std=0.02, noise_rel=0.01)
    res = n4sid(u, y, dt_s=0.02, order=6)
    assert res.decimation > 1
    assert res.model.dt_s == 0.02
    fe, ze = match(f, z, res.model)
    assert np.all(fe < 5e-3), fe
    assert np.all(ze < 0.2), ze


def test_closely_spaced_very_lightly_damped_modes_and_a_real_pole() -> None:
    rng = np.random.default_rng(8)
    f, z = [1.0, 1.06, 2.0], [0.002, 0.003, 0.01]
    plant = modal_plant(rng, f, z, n_outputs=3, real_poles_per_s=(1.5,))
    u = rng.standard_normal((1, 12000))
    y = simulate(plant, u, rng, noise_rel=0.01)
    res = n4sid(u, y, dt_s=plant.dt_s, order=7)
    fe, ze = match(f, z, res.model)
    assert np.all(fe < 1e-3), fe
    assert np.all(ze < 0.2), ze
    lam = la.eigvals(res.model.A)
    real = lam[np.abs(lam.imag) < 1e-12].real
    assert real.size == 1
    assert abs(np.log(real[0]) / plant.dt_s + 1.5) < 0.15


def test_more_outputs_than_excited_modes() -> None:
    rng = np.random.default_rng(9)
    plant = modal_plant(rng, [0.8], [0.02], n_outputs=4)
    u = rng.standard_normal((1, 4000))
    y = simulate(plant, u, rng, noise_rel=0.01)
    res = n4sid(u, y, dt_s=plant.dt_s, order=2)
    fe, ze = match([0.8], [0.02], res.model)
    assert fe[0] < 2e-3
    assert ze[0] < 0.1
    assert res.model.C.shape == (4, 2)


def test_progress_is_reported_up_to_one(
    noisy_case: tuple[StateSpaceModel, np.ndarray, np.ndarray],
) -> None:
    plant, u, y = noisy_case
    seen: list[float] = []
    n4sid(u[:, :3000], y[:, :3000], dt_s=plant.dt_s, order=6, progress=seen.append)
    assert seen == sorted(seen)
    assert seen[-1] == 1.0
    assert len(seen) >= 3


def test_blas_runs_one_thread_inside_and_is_restored_after(
    noisy_case: tuple[StateSpaceModel, np.ndarray, np.ndarray],
) -> None:
    """Small narrow matrices: n4sid scopes BLAS to one thread and gives it back."""
    from threadpoolctl import threadpool_info, threadpool_limits

    def blas_threads() -> list[int]:
        return [int(d["num_threads"]) for d in threadpool_info() if d["user_api"] == "blas"]

    plant, u, y = noisy_case
    inside: list[list[int]] = []
    with threadpool_limits(limits=2, user_api="blas"):
        before = blas_threads()
        n4sid(
            u[:, :3000],
            y[:, :3000],
            dt_s=plant.dt_s,
            order=6,
            progress=lambda _f: inside.append(blas_threads()),
        )
        after = blas_threads()
    assert before, "numpy links no BLAS that threadpoolctl can see"
    assert inside
    assert all(t == [1] * len(before) for t in inside)
    assert after == before


# --------------------------------------------------------------------------- bad input


@pytest.fixture(scope="module")
def small() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(0)
    return rng.standard_normal((1, 600)), rng.standard_normal((2, 600))


def test_nan_sample_is_named_by_channel_and_sample(small: tuple[np.ndarray, np.ndarray]) -> None:
    u, y = small
    y = y.copy()
    y[1, 123] = np.nan
    with pytest.raises(IdentificationError, match=r"y segment 0 .* channel 1 at sample 123"):
        n4sid(u, y, dt_s=0.05, order=2)


def test_infinite_input_is_refused(small: tuple[np.ndarray, np.ndarray]) -> None:
    u, y = small
    u = u.copy()
    u[0, 7] = np.inf
    with pytest.raises(IdentificationError, match=r"u segment 0 .* channel 0 at sample 7"):
        n4sid(u, y, dt_s=0.05, order=2)


def test_mismatched_lengths(small: tuple[np.ndarray, np.ndarray]) -> None:
    u, y = small
    with pytest.raises(IdentificationError, match=r"u has 600 samples but y has 599"):
        n4sid(u, y[:, :599], dt_s=0.05, order=2)


def test_segment_counts_must_agree(small: tuple[np.ndarray, np.ndarray]) -> None:
    u, y = small
    with pytest.raises(IdentificationError, match=r"u has 2 segments but y has 1"):
        n4sid([u, u], [y], dt_s=0.05, order=2)


def test_segments_must_share_channel_counts(small: tuple[np.ndarray, np.ndarray]) -> None:
    u, y = small
    with pytest.raises(DimensionError, match=r"y segment 1 has 1 channels, expected 2"):
        n4sid([u, u], [y, y[:1]], dt_s=0.05, order=2)


def test_too_few_samples_for_the_horizon(small: tuple[np.ndarray, np.ndarray]) -> None:
    u, y = small
    with pytest.raises(IdentificationError, match=r"too few samples for horizon 100"):
        n4sid(u[:, :300], y[:, :300], dt_s=0.05, order=2, horizon=100)


def test_order_above_what_the_data_support(small: tuple[np.ndarray, np.ndarray]) -> None:
    u, y = small
    with pytest.raises(IdentificationError, match=r"order 50 is above what the data support"):
        n4sid(u, y, dt_s=0.05, order=50, horizon=10)


def test_unknown_weighting_and_bad_arguments(small: tuple[np.ndarray, np.ndarray]) -> None:
    u, y = small
    with pytest.raises(IdentificationError, match=r"weighting is 'PCA'"):
        n4sid(u, y, dt_s=0.05, order=2, weighting="PCA")  # type: ignore[arg-type]
    with pytest.raises(DimensionError, match=r"dt_s must be a positive"):
        n4sid(u, y, dt_s=0.0, order=2)
    with pytest.raises(IdentificationError, match=r"order must be a positive integer"):
        n4sid(u, y, dt_s=0.05, order=0)
    with pytest.raises(DimensionError, match=r"u segment 0 has shape \(1, 2, 300\)"):
        n4sid(u.reshape(1, 2, 300), y, dt_s=0.05, order=2)


# --------------------------------------------------------------------------- bench scale


@pytest.mark.slow
def test_bench_scale_ip_like_plant_at_the_native_rate() -> None:
    """Ten modes 0.05-2.4 Hz (Q 12-200), 900 s at 50 Hz, 3 outputs, coloured disturbance."""
    rng = np.random.default_rng(21)
    f = [0.05, 0.14, 0.33, 0.48, 0.62, 0.95, 1.25, 1.6, 2.2, 2.4]
    q = [12, 20, 50, 60, 80, 120, 120, 160, 200, 180]
    z = [1 / (2 * qi) for qi in q]
    plant = modal_plant(rng, f, z, n_outputs=3, dt_s=0.02)
    sos = sig.butter(4, [0.01, 5.0], btype="bandpass", fs=50.0, output="sos")
    n = 45000
    u = sig.sosfilt(sos, rng.standard_normal(n + 5000))[None, 5000:]
    u /= u.std()
    d_sos = sig.butter(2, 0.3, fs=50.0, output="sos")
    w = sig.sosfilt(d_sos, rng.standard_normal(n)) * 0.3
    y = simulate(plant, u + w[None, :], rng, noise_rel=0.01)
    res = n4sid(u, y, dt_s=0.02, order=20)
    fe, ze = match(f, z, res.model)
    found = (fe < 0.01) & (ze < 0.3)
    assert found.sum() >= 8, (fe, ze)
    assert np.median(ze[found]) < 0.1
    m = res.model
    assert m.K is not None
    assert np.max(np.abs(la.eigvals(m.A))) < 1.0
    assert np.max(np.abs(la.eigvals(m.A - m.K @ m.C))) < 1.0
