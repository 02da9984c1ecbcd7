"""Signal names of a recording: the contract's topics and fields, and a user's mapping."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping

import numpy as np

from ._decode import Signal
from ._records import Channel
from .errors import SchemaMismatchError, UnknownSignalError
from .schema import TOPICS


def resolve(
    path: str,
    channels: Mapping[int, Channel],
    metadata: Mapping[str, str],
    mapping: Mapping[str, str],
) -> tuple[tuple[str, ...], dict[str, Signal], tuple[str, ...]]:
    """Return the suspensions, every signal by name, and the public signal names.

    Field names (``xLvdt``) name a single suspension's signals, qualified names
    (``WE/xLvdt``) always work; the mapping's names are added and take precedence.
    """
    by_topic = {c.topic: c for c in channels.values()}
    listed = metadata.get("suspension", "")
    suspensions = [s for s in listed.split(",") if s]
    native: dict[str, tuple[str, str]] = {}  # qualified -> (topic, field)
    for topic in sorted(by_topic):
        parts = topic.split("/")
        if len(parts) != 3 or parts[0]:
            continue
        for tl in TOPICS:
            if parts[2] == tl.suffix:
                if parts[1] not in suspensions:
                    suspensions.append(parts[1])
                for f in tl.fields:
                    native[f"{parts[1]}/{f}"] = (topic, f)
    sigs: dict[str, Signal] = {}
    public: list[str] = []
    single = len(suspensions) == 1
    for qual, (topic, f) in native.items():
        sig = Signal(qual, by_topic[topic].id, topic, (f,))
        sigs[qual] = sig
        if single:
            sigs[f] = Signal(f, sig.channel, topic, (f,))
            public.append(f)
        else:
            public.append(qual)
    for name, target in mapping.items():
        sigs[name] = _map(path, name, target, by_topic)
        if name not in public:
            public.append(name)
    return tuple(suspensions), sigs, tuple(public)


def _map(path: str, name: str, target: str, by_topic: Mapping[str, Channel]) -> Signal:
    best = ""
    for topic in by_topic:
        if target.startswith(topic + ".") and len(topic) > len(best):
            best = topic
    if not best:
        raise UnknownSignalError(
            f"{path}: mapping {name!r} -> {target!r}: no topic of the recording is a "
            f"prefix of it (topics: {', '.join(sorted(by_topic)) or 'none'})"
        )
    field_path = tuple(target[len(best) + 1 :].split("."))
    if not all(field_path):
        raise UnknownSignalError(f"{path}: mapping {name!r} -> {target!r}: empty field")
    ch = by_topic[best]
    if ch.message_encoding != "json":
        raise SchemaMismatchError(
            f"{path}: topic {best} is {ch.message_encoding!r} encoded; "
            "only json messages can be read"
        )
    return Signal(name, ch.id, best, field_path)


def sample_rate(metadata: Mapping[str, str], times: Callable[[], list[int]]) -> float:
    """Return the session record's sample rate, else one from the median time step, Hz.

    ``times()`` gives some log times of one channel (ns); it is called only without a
    session rate. NaN when neither gives a rate.
    """
    text = metadata.get("sample_rate_hz")
    if text is not None:
        try:
            fs = float(text)
        except ValueError:
            fs = math.nan
        if math.isfinite(fs) and fs > 0:
            return fs
    steps = np.diff(np.sort(np.asarray(times(), dtype=np.int64)))
    steps = steps[steps > 0]
    if not steps.size:
        return math.nan
    return 1e9 / float(np.median(steps))
