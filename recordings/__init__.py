"""modescope recordings: the MCAP layout of the contract, reader, writer, plant simulator."""

from .cli import register_commands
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
    UnsupportedRecordingError,
)
from .reader import Attachment, ChannelInfo, Recording, TimingIssue, TimingReport, open_recording
from .sim import (
    DemoSet,
    Plant,
    PlantMode,
    Scenario,
    Simulation,
    simulate_ambient,
    simulate_experiment,
    superattenuator_plant,
    write_demo,
    write_simulation,
)
from .writer import RecordingWriter

__all__ = [
    "Attachment",
    "ChannelInfo",
    "CorruptRecordingError",
    "DemoSet",
    "InvalidMessageError",
    "NotARecordingError",
    "Plant",
    "PlantMode",
    "Recording",
    "RecordingError",
    "RecordingWarning",
    "RecordingWriter",
    "Scenario",
    "SchemaMismatchError",
    "Simulation",
    "TimingIssue",
    "TimingReport",
    "TimingWarning",
    "TruncatedRecordingError",
    "UnknownSignalError",
    "UnsupportedRecordingError",
    "open_recording",
    "register_commands",
    "simulate_ambient",
    "simulate_experiment",
    "superattenuator_plant",
    "write_demo",
    "write_simulation",
]
