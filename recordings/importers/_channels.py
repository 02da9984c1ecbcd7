"""Channel maps: which detector channel feeds which signal of the contract."""

from __future__ import annotations

import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Final

from ..errors import ChannelMapError
from ..schema import TOPICS, field_topic

__all__ = [
    "DEFAULT_PATTERN",
    "channel_map_from_pattern",
    "check_channel_map",
    "check_one_suspension",
    "parse_channel_map",
    "read_channel_map",
]

DEFAULT_PATTERN: Final = "V1:Sa_{suspension}_F0_{kind}_{dof}_500Hz"
"""The built-in channel name pattern (Virgo superattenuator, top stage F0, 500 Hz)."""

# The pattern's {kind} per topic and {dof} per field prefix.
_KIND: Final = {"coils": "COIL", "lvdt": "LVDT", "accelerometers": "ACC"}
_DOF: Final = {"x": "X", "z": "Z", "ty": "TY"}
_DEFAULT_TOPICS: Final = ("coils", "lvdt")


def channel_map_from_pattern(
    suspension: str, pattern: str = DEFAULT_PATTERN, *, accelerometers: bool = False
) -> dict[str, str]:
    """Return the channel map the pattern gives for a suspension.

    Parameters
    ----------
    suspension : str
        The suspension, ``"WE"``; fills ``{suspension}``.
    pattern : str
        A channel name with placeholders ``{suspension}``, ``{kind}`` (``COIL``, ``LVDT``,
        ``ACC``) and ``{dof}`` (``X``, ``Z``, ``TY``).
    accelerometers : bool
        Also map ``xAcc``, ``zAcc``, ``tyAcc`` (default: coils and LVDTs only).

    Returns
    -------
    dict of str to str
        Signal (``xLvdt``) to channel (``V1:Sa_WE_F0_LVDT_X_500Hz``).

    Raises
    ------
    ChannelMapError
        For a pattern with an unknown placeholder or one that names every signal alike.
    """
    topics = (*_DEFAULT_TOPICS, "accelerometers") if accelerometers else _DEFAULT_TOPICS
    out: dict[str, str] = {}
    for layout in TOPICS:
        if layout.suffix not in topics:
            continue
        for name in layout.fields:
            dof = _DOF[name[:2] if name.startswith("ty") else name[:1]]
            try:
                out[name] = pattern.format(
                    suspension=suspension, kind=_KIND[layout.suffix], dof=dof
                )
            except (KeyError, IndexError, ValueError) as exc:
                raise ChannelMapError(
                    f"channel pattern {pattern!r}: {exc!r}; use the placeholders "
                    "{suspension}, {kind} and {dof}"
                ) from None
    if len(set(out.values())) != len(out):
        raise ChannelMapError(
            f"channel pattern {pattern!r} gives the same channel to several signals; "
            "it needs {kind} and {dof}"
        )
    return out


def read_channel_map(path: str | Path) -> dict[str, str]:
    """Read a channel map file: one line per signal, ``xLvdt = "V1:Sa_WE_F0_LVDT_X_500Hz"``.

    Raises
    ------
    ChannelMapError
        When the file is not TOML, a value is not a string, or the map fails
        :func:`check_channel_map`; the message names the file and the key.
    OSError
        When the file cannot be read.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ChannelMapError(f"{p}: not a TOML channel map: {exc}") from None
    return parse_channel_map(text, where=str(p))


def parse_channel_map(text: str, *, where: str = "channel map") -> dict[str, str]:
    """Parse channel-map TOML text (the format of :func:`read_channel_map`).

    Raises
    ------
    ChannelMapError
        As :func:`read_channel_map`, naming ``where`` instead of a file.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ChannelMapError(f"{where}: not a TOML channel map: {exc}") from None
    out: dict[str, str] = {}
    for key, value in doc.items():
        if not isinstance(value, str) or not value.strip():
            raise ChannelMapError(
                f'{where}: {key} must be a channel name in quotes, e.g. {key} = "V1:..."'
            )
        out[key] = value.strip()
    return check_channel_map(out, where=where)


def check_channel_map(channels: Mapping[str, str], *, where: str = "channel map") -> dict[str, str]:
    """Check that a map names contract signals, whole topics and distinct channels.

    Raises
    ------
    ChannelMapError
        For an unknown signal, a topic mapped in part (the recording holds every field of
        a topic), a channel given to two signals, or an empty map.
    """
    if not channels:
        raise ChannelMapError(f"{where}: maps no signal")
    known = [f for t in TOPICS for f in t.fields]
    for name in channels:
        if field_topic(name) is None:
            raise ChannelMapError(
                f"{where}: {name!r} is not a signal of the contract ({', '.join(known)})"
            )
    for layout in TOPICS:
        mapped = [f for f in layout.fields if f in channels]
        if mapped and len(mapped) != len(layout.fields):
            missing = [f for f in layout.fields if f not in channels]
            raise ChannelMapError(
                f"{where}: topic {layout.suffix} needs every field; {', '.join(missing)} "
                f"not mapped (only {', '.join(mapped)})"
            )
    seen: dict[str, str] = {}
    for name, channel in channels.items():
        if channel in seen:
            raise ChannelMapError(
                f"{where}: channel {channel} is mapped to both {seen[channel]} and {name}"
            )
        seen[channel] = name
    return {f: channels[f] for f in known if f in channels}


def check_one_suspension(
    channels: Mapping[str, str], suspension: str, *, where: str = "channel map"
) -> None:
    """Refuse a map whose channels name the suspension only in part.

    A recording is one suspension's. When some channels carry the suspension's name as a
    token of their name (``V1:Sa_WE_F0_LVDT_X_500Hz`` for ``WE``) and others do not, the
    others are another suspension's (or a typing error); a map none of whose channels
    names the suspension is the user's own naming and passes.

    Raises
    ------
    ChannelMapError
        Naming the channels that do not name the suspension.
    """
    sus = suspension.strip()
    if not sus:
        raise ChannelMapError("an import needs the suspension its channels belong to (e.g. WE)")
    named = {s: c for s, c in channels.items() if sus in re.split(r"[^0-9A-Za-z]+", c)}
    if not named or len(named) == len(channels):
        return
    others = [f"{s} = {c}" for s, c in channels.items() if s not in named]
    raise ChannelMapError(
        f"{where}: an import is one suspension's, and {', '.join(others)} "
        f"{'does' if len(others) == 1 else 'do'} not name suspension {sus} as "
        f"{', '.join(list(named.values())[:2])} do; import each suspension on its own"
    )
