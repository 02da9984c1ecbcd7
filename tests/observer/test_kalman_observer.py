"""Steady-state Kalman gains and the batch / streaming observer."""

from __future__ import annotations

import itertools

import control as ct
import numpy as np
import pytest
import scipy.linalg as la
from hypothesis import given
from hypothesis import settings as hsettings
from hypothesis import strategies as st
from observer_hypothesis import HYPOTHESIS

import observer._lifting as lifting
import observer._lifting_modal as lifting_modal
import observer._threads as threads
from observer import (
    DimensionError,
    KalmanObserver,
    NotObservableError,
    NumericalError,
    StateSpaceModel,
    bode_matrix,
    observer_system,
    steady_state_kalman,
    to_control,
)


def _plain_recursion(m, K, u, y, x0):
    """The defining recursion, one sample at a time (the oracle)."""
    F = m.A - K @ m.C
    Bo = m.B - K @ m.D
    n, N = m.n_states, y.shape[1]
    X = np.empty((n, N))
    x = x0.copy()
    for k in range(N):
        X[:, k] = x
        x = F @ x + Bo @ u[:, k] + K @ y[:, k]
    return X, m.C @ X + m.D @ u, x


def _simulate_innovation_model(m, rng, N):
    """x+ = A x + B u + K e, y = C x + D u + e with e ~ N(0, noise_covariance)."""
    u = rng.standard_normal((m.n_inputs, N))
    e = la.cholesky(m.noise_covariance, lower=True) @ rng.standard_normal((m.n_outputs, N))
    X = np.empty((m.n_states, N))
    x = np.zeros(m.n_states)
    for k in range(N):
        X[:, k] = x
        x = m.A @ x + m.B @ u[:, k] + m.K @ e[:, k]
    return u, m.C @ X + m.D @ u + e, X, e


def test_dare_residual_and_control_oracle(plant_factory, rng):
    m = plant_factory(rng, n_modes=5, n_inputs=1, n_outputs=3)
    n, p = m.n_states, m.n_outputs
    Q = 1e-3 * m.B @ m.B.T + 1e-5 * np.eye(n)
    R = np.diag([1e-2, 2e-2, 5e-3])
    g = steady_state_kalman(m, process_noise=Q, measurement_noise=R)
    P = g.predicted_covariance
    S = m.C @ P @ m.C.T + R
    res = m.A @ P @ m.A.T + Q - m.A @ P @ m.C.T @ np.linalg.solve(S, m.C @ P @ m.A.T) - P
    assert np.abs(res).max() < 1e-10 * np.abs(P).max()
    assert g.dare_residual < 1e-10
    assert g.source == "dare"
    X, _, G = ct.dare(m.A.T, m.C.T, Q, R)
    assert np.allclose(P, X, rtol=1e-7, atol=1e-10 * np.abs(X).max())
    assert np.allclose(g.predictor_gain, np.asarray(G).T, rtol=1e-6, atol=1e-9)
    assert np.allclose(g.innovation_covariance, S)
    assert np.allclose(g.filter_gain, P @ m.C.T @ np.linalg.inv(S))
    Pf = g.filtered_covariance
    assert np.allclose(Pf, P - P @ m.C.T @ np.linalg.solve(S, m.C @ P), atol=1e-12)
    assert np.all(np.linalg.eigvalsh(P - Pf) > -1e-12)  # filtering never hurts
    assert g.observer_spectral_radius < 1.0
    assert g.innovation_covariance.shape == (p, p)


def test_cross_covariance_enters_the_gain(plant_factory, rng):
    m = plant_factory(rng, n_modes=3, n_outputs=2)
    n = m.n_states
    Q, R = 1e-3 * np.eye(n), 1e-2 * np.eye(2)
    S = 1e-4 * rng.standard_normal((n, 2))
    g = steady_state_kalman(m, process_noise=Q, measurement_noise=R, cross_covariance=S)
    P = g.predicted_covariance
    Sig = m.C @ P @ m.C.T + R
    assert np.allclose(g.predictor_gain, (m.A @ P @ m.C.T + S) @ np.linalg.inv(Sig))


def test_gains_from_identified_model(plant_factory, rng):
    m = plant_factory(rng, n_modes=3)
    g = steady_state_kalman(m)
    assert g.source == "model"
    assert np.array_equal(g.predictor_gain, m.K)
    assert np.array_equal(g.innovation_covariance, m.noise_covariance)
    assert not g.filter_gain.any()
    assert not g.predicted_covariance.any()


