"""A browser tab closed mid-stream, against a real uvicorn: quiet, and the others go on."""

from __future__ import annotations

import base64
import gc
import json
import logging
import os
import socket
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from live_server import LiveServer
from srv_helpers import model_document
from test_live_server import _mcap
from websockets.sync.client import connect


class _Records(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@pytest.fixture
def warnings_logged() -> Iterator[list[logging.LogRecord]]:
    handler = _Records()
    loggers = [logging.getLogger(n) for n in ("", "asyncio", "uvicorn", "uvicorn.error")]
    for lg in loggers:
        lg.addHandler(handler)
    yield handler.records
    for lg in loggers:
        lg.removeHandler(handler)


def _abrupt_client(live: LiveServer, sid: str) -> None:
    """Open the session's websocket by hand, read a little, then reset the connection."""
    host, port = live.base.removeprefix("http://").split(":")
    s = socket.create_connection((host, int(port)))
    key = base64.b64encode(os.urandom(16)).decode()
    s.sendall(
        (
            f"GET /ws/sessions/{sid} HTTP/1.1\r\nHost: {host}:{port}\r\n"
            "Upgrade: websocket\r\nConnection: Upgrade\r\n"
            f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n"
        ).encode()
    )
    assert s.recv(65536).startswith(b"HTTP/1.1 101")
    s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    s.close()  # an RST, no close frame: the tab is gone


def test_a_closed_tab_logs_nothing_and_the_others_keep_receiving(
    live: LiveServer, tmp_path: Path, warnings_logged: list[logging.LogRecord]
) -> None:
    with httpx.Client(base_url=live.base, headers=live.auth, timeout=30) as c:
        mcap = _mcap(tmp_path / "d.mcap", 1200.0, 5)
        rec = c.post("/api/recordings", files={"file": ("d.mcap", mcap)}).json()["id"]
        mid = c.post("/api/models", json=model_document()).json()["id"]
        sid = c.post("/api/sessions", json={"recording": rec, "models": [mid], "speed": 0}).json()[
            "id"
        ]
        with connect(f"{live.ws}/ws/sessions/{sid}") as ws:
            for k in range(16):  # tabs come and go while frames flow
                if k % 2:
                    _abrupt_client(live, sid)
                else:  # a tab closed the usual way: a close frame while frames flow
                    with connect(f"{live.ws}/ws/sessions/{sid}") as tab:
                        for _ in range(3):
                            tab.recv(timeout=10)
                time.sleep(0.02)
            t0 = time.monotonic()
            while True:  # the first pass ends
                assert time.monotonic() - t0 < 60, "the replay never finished"
                f = json.loads(ws.recv(timeout=30))
                if f["type"] == "status" and f["state"] == "finished":
                    break
            ctl = f"/api/sessions/{sid}/control"
            c.post(ctl, json={"action": "seek", "position_s": 0})
            c.post(ctl, json={"action": "play"})
            later = 0
            while later < 3:  # the remaining client gets the new pass's rows
                assert time.monotonic() - t0 < 60, "the remaining client stopped receiving"
                later += json.loads(ws.recv(timeout=30))["type"] == "modes"
        st = c.get(f"/api/sessions/{sid}").json()
        assert st["clients"] <= 1  # the closed tabs are forgotten
        c.delete(f"/api/sessions/{sid}")
    gc.collect()  # an unretrieved task exception is reported when the task is collected
    time.sleep(0.2)
    bad = [
        r
        for r in warnings_logged
        if "never retrieved" in r.getMessage()
        or "WebSocketDisconnect" in r.getMessage()
        or (r.exc_info and "Disconnect" in type(r.exc_info[1]).__name__)
    ]
    assert not bad, [r.getMessage() for r in bad]
