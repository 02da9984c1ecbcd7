"""Websockets: ``/ws/sessions/{id}`` (frames out) and ``/ws/ingest/{suspension}`` (data in)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from ..auth import check_token
from ..services.errors import InvalidInputError, ServiceError
from ..services.fleet import check_suspension_name
from ._deps import HubDep

router = APIRouter(tags=["websockets"])
log = logging.getLogger("modescope.ws")

MAX_INGEST_SAMPLES = 100_000


@router.websocket("/ws/sessions/{session_id}")
async def session_stream(ws: WebSocket, session_id: str, hub: HubDep) -> None:
    """Stream a session's frames (see ``server.messages``) to one client."""
    await ws.accept()
    try:
        sess = hub.sessions.get(session_id)
        client = sess.fanout.add()
    except ServiceError as exc:
        await ws.close(code=4404 if exc.status == 404 else 4409, reason=_reason(str(exc)))
        return
    try:
        for text in sess.greeting():
            await ws.send_text(text)
        sender = asyncio.create_task(sess.fanout.pump(client, ws.send_text))
        receiver = asyncio.create_task(_drain(ws))
        done, pending = await asyncio.wait({sender, receiver}, return_when=asyncio.FIRST_COMPLETED)
        for task in pending:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        for task in done:  # retrieved, so no "Task exception was never retrieved"
            err = None if task.cancelled() else task.exception()
            if err is not None:
                log.debug("session %s: a client's stream ended (%r)", session_id, err)
    except (WebSocketDisconnect, RuntimeError, OSError) as exc:
        log.debug("session %s: a client went away (%r)", session_id, exc)
    finally:
        sess.fanout.remove(client)
        with contextlib.suppress(Exception):
            await ws.close()


async def _drain(ws: WebSocket) -> None:
    """Read (and ignore) what the client sends, to notice it leaving."""
    with contextlib.suppress(WebSocketDisconnect):
        while True:
            msg = await ws.receive()
            if msg.get("type") == "websocket.disconnect":
                return


def _reason(text: str) -> str:
    """``text`` cut to what a close frame carries (123 bytes of UTF-8, a few spare)."""
    return text.encode()[:120].decode(errors="ignore")


def _frame_error(data: object) -> str | None:
    if not isinstance(data, dict):
        return "an ingest frame must be a JSON object"
    fs = data.get("sample_rate_hz")
    if not isinstance(fs, int | float) or not math.isfinite(fs) or fs <= 0:
        return "sample_rate_hz must be a positive number"
    sig = data.get("signals")
    if not isinstance(sig, dict) or not sig:
        return "signals must be an object of name -> list of numbers"
    lengths = set()
    for k, v in sig.items():
        if not isinstance(v, list) or not all(isinstance(x, int | float) for x in v):
            return f"signal {k!r} must be a list of numbers"
        lengths.add(len(v))
    if len(lengths) != 1:
        return "every signal of a frame must have the same number of samples"
    if lengths.pop() > MAX_INGEST_SAMPLES:
        return f"a frame holds at most {MAX_INGEST_SAMPLES} samples per signal"
    return None


@router.websocket("/ws/ingest/{suspension}")
async def ingest(ws: WebSocket, suspension: str, hub: HubDep) -> None:
    """Feed live data into the live session of ``suspension``.

    Each text frame: ``{"t0": unix_s, "sample_rate_hz": 50, "signals": {"xLvdt": [...]}}``.
    The server answers each frame with ``{"ok": true, "session": id, "position_s": ...}``
    or ``{"ok": false, "detail": "..."}``. A name that cannot be a suspension's (see
    :func:`~server.services.fleet.check_suspension_name`) is answered once with
    ``{"ok": false, "detail"}`` and the socket closed with 1008, before anything is made.
    """
    await ws.accept()
    try:
        check_token(hub.settings, ws.headers.get("authorization"))
    except ServiceError as exc:
        await ws.close(code=4401, reason=_reason(str(exc)))
        return
    try:
        check_suspension_name(suspension)
    except InvalidInputError as exc:
        await ws.send_text(json.dumps({"ok": False, "detail": str(exc)}))
        await ws.close(code=1008, reason=_reason(str(exc)))
        return
    try:
        while True:
            text = await ws.receive_text()
            try:
                data = json.loads(text)
            except json.JSONDecodeError as exc:
                await ws.send_text(json.dumps({"ok": False, "detail": f"not JSON: {exc}"}))
                continue
            err = _frame_error(data)
            if err is not None:
                await ws.send_text(json.dumps({"ok": False, "detail": err}))
                continue
            try:
                sess = await hub.sessions.live(
                    suspension, float(data["sample_rate_hz"]), list(data["signals"])
                )
                await sess.ingest(data["signals"])
            except ServiceError as exc:
                await ws.send_text(json.dumps({"ok": False, "detail": str(exc)}))
                continue
            await ws.send_text(
                json.dumps({"ok": True, "session": sess.id, "position_s": sess.position_s})
            )
    except WebSocketDisconnect:
        return
