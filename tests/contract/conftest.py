"""A real uvicorn server on a free loopback port, in a thread, for the contract checks."""

from __future__ import annotations

import socket
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import uvicorn

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "server"))

from live_server import TOKEN, LiveServer

from server.app import create_app
from server.settings import Settings


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveServer]:
    port = _free_port()
    settings = Settings(
        data_dir=tmp_path_factory.mktemp("live"),
        demo=False,
        worker="thread",
        token=TOKEN,
        max_upload_bytes=2_000_000,
        port=port,
    )
    app = create_app(settings)
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="on")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    t0 = time.monotonic()
    while not server.started:
        if time.monotonic() - t0 > 30 or not thread.is_alive():
            raise RuntimeError("uvicorn did not start")
        time.sleep(0.02)
    yield LiveServer(
        f"http://127.0.0.1:{port}",
        f"ws://127.0.0.1:{port}",
        {"Authorization": f"Bearer {TOKEN}"},
        app,
    )
    server.should_exit = True
    thread.join(timeout=10)
