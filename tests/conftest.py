"""Shared fixtures: seeded randomness and the location of ../shared/data."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path | None:
    """../shared/data or $VISION_ARTIC_TEST_DATA, None when neither exists."""
    env = os.environ.get("VISION_ARTIC_TEST_DATA")
    for cand in ([Path(env)] if env else []) + [ROOT.parent / "shared" / "data"]:
        if cand.is_dir():
            return cand
    return None


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture
def data_dir() -> Path:
    """The real test data folder; skips the test with a reason when absent."""
    d = shared_data_dir()
    if d is None:
        pytest.skip("real test data not found at ../shared/data or $VISION_ARTIC_TEST_DATA")
    return d
