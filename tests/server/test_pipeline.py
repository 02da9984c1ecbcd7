"""Pipeline numerics: the measured transfer-function matrix, the ring buffer, blocks."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import scipy.signal
from srv_helpers import model_document, simulate_document, simulate_plant, three_mode_document

from server.services.pipeline import Pipeline, PipelineConfig, Ring, _h1
from server.services.sources import save_arrays


def test_h1_matches_per_pair_welch_and_a_known_gain() -> None:
    rng = np.random.default_rng(0)
    u = rng.standard_normal((2, 4096))
    b, a = scipy.signal.butter(2, 0.2)
    y = np.vstack([2.0 * u[0], scipy.signal.lfilter(b, a, u[1]) + 0.5 * u[0], u[1]])
    f, H, C = _h1(u, y, 10.0, 256)
    assert H.shape == (3, 2, f.size)
    np.testing.assert_allclose(H[0, 0], 2.0, rtol=1e-9)
    np.testing.assert_allclose(C[0, 0], 1.0, rtol=1e-9)
    for i in range(3):
        for j in range(2):
            _, Suu = scipy.signal.welch(u[j], fs=10.0, nperseg=256)
            _, Suy = scipy.signal.csd(u[j], y[i], fs=10.0, nperseg=256)
            np.testing.assert_allclose(H[i, j], Suy / Suu, rtol=1e-9, atol=1e-12)


def test_ring_keeps_the_latest_samples_in_order() -> None:
    r = Ring(2, 5)
    x = np.vstack([np.arange(12.0), -np.arange(12.0)])
    for k in range(0, 12, 3):
        r.push(x[:, k : k + 3])
    np.testing.assert_array_equal(r.last(5), x[:, 7:12])
    np.testing.assert_array_equal(r.last(2), x[:, 10:12])
    r.push(np.vstack([np.arange(20.0), np.arange(20.0)]))
    np.testing.assert_array_equal(r.last(9)[0], np.arange(15.0, 20.0))


def test_blocks_cover_the_recording_and_events_are_plain(tmp_path: Path) -> None:
    path = tmp_path / "r.npz"
    save_arrays(path, suspension="WE", sample_rate_hz=10.0, data=simulate_plant(300, seed=1))
    cfg = PipelineConfig(session_id="s", source_path=str(path), models=(("m", model_document()),))
    p = Pipeline(cfg)
    events = p.advance(1e9, fast=True)
    assert p.position_s == 300.0
    blocks = [e for e in events if e["kind"] == "block"]
    assert sum(e["n"] for e in blocks) == 3000
    bode = [e for e in events if e["kind"] == "bode"]
    assert bode
    H = np.array(bode[-1]["H"][0]) + 1j * np.array(bode[-1]["H"][1])
    Hm = np.array(bode[-1]["H_model"][0]) + 1j * np.array(bode[-1]["H_model"][1])
    f = np.array(bode[-1]["freq_hz"])
    coh = np.array(bode[-1]["coherence"])
    assert f.size == H.shape[2]
    near = coh[0, 0] > 0.6  # process noise drives the plant too: few coherent bins
    assert near.any()
    # where the data are coherent, measured and model responses agree (the model is the plant)
    np.testing.assert_allclose(np.abs(H[0, 0, near]), np.abs(Hm[0, 0, near]), rtol=0.3)
    p.seek(100.0)
    assert p.position_s == 100.0
    more = p.advance(150.0)
    assert p.position_s == 150.0
    assert all(e["t"] <= 150.0 for e in more)


def test_stage_filters_read_only_blocks() -> None:
    """Blocks of a memory-mapped recording are read-only: the streaming filter must not care."""
    from server.services.pipeline import _Stage

    rng = np.random.default_rng(0)
    x = rng.standard_normal((2, 1000))
    whole = _Stage(2, 50.0, 5, 100.0).push(x.copy())
    st = _Stage(2, 50.0, 5, 100.0)
    parts = []
    for k in range(0, 1000, 130):
        block = x[:, k : k + 130].copy()
        block.setflags(write=False)
        parts.append(st.push(block))
    np.testing.assert_allclose(np.hstack(parts), whole, rtol=1e-12, atol=1e-12)


def _shadowed(doc: dict[str, object]) -> dict[int, str]:
    from server.services import backend
    from server.services.pipeline import shadowed_modes

    m = backend.model_from_document(doc)
    T, refs = backend.modal_transform(m)
    return shadowed_modes(m, np.linalg.inv(T), T, refs)


def test_a_weak_pole_between_two_strong_neighbours_is_not_tracked(tmp_path: Path) -> None:
    # 0.2 % of its neighbours' drive: the noise-dynamics pair of the demo model
    doc = three_mode_document(2e-3, (0.5, 0.53, 0.56))
    gated = _shadowed(doc)
    assert list(gated) == [1]
    assert "response to the actuators is" in gated[1]
    assert "mode 0" in gated[1] or "mode 2" in gated[1]
    # driven a tenth as hard it is a mode of its own; far from the others it takes no pole
    assert _shadowed(three_mode_document(0.1, (0.5, 0.53, 0.56))) == {}
    assert _shadowed(three_mode_document(2e-3, (0.2, 0.5, 1.3))) == {}
    # a model without drives has nothing to compare
    assert _shadowed(model_document(B=[[0.0]] * 4)) == {}
    # in a session: the row says why, and the tracker neither tracks it nor lets it compete
    path = tmp_path / "r.npz"
    save_arrays(path, suspension="WE", sample_rate_hz=10.0, data=simulate_document(doc, 300, 3))
    cfg = PipelineConfig(session_id="s", source_path=str(path), models=(("m", doc),))
    p = Pipeline(cfg)
    modes = p.info()["models"][0]["modes"]
    assert [md["not_tracked"] is not None for md in modes] == [False, True, False]
    tracked = {e["mode"] for e in p.advance(1e9, fast=True) if e["kind"] == "track"}
    assert tracked == {modes[0]["index"], modes[2]["index"]}
