"""Fig. 6 of a model identified from the dashboard has its columns in the input order given to
identification (issue 15): they came out alphabetical (tyCorr, xCorr, zCorr).

The operator types the inputs in the identification form in a chosen order (zCorr, tyCorr,
xCorr: neither the alphabetical order nor the recording's xCorr, zCorr, tyCorr). Each coil
drives one mode of the plant alone, so the column a name heads must peak at its coil's mode
(the physics is the oracle for the names, as in tests/server/test_identify_order.py). Left
empty, the inputs are the recording's, in its order.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import scipy.linalg
import scipy.signal
from e2e_support import Page, Server, remove_model, upload_recording

from recordings import RecordingWriter

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

FS_HZ = 20.0
#: coil -> the frequency (Hz) of the one mode it drives, in the recording's order
DRIVES = {"xCorr": 0.4, "zCorr": 1.1, "tyCorr": 2.6}
#: the order the operator gives the identification
CHOSEN = ["zCorr", "tyCorr", "xCorr"]


def _plant() -> Any:
    """Three lightly damped modes, mode i driven by coil i alone, seen by all three LVDTs."""
    blocks = []
    for f in DRIVES.values():
        w = 2 * np.pi * f
        blocks.append(np.array([[0.0, 1.0], [-(w**2), -2 * 0.03 * w]]))
    n = 2 * len(DRIVES)
    Bc = np.zeros((n, 3))
    for i in range(3):
        Bc[2 * i + 1, i] = 1.0
    C = np.array([[1.0, 0, 0.5, 0, 0.2, 0], [0.3, 0, 1.0, 0, 0.4, 0], [0.2, 0, 0.3, 0, 1.0, 0]])
    Ac = scipy.linalg.block_diag(*blocks)
    return scipy.signal.StateSpace(Ac, Bc, C, np.zeros((3, 3))).to_discrete(1 / FS_HZ)


def _write(path: Path) -> Path:
    rng = np.random.default_rng(11)
    n = int(300 * FS_HZ)
    u = rng.normal(size=(n, 3))
    _, y, _ = scipy.signal.dlsim(_plant(), u)
    y = y + 1e-3 * np.std(y) * rng.normal(size=y.shape)
    with RecordingWriter(path, suspension="WE", sample_rate_hz=FS_HZ) as w:
        w.write_block(
            1_700_000_000_000_000_000,
            {name: u[:, i] for i, name in enumerate(DRIVES)}
            | {name: y[:, i] for i, name in enumerate(("xLvdt", "zLvdt", "tyLvdt"))},
        )
    return path


@pytest.fixture(scope="module")
def recording(server: Server, tmp_path_factory: pytest.TempPathFactory) -> str:
    rec = upload_recording(server, _write(tmp_path_factory.mktemp("fig6") / "coils-z-ty-x.mcap"))
    signals = server.http.get("/api/recordings").json()
    mine = next(r for r in signals if r["id"] == rec)
    assert mine["signals"][:3] == list(DRIVES)  # the recording's own order
    return rec


@pytest.fixture
def identified(server: Server) -> Iterator[list[str]]:
    """The models the test identifies, deleted afterwards (the e2e server is shared)."""
    made: list[str] = []
    yield made
    for mid in made:
        remove_model(server, mid)


def test_fig6_columns_follow_the_input_order_given_to_an_identification_from_the_dashboard(
    dashboard: Page, server: Server, recording: str, identified: list[str]
) -> None:
    p = dashboard.page
    p.reload()  # the recording list is read at load
    p.wait_for_selector("body[data-ready='1']")
    p.select_option("[data-testid=ident-recordings]", [recording])
    p.fill("#ident-order", "6")
    p.fill("[data-testid=ident-inputs]", ", ".join(CHOSEN))
    p.click("[data-testid=ident-start]")
    p.locator("[data-testid=ident-msg].ok").wait_for(timeout=240_000)
    mid = p.evaluate(
        "() => document.querySelector('[data-testid=model-list] tr.selected')?.dataset.model"
    )
    assert mid, "the identified model is not the one in focus"
    identified.append(mid)
    assert server.http.get(f"/api/models/{mid}").json()["summary"]["inputs"] == CHOSEN
    # Fig. 6 of the model in focus: one column per input, headed by its name, in that order.
    p.wait_for_function(
        """() => {
            const g = document.querySelector("[data-testid=modal-plot]");
            return g && g.layout && g.layout.xaxis3 && (g.data || []).length >= 9;
        }"""
    )
    fig: dict[str, Any] = p.evaluate(
        """() => {
        const g = document.querySelector("[data-testid=modal-plot]");
        const axes = ["xaxis", "xaxis2", "xaxis3"];
        const ids = ["x", "x2", "x3"];
        return {
            titles: axes.map((a) => g.layout[a].title.text),
            columns: ids.map((id) => g.data.filter((t) => (t.xaxis || "x") === id)
                .map((t) => ({x: t.x, y: t.y}))),
        };
    }"""
    )
    assert fig["titles"] == [f"{name} · f / Hz" for name in CHOSEN]
    # The oracle for the names: the strongest modal response of a column peaks at the mode
    # its coil drives.
    for name, column in zip(CHOSEN, fig["columns"], strict=True):
        assert len(column) == 3, (name, len(column))
        best = max(column, key=lambda t: max(v for v in t["y"] if v is not None))
        y = np.array([np.nan if v is None else v for v in best["y"]])
        peak_hz = best["x"][int(np.nanargmax(y))]
        assert peak_hz == pytest.approx(DRIVES[name], rel=0.05), (name, peak_hz)
    dashboard.screenshot("fig6-input-order")
    assert [e for e in dashboard.errors if "Failed to load resource" not in e] == []
