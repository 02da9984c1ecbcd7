"""The inputs of an identified model are in the order given to identification (issue 15).

A dashboard identification gives no inputs: the recording's order (xCorr, zCorr, tyCorr)
is kept, not the alphabetical one (tyCorr, xCorr, zCorr, which Fig. 6 showed). Given
inputs keep their order. The oracle for the names: each coil drives one mode of the plant
alone, so the column a name heads must peak at that coil's mode.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from fastapi.testclient import TestClient

from recordings import RecordingWriter
from server.app import create_app
from server.settings import Settings

FS_HZ = 20.0
#: coil -> the frequency (Hz) of the one mode it drives
DRIVES = {"xCorr": 0.4, "zCorr": 1.1, "tyCorr": 2.6}


def _plant() -> scipy.signal.dlti:
    blocks, n = [], 2 * len(DRIVES)
    for f in DRIVES.values():
        w = 2 * np.pi * f
        blocks.append(np.array([[0.0, 1.0], [-(w**2), -2 * 0.03 * w]]))
    Ac = scipy.linalg.block_diag(*blocks)
    Bc = np.zeros((n, 3))
    for i in range(3):
        Bc[2 * i + 1, i] = 1.0
    C = np.array([[1.0, 0, 0.5, 0, 0.2, 0], [0.3, 0, 1.0, 0, 0.4, 0], [0.2, 0, 0.3, 0, 1.0, 0]])
    sys = scipy.signal.StateSpace(Ac, Bc, C, np.zeros((3, 3))).to_discrete(1 / FS_HZ)
    return sys


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rng = np.random.default_rng(11)
    n = int(300 * FS_HZ)
    u = rng.normal(size=(n, 3))
    _, y, _ = scipy.signal.dlsim(_plant(), u)
    y = y + 1e-3 * np.std(y) * rng.normal(size=y.shape)
    path = tmp_path_factory.mktemp("rec") / "three_coils.mcap"
    with RecordingWriter(path, suspension="WE", sample_rate_hz=FS_HZ) as w:
        w.write_block(
            1_700_000_000_000_000_000,
            {name: u[:, i] for i, name in enumerate(DRIVES)}
            | {name: y[:, i] for i, name in enumerate(("xLvdt", "zLvdt", "tyLvdt"))},
        )
    return path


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


def _identify(c: TestClient, rec: str, inputs: list[str] | None) -> dict[str, Any]:
    body = {"recordings": [rec], "inputs": inputs, "order": 6}
    r = c.post("/api/identifications", json=body)
    assert r.status_code == 202, r.text
    t0 = time.monotonic()
    while time.monotonic() - t0 < 240:
        job: dict[str, Any] = c.get(f"/api/identifications/{r.json()['id']}").json()
        if job["state"] in ("done", "failed"):
            assert job["state"] == "done", job
            return job
        time.sleep(0.1)
    raise AssertionError("the identification never ended")


@pytest.mark.slow  # two identification jobs, each in a spawned process
@pytest.mark.parametrize(
    "inputs", [None, ["zCorr", "tyCorr", "xCorr"]], ids=["dashboard-default", "given"]
)
def test_model_inputs_keep_the_order_given(
    server: TestClient, recording: Path, inputs: list[str] | None
) -> None:
    r = server.post("/api/recordings", files={"file": (recording.name, recording.read_bytes())})
    assert r.status_code == 201, r.text
    assert r.json()["signals"][:3] == list(DRIVES)  # the recording's own order
    job = _identify(server, r.json()["id"], inputs)
    want = inputs or list(DRIVES)
    summary = server.get(f"/api/models/{job['model']}").json()["summary"]
    assert summary["inputs"] == want
    resp = server.get(f"/api/models/{job['model']}/response", params={"n": 400}).json()
    assert resp["inputs"] == want
    f = np.array(resp["freq_hz"])
    H = np.hypot(np.array(resp["response"]["re"]), np.array(resp["response"]["im"]))
    for j, name in enumerate(want):
        peak_hz = f[np.argmax(H[:, j, :].sum(axis=0))]
        assert peak_hz == pytest.approx(DRIVES[name], rel=0.05), (name, peak_hz)
