"""One identification service: ``modescope identify`` and POST /api/identifications agree.

The same recordings give the same model from both, an input that is zero in every
recording is left out by both with the same note, and a recording with missing samples
(NaN after aligning its topics) or with every input zero gets the same refusal from both.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from recordings import (
    RecordingWriter,
    open_recording,
    simulate_experiment,
    superattenuator_plant,
    write_simulation,
)
from server.app import create_app
from server.cli import main
from server.services.identification import default_signals, identify_recordings
from server.services.sources import open_source
from server.settings import Settings

OUTPUTS = ["xLvdt", "zLvdt", "tyLvdt"]
ORDER = 8


@pytest.fixture(scope="module")
def recs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("recs")
    plant = superattenuator_plant(0)
    out: dict[str, Path] = {}
    for drive, seed in (("xCorr", 3), ("zCorr", 4)):
        sim = simulate_experiment(plant, drive, 120.0, seed=seed)
        out[drive], _ = write_simulation(sim, d / f"exc_{drive}.mcap")
    # a dropout of the coil topic: 2 s of LVDT samples without their coil samples
    sim = simulate_experiment(plant, "xCorr", 60.0, seed=5)
    sig = sim.signals()
    n = sim.u.shape[1]
    a, b = n // 2, n // 2 + int(2 * sim.sample_rate_hz)
    dt_ns = 1e9 / sim.sample_rate_hz
    out["gap"] = d / "gap.mcap"
    with RecordingWriter(out["gap"], suspension="WE", sample_rate_hz=sim.sample_rate_hz) as w:
        w.write_block(sim.t0_ns, {k: v[:a] for k, v in sig.items()})
        lvdt = {k: v[a:b] for k, v in sig.items() if k.endswith("Lvdt")}
        w.write_block(sim.t0_ns + round(a * dt_ns), lvdt)
        w.write_block(sim.t0_ns + round(b * dt_ns), {k: v[b:] for k, v in sig.items()})
    # a dropout of every topic: the timestamps jump by 2 s
    out["jump"] = d / "jump.mcap"
    with RecordingWriter(out["jump"], suspension="WE", sample_rate_hz=sim.sample_rate_hz) as w:
        w.write_block(sim.t0_ns, {k: v[:a] for k, v in sig.items()})
        w.write_block(sim.t0_ns + round(b * dt_ns), {k: v[b:] for k, v in sig.items()})
    return out


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    settings = Settings(
        data_dir=tmp_path_factory.mktemp("data"),
        demo=False,
        worker="thread",
        max_upload_bytes=50_000_000,
    )
    with TestClient(create_app(settings)) as c:
        yield c


def _cli(paths: list[Path], inputs: list[str], out: Path) -> tuple[int, str]:
    """Run ``modescope identify``; return its exit status and stderr."""
    import contextlib
    import io

    err = io.StringIO()
    args = [*map(str, paths), "--inputs", ",".join(inputs), "--outputs", ",".join(OUTPUTS)]
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["identify", *args, "--order", str(ORDER), "-o", str(out)])
    return rc, err.getvalue()


def _server(c: TestClient, paths: list[Path], inputs: list[str]) -> dict[str, Any]:
    """Upload the recordings, run an identification job; return the job at its end."""
    ids = []
    for p in paths:
        r = c.post("/api/recordings", files={"file": (p.name, p.read_bytes())})
        assert r.status_code == 201, r.text
        ids.append(r.json()["id"])
    body = {"recordings": ids, "inputs": inputs, "outputs": OUTPUTS, "order": ORDER}
    r = c.post("/api/identifications", json=body)
    assert r.status_code == 202, r.text
    t0 = time.monotonic()
    while time.monotonic() - t0 < 240:
        job: dict[str, Any] = c.get(f"/api/identifications/{r.json()['id']}").json()
        if job["state"] in ("done", "failed"):
            return job
        time.sleep(0.1)
    raise AssertionError(f"the identification never ended: {job}")


@pytest.mark.slow  # three identification jobs, each in a spawned process
def test_cli_and_server_give_the_same_model(
    recs: dict[str, Path], server: TestClient, tmp_path: Path
) -> None:
    paths = [recs["xCorr"], recs["zCorr"]]
    inputs = ["xCorr", "zCorr", "tyCorr"]  # tyCorr is zero in both: left out by both
    rc, err = _cli(paths, inputs, tmp_path / "m.json")
    assert rc == 0, err
    cli_doc = json.loads((tmp_path / "m.json").read_text())
    job = _server(server, paths, inputs)
    assert job["state"] == "done", job
    srv_doc = server.get(f"/api/models/{job['model']}").json()["document"]
    note = "left out the input tyCorr: all zero in every recording, so not identifiable"
    assert job["notes"] == [note]
    assert f"modescope identify: note: {note}" in err
    for key in ("format", "name", "suspension", "sample_rate_hz", "inputs", "outputs"):
        assert cli_doc[key] == srv_doc[key], key
    assert cli_doc["inputs"] == ["xCorr", "zCorr"]
    for key in ("A", "B", "C", "D", "K", "noise_covariance"):
        np.testing.assert_allclose(cli_doc[key], srv_doc[key], rtol=1e-9, atol=1e-12, err_msg=key)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("which", "inputs", "words"),
    [
        ("gap", ["xCorr"], "100 samples of xCorr are missing or not finite"),
        (
            "jump",
            ["xCorr"],
            "1 gap(s) or irregular timestamp(s), the first a step of 2.020 s after 29.980 s",
        ),
        ("xCorr", ["zCorr", "tyCorr"], "every input (zCorr, tyCorr) is zero in every recording"),
    ],
)
def test_cli_and_server_refuse_alike(
    recs: dict[str, Path],
    server: TestClient,
    tmp_path: Path,
    which: str,
    inputs: list[str],
    words: str,
) -> None:
    rc, err = _cli([recs[which]], inputs, tmp_path / "m.json")
    assert rc == 1
    assert not (tmp_path / "m.json").exists()
    [line] = err.splitlines()
    prefix = "modescope identify: error: "
    assert line.startswith(prefix)
    assert words in line
    job = _server(server, [recs[which]], inputs)
    assert job["state"] == "failed"
    assert job["model"] is None
    # the same sentence but for the file name (the server stores the upload under its id)
    cli_msg = line.removeprefix(prefix).split(": ", 1)[1]
    srv_msg = job["error"].split(": ", 1)[1]
    assert cli_msg == srv_msg


def test_the_gap_is_a_gap_of_the_recording(recs: dict[str, Path]) -> None:
    """The dropout recording reads as NaN coils over 2 s, nothing else (the oracle above)."""
    _, data = open_recording(recs["gap"]).read(["xCorr", "xLvdt"], on_timing="ignore")
    assert np.isnan(data[0]).sum() == 100
    assert not np.isnan(data[1]).any()


def test_all_zero_inputs_are_left_out_with_a_note(recs: dict[str, Path]) -> None:
    ins, outs = default_signals(list(open_source(recs["xCorr"]).signals))
    assert sorted(ins) == ["tyCorr", "xCorr", "zCorr"]
    res = identify_recordings([recs["xCorr"]], ins, outs, order=6)
    assert res.document["inputs"] == ["xCorr"]
    [note] = res.notes
    assert "tyCorr" in note
    assert "zCorr" in note
    assert "xCorr" not in note
    assert np.asarray(res.document["B"]).shape == (6, 1)
    assert res.identified_from == ["exc_xCorr"]
