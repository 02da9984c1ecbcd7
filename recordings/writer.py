"""Write recordings in the MCAP layout of the contract (section 1)."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any, Final

import numpy as np
import orjson
from mcap.writer import CompressionType, Writer
from numpy.typing import ArrayLike

from .errors import RecordingError, SchemaMismatchError
from .schema import (
    ALARM_SCHEMA_NAME,
    ALARM_TOPIC,
    MODEL_MEDIA_TYPE,
    SESSION_METADATA,
    TOPICS,
    TopicLayout,
    alarm_schema,
    field_topic,
    schema_bytes,
    signal_schema,
)

__all__ = ["RecordingWriter"]

LIBRARY: Final = "modescope/0.1 (mcap-python)"
_LOG_LEVEL: Final = {"INFO": 2, "MINOR": 3, "MAJOR": 4, "INVALID": 4}


class RecordingWriter:
    """Write one session of one or more suspensions to an MCAP file.

    One JSON message per sample per topic (``/S/coils``, ``/S/lvdt``,
    ``/S/accelerometers``), ``log_time = publish_time =`` the sample time in ns, JSON
    schemas, zstd chunks, an indexed summary section and the ``modescope.session``
    metadata record. A chunk is closed (and the file flushed) every ``chunk_duration_s``
    of data, so a follower sees data promptly.

    Parameters
    ----------
    path : str or Path
        File to create (overwritten).
    suspension : str or sequence of str
        The suspension (``"WE"``), or several sharing the file; then signals are named
        ``"WE/xLvdt"``.
    sample_rate_hz : float
        Sample rate of every signal, Hz.
    metadata : mapping, optional
        More ``modescope.session`` entries (``excitation``, ``description``, ...); values
        are stored as strings.
    chunk_duration_s : float
        Data time covered by one chunk, s (default 1 s).
    chunk_size : int
        A chunk is also closed when its records reach this many bytes.

    Raises
    ------
    RecordingError
        On a bad suspension name or sample rate.
    OSError
        When the file cannot be created.

    Examples
    --------
    >>> with RecordingWriter("s.mcap", suspension="WE", sample_rate_hz=50) as w:  # doctest: +SKIP
    ...     w.write_block(t0_ns, {"xCorr": u, "zCorr": 0 * u, "tyCorr": 0 * u,
    ...                           "xLvdt": y[0], "zLvdt": y[1], "tyLvdt": y[2]})
    """

    def __init__(
        self,
        path: str | Path,
        *,
        suspension: str | Sequence[str],
        sample_rate_hz: float,
        metadata: Mapping[str, object] | None = None,
        chunk_duration_s: float = 1.0,
        chunk_size: int = 1 << 20,
    ) -> None:
        suspensions = (suspension,) if isinstance(suspension, str) else tuple(suspension)
        if not suspensions or len(set(suspensions)) != len(suspensions):
            raise SchemaMismatchError(f"suspension must name distinct suspensions: {suspension!r}")
        for s in suspensions:
            if not s or "/" in s or not s.isprintable() or s.strip() != s:
                raise SchemaMismatchError(f"suspension name {s!r} is not a plain name like 'WE'")
        fs = float(sample_rate_hz)
        if not np.isfinite(fs) or fs <= 0:
            raise SchemaMismatchError(f"sample_rate_hz must be positive, got {sample_rate_hz}")
        if not chunk_duration_s > 0:
            raise SchemaMismatchError(f"chunk_duration_s must be positive, got {chunk_duration_s}")
        self.path = Path(path)
        self.suspensions = suspensions
        self.sample_rate_hz = fs
        self._samples_per_chunk = max(1, round(chunk_duration_s * fs))
        self._in_chunk = 0
        # A new inode: readers still mapping an old file of this name keep theirs intact.
        self.path.unlink(missing_ok=True)
        self._file: IO[bytes] = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library=LIBRARY)
        session = {
            "suspension": ",".join(suspensions),
            "sample_rate_hz": _fmt_number(fs),
        }
        for key, value in (metadata or {}).items():
            session[str(key)] = str(value)
        self._mcap.add_metadata(SESSION_METADATA, session)
        self._file.flush()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._closed = False
        self.samples_written = 0
        self.end_ns: int | None = None

    # ------------------------------------------------------------------ context manager
    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Write the summary section and footer and close the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.finish()  # type: ignore[no-untyped-call]
        finally:
            self._file.close()

    def flush(self) -> None:
        """Close the chunk in progress and flush the file, so a follower sees everything."""
        self._check_open()
        self._mcap.flush()  # type: ignore[no-untyped-call]
        self._file.flush()
        self._in_chunk = 0

    # ------------------------------------------------------------------ channels
    def _channel(self, topic: str, schema_name: str, schema: dict[str, Any]) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            sid = self._schemas.get(schema_name)
            if sid is None:
                sid = self._mcap.register_schema(
                    name=schema_name, encoding="jsonschema", data=schema_bytes(schema)
                )
                self._schemas[schema_name] = sid
            ch = self._mcap.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self._channels[topic] = ch
            self._sequence[ch] = 0
        return ch

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"{self.path}: the recording is closed")

    def _resolve(self, key: str) -> tuple[str, TopicLayout, str]:
        suspension, _, name = key.rpartition("/")
        if not suspension:
            if len(self.suspensions) > 1:
                raise SchemaMismatchError(
                    f"signal {key!r} must be qualified by its suspension "
                    f"({', '.join(s + '/' + key for s in self.suspensions)})"
                )
            suspension = self.suspensions[0]
        elif suspension not in self.suspensions:
            raise SchemaMismatchError(
                f"signal {key!r}: suspension {suspension!r} is not one of {self.suspensions}"
            )
        layout = field_topic(name)
        if layout is None:
            known = ", ".join(f for t in TOPICS for f in t.fields)
            raise SchemaMismatchError(f"signal {key!r} is not a contract signal ({known})")
        return suspension, layout, name

    # ------------------------------------------------------------------ data
    def write_block(self, t0_ns: int, signals: Mapping[str, ArrayLike]) -> None:
        """Write one block of samples of several signals.

        Parameters
        ----------
        t0_ns : int
            Time of the block's first sample, ns since the Unix epoch; sample ``k`` is at
            ``t0_ns + round(k * 1e9 / sample_rate_hz)``.
        signals : mapping of str to (n_samples,) array
            Every field of each topic written (``xCorr``, ``zCorr``, ``tyCorr`` together),
            all of the same length, finite; qualified ``"WE/xLvdt"`` when the file holds
            several suspensions.

        Raises
        ------
        SchemaMismatchError
            For an unknown signal, a topic with missing fields, arrays of different lengths,
            or non-finite samples, naming the culprit.
        """
        self._check_open()
        if not signals:
            raise SchemaMismatchError("write_block needs at least one signal")
        t0 = int(t0_ns)
        if t0 < 0:
            raise SchemaMismatchError(f"t0_ns must be a time since the Unix epoch, got {t0_ns}")
        groups: dict[tuple[str, str], dict[str, np.ndarray[Any, np.dtype[np.float64]]]] = {}
        layouts: dict[tuple[str, str], TopicLayout] = {}
        n: int | None = None
        for key, value in signals.items():
            suspension, layout, name = self._resolve(key)
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise SchemaMismatchError(f"signal {key!r} is not numeric: {exc}") from None
            if arr.ndim != 1:
                raise SchemaMismatchError(
                    f"signal {key!r} has shape {arr.shape}, expected (n_samples,)"
                )
            if n is None:
                n = arr.shape[0]
            elif arr.shape[0] != n:
                raise SchemaMismatchError(
                    f"signal {key!r} has {arr.shape[0]} samples, the others have {n}"
                )
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                raise SchemaMismatchError(
                    f"signal {key!r} has a non-finite sample at index {bad[0]}: {arr[bad[0]]}"
                    " (JSON cannot hold it)"
                )
            groups.setdefault((suspension, layout.suffix), {})[name] = arr
            layouts[(suspension, layout.suffix)] = layout
        for gkey, fields in groups.items():
            missing = [f for f in layouts[gkey].fields if f not in fields]
            if missing:
                raise SchemaMismatchError(
                    f"topic {layouts[gkey].topic(gkey[0])} needs every field: "
                    f"{', '.join(missing)} missing"
                )
        if not n:
            return
        times = t0 + np.round(np.arange(n) * (1e9 / self.sample_rate_hz)).astype(np.int64)
        topics = []
        for gkey in sorted(groups):
            layout = layouts[gkey]
            ch = self._channel(layout.topic(gkey[0]), layout.schema_name, signal_schema(layout))
            template = (
                '{"timestamp":{"sec":%d,"nsec":%d},'
                + ",".join(f'"{f}":%r' for f in layout.fields)
                + "}"
            )
            cols = np.stack([groups[gkey][f] for f in layout.fields], axis=1).tolist()
            topics.append((ch, template, cols))
        self._write_samples(times.tolist(), topics)
        self.samples_written += n
        self.end_ns = int(times[-1]) if self.end_ns is None else max(self.end_ns, int(times[-1]))

    def _write_samples(self, times: list[int], topics: list[tuple[int, str, list[Any]]]) -> None:
        add = self._mcap.add_message
        seq = self._sequence
        k = 0
        n = len(times)
        while k < n:
            stop = min(n, k + self._samples_per_chunk - self._in_chunk)
            for ch, template, cols in topics:
                s = seq[ch]
                for i in range(k, stop):
                    t = times[i]
                    body = template % (t // 1_000_000_000, t % 1_000_000_000, *cols[i])
                    add(ch, t, body.encode(), t, s + i - k)
                seq[ch] = s + stop - k
            self._in_chunk += stop - k
            k = stop
            if self._in_chunk >= self._samples_per_chunk:
                self.flush()

    def attach_model(
        self,
        document: Mapping[str, Any],
        *,
        name: str = "model.json",
        create_time_ns: int | None = None,
    ) -> None:
        """Attach the observer model document (CONTRACT section 2) the session ran with.

        Stored as an MCAP attachment of media type ``application/json`` so that a replay
        is reproducible; ``create_time_ns`` defaults to now.

        Raises
        ------
        SchemaMismatchError
            When the document is not JSON-serialisable.
        """
        self._check_open()
        try:
            data = orjson.dumps(document, option=orjson.OPT_SERIALIZE_NUMPY)
        except TypeError as exc:
            raise SchemaMismatchError(f"model document {name!r} is not JSON: {exc}") from None
        now = time.time_ns() if create_time_ns is None else int(create_time_ns)
        self._mcap.add_attachment(
            create_time=now,
            log_time=self.end_ns if self.end_ns is not None else now,
            name=name,
            media_type=MODEL_MEDIA_TYPE,
            data=data,
        )
        self._file.flush()

    def log_alarm(self, t_ns: int, alarm: Mapping[str, Any]) -> None:
        """Log one alarm transition on ``/modescope/alarms`` (a ``foxglove.Log``).

        Parameters
        ----------
        t_ns : int
            Time of the transition, ns since the Unix epoch.
        alarm : mapping
            The alarm as the server reports it (``kind``, ``state``, ``severity``, ``mode``,
            ``value``, ...); stored whole under ``alarm``.
        """
        self._check_open()
        t = int(t_ns)
        severity = str(alarm.get("severity", "INFO"))
        state = str(alarm.get("state", ""))
        level = 2 if state == "resolved" else _LOG_LEVEL.get(severity, 2)
        text = " ".join(str(alarm[k]) for k in ("severity", "kind", "mode", "state") if k in alarm)
        body = {
            "timestamp": {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000},
            "level": level,
            "message": text or "alarm",
            "name": "modescope.alarms",
            "file": "",
            "line": 0,
            "alarm": dict(alarm),
        }
        try:
            data = orjson.dumps(body, option=orjson.OPT_SERIALIZE_NUMPY)
        except TypeError as exc:
            raise SchemaMismatchError(f"alarm is not JSON-serialisable: {exc}") from None
        ch = self._channel(ALARM_TOPIC, ALARM_SCHEMA_NAME, alarm_schema())
        s = self._sequence[ch]
        self._sequence[ch] = s + 1
        self._mcap.add_message(ch, t, data, t, s)


def _fmt_number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))