def test_missing_noise_information_is_named(plant_factory, rng):
    m = plant_factory(rng, n_modes=2, with_kalman=False)
    with pytest.raises(DimensionError, match="no K and no noise_covariance"):
        steady_state_kalman(m)
    with pytest.raises(DimensionError, match="measurement_noise is missing"):
        steady_state_kalman(m, process_noise=np.eye(m.n_states))
    with pytest.raises(
        DimensionError, match=r"process_noise has shape \(2, 2\), expected \(4, 4\)"
    ):
        steady_state_kalman(m, process_noise=np.eye(2), measurement_noise=np.eye(3))
    with pytest.raises(DimensionError, match="measurement_noise is not positive definite"):
        steady_state_kalman(m, process_noise=np.eye(4), measurement_noise=np.zeros((3, 3)))
    with pytest.raises(DimensionError, match="process_noise is not positive semi-definite"):
        steady_state_kalman(m, process_noise=-np.eye(4), measurement_noise=np.eye(3))


def test_undetectable_model_has_no_stabilising_gain():
    A = np.diag([1.2, 0.5])
    C = np.array([[0.0, 1.0]])  # the unstable pole is invisible
    m = StateSpaceModel(A, np.ones((2, 1)), C, np.zeros((1, 1)), 0.02)
    with pytest.raises((NotObservableError, NumericalError)):
        steady_state_kalman(m, process_noise=np.eye(2), measurement_noise=np.eye(1))


def test_divergent_identified_gain_is_refused():
    m = StateSpaceModel(
        [[0.9]], [[1.0]], [[1.0]], [[0.0]], 0.02, K=[[-0.5]], noise_covariance=[[1.0]]
    )
    with pytest.raises(NumericalError, match="diverge"):
        KalmanObserver(m)


_L1, _M = (
    lifting_modal.MODAL_L1,
    lifting_modal.MODAL_L1 * lifting_modal.MODAL_L2,
)  # block, super-block
_TILE = lifting_modal.TILE_SUPERBLOCKS * _M  # samples per GEMM tile of the modal engine
_SEGMENT = lifting_modal.SEGMENT_TILES * _TILE  # samples per unit of work of a thread
_PARALLEL = lifting.PARALLEL_MIN_SAMPLES
#: every kind of remainder of both engines (the dense one lifts 16 x 8 = 128 samples):
#: under one block, whole blocks, one and two super-blocks, whole and partial tiles and
#: segments
_LENGTHS = sorted(
    {1, _L1 - 1, _L1, _M - 1, _M, _M + 1, 2 * _M - 1, 2 * _M + _L1 + 1, 127, 128, 255, 256}
    | {_TILE - 1, _TILE, _TILE + _M, 2 * _TILE + 3 * _M + _L1 - 1, 9000}
    | {_SEGMENT, _SEGMENT + _TILE + _M + 1}
)


@pytest.mark.parametrize("engine", ["dense", "modal"])
@pytest.mark.parametrize("N", _LENGTHS)
def test_batch_equals_plain_recursion(plant_factory, rng, N, engine):
    m = plant_factory(rng, n_modes=6, n_inputs=2, n_outputs=3, n_real=1)
    u, y = rng.standard_normal((2, N)), rng.standard_normal((3, N))
    x0 = rng.standard_normal(m.n_states)
    out = KalmanObserver(m, engine=engine).run(u, y, x0=x0)
    X, Yh, xN = _plain_recursion(m, m.K, u, y, x0)
    scale = np.abs(X).max()
    assert np.abs(out.states - X).max() < 1e-12 * scale
    assert np.abs(out.outputs - Yh).max() < 1e-12 * np.abs(Yh).max()
    assert np.abs(out.final_state - xN).max() < 1e-12 * scale
    assert np.allclose(out.innovations, y - Yh, atol=1e-12 * np.abs(y).max())


