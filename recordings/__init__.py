"""modescope recordings: the MCAP layout of the contract, reader, writer, plant simulator."""

from .cli import ProgressBar, mapping_option, parse_mapping, register_commands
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
from .reader import Attachment, Recording, TimingIssue, TimingReport, open_recording
from .simulate import (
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
    "CorruptRecordingError",
    "DemoSet",
    "InvalidMessageError",
    "NotARecordingError",
    "Plant",
    "PlantMode",
    "ProgressBar",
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
    "mapping_option",
    "open_recording",
    "parse_mapping",
    "register_commands",
    "simulate_ambient",
    "simulate_experiment",
    "superattenuator_plant",
    "write_demo",
    "write_simulation",
]
