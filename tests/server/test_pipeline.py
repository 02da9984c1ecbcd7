"""Pipeline numerics: the measured transfer-function matrix, the ring buffer, blocks."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.signal
from srv_helpers import model_document, simulate_document, simulate_plant, three_mode_document

from observer import bode_matrix, model_from_document, transfer_function_estimate
from server.services.buffers import Ring, Stage
from server.services.events import BlockEvent, BodeEvent, NoDataEvent, TrackEvent
from server.services.pipeline import Pipeline, PipelineConfig
from server.services.sources import save_arrays


def _two_input_doc() -> dict[str, Any]:
    """The small plant driven by two inputs through different gains."""
    doc = model_document()
    B = np.array(doc["B"])
    doc.update(B=np.hstack([B, 0.5 * B]).tolist(), D=np.zeros((2, 2)).tolist())
    doc["inputs"] = ["xCorr", "zCorr"]
    return doc


def test_measured_bode_is_the_observers_multi_input_h1(tmp_path: Path) -> None:
    """Correlated drives: the old per-pair ratio was biased, the multi-input H1 is not."""
    doc = _two_input_doc()
    m = model_from_document(doc)
    rng = np.random.default_rng(0)
    w = rng.standard_normal((2, 3000))
    u = np.vstack([w[0], 0.7 * w[0] + 0.7 * w[1]])
    y = scipy.signal.dlsim((m.A, m.B, m.C, m.D, m.dt_s), u.T)[1].T
    path = tmp_path / "r.npz"
    data = {"xCorr": u[0], "zCorr": u[1], "xLvdt": y[0], "zLvdt": y[1]}
    save_arrays(path, suspension="WE", sample_rate_hz=10.0, data=data)
    cfg = PipelineConfig(session_id="s", source_path=str(path), models=(("m", doc),))
    bode = [e for e in Pipeline(cfg).advance(1e9, fast=True) if isinstance(e, BodeEvent)]
    assert bode
    ev = bode[-1]
    H = np.array(ev.H[0]) + 1j * np.array(ev.H[1])
    f = np.array(ev.freq_hz)
    coh = np.array(ev.coherence)
    assert H.shape == coh.shape == (2, 2, f.size)
    # one coherence per cell on the wire: each output's multiple coherence with both inputs
    np.testing.assert_array_equal(coh[:, 0], coh[:, 1])
    # the same numbers as observer.transfer_function_estimate over the session's window
    n = round(ev.t * 10.0)
    est = transfer_function_estimate(u[:, :n], y[:, :n], 10.0, nperseg=256)
    np.testing.assert_allclose(f, est.freq_hz)
    np.testing.assert_allclose(H, est.H, rtol=1e-4, atol=1e-5 * np.abs(est.H).max())
    np.testing.assert_allclose(coh[:, 0], est.coherence, atol=1e-4)
    # noise-free data: the model is recovered where the inputs explain the outputs
    good = coh[0, 0] > 0.98
    assert good.mean() > 0.6
    G = bode_matrix(m, f)
    for j in range(2):  # window leakage at the light resonances: compare the typical bin
        ratio_j = np.abs(H[0, j, good]) / np.abs(G[0, j, good])
        assert np.median(ratio_j) == pytest.approx(1.0, abs=0.03)
    # the per-pair ratio S_yu0 / S_u0u0 of the old estimate: 1 + 0.5 * 0.7 = 1.35 times G
    _, Suu = scipy.signal.welch(u[0], fs=10.0, nperseg=256)
    fp, Suy = scipy.signal.csd(u[0], y[0], fs=10.0, nperseg=256)
    sel = (fp > 0.1) & (fp < 2.0)
    ratio = np.abs(Suy / Suu)[sel] / np.abs(bode_matrix(m, fp)[0, 0, sel])
    assert np.median(ratio) == pytest.approx(1.35, rel=0.05)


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
    assert {type(e) for e in events} <= {BlockEvent, TrackEvent, BodeEvent, NoDataEvent}
    blocks = [e for e in events if isinstance(e, BlockEvent)]
    assert sum(e.n for e in blocks) == 3000
    bode = [e for e in events if isinstance(e, BodeEvent)]
    assert bode
    H = np.array(bode[-1].H[0]) + 1j * np.array(bode[-1].H[1])
    Hm = np.array(bode[-1].H_model[0]) + 1j * np.array(bode[-1].H_model[1])
    f = np.array(bode[-1].freq_hz)
    coh = np.array(bode[-1].coherence)
    assert f.size == H.shape[2]
    near = coh[0, 0] > 0.6  # process noise drives the plant too: few coherent bins
    assert near.any()
    # where the data are coherent, measured and model responses agree (the model is the plant)
    np.testing.assert_allclose(np.abs(H[0, 0, near]), np.abs(Hm[0, 0, near]), rtol=0.3)
    p.seek(100.0)
    assert p.position_s == 100.0
    more = p.advance(150.0)
    assert p.position_s == 150.0
    assert all(e.t <= 150.0 for e in more)


def test_stage_filters_read_only_blocks() -> None:
    """Blocks of a memory-mapped recording are read-only: the streaming filter must not care."""
    rng = np.random.default_rng(0)
    x = rng.standard_normal((2, 1000))
    whole = Stage(2, 50.0, 5, 100.0).push(x.copy())
    st = Stage(2, 50.0, 5, 100.0)
    parts = []
    for k in range(0, 1000, 130):
        block = x[:, k : k + 130].copy()
        block.setflags(write=False)
        parts.append(st.push(block))
    np.testing.assert_allclose(np.hstack(parts), whole, rtol=1e-12, atol=1e-12)


def _shadowed(doc: dict[str, object]) -> dict[int, str]:
    from observer import modal_form
    from server.services.pipeline import shadowed_modes

    modal = modal_form(model_from_document(doc))
    return shadowed_modes(modal, modal.modes)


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
    tracked = {e.mode for e in p.advance(1e9, fast=True) if isinstance(e, TrackEvent)}
    assert tracked == {modes[0]["index"], modes[2]["index"]}


def test_rest_and_websocket_send_the_same_model_response(tmp_path: Path) -> None:
    """One rounding for the wire: REST used 7 significant digits and the frames 5, so the
    same model's response read back differed by channel."""
    from server.services.models import model_response
    from server.services.wire import DIGITS

    doc = _two_input_doc()
    m = model_from_document(doc)
    u = np.zeros((2, 600))
    path = tmp_path / "r.npz"
    data = {"xCorr": u[0], "zCorr": u[1], "xLvdt": u[0], "zLvdt": u[1]}
    save_arrays(path, suspension="WE", sample_rate_hz=10.0, data=data)
    cfg = PipelineConfig(session_id="s", source_path=str(path), models=(("m", doc),))
    [static] = Pipeline(cfg).info()["models"]
    f = np.array(static["freq_hz"])
    rest = model_response(m, f)["response"]
    ws_re, ws_im = static["H"]
    assert rest["re"] == ws_re
    assert rest["im"] == ws_im
    # and the rounding is the stated one: DIGITS significant digits, not fewer
    H = bode_matrix(m, f)
    got = np.array(rest["re"])
    np.testing.assert_allclose(got, H.real, rtol=0.6 * 10.0 ** (1 - DIGITS), atol=0)
    assert not np.allclose(got, H.real, rtol=0.1 * 10.0 ** (1 - DIGITS), atol=0)