@pytest.mark.parametrize(
    ("engine", "workers", "N"),
    [
        ("dense", 1, 3001),
        ("modal", 1, _M + 5),
        ("modal", 1, 3001),
        ("modal", 2, _PARALLEL + _M + 3),
    ],
)
def test_caller_buffer_holds_the_results_and_is_reused(plant_factory, rng, engine, workers, N):
    m = plant_factory(rng, n_modes=4, n_inputs=1, n_outputs=3, n_real=1)
    n, p = m.n_states, m.n_outputs
    obs = KalmanObserver(m, engine=engine, workers=workers)
    buf = np.full((N, n + p), np.nan)
    for _ in range(2):  # the second run overwrites the first in the same buffer
        u, y = rng.standard_normal((1, N)), rng.standard_normal((3, N))
        ref = obs.run(u, y)
        got = obs.run(u, y, out=buf)
        assert np.shares_memory(got.states, buf)
        assert np.shares_memory(got.outputs, buf)
        assert np.array_equal(buf, np.hstack([ref.states.T, ref.outputs.T]))
        for field in ("states", "outputs", "innovations", "nis", "final_state"):
            assert np.array_equal(getattr(got, field), getattr(ref, field))
    obs.reset()
    half = N // 2
    parts = [obs.update(u[:, :half], y[:, :half], out=buf[:half])]
    parts.append(obs.update(u[:, half:], y[:, half:], out=buf[half:]))
    assert np.abs(buf[:, :n].T - ref.states).max() <= 1e-12 * np.abs(ref.states).max()
    assert np.allclose(obs.state, ref.final_state, rtol=1e-12, atol=1e-14)


def test_bad_caller_buffer_is_named(plant_factory, rng):
    m = plant_factory(rng, n_modes=2, n_inputs=1, n_outputs=3)
    obs = KalmanObserver(m)
    N, q = 50, m.n_states + m.n_outputs
    u, y = rng.standard_normal((1, N)), rng.standard_normal((3, N))
    with pytest.raises(DimensionError, match=r"out has shape \(50, 6\), expected \(50, 7\)"):
        obs.run(u, y, out=np.empty((N, q - 1)))
    with pytest.raises(DimensionError, match="out has dtype float32, expected float64"):
        obs.run(u, y, out=np.empty((N, q), dtype=np.float32))
    with pytest.raises(DimensionError, match="out is not C-contiguous"):
        obs.run(u, y, out=np.empty((N, q), order="F"))
    ro = np.empty((N, q))
    ro.setflags(write=False)
    with pytest.raises(DimensionError, match="out is read-only"):
        obs.run(u, y, out=ro)
    with pytest.raises(DimensionError, match="out must be a numpy array, got list"):
        obs.run(u, y, out=np.empty((N, q)).tolist())  # type: ignore[arg-type]
    buf = np.empty((N, q))
    buf[:, :3] = y.T
    with pytest.raises(DimensionError, match="out shares memory with u or y"):
        obs.run(u, buf[:, :3].T, out=buf)  # the measurements would be overwritten


def test_modal_engine_exact_with_dead_beat_and_fast_poles(rng):
    # A - K C (K = 0) with poles at 0 and 1e-4 beside lightly damped pairs: mu = lambda^L1
    # underflows towards 0 and the first-order steps must stay exact (no division by mu)
    blocks = [np.array([[0.0]]), np.array([[1e-4]]), np.array([[-0.3]])]
    for f, r in ((0.02, 0.999), (0.2, 0.99)):
        c, s = r * np.cos(2 * np.pi * f), r * np.sin(2 * np.pi * f)
        blocks.append(np.array([[c, s], [-s, c]]))
    A0 = la.block_diag(*blocks)
    n = A0.shape[0]
    T = la.qr(rng.standard_normal((n, n)))[0]
    A = T.T @ A0 @ T
    B, C = rng.standard_normal((n, 1)), rng.standard_normal((2, n))
    m = StateSpaceModel(
        A, B, C, np.zeros((2, 1)), 0.02, K=np.zeros((n, 2)), noise_covariance=np.eye(2)
    )
    N = 2 * _TILE + _M + 3
    u, y = rng.standard_normal((1, N)), rng.standard_normal((2, N))
    x0 = rng.standard_normal(n)
    out = KalmanObserver(m, engine="modal").run(u, y, x0=x0)
    X, Yh, xN = _plain_recursion(m, m.K, u, y, x0)
    assert np.abs(out.states - X).max() < 1e-12 * np.abs(X).max()
    assert np.abs(out.outputs - Yh).max() < 1e-12 * np.abs(Yh).max()
    assert np.abs(out.final_state - xN).max() < 1e-12 * np.abs(X).max()


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_chunked_parallel_batch_equals_plain_recursion(plant_factory, rng, workers):
    # long enough for several chunks of whole super-blocks, with every kind of remainder
    m = plant_factory(rng, n_modes=6, n_inputs=2, n_outputs=3, n_real=1)
    base = lifting.PARALLEL_MIN_SAMPLES
    N_max = base + _TILE + 3 * _M + 77
    u, y = rng.standard_normal((2, N_max)), rng.standard_normal((3, N_max))
    x0 = rng.standard_normal(m.n_states)
    X, Yh, _ = _plain_recursion(m, m.K, u, y, x0)
    F, Bo = m.A - m.K @ m.C, m.B - m.K @ m.D
    obs = KalmanObserver(m, engine="modal", workers=workers)
    Sinv = np.linalg.inv(m.noise_covariance)
    for N in (base, base + 1, base + _M - 1, base + _M, base + _TILE + _L1, N_max):
        out = obs.run(u[:, :N], y[:, :N], x0=x0)
        xN = F @ X[:, N - 1] + Bo @ u[:, N - 1] + m.K @ y[:, N - 1]
        scale = np.abs(X).max()
        assert np.abs(out.states - X[:, :N]).max() < 1e-12 * scale
        assert np.abs(out.outputs - Yh[:, :N]).max() < 1e-12 * np.abs(Yh).max()
        assert np.abs(out.final_state - xN).max() < 1e-12 * scale
        e = y[:, :N] - Yh[:, :N]
        assert np.abs(out.innovations - e).max() < 1e-12 * np.abs(y).max()
        nis = np.einsum("pk,pq,qk->k", e, Sinv, e)
        assert np.allclose(out.nis, nis, rtol=1e-9, atol=1e-12)


