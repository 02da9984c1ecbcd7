"""The external contract, pinned: the OpenAPI schema and the websocket-message schema.

A change to either is a change of the contract and must be deliberate. Regenerate with

    MODESCOPE_UPDATE_SNAPSHOTS=1 .venv/bin/pytest tests/contract/test_snapshots.py

and commit the new ``openapi.json`` / ``messages.schema.json`` with a message saying why.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from server.app import create_app
from server.messages import message_schema
from server.settings import Settings

HERE = Path(__file__).resolve().parent
UPDATE = os.environ.get("MODESCOPE_UPDATE_SNAPSHOTS") == "1"


def _check(name: str, current: dict[str, Any]) -> None:
    path = HERE / name
    text = json.dumps(current, indent=1, sort_keys=True) + "\n"
    if UPDATE or not path.exists():
        path.write_text(text)
    assert json.loads(path.read_text()) == json.loads(text), (
        f"{name} changed: if deliberate, regenerate with MODESCOPE_UPDATE_SNAPSHOTS=1 "
        "(see this module's docstring)"
    )


@pytest.fixture(scope="module")
def openapi(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    app = create_app(Settings(data_dir=tmp_path_factory.mktemp("data"), demo=False))
    return app.openapi()


def test_openapi_snapshot(openapi: dict[str, Any]) -> None:
    _check("openapi.json", openapi)


def test_message_schema_snapshot() -> None:
    _check("messages.schema.json", message_schema())


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("get", "/api/health"),
        ("post", "/api/models"),
        ("get", "/api/models"),
        ("get", "/api/models/{model_id}"),
        ("delete", "/api/models/{model_id}"),
        ("post", "/api/recordings"),
        ("get", "/api/recordings"),
        ("post", "/api/references"),
        ("get", "/api/references"),
        ("get", "/api/references/{reference_id}"),
        ("delete", "/api/references/{reference_id}"),
        ("get", "/api/models/{model_id}/compare"),
        ("post", "/api/identifications"),
        ("get", "/api/identifications/{job_id}"),
        ("post", "/api/sessions"),
        ("get", "/api/sessions/{session_id}"),
        ("post", "/api/sessions/{session_id}/control"),
        ("delete", "/api/sessions/{session_id}"),
        ("get", "/api/sessions/{session_id}/alarms"),
        ("post", "/api/sessions/{session_id}/alarms/{alarm_id}/ack"),
        ("get", "/api/sessions/{session_id}/trends"),
    ],
)
def test_every_contract_endpoint_is_documented(
    openapi: dict[str, Any], method: str, path: str
) -> None:
    op = openapi["paths"][path][method]
    assert op.get("summary")
    assert op.get("description")


def test_message_types_of_the_contract() -> None:
    schema = message_schema()
    types = {
        d["properties"]["type"]["const"]
        for d in schema["$defs"].values()
        if "type" in d.get("properties", {})
    }
    assert {"status", "modes", "bode", "hsv", "alarm"} <= types
