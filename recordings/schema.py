"""The MCAP layout of the contract (section 1): topics, JSON schemas, metadata record.

One message per sample per topic, JSON encoded, with a ``timestamp: {sec, nsec}`` field
in the shape Foxglove recognises as a time (its ``time`` type), so Foxglove opens and plots
a recording written by modescope.
"""

from __future__ import annotations

from typing import Any, Final

import orjson

__all__ = [
    "ALARM_SCHEMA_NAME",
    "ALARM_TOPIC",
    "MODEL_MEDIA_TYPE",
    "SESSION_METADATA",
    "TOPICS",
    "TopicLayout",
    "alarm_schema",
    "field_topic",
    "schema_bytes",
    "signal_schema",
]

SESSION_METADATA: Final = "modescope.session"
ALARM_TOPIC: Final = "/modescope/alarms"
ALARM_SCHEMA_NAME: Final = "foxglove.Log"
MODEL_MEDIA_TYPE: Final = "application/json"


class TopicLayout:
    """One topic of a suspension: its suffix, schema name, fields and their units."""

    __slots__ = ("description", "fields", "schema_name", "suffix", "units")

    def __init__(
        self,
        suffix: str,
        schema_name: str,
        fields: tuple[str, ...],
        units: tuple[str, ...],
        description: str,
    ) -> None:
        self.suffix = suffix
        self.schema_name = schema_name
        self.fields = fields
        self.units = units
        self.description = description

    def topic(self, suspension: str) -> str:
        """Return the topic of this layout for suspension ``suspension`` (``/WE/lvdt``)."""
        return f"/{suspension}/{self.suffix}"


TOPICS: Final[tuple[TopicLayout, ...]] = (
    TopicLayout(
        "coils",
        "modescope.Coils",
        ("xCorr", "zCorr", "tyCorr"),
        ("N", "N", "N m"),
        "Virtual coil drives of the inverted-pendulum top ring (pinwheel actuators).",
    ),
    TopicLayout(
        "lvdt",
        "modescope.Lvdt",
        ("xLvdt", "zLvdt", "tyLvdt"),
        ("m", "m", "rad"),
        "Virtual LVDT readouts of the inverted-pendulum top ring.",
    ),
    TopicLayout(
        "accelerometers",
        "modescope.Accelerometers",
        ("xAcc", "zAcc", "tyAcc"),
        ("m/s^2", "m/s^2", "rad/s^2"),
        "Virtual accelerometer readouts of the inverted-pendulum top ring.",
    ),
)


def field_topic(field: str) -> TopicLayout | None:
    """Return the layout a contract field name (``xLvdt``) belongs to, or None."""
    for layout in TOPICS:
        if field in layout.fields:
            return layout
    return None


_TIME: Final[dict[str, Any]] = {
    "type": "object",
    "title": "time",
    "description": "Sample time since the Unix epoch (equal to the message log time).",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
    "required": ["sec", "nsec"],
}


def signal_schema(layout: TopicLayout) -> dict[str, Any]:
    """Return the JSON schema (draft 2020-12) of one topic layout's messages."""
    props: dict[str, Any] = {"timestamp": _TIME}
    for name, unit in zip(layout.fields, layout.units, strict=True):
        props[name] = {"type": "number", "description": f"{name} in {unit}"}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": layout.schema_name,
        "description": layout.description,
        "type": "object",
        "properties": props,
        "required": ["timestamp", *layout.fields],
    }


def alarm_schema() -> dict[str, Any]:
    """JSON schema of the alarm log channel: Foxglove's ``foxglove.Log`` plus ``alarm``.

    Foxglove shows ``foxglove.Log`` messages in its Log panel; the ``alarm`` object is the
    alarm transition as the server reports it.
    """
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": ALARM_SCHEMA_NAME,
        "description": "Alarm transitions of modescope (a foxglove.Log with the alarm attached).",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "level": {"type": "integer", "minimum": 0, "maximum": 5},
            "message": {"type": "string"},
            "name": {"type": "string"},
            "file": {"type": "string"},
            "line": {"type": "integer", "minimum": 0},
            "alarm": {"type": "object"},
        },
        "required": ["timestamp", "level", "message", "name"],
    }


def schema_bytes(schema: dict[str, Any]) -> bytes:
    """Return the canonical bytes of a schema, as stored in the MCAP schema record."""
    return orjson.dumps(schema, option=orjson.OPT_SORT_KEYS)