def test_parallel_streaming_equals_batch(plant_factory, rng):
    m = plant_factory(rng, n_modes=4, n_inputs=1, n_outputs=3)
    N = 2 * lifting.PARALLEL_MIN_SAMPLES + 1000
    u, y = rng.standard_normal((1, N)), rng.standard_normal((3, N))
    obs = KalmanObserver(m, workers=2)
    batch = obs.run(u, y)
    cut = [0, 5, lifting.PARALLEL_MIN_SAMPLES + 5, N]  # a short chunk, then two parallel ones
    parts = [obs.update(u[:, a:b], y[:, a:b]) for a, b in itertools.pairwise(cut)]
    for field in ("states", "outputs", "innovations"):
        got = np.hstack([getattr(p, field) for p in parts])
        ref = getattr(batch, field)
        assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()
    assert np.allclose(np.concatenate([p.nis for p in parts]), batch.nis, rtol=1e-9, atol=1e-12)
    assert np.allclose(obs.state, batch.final_state, rtol=1e-12, atol=1e-14)


def test_concurrent_parallel_runs_agree_and_restore_blas_threads(plant_factory, rng):
    from concurrent.futures import ThreadPoolExecutor

    from threadpoolctl import ThreadpoolController

    def blas_threads() -> list[int]:
        return [
            c.num_threads for c in ThreadpoolController().select(user_api="blas").lib_controllers
        ]

    m = plant_factory(rng, n_modes=4, n_inputs=1, n_outputs=3)
    N = lifting.PARALLEL_MIN_SAMPLES + 333
    data = [(rng.standard_normal((1, N)), rng.standard_normal((3, N))) for _ in range(4)]
    obs = KalmanObserver(m, workers=2)
    ref = [KalmanObserver(m, workers=1).run(u, y).states for u, y in data]
    before = blas_threads()
    with ThreadPoolExecutor(4) as ex:  # overlapping callers share the one-thread BLAS limit
        got = list(ex.map(lambda uy: obs.run(*uy).states, data * 2))
    assert blas_threads() == before
    for g, r in zip(got, ref * 2, strict=True):
        assert np.abs(g - r).max() <= 1e-12 * np.abs(r).max()


def test_long_one_worker_run_holds_blas_at_one_thread_and_restores_it(
    plant_factory, rng, monkeypatch
):
    from threadpoolctl import ThreadpoolController

    m = plant_factory(rng, n_modes=4, n_inputs=1, n_outputs=3)
    N = lifting.PARALLEL_MIN_SAMPLES + 77
    u, y = rng.standard_normal((1, N)), rng.standard_normal((3, N))
    obs = KalmanObserver(m, workers=1)
    ref = obs.run(u, y).states
    ctl = ThreadpoolController()
    seen: list[int] = []
    real_emit = lifting_modal.ModalEngine._emit

    def spy(self, *args):  # the BLAS thread counts while a tile runs
        seen.extend(c.num_threads for c in ctl.select(user_api="blas").lib_controllers)
        return real_emit(self, *args)

    monkeypatch.setattr(lifting_modal.ModalEngine, "_emit", spy)
    with ctl.limit(limits=2, user_api="blas"):
        got = obs.run(u, y).states
        after = [c.num_threads for c in ctl.select(user_api="blas").lib_controllers]
    assert seen
    assert set(seen) == {1}
    assert set(after) == {2}  # restored
    assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()


