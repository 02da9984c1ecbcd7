"""modescope recordings: the MCAP layout of the contract, reader, writer, plant simulator."""

from .errors import (
    CorruptRecordingError,
    InvalidMessageError,
    NotARecordingError,
    RecordingError,
    RecordingWarning,
    SchemaMismatchError,
    TimingWarning,
    TruncatedRecordingError,
    UnknownSignalError,
)
from .reader import Attachment, Recording, TimingIssue, TimingReport, open_recording
from .writer import RecordingWriter

__all__ = [
    "Attachment",
    "CorruptRecordingError",
    "InvalidMessageError",
    "NotARecordingError",
    "Recording",
    "RecordingError",
    "RecordingWarning",
    "RecordingWriter",
    "SchemaMismatchError",
    "TimingIssue",
    "TimingReport",
    "TimingWarning",
    "TruncatedRecordingError",
    "UnknownSignalError",
    "open_recording",
]
