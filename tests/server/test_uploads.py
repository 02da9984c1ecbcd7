"""The upload routes read their form alike: a missing file part, a file where text goes."""

from __future__ import annotations

import pytest
from fastapi.testclient import TestClient

ROUTES = ["/api/references", "/api/recordings"]


@pytest.mark.parametrize("route", ROUTES)
def test_a_form_without_the_file_part_is_a_400(client: TestClient, route: str) -> None:
    r = client.post(route, files={"other": ("x.bin", b"abc")}, data={"suspension": "WE"})
    assert r.status_code == 400, r.json()
    assert r.json()["detail"] == "the multipart form has no file field named 'file'"


@pytest.mark.parametrize("route", ROUTES)
@pytest.mark.parametrize("field", ["suspension", "channels", "rate"])
def test_a_file_in_a_text_field_is_a_400(client: TestClient, route: str, field: str) -> None:
    """One file per form: a second file part is refused while the form is parsed."""
    r = client.post(route, files={"file": ("a.xml", b"<x/>"), field: ("f.txt", b"WE")})
    assert r.status_code == 400, r.json()
    assert "Maximum number of files is 1" in r.json()["detail"]
    assert client.get(route).json() == []


def test_a_rate_that_is_not_a_number_is_a_422(client: TestClient) -> None:
    r = client.post(
        "/api/recordings",
        files={"file": ("a.csv", b"t\n")},
        data={"suspension": "WE", "rate": "fast"},
    )
    assert r.status_code == 422
    assert "rate is 'fast': it must be a number of Hz" in r.json()["detail"]


@pytest.mark.parametrize("route", ["/api/references"])
def test_a_file_part_above_the_limit_under_the_declared_slack_is_a_413(
    client: TestClient, route: str
) -> None:
    """The declared length passes the pre-check (64 KiB of framing slack); the read does not."""
    data = b" " * 210_000  # the test server's limit is 200 000 bytes
    r = client.post(route, files={"file": ("big.xml", data)}, data={"suspension": "WE"})
    assert r.status_code == 413, r.json()
    assert r.json()["detail"] == "the upload exceeds this server's limit of 200000 bytes"
    assert client.get(route).json() == []
