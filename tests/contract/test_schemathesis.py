"""The OpenAPI document is the API: schemathesis against a real uvicorn, 0 failures.

``st run --checks all`` generates requests from ``/openapi.json`` (examples at the
schema's edges, random ones, and stateful sequences that follow the inferred links) and
checks every answer: no 5xx, every status and body documented, schema-invalid requests
refused, schema-valid ones accepted (but for the uploads that ``schemathesis.toml`` beside
this file names, with its reason), 405 with an ``Allow`` header for any other method.
The number of examples per operation is bounded (about 40 s on two shared cores) and the
seed fixed, so a failure reproduces; raise ``MODESCOPE_SCHEMATHESIS_EXAMPLES`` to search
wider by hand.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import httpx
import numpy as np
import pytest
from live_server import TOKEN, LiveServer
from srv_helpers import model_document, simulate_plant

from recordings import RecordingWriter

HERE = Path(__file__).resolve().parent
EXAMPLES = int(os.environ.get("MODESCOPE_SCHEMATHESIS_EXAMPLES", "10"))


def _seed(live: LiveServer, tmp_path: Path) -> None:
    """A stored model and a short recording, so the generated sequences reach real ones.

    The stateful phase finds their ids in the list answers and follows the links from
    there (sessions created, controlled, their alarms and trends read, deleted).
    """
    rec = tmp_path / "seed.mcap"
    d = simulate_plant(120.0, seed=11)
    n = d["xCorr"].size
    with RecordingWriter(rec, suspension="WE", sample_rate_hz=10.0) as w:
        w.write_block(
            1_700_000_000_000_000_000,
            {
                "xCorr": d["xCorr"],
                "zCorr": np.zeros(n),
                "tyCorr": np.zeros(n),
                "xLvdt": d["xLvdt"],
                "zLvdt": d["zLvdt"],
                "tyLvdt": np.zeros(n),
            },
        )
    with httpx.Client(base_url=live.base, headers=live.auth) as c:
        assert c.post("/api/models", json=model_document()).status_code == 201
        files = {"file": ("seed.mcap", rec.read_bytes())}
        assert c.post("/api/recordings", files=files).status_code == 201


@pytest.mark.slow
def test_schemathesis_finds_no_contract_failure(live: LiveServer, tmp_path: Path) -> None:
    _seed(live, tmp_path)
    st = Path(sys.executable).with_name("st")
    cmd = [
        str(st),
        "--config-file",
        str(HERE / "schemathesis.toml"),
        "--no-color",
        "run",
        f"{live.base}/openapi.json",
        "--checks",
        "all",
        "--max-examples",
        str(EXAMPLES),
        "--seed",
        "1",
        "--workers",
        "1",
        "--generation-database",
        "none",
        "--request-timeout",
        "20",
        "--header",
        f"Authorization: Bearer {TOKEN}",
    ]
    proc = subprocess.run(
        cmd, cwd=tmp_path, capture_output=True, text=True, timeout=240, check=False
    )
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-12000:]
    paths = httpx.get(f"{live.base}/openapi.json").json()["paths"]
    n_ops = sum(len(ops) for ops in paths.values())
    assert n_ops >= 26  # the contract's 21 and the 5 of the references
    # every operation of the document was selected
    assert f"{n_ops}/{n_ops}" in out, out[-4000:]
    # every generated case passed every check (the summary's own count)
    counts = re.search(r"(\d+) generated, (\d+) passed", out)
    assert counts is not None, out[-4000:]
    assert int(counts[1]) == int(counts[2]) > 20 * EXAMPLES, out[-4000:]
