"""The public surface of each package, pinned: ``__all__`` as written here, every name real.

A change to a package's ``__all__`` is a change to what other packages and users may rely
on: make it here too, on purpose. Names that other packages, benchmarks and tests import
from a package root must be in its ``__all__`` (or be a submodule), so nothing leans on an
accidental import.
"""

from __future__ import annotations

import ast
import importlib
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# pytest puts tests/ first on sys.path for this module, where tests/observer (a plain
# directory) would import as an empty namespace package ahead of the editable install
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

PUBLIC: dict[str, tuple[str, ...]] = {
    "observer": (
        "BoolArray",
        "Calibration",
        "ComplexArray",
        "ControllerDesignError",
        "ControllerSections",
        "DEFAULT_MAX_MATCH_COST",
        "DimensionError",
        "FloatArray",
        "IdentificationError",
        "IdentificationResult",
        "IntArray",
        "KalmanGains",
        "KalmanObserver",
        "LoopComparison",
        "LqgController",
        "MAX_RESONANCE_DAMPING",
        "ModalModel",
        "Mode",
        "ModeComparison",
        "ModeDamping",
        "ModeEstimate",
        "ModeMatching",
        "ModePair",
        "ModelDocumentError",
        "NonRobustLoopError",
        "NotObservableError",
        "NotStabilizableError",
        "NumericalError",
        "ObservabilityReport",
        "ObserverError",
        "ObserverOutput",
        "StateSpaceModel",
        "TransferFunctionEstimate",
        "bode_matrix",
        "calibrate",
        "compare_loops",
        "continuous_pole",
        "controllability_gramian",
        "controller_document",
        "controller_sections",
        "cusum_arl",
        "cusum_threshold",
        "cusum_update",
        "damping_uncertainty",
        "drift_score",
        "frequency_uncertainty",
        "from_control",
        "glr_buffer_length",
        "glr_scan",
        "glr_table_threshold",
        "hankel_singular_values",
        "load_model_file",
        "lqg_regulator",
        "match_modes",
        "modal_assurance",
        "modal_form",
        "modal_h2_norms",
        "mode_table",
        "model_from_document",
        "model_to_document",
        "n4sid",
        "nis_bounds",
        "observability",
        "observability_gramian",
        "observer_system",
        "rate_threshold",
        "resample_controller",
        "spectral_radius",
        "steady_state_kalman",
        "summarize_model",
        "to_control",
        "track_modes",
        "transfer_function_estimate",
        "tune_lqg",
        "whiteness",
        "whiteness_bound",
    ),
    "recordings": (
        "ArchiveError",
        "Attachment",
        "ChannelInfo",
        "ChannelMapError",
        "CorruptRecordingError",
        "DampingLoops",
        "DemoSet",
        "ImportResult",
        "InvalidMessageError",
        "MissingChannelError",
        "NoDataError",
        "NotAFrameFileError",
        "NotARecordingError",
        "OverlappingSourcesError",
        "Plant",
        "PlantMode",
        "ProgressBar",
        "Recording",
        "RecordingError",
        "RecordingWarning",
        "RecordingWriter",
        "SampleRateError",
        "Scenario",
        "SchemaMismatchError",
        "Simulation",
        "TimingIssue",
        "TimingReport",
        "TimingWarning",
        "TruncatedRecordingError",
        "UnknownSignalError",
        "UnsupportedRecordingError",
        "channel_map_from_pattern",
        "damping_loops",
        "import_archive",
        "mapping_option",
        "open_recording",
        "parse_channel_map",
        "parse_mapping",
        "register_commands",
        "simulate_ambient",
        "simulate_experiment",
        "superattenuator_plant",
        "write_demo",
        "write_simulation",
    ),
    # the server is an application: its entry points are server.app and server.cli
    "server": (),
}


@pytest.mark.parametrize("pkg", sorted(PUBLIC))
def test_all_is_pinned_and_every_name_exists(pkg: str) -> None:
    mod = importlib.import_module(pkg)
    assert tuple(sorted(mod.__all__)) == PUBLIC[pkg], f"{pkg}.__all__ changed: update PUBLIC"
    assert len(set(mod.__all__)) == len(mod.__all__), f"{pkg}.__all__ lists a name twice"
    missing = [name for name in mod.__all__ if getattr(mod, name, None) is None]
    assert not missing, f"{pkg}.__all__ names what {pkg} does not define: {missing}"


def _root_imports(path: Path) -> list[tuple[int, str, str]]:
    """(line, package, name) of each ``from <package> import name`` of a pinned package."""
    tree = ast.parse(path.read_text(), filename=str(path))
    return [
        (node.lineno, node.module, alias.name)
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module in PUBLIC
        for alias in node.names
    ]


def test_names_imported_from_a_package_root_are_public() -> None:
    bad = []
    for folder in ("observer", "recordings", "server", "bench", "tests"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            if any(part.startswith(".") for part in path.relative_to(ROOT).parts):
                continue  # bench/.anchors: the anchors' virtual environment, not ours
            for line, pkg, name in _root_imports(path):
                if path.is_relative_to(ROOT / pkg):
                    continue  # a package's own modules may use its internals
                sub = (ROOT / pkg / f"{name}.py").exists() or (ROOT / pkg / name).is_dir()
                if name not in PUBLIC[pkg] and not sub:
                    bad.append(f"{path.relative_to(ROOT)}:{line} imports {name} from {pkg}")
    assert not bad, "imports of names outside __all__:\n" + "\n".join(bad)


def test_the_checker_sees_a_root_import(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text("from observer import KalmanObserver, _secret\nfrom . import x\nimport observer\n")
    assert [(pkg, name) for _, pkg, name in _root_imports(f)] == [
        ("observer", "KalmanObserver"),
        ("observer", "_secret"),
    ]
