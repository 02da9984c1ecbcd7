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

import pytest
from conftest import TOKEN, LiveServer

HERE = Path(__file__).resolve().parent
EXAMPLES = int(os.environ.get("MODESCOPE_SCHEMATHESIS_EXAMPLES", "15"))


@pytest.mark.slow
def test_schemathesis_finds_no_contract_failure(live: LiveServer, tmp_path: Path) -> None:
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
    assert "21/21" in out, out[-4000:]  # every operation of the document was selected
    # every generated case passed every check (the summary's own count)
    counts = re.search(r"(\d+) generated, (\d+) passed", out)
    assert counts is not None, out[-4000:]
    assert int(counts[1]) == int(counts[2]) > 20 * EXAMPLES, out[-4000:]
