"""Server settings from the environment (prefix ``MODESCOPE_``), never read at import time."""

from __future__ import annotations

import ipaddress
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["Settings", "is_loopback"]


def is_loopback(host: str) -> bool:
    """Return True when ``host`` names only this machine (``localhost``, 127/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Settings(BaseSettings):
    """Everything the server can be told, each overridable by ``MODESCOPE_<NAME>``.

    Build one with ``Settings()`` (reads the environment) or ``Settings(data_dir=...)``
    in tests; :func:`server.app.create_app` takes it as an argument.
    """

    model_config = SettingsConfigDict(env_prefix="MODESCOPE_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    data_dir: Path = Path("modescope-data")
    token: str | None = None
    max_upload_bytes: int = Field(512 * 1024 * 1024, gt=0)
    max_model_order: int = Field(200, gt=0)
    max_sessions: int = Field(8, gt=0)
    max_clients_per_session: int = Field(64, gt=0)
    client_queue_frames: int = Field(256, gt=0)
    demo: bool = True
    demo_speed: float = Field(
        120.0,
        ge=0,
        description="Replay speed of the demo: 120 shows the 2-hour drift session in 1 minute.",
    )
    demo_fast_start: bool = Field(
        True,
        description="Replay the demo as fast as possible until its first alarm fires, then at "
        "demo_speed (a first start shows an alarm within a minute also on a loaded machine).",
    )
    worker: Literal["process", "thread"] = "process"
    worker_processes: int = Field(
        2,
        gt=0,
        description="Worker processes the sessions' observers run in; more sessions share "
        "them (a process per session did not scale to a fleet on 2 cores).",
    )
    tick_s: float = Field(0.1, gt=0, description="Wall-clock period of the replay loop.")
    frame_interval_s: float = Field(
        0.05,
        ge=0,
        description="Least wall time between two modes (or health) frames of one model: "
        "faster ones are coalesced, the newest kept (0: every block's frame is sent).",
    )
    block_s: float = Field(1.0, gt=0, description="Session time per observer block.")
    tracking_window_s: float = Field(
        900.0,
        gt=0,
        description="Longest tracking window (the IP modes'); the input-output tracker "
        "needs no more than 900 s, and a shorter window detects sooner.",
    )
    tracking_step_s: float = Field(
        30.0, gt=0, description="Least interval between two tracked estimates of a mode."
    )
    reference_period_s: float = Field(
        900.0,
        ge=0,
        description="Session time whose tracked modes calibrate the alarms (a full IP window).",
    )
