"""Where the real calibration data live (``../shared/datasets`` beside the repository), and a
helper that skips a test cleanly when a data set is absent (a user's fresh clone has none)."""

from __future__ import annotations

from pathlib import Path

import pytest

DATASETS = Path(__file__).resolve().parents[2] / "shared" / "datasets"


def dataset(name: str) -> Path:
    """The folder of data set ``name``; skips the calling test when it is not there."""
    path = DATASETS / name
    if not path.is_dir():
        pytest.skip(f"data set {name} not available at {path}")
    return path
