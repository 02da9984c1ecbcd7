"""Fixtures for the recordings tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rec_helpers import write_recording


@pytest.fixture
def small(tmp_path: Path) -> tuple[Path, dict[str, np.ndarray]]:
    path = tmp_path / "small.mcap"
    return path, write_recording(path, 500, blocks=3)
