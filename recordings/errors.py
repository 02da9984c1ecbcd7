"""Exceptions and warnings of the recordings package.

Every error is also a built-in exception (a damaged file is a ``ValueError``, a missing
file an ``OSError`` stays an ``OSError``), and each message says what is wrong and where:
the file, the byte offset or chunk, the topic and the time.
"""

from __future__ import annotations

__all__ = [
    "CorruptRecordingError",
    "InvalidMessageError",
    "NotARecordingError",
    "RecordingError",
    "RecordingWarning",
    "SchemaMismatchError",
    "TimingWarning",
    "TruncatedRecordingError",
    "UnknownSignalError",
    "UnsupportedRecordingError",
]


class RecordingError(Exception):
    """Base of every error raised by :mod:`recordings`."""


class NotARecordingError(RecordingError, ValueError):
    """The file is not an MCAP file at all (no MCAP magic at its start)."""


class TruncatedRecordingError(RecordingError, ValueError):
    """The file ends inside a record or before its footer.

    A recording still being written looks like this too; open it with ``salvage=True``
    (or follow it) to read every complete record so far.
    """


class CorruptRecordingError(RecordingError, ValueError):
    """A record is damaged: bad CRC, bad compression, impossible lengths or offsets."""


class UnsupportedRecordingError(RecordingError, ValueError):
    """The file is sound but uses what this reader does not read (e.g. lz4 chunks)."""


class InvalidMessageError(RecordingError, ValueError):
    """A message body is not valid JSON."""


class SchemaMismatchError(RecordingError, ValueError):
    """A message lacks a field, holds a non-numeric value, or a channel has another encoding.

    Also raised by the writer for blocks that do not fit the layout of the contract.
    """


class UnknownSignalError(RecordingError, LookupError):
    """A signal name, or a mapping's ``topic.field`` path, is not in the recording."""

    def __str__(self) -> str:
        # LookupError would print the repr of its argument (KeyError does); say it plainly.
        return str(self.args[0]) if self.args else ""


class RecordingWarning(UserWarning):
    """Base of the warnings of :mod:`recordings`."""


class TimingWarning(RecordingWarning):
    """Gaps, duplicate or out-of-order timestamps in the data read.

    The data are returned as recorded (sorted by time, never interpolated across a gap);
    ``Recording.timing_report()`` lists every irregularity.
    """


class ArchiveError(RecordingError, ValueError):
    """A source of ``modescope import`` (frame, HDF5, CSV or NPZ file) cannot be imported.

    The message names the file, the channel or the GPS span at fault. Nothing is written
    when it is raised: the recording is built in a temporary file and renamed at the end.
    """


class NotAFrameFileError(ArchiveError):
    """A source is not a GWF frame file, an HDF5, CSV or NPZ file of time series."""


class MissingChannelError(ArchiveError, LookupError):
    """A source file lacks a channel that the channel map asks for."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class ChannelMapError(ArchiveError):
    """The channel map (``map.toml``) is malformed or maps what the contract does not know."""


class SampleRateError(ArchiveError):
    """A channel's sample rate is not an integer multiple of the target rate."""


class OverlappingSourcesError(ArchiveError):
    """Two sources hold the same channel over an overlapping GPS span."""


class NoDataError(ArchiveError):
    """The span asked for holds no sample where every mapped channel has data."""


__all__ += [
    "ArchiveError",
    "ChannelMapError",
    "MissingChannelError",
    "NoDataError",
    "NotAFrameFileError",
    "OverlappingSourcesError",
    "SampleRateError",
]
