"""A model downloaded from ``GET /api/models/{id}`` uploads again as it is (issue 15).

The answer of a fetch (``{"id", "document", "summary"}``) is what an operator saves; posted
back, as a JSON body or as a ``.json`` file, it gives the same model: the same matrices, the
same summary (but the id), and an identified model keeps how its order was chosen. The
summary's OpenAPI schema names every field the server answers.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from srv_helpers import model_document

MATRICES = ("A", "B", "C", "D", "K", "noise_covariance")
IDENT = {
    "singular_values": [9.0, 5.0, 2.0, 1.0, 0.01, 0.005],
    "order_reason": "the largest gap in the singular values",
    "identified_from": ["exc_xCorr"],
}


def _same_model(a: dict[str, Any], b: dict[str, Any]) -> None:
    for k in MATRICES:
        np.testing.assert_array_equal(a["document"][k], b["document"][k], err_msg=k)
    for k in ("name", "suspension", "sample_rate_hz", "inputs", "outputs", "format"):
        assert a["document"][k] == b["document"][k], k
    assert {**a["summary"], "id": ""} == {**b["summary"], "id": ""}


def _stored(client: TestClient) -> dict[str, Any]:
    doc = {**model_document(), "inputs": ["zCorr"], "name": "round trip"}
    r = client.post("/api/models", json=doc)
    assert r.status_code == 201, r.text
    got = client.get(f"/api/models/{r.json()['id']}")
    assert got.status_code == 200
    body: dict[str, Any] = got.json()
    return body


@pytest.mark.parametrize("how", ["json-body", "json-file"])
def test_a_fetched_model_uploads_again_as_it_is(client: TestClient, how: str) -> None:
    first = _stored(client)
    text = json.dumps(first)
    if how == "json-body":
        r = client.post("/api/models", content=text, headers={"content-type": "application/json"})
    else:
        r = client.post(
            "/api/models", files={"file": ("model.json", text.encode(), "application/json")}
        )
    assert r.status_code == 201, r.text
    assert r.json()["id"] != first["id"]
    again = client.get(f"/api/models/{r.json()['id']}").json()
    _same_model(first, again)
    assert again["summary"]["inputs"] == ["zCorr"]
    # and the second download uploads again too
    r3 = client.post("/api/models", json=again)
    assert r3.status_code == 201, r3.text
    _same_model(first, client.get(f"/api/models/{r3.json()['id']}").json())


def test_an_identified_model_keeps_how_its_order_was_chosen(client: TestClient) -> None:
    hub = client.app.state.hub  # type: ignore[attr-defined]
    from server.services.models import parse_document

    entry = hub.models.add(parse_document(model_document()), extra=IDENT)
    first = client.get(f"/api/models/{entry.id}").json()
    assert {k: first["summary"][k] for k in IDENT} == IDENT
    r = client.post("/api/models", json=first)
    assert r.status_code == 201, r.text
    assert {k: r.json()[k] for k in IDENT} == IDENT
    _same_model(first, client.get(f"/api/models/{r.json()['id']}").json())


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ({"id": "x", "document": [1, 2]}, "document must be a model document"),
        ({"id": "x", "document": {"format": "modescope.model/1"}}, "lacks sample_rate_hz"),
        ({"document": model_document(), "summary": "no"}, "summary must be a JSON object"),
    ],
)
def test_a_broken_download_is_refused_naming_the_part(
    client: TestClient, body: dict[str, Any], words: str
) -> None:
    r = client.post("/api/models", json=body)
    assert r.status_code == 422, r.text
    assert words in r.json()["detail"]


def test_the_summary_schema_names_what_the_server_answers(client: TestClient) -> None:
    hub = client.app.state.hub  # type: ignore[attr-defined]
    from server.services.models import parse_document

    entry = hub.models.add(parse_document(model_document()), extra=IDENT)
    answered = client.get("/api/models").json()[0]
    schemas = client.get("/openapi.json").json()["components"]["schemas"]
    props = schemas["ModelSummary"]["properties"]
    assert set(answered) <= set(props), set(answered) - set(props)
    for k in ("inputs", "outputs", "stable", "singular_values", "order_reason"):
        assert k in schemas["ModelSummary"]["properties"], k
    assert {"inputs", "outputs", "stable", "sample_rate_hz"} <= set(
        schemas["ModelSummary"]["required"]
    )
    assert answered["id"] == entry.id
    assert set(schemas["ModeEntry"]["properties"]) >= set(answered["modes"][0])


def test_health_advertises_the_upload_limit(client: TestClient) -> None:
    limit = client.app.state.hub.settings.max_upload_bytes  # type: ignore[attr-defined]
    h = client.get("/api/health").json()
    assert h["max_upload_bytes"] == limit == 200_000
    too_big = b"\0" * (limit + 70_000)
    r = client.post("/api/recordings", files={"file": ("big.mcap", too_big)})
    assert r.status_code == 413  # what the dashboard spares the operator from waiting for
