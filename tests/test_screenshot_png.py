"""pipelines/screenshot_recording.py keeps the screenshot's colours exact: its PNG
re-compression is lossless (a 256-colour palette had greyed small legend patches)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location(
        "screenshot_recording", ROOT / "pipelines" / "screenshot_recording.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_png_recompression_keeps_every_colour(tmp_path):
    Image = pytest.importorskip("PIL.Image")

    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (120, 200, 3), dtype=np.uint8)  # thousands of colours
    img[10:14, 10:14] = [255, 127, 14]                          # small legend patches
    img[20:24, 10:14] = [44, 160, 44]
    src, dst = tmp_path / "raw.png", tmp_path / "out.png"
    Image.fromarray(img).save(src)
    _script()._optimise_png(src, dst)
    assert np.array_equal(np.asarray(Image.open(dst).convert("RGB")), img)
