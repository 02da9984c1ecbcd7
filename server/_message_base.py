"""The base of every websocket frame (:mod:`server.messages`): version, sequence, time."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

__all__ = ["VERSION", "Num", "_Frame"]

VERSION: Literal[1] = 1

Num = float | None
"""A number that may be missing (NaN/inf are written as ``null``)."""


class _Frame(BaseModel):
    model_config = ConfigDict(frozen=True, ser_json_inf_nan="null")

    v: Literal[1] = VERSION
    seq: int = Field(0, description="Session stream sequence number, +1 per frame.")
    t: float = Field(description="Session time in seconds.")
    session: str = ""
