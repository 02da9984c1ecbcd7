"""The modescope.model/1 document, model files (.json/.mat/.npz) and summaries."""

from __future__ import annotations

import io
import json

import numpy as np
import pytest
import scipy.io

from observer import (
    ModelDocumentError,
    StateSpaceModel,
    load_model_file,
    mode_table,
    model_from_document,
    model_to_document,
    steady_state_kalman,
    summarize_model,
)


@pytest.fixture
def model(plant_factory, rng):
    m = plant_factory(rng, n_modes=3, n_inputs=1, n_outputs=3)
    return StateSpaceModel(
        m.A, m.B, m.C, m.D, m.dt_s, K=m.K, noise_covariance=m.noise_covariance,
        input_names=("xCorr",), output_names=("xLvdt", "zLvdt", "tyLvdt"), name="WE IP",
    )  # fmt: skip


def _same(a, b):
    for k in ("A", "B", "C", "D", "K", "noise_covariance"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert a.input_names == b.input_names
    assert a.output_names == b.output_names
    assert a.dt_s == pytest.approx(b.dt_s, rel=1e-15)


def test_json_round_trip_is_exact(model):
    doc = model_to_document(model, suspension="WE")
    assert doc["format"] == "modescope.model/1"
    assert doc["sample_rate_hz"] == 50.0
    assert doc["inputs"] == ["xCorr"]
    assert doc["suspension"] == "WE"
    assert doc["name"] == "WE IP"
    back = model_from_document(json.loads(json.dumps(doc)))
    _same(model, back)
    assert back.metadata["suspension"] == "WE"
    assert back.name == "WE IP"
    _same(model, load_model_file(json.dumps(doc).encode(), "m.JSON"))


def test_process_and_measurement_noise_give_the_dare_gain(model):
    doc = model_to_document(model, suspension="WE")
    del doc["K"], doc["noise_covariance"]
    Q, R = 1e-4 * np.eye(model.n_states), 1e-2 * np.eye(3)
    doc["process_noise"], doc["measurement_noise"] = Q.tolist(), R.tolist()
    m = model_from_document(doc)
    g = steady_state_kalman(model, process_noise=Q, measurement_noise=R)
    assert np.allclose(m.K, g.predictor_gain)
    assert np.allclose(m.noise_covariance, g.innovation_covariance)
    assert m.metadata["gain_source"] == "dare"


def test_missing_keys_are_named(model):
    doc = model_to_document(model, suspension="WE")
    del doc["K"], doc["noise_covariance"]
    with pytest.raises(ModelDocumentError, match="needs K and noise_covariance, or process_noise"):
        model_from_document(doc)
    doc["K"] = model.K.tolist()
    with pytest.raises(ModelDocumentError, match="it has only K"):
        model_from_document(doc)
    for key in ("A", "sample_rate_hz"):
        d = model_to_document(model, suspension="WE")
        del d[key]
        with pytest.raises(ModelDocumentError, match=f"lacks {key}"):
            model_from_document(d)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"format": "other/2"}, "format is 'other/2'"),
        ({"sample_rate_hz": -50}, "sample_rate_hz must be a positive"),
        ({"sample_rate_hz": "50"}, "sample_rate_hz must be a number"),
        ({"inputs": ["a", "b"]}, "inputs has 2 names but there are 1 columns of B"),
        ({"outputs": ["a", "a", "b"]}, "duplicate"),
        ({"C": [[1.0] * 6] * 2}, r"D has shape \(3, 1\), expected \(2, 1\)"),
        ({"B": [[1.0]] * 5}, r"B has shape \(5, 1\), expected \(6, 1\)"),
        ({"A": [[1.0, "x"]]}, "A is not a numeric matrix"),
        ({"A": (np.eye(401) * 0.5).tolist()}, "at most 400 states"),
        ({"noise_covariance": [[1.0, 0, 0], [0, 1.0, 0], [0, 0, float("nan")]]}, "non-finite"),
    ],
)
def test_bad_documents(model, change, message):
    doc = {**model_to_document(model, suspension="WE"), **change}
    with pytest.raises(ModelDocumentError, match=message):
        model_from_document(doc)


def test_not_a_mapping():
    with pytest.raises(ModelDocumentError, match="JSON object"):
        model_from_document([1, 2])  # type: ignore[arg-type]


def test_mat_file_as_idss_exports_it(model):
    buf = io.BytesIO()
    names = np.empty((3, 1), dtype=object)  # a MATLAB cell array of char vectors
    names[:, 0] = ["xLvdt", "zLvdt", "tyLvdt"]
    scipy.io.savemat(
        buf,
        {
            "A": model.A, "B": model.B, "C": model.C, "D": model.D, "K": model.K,
            "Ts": 0.02, "NoiseVariance": model.noise_covariance,
            "InputName": np.array(["xCorr"], dtype=object), "OutputName": names,
        },
    )  # fmt: skip
    _same(model, load_model_file(buf.getvalue(), "model.mat"))


def test_mat_file_errors(model):
    buf = io.BytesIO()
    scipy.io.savemat(buf, {"A": model.A, "B": model.B, "C": model.C})
    with pytest.raises(ModelDocumentError, match="lacks the variable"):
        load_model_file(buf.getvalue(), "m.mat")
    with pytest.raises(ModelDocumentError, match="not a readable MATLAB"):
        load_model_file(b"garbage", "m.mat")


def test_npz_round_trip_and_pickle_refused(model):
    doc = model_to_document(model, suspension="WE")
    arrays = {k: np.asarray(v) for k, v in doc.items()}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _same(model, load_model_file(buf.getvalue(), "m.npz"))
    evil = io.BytesIO()
    np.savez(evil, **{**arrays, "inputs": np.array([{"x": 1}], dtype=object)})
    with pytest.raises(ModelDocumentError, match="pickled object array"):
        load_model_file(evil.getvalue(), "m.npz")


def test_unknown_and_broken_files():
    with pytest.raises(ModelDocumentError, match=r"unsupported model file type '\.txt'"):
        load_model_file(b"{}", "m.txt")
    with pytest.raises(ModelDocumentError, match="not valid JSON"):
        load_model_file(b"{nope", "m.json")
    with pytest.raises(ModelDocumentError, match=r"not a readable \.npz"):
        load_model_file(b"nope", "m.npz")


def test_to_document_needs_the_gain(plant_factory, rng):
    m = plant_factory(rng, n_modes=1, with_kalman=False)
    with pytest.raises(ModelDocumentError, match="no K and no noise_covariance"):
        model_to_document(m, suspension="WE")


def test_summary_is_json_ready_and_right(model):
    s = summarize_model(model)
    json.dumps(s, allow_nan=False)
    assert s["order"] == 6
    assert s["n_inputs"] == 1
    assert s["outputs"] == ["xLvdt", "zLvdt", "tyLvdt"]
    modes = mode_table(model)
    assert [d["frequency_hz"] for d in s["modes"]] == [md.frequency_hz for md in modes]
    assert [d["index"] for d in s["modes"]] == [0, 1, 2]
    assert len(s["hankel_singular_values"]) == 6
    assert s["observable"]
    assert s["stable"]
    assert s["has_kalman_gain"]
    assert s["observer_spectral_radius"] < 1


def test_summary_of_an_unstable_model():
    m = StateSpaceModel([[1.5]], [[1.0]], [[1.0]], [[0.0]], 0.02)
    s = summarize_model(m)
    json.dumps(s, allow_nan=False)
    assert not s["stable"]
    assert s["hankel_singular_values"] is None
    assert any("not stable" in w for w in s["warnings"])