def test_two_worker_run_shortens_the_gil_switch_interval_and_restores_it(
    plant_factory, rng, monkeypatch
):
    import sys
    from concurrent.futures import ThreadPoolExecutor

    m = plant_factory(rng, n_modes=4, n_inputs=1, n_outputs=3)
    N = lifting.PARALLEL_MIN_SAMPLES + 77
    u, y = rng.standard_normal((1, N)), rng.standard_normal((3, N))
    seen: list[float] = []
    real_gemm = lifting_modal.ModalEngine._gemm

    def spy(self, *args):
        seen.append(sys.getswitchinterval())
        return real_gemm(self, *args)

    monkeypatch.setattr(lifting_modal.ModalEngine, "_gemm", spy)
    before = sys.getswitchinterval()
    obs = KalmanObserver(m, workers=2)
    with ThreadPoolExecutor(3) as ex:  # overlapping callers share one depth-counted setting
        list(ex.map(lambda _: obs.run(u, y), range(3)))
    assert seen
    assert max(seen) <= threads.GIL_SWITCH_INTERVAL_S * (1 + 1e-9)
    assert sys.getswitchinterval() == before
    seen.clear()
    KalmanObserver(m, workers=1).run(u, y)  # one worker: left alone
    assert seen
    assert set(seen) == {before}


@pytest.mark.parametrize("workers", [0, -1, 1.5, "2"])
def test_bad_worker_count_is_named(plant_factory, rng, workers):
    with pytest.raises(DimensionError, match="workers must be a positive integer"):
        KalmanObserver(plant_factory(rng, n_modes=2), workers=workers)


def test_ill_conditioned_observer_falls_back_to_the_dense_engine(rng):
    # A - K C (K = 0) is a near-Jordan block: its eigenvector basis has cond ~1e9
    A = np.array([[0.9, 1.0], [0.0, 0.9 + 1e-9]])
    m = StateSpaceModel(
        A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 0.02, K=[[0.0]] * 2, noise_covariance=[[1.0]]
    )
    with pytest.raises(NumericalError, match="well-conditioned eigenbasis"):
        KalmanObserver(m, engine="modal")
    u, y = rng.standard_normal((1, 2000)), rng.standard_normal((1, 2000))
    X, _, _ = _plain_recursion(m, m.K, u, y, np.zeros(2))
    assert np.abs(KalmanObserver(m).run(u, y).states - X).max() < 1e-12 * np.abs(X).max()
    with pytest.raises(DimensionError, match="engine must be"):
        KalmanObserver(m, engine="fast")


def test_large_model_uses_the_other_block_sizes(plant_factory, rng):
    m = plant_factory(rng, n_modes=52, n_inputs=1, n_outputs=2, with_kalman=False)
    Q, R = 1e-4 * np.eye(m.n_states), 1e-2 * np.eye(2)
    obs = KalmanObserver(m, process_noise=Q, measurement_noise=R)
    u, y = rng.standard_normal((1, 700)), rng.standard_normal((2, 700))
    X, _, _ = _plain_recursion(m, obs.gains.predictor_gain, u, y, np.zeros(m.n_states))
    assert np.abs(obs.run(u, y).states - X).max() < 1e-11 * np.abs(X).max()


def test_observer_recovers_the_innovation_model_states(plant_factory, rng):
    m = plant_factory(rng, n_modes=4, n_inputs=1, n_outputs=3)
    u, y, X, e = _simulate_innovation_model(m, rng, 4000)
    out = KalmanObserver(m).run(u, y)
    assert np.abs(out.states - X).max() < 1e-9 * np.abs(X).max()
    assert np.abs(out.innovations - e).max() < 1e-9 * np.abs(e).max()
    # NIS is chi-square with p dof: mean p, standard error sqrt(2 p / N)
    assert abs(out.nis.mean() - 3.0) < 5 * np.sqrt(6.0 / 4000)
    w = np.linalg.solve(la.cholesky(m.noise_covariance, lower=True), out.innovations)
    assert np.allclose(out.nis, (w**2).sum(axis=0))


