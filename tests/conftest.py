"""Shared fixtures: seeded randomness, the real test data of tests/data, and the shipped
videos (videos/<scene>/) tracked once per test session."""

from __future__ import annotations

import copy
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from vision_artic.core.tracks import Tracks

REPO = Path(__file__).resolve().parents[1]
#: The real images, video and pose logs shipped with the tests (see tests/data/README.md).
DATA_DIR = REPO / "tests" / "data"
#: The shipped rendered videos, one folder a scene (video.mp4, calib.yaml, ground truth).
VIDEOS = REPO / "videos"

# benchmarks/baselines.py (the plain-OpenCV baseline) serves the tests and the benchmarks
sys.path.append(str(REPO / "benchmarks"))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)


@pytest.fixture
def data_dir() -> Path:
    """The real test data folder: tests/data, or $VISION_ARTIC_TEST_DATA when set."""
    env = os.environ.get("VISION_ARTIC_TEST_DATA")
    d = Path(env) if env else DATA_DIR
    if not d.is_dir():
        raise FileNotFoundError(f"real test data folder {d} not found")
    return d


@pytest.fixture(scope="session")
def shipped_tracks() -> Callable[[str], Tracks]:
    """``track(scene)``: the tracks of videos/<scene>/video.mp4, whole sequence, with its
    ground truth's dictionary and marker sizes, its calib.yaml and TrackConfig's other
    defaults. Each scene is tracked once per session; every call returns a copy of its
    own, so no test sees what another did to its tracks. Skips when the video is absent."""
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.io.calibration import read_calibration
    from vision_artic.io.video import open_frames
    from vision_artic.tracking.track import track_video

    cache: dict[str, Tracks] = {}

    def track(scene: str) -> Tracks:
        d = VIDEOS / scene
        if not (d / "video.mp4").is_file():
            pytest.skip(f"{d}/video.mp4 not shipped")
        if scene not in cache:
            info = json.loads((d / "ground_truth.json").read_text())
            config = TrackConfig(dictionary=info["dictionary"],
                                 marker_sizes={int(k): float(v)
                                               for k, v in info["marker_sizes"].items()})
            cache[scene] = track_video(open_frames(d / "video.mp4"),
                                       read_calibration(d / "calib.yaml"), config,
                                       progress=False)
        return copy.deepcopy(cache[scene])

    return track


@pytest.fixture(scope="session")
def batch_videos(tmp_path_factory) -> dict[str, Path]:
    """Two 2-second 480x270 renders (microwave, garage_door: one rotational link each),
    each in a folder of its scene's name holding video.mp4, calib.yaml and the ground
    truth. Shared by the batch tests: treat the folders as read-only."""
    from vision_artic.cli.main import main

    root = tmp_path_factory.mktemp("videos")
    for scene in ("microwave", "garage_door"):
        assert main(["render", scene, "-o", str(root / scene), "--seconds", "2",
                     "--width", "480", "--height", "270"]) == 0
    return {s: root / s for s in ("microwave", "garage_door")}


#: Size of the small camera of the ``camera`` / ``calib`` fixtures, pixels (the tests
#: that use them render their videos at this size).
SMALL_W, SMALL_H = 320, 180


@pytest.fixture(scope="module")
def camera():
    """A 320x180 pinhole camera (``SMALL_W`` x ``SMALL_H``) for small rendered videos."""
    from vision_artic.render.camera import default_camera

    return default_camera(SMALL_W, SMALL_H)


@pytest.fixture
def calib(tmp_path, camera):
    """``camera``'s intrinsics written as a calibration YAML in ``tmp_path``."""
    from vision_artic.io.calibration import write_calibration

    p = tmp_path / "calib.yaml"
    write_calibration(p, camera.intrinsics)
    return p
