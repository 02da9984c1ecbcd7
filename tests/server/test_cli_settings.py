"""The serve command's guard, the settings' environment, the loopback test."""

from __future__ import annotations

import pytest

from server.cli import build_parser, main
from server.settings import Settings, is_loopback


def test_refuses_a_public_host_without_a_token(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("MODESCOPE_TOKEN", raising=False)
    assert main(["serve", "--host", "0.0.0.0", "--port", "1"]) == 2
    assert "MODESCOPE_TOKEN" in capsys.readouterr().err


def test_parser_has_serve_and_the_recordings_commands() -> None:
    args = build_parser().parse_args(["serve", "--port", "9000", "--data-dir", "/tmp/x"])
    assert args.port == 9000
    assert args.data_dir == "/tmp/x"
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert {"serve", "simulate", "info", "identify"} <= set(sub.choices)  # type: ignore[arg-type]


def test_settings_from_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MODESCOPE_TOKEN", "abc")
    monkeypatch.setenv("MODESCOPE_MAX_SESSIONS", "3")
    s = Settings()
    assert s.token == "abc"
    assert s.max_sessions == 3
    monkeypatch.setenv("MODESCOPE_MAX_SESSIONS", "0")
    with pytest.raises(ValueError, match="max_sessions"):
        Settings()


@pytest.mark.parametrize(
    ("host", "loop"),
    [
        ("127.0.0.1", True),
        ("localhost", True),
        ("::1", True),
        ("0.0.0.0", False),
        ("10.1.2.3", False),
        ("example.org", False),
    ],
)
def test_is_loopback(host: str, loop: bool) -> None:
    assert is_loopback(host) is loop
