"""An independent implementation reads our files: the TypeScript @mcap/core under node.

``make test`` installs it (``npm ci`` in tests/node via the Makefile's node-deps target).
Under CI (``CI=true``) a missing installation fails the test instead of skipping it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from recordings import RecordingWriter, open_recording, simulate_experiment, superattenuator_plant
from recordings.sim import write_simulation

HERE = Path(__file__).resolve().parent
FIXTURES = HERE.parent / "recordings" / "fixtures"
T0_NS = 1_767_225_600_000_000_000


def _node_ready() -> str:
    node = shutil.which("node")
    problem = None
    if node is None:
        problem = "node is not installed"
    elif not (HERE / "node_modules" / "@mcap" / "core").is_dir():
        problem = "tests/node/node_modules is missing: run `make node-deps` (npm ci in tests/node)"
    if problem is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(problem)
        pytest.skip(problem)
    assert node is not None
    return node


def _read(path: Path) -> dict[str, Any]:
    node = _node_ready()
    proc = subprocess.run(
        [node, str(HERE / "read_mcap.mjs"), str(path)],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    out: dict[str, Any] = json.loads(proc.stdout)
    return out


def _compare(path: Path, ts: dict[str, Any]) -> None:
    rec = open_recording(path)
    assert ts["chunkCompression"] == ["zstd"]
    assert int(ts["statistics"]["messageCount"]) == rec.message_count
    assert int(ts["statistics"]["start"]) == rec.start_ns
    assert {c["topic"] for c in ts["channels"]} == set(rec.topics)
    for c in ts["channels"]:
        assert c["messageEncoding"] == "json"
    for s in ts["schemas"]:
        assert s["encoding"] == "jsonschema"
        assert s["schema"]["type"] == "object"
        assert "timestamp" in s["schema"]["properties"]
    session = [m["metadata"] for m in ts["metadata"] if m["name"] == "modescope.session"]
    assert session == [rec.metadata]
    for topic, t in ts["topics"].items():
        assert t["timestampMismatch"] == 0, topic
        if topic == "/modescope/alarms":
            assert [m["alarm"]["kind"] for m in t["messages"]] == [a["kind"] for a in rec.alarms()]
            continue
        fields = [k for k in t["messages"][0] if k != "timestamp"]
        suspension = topic.split("/")[1]
        names = [f if f in rec.signals else f"{suspension}/{f}" for f in fields]
        t_s, data = rec.read(names)
        theirs = np.array([[m[f] for m in t["messages"]] for f in fields], dtype=np.float64)
        np.testing.assert_array_equal(theirs, data)
        their_t = (np.array([int(x) for x in t["logTimes"]]) - rec.start_ns) * 1e-9
        np.testing.assert_allclose(their_t, t_s, atol=1e-9)
    assert [a["name"] for a in ts["attachments"]] == [a.name for a in rec.attachments]
    for a in ts["attachments"]:
        assert json.loads(a["text"]) == rec.model_document()
    assert ts["records"]["Footer"] == 1


@pytest.mark.parametrize("name", ["tiny_we", "two_suspensions"])
def test_mcap_core_reads_the_golden_fixtures(name: str) -> None:
    path = FIXTURES / f"{name}.mcap"
    _compare(path, _read(path))


def test_mcap_core_reads_a_fresh_recording(tmp_path: Path) -> None:
    path = tmp_path / "fresh.mcap"
    rng = np.random.default_rng(3)
    sig = {
        k: rng.standard_normal(240) * 1e-6
        for k in ("xCorr", "zCorr", "tyCorr", "xLvdt", "zLvdt", "tyLvdt")
    }
    with RecordingWriter(
        path, suspension="WE", sample_rate_hz=50, metadata={"excitation": "none"}
    ) as w:
        w.write_block(T0_NS, sig)
        w.attach_model({"format": "modescope.model/1", "A": [[0.25]]})
        w.log_alarm(
            T0_NS + 2 * 10**9, {"kind": "no_data", "state": "firing", "severity": "INVALID"}
        )
    _compare(path, _read(path))


def test_mcap_core_reads_a_simulated_experiment(tmp_path: Path) -> None:
    sim = simulate_experiment(superattenuator_plant(1), "tyCorr", 12, seed=4)
    path, _ = write_simulation(sim, tmp_path / "sim.mcap")
    _compare(path, _read(path))


@pytest.mark.parametrize("name", ["truncated", "bad_crc"])
def test_mcap_core_also_refuses_our_damaged_fixtures(name: str) -> None:
    node = _node_ready()
    proc = subprocess.run(
        [node, str(HERE / "read_mcap.mjs"), str(FIXTURES / f"{name}.mcap")],
        capture_output=True,
        text=True,
        check=False,
        timeout=120,
    )
    assert proc.returncode == 1
    assert "read_mcap.mjs:" in proc.stderr


def test_missing_install_fails_under_ci(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Under CI a missing node_modules is a failure, never a quiet skip."""
    import sys

    module = sys.modules[__name__]
    monkeypatch.setattr(module, "HERE", tmp_path)
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="node_modules is missing"):
        _node_ready()
    monkeypatch.setenv("CI", "false")
    with pytest.raises(pytest.skip.Exception):
        _node_ready()
