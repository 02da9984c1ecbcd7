"""What the OpenAPI document promises, checked against the app in milliseconds.

The schemathesis run (test_schemathesis.py) searches; these pin the rules it found
broken: error bodies are ``{"detail": str}`` everywhere, a JSON body can answer 400,
the configured order limit is in the document, and 405 answers carry ``Allow``.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import Settings

ERROR = {"$ref": "#/components/schemas/ErrorBody"}


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    settings = Settings(data_dir=tmp_path, demo=False, worker="thread", max_model_order=50)
    with TestClient(create_app(settings)) as c:
        yield c


def _operations(doc: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    for path, ops in doc["paths"].items():
        for method, op in ops.items():
            yield path, method, op


def test_every_error_answer_is_a_sentence(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    assert "HTTPValidationError" not in doc["components"]["schemas"]
    for path, method, op in _operations(doc):
        for status, resp in op["responses"].items():
            if status.startswith(("4", "5")):
                schema = resp["content"]["application/json"]["schema"]
                assert schema == ERROR, (method, path, status)
        has_input = op.get("parameters") or op.get("requestBody")
        assert ("422" in op["responses"]) == bool(has_input), (method, path)
        body = op.get("requestBody", {}).get("content", {})
        if "application/json" in body:
            assert "400" in op["responses"], (method, path)
    r = client.get("/api/models/x/response", params={"n": "many"})
    assert r.status_code == 422
    assert isinstance(r.json()["detail"], str)
    assert "n" in r.json()["detail"]


def test_the_order_limit_of_this_server_is_in_its_document(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    order = doc["components"]["schemas"]["IdentificationRequest"]["properties"]["order"]
    assert {"type": "integer", "exclusiveMinimum": 0, "maximum": 50} in order["anyOf"]
    r = client.post("/api/identifications", json={"recordings": ["r"], "order": 51})
    assert r.status_code == 422
    assert r.json()["detail"] == "order 51 is above this server's limit of 50"
    # within the limit the request goes on to look the recording up
    r = client.post("/api/identifications", json={"recordings": ["r"], "order": 50})
    assert r.status_code == 404


def test_the_model_document_schema_requires_what_the_observer_requires(
    client: TestClient,
) -> None:
    doc = client.get("/openapi.json").json()
    body = doc["paths"]["/api/models"]["post"]["requestBody"]["content"]["application/json"]
    # a document, or what GET /api/models/{id} answers with the document inside (issue 15)
    schema, detail = body["schema"]["anyOf"]
    assert detail["required"] == ["document"]
    assert detail["properties"]["document"] == schema
    assert schema["required"] == ["sample_rate_hz", "A", "B", "C"]
    assert [b["required"] for b in schema["anyOf"]] == [
        ["K", "noise_covariance"],
        ["process_noise", "measurement_noise"],
    ]
    r = client.post("/api/models", json={"sample_rate_hz": 10.0})
    assert r.status_code == 422
    assert r.json()["detail"] == "the model document lacks A, B, C"


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("GET", "/api/identifications", "POST"),
        ("PUT", "/api/models/abc", "DELETE, GET"),
        ("OPTIONS", "/api/sessions/s1/control", "POST"),
        ("TRACE", "/api/health", "GET"),
        ("PATCH", "/api/models", "GET, POST"),
    ],
)
def test_405_names_every_method_of_the_path(
    client: TestClient, method: str, path: str, allow: str
) -> None:
    r = client.request(method, path)
    assert r.status_code == 405
    assert r.headers["allow"] == allow
    assert allow in r.json()["detail"]
    doc = client.get("/openapi.json").json()
    template = path.replace("abc", "{model_id}").replace("s1", "{session_id}")
    assert allow == ", ".join(sorted(m.upper() for m in doc["paths"][template]))


def test_unknown_paths_stay_404(client: TestClient) -> None:
    assert client.get("/api/nope").status_code == 404
    assert client.get("/api/models/a/b").status_code == 404
    # what no API path serves falls to the dashboard's static files, which take GET
    r = client.delete("/api/models/a/b")
    assert (r.status_code, r.headers["allow"]) == (405, "GET, HEAD")


def test_request_bodies_take_the_json_types_of_the_schema(client: TestClient) -> None:
    # lax parsing read false as a speed of 0 (schemathesis: schema-violating, accepted)
    r = client.post("/api/sessions/s1/control", json={"action": "speed", "speed": False})
    assert r.status_code == 422
    assert "speed" in r.json()["detail"]
    r = client.post("/api/sessions", json={"recording": "r", "loop": "yes"})
    assert r.status_code == 422
    # an int is a number: past validation, the unknown ids answer
    r = client.post("/api/sessions/s1/control", json={"action": "speed", "speed": 2})
    assert r.status_code == 404


def test_trend_series_names_follow_the_trend_store(client: TestClient) -> None:
    url = "/api/sessions/s1/trends"
    assert client.get(url, params={"series": "-0.06"}).status_code == 422
    for name in ("abc123/0/frequency_hz", "abc123/12/damping_ratio", "abc123/nis"):
        assert client.get(url, params={"series": name}).status_code == 404, name