@hsettings(HYPOTHESIS, max_examples=10)
@given(seed=st.integers(0, 2**32 - 1))
def test_streaming_equals_batch(plant_factory, seed):
    r = np.random.default_rng(seed)
    m = plant_factory(r, n_modes=3, n_inputs=1, n_outputs=3)
    N = 2000
    u, y = r.standard_normal((1, N)), r.standard_normal((3, N))
    obs = KalmanObserver(m)
    batch = obs.run(u, y)
    parts, i = [], 0
    while i < N:
        c = int(r.choice([1, 1, 2, 7, 50, 129, 300]))
        parts.append(obs.update(u[:, i : i + c], y[:, i : i + c]))
        i += c
    for field in ("states", "outputs", "innovations"):
        got = np.hstack([getattr(p, field) for p in parts])
        ref = getattr(batch, field)
        assert np.abs(got - ref).max() <= 1e-12 * np.abs(ref).max()
    assert np.allclose(np.concatenate([p.nis for p in parts]), batch.nis, rtol=1e-9, atol=1e-12)
    assert np.allclose(obs.state, batch.final_state, rtol=1e-12, atol=1e-14)
    obs.reset()
    assert not obs.state.any()


def test_run_does_not_touch_streaming_state(plant_factory, rng):
    m = plant_factory(rng, n_modes=2)
    obs = KalmanObserver(m)
    obs.update(rng.standard_normal((1, 10)), rng.standard_normal((3, 10)))
    before = obs.state
    obs.run(rng.standard_normal((1, 50)), rng.standard_normal((3, 50)))
    assert np.array_equal(obs.state, before)


def test_observer_system_matches_control(plant_factory, rng):
    m = plant_factory(rng, n_modes=3, n_inputs=1, n_outputs=3)
    osys = observer_system(m)
    assert (osys.n_inputs, osys.n_outputs, osys.n_states) == (4, 6 + 3, 6)
    N = 500
    u, y = rng.standard_normal((1, N)), rng.standard_normal((3, N))
    r = ct.forced_response(to_control(osys), U=np.vstack([u, y]))
    out = KalmanObserver(m).run(u, y)
    ref = np.asarray(r.outputs)
    assert np.allclose(np.vstack([out.states, out.outputs]), ref, atol=1e-10 * np.abs(ref).max())
    f = np.linspace(0.0, 20.0, 40)
    Hct = ct.frequency_response(to_control(osys), 2 * np.pi * f).complex
    assert np.allclose(bode_matrix(osys, f), Hct, rtol=1e-8, atol=1e-10 * np.abs(Hct).max())


def test_bad_signals_are_named(plant_factory, rng):
    m = plant_factory(rng, n_modes=2, n_inputs=1, n_outputs=3)
    obs = KalmanObserver(m)
    u, y = rng.standard_normal((1, 20)), rng.standard_normal((3, 20))
    with pytest.raises(DimensionError, match=r"y has shape \(2, 20\), expected \(3, n_samples\)"):
        obs.run(u, y[:2])
    with pytest.raises(DimensionError, match="u has 19 samples, expected 20"):
        obs.run(u[:, :19], y)
    y[1, 7] = np.nan
    with pytest.raises(DimensionError, match="y has a non-finite sample at channel 1, index 7"):
        obs.run(u, y)
    with pytest.raises(DimensionError, match=r"x0 has shape \(3, 1\), expected \(4, 1\)"):
        KalmanObserver(m, x0=np.zeros(3))
    u1 = rng.standard_normal(20)  # one input may be given 1-D
    assert obs.run(u1, rng.standard_normal((3, 20))).states.shape == (4, 20)


@hsettings(HYPOTHESIS, max_examples=12)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_modes=st.integers(1, 10),
    n_real=st.integers(0, 3),
    n_inputs=st.integers(0, 3),
    N=st.integers(1, 1500),
)
def test_batch_equals_plain_recursion_property(plant_factory, seed, n_modes, n_real, n_inputs, N):
    r = np.random.default_rng(seed)
    m = plant_factory(r, n_modes=n_modes, n_real=n_real, n_inputs=n_inputs, n_outputs=2)
    u, y = r.standard_normal((n_inputs, N)), r.standard_normal((2, N))
    x0 = r.standard_normal(m.n_states)
    X, Yh, xN = _plain_recursion(m, m.K, u, y, x0)
    for engine in ("auto", "dense"):
        out = KalmanObserver(m, engine=engine).run(u if n_inputs else None, y, x0=x0)
        assert np.abs(out.states - X).max() <= 1e-11 * np.abs(X).max()
        assert np.abs(out.outputs - Yh).max() <= 1e-11 * max(np.abs(Yh).max(), 1e-300)
        assert np.abs(out.final_state - xN).max() <= 1e-11 * np.abs(X).max()
