"""Shared fixtures: the third-party test data in ../shared/data (skipped when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("STEREOVIZ_SHARED_DATA", REPO.parent / "shared" / "data"))
RECORDINGS = REPO / "recordings"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` beside the clone; tests using it skip in a user's own clone."""
    if not (SHARED_DATA / "third_party").is_dir():
        pytest.skip(f"third-party test data not found at {SHARED_DATA} (only in the project's CI)")
    return SHARED_DATA / "third_party"


@pytest.fixture(scope="session")
def recordings_dir() -> Path:
    return RECORDINGS
