"""`track` reports at least the marker poses plain OpenCV reports, on real and rendered input.

Plain OpenCV: the default ``cv2.aruco.ArucoDetector`` and ``SOLVEPNP_IPPE_SQUARE``; a
pose counts when it is finite, in front of the camera and seen at most 75 degrees off
the marker's normal (the tracker's grazing cut). An OpenCV pose is matched by one of ours
of the same frame and printed id whose centre is within half a marker side.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest
from baselines import plain_opencv, side_px, view_angle_deg

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.track_config import DetectorConfig, TrackConfig
from vision_artic.core.tracks import CORNER_COLUMNS
from vision_artic.io.calibration import read_calibration
from vision_artic.io.video import open_frames
from vision_artic.render.sheet import MarkerSheet, grid_sheet, render_sheet, sheet_pose
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.detector import make_detector
from vision_artic.tracking.track import track_video

pytestmark = pytest.mark.slow

W, H, F = 640, 480, 600.0  # rendered images: pixels, focal length in pixels
K = np.array([[F, 0, (W - 1) / 2], [0, F, (H - 1) / 2], [0, 0, 1]])
PPM = 4000.0  # sheet texture pixels per metre


def opencv_poses(images: list[np.ndarray], dictionary: str, size_m: float, K: np.ndarray,
                 D: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
    """(frame, id, corners (4, 2) pixels) of plain OpenCV's poses within the grazing cut."""
    return [(p.frame, p.marker, p.corners)
            for p in plain_opencv(images, dictionary, lambda _: size_m, K, D)
            if view_angle_deg(p.T) <= 75]


def _corners(tracks) -> np.ndarray:
    """The tracks' image corners (n, 4, 2), pixels."""
    return np.stack([tracks.extra[k] for k in CORNER_COLUMNS], axis=1).reshape(-1, 4, 2)


def recall(reference: list, tracks, n_ids: int) -> float:
    """Share of ``reference`` poses (frame, id, corners) that ``tracks`` also reports."""
    corners = _corners(tracks)
    printed = tracks.marker % n_ids
    hit = 0
    for frame, m, c in reference:
        sel = (tracks.frame == frame) & (printed == m)
        if sel.any():
            d = np.linalg.norm(corners[sel].mean(axis=1) - c.mean(axis=0), axis=1)
            hit += d.min() <= 0.5 * side_px(c)
    return hit / len(reference)


# ------------------------------------------------------------------------------- renders

def render(sheet: MarkerSheet, distance: float, tilt_deg: float, tilt_axis: float,
           roll_deg: float, rng: np.random.Generator, blur_px: float = 0.0) -> np.ndarray:
    """The sheet's centre at ``distance`` (metres) on the optical axis, rolled and tilted
    (degrees), 3x3 supersampled, 0.5 px defocus, optional linear motion blur (pixels),
    noise (std 2 grey levels); BGR."""
    T = sheet_pose(sheet, [0.0, 0.0, distance], tilt_deg, tilt_axis, roll_deg)
    return render_sheet(sheet, K, W, H, T, rng, blur_px=blur_px)


def views(sheet: MarkerSheet, n: int, distances: tuple[float, float], tilt_deg: float,
          seed: int, blur: tuple[float, float] = (0.0, 0.0)) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [render(sheet, d, tilt_deg * np.sin(np.pi * (k + 0.5) / n), rng.uniform(0, np.pi),
                   rng.uniform(-30, 30), rng, blur_px=b)
            for k, (d, b) in enumerate(zip(np.linspace(*distances, n), np.linspace(*blur, n),
                                           strict=True))]


def write_folder(folder: Path, images: list[np.ndarray]) -> Path:
    folder.mkdir()
    for i, img in enumerate(images):
        cv2.imwrite(str(folder / f"{i:03d}.png"), img)
    return folder


RENDERED = {  # name: (dictionary, marker side m, sheet, views)
    "chessboard": ("DICT_ARUCO_ORIGINAL", 0.04,
                   lambda: grid_sheet("DICT_ARUCO_ORIGINAL", 6, 6, 0.04, 0.0, chess=True, ppm=PPM),
                   dict(n=6, distances=(0.45, 0.75), tilt_deg=50, seed=3)),
    "small": ("DICT_4X4_50", 0.01,
              lambda: grid_sheet("DICT_4X4_50", 9, 5, 0.01, 0.01, ppm=PPM),
              dict(n=6, distances=(0.38, 0.5), tilt_deg=35, seed=6)),
    "motion_blur": ("DICT_6X6_250", 0.04,
                    lambda: grid_sheet("DICT_6X6_250", 4, 5, 0.04, 0.01, ppm=PPM),
                    dict(n=8, distances=(0.45, 0.7), tilt_deg=40, seed=7, blur=(5.0, 10.0))),
}


@pytest.mark.parametrize("profile", ["fast", "thorough"])
@pytest.mark.parametrize("name", sorted(RENDERED))
def test_rendered_recall(tmp_path, name, profile):
    """Touching markers, markers of 11-15 px, 5-10 px motion blur: >= 98% of OpenCV's."""
    dictionary, side, make_sheet, how = RENDERED[name]
    images = views(make_sheet(), **how)
    ref = opencv_poses(images, dictionary, side, K, np.zeros(5))
    assert len(ref) >= 50
    cam = CameraIntrinsics(K, np.zeros(5), W, H)
    config = TrackConfig(dictionary=dictionary, marker_size_m=side,
                         detector=DetectorConfig(profile=profile))
    tracks = track_video(open_frames(write_folder(tmp_path / "frames", images)),
                         cam, config, progress=False)
    n_ids = make_detector(dictionary).n_ids
    assert recall(ref, tracks, n_ids) >= 0.98, (len(ref), recall(ref, tracks, n_ids))


def test_printed_copies_tracked_apart(tmp_path):
    """A chessboard of six ids printed three times each: every copy is reported, as its
    own marker (id + k * 1024), the same copy under the same number in every frame."""
    side = 0.04
    sheet = grid_sheet("DICT_ARUCO_ORIGINAL", 6, 6, side, 0.0, [1 + k % 6 for k in range(18)],
                       chess=True, ppm=PPM)
    rng = np.random.default_rng(4)
    # the sheet slides and turns a little from frame to frame
    images = [render(sheet, 0.55 + 0.01 * k, 20 + 2 * k, 0.3, 3.0 * k, rng) for k in range(6)]
    ref = opencv_poses(images, "DICT_ARUCO_ORIGINAL", side, K, np.zeros(5))
    assert len(ref) >= 90
    cam = CameraIntrinsics(K, np.zeros(5), W, H)
    config = TrackConfig(dictionary="DICT_ARUCO_ORIGINAL", marker_size_m=side,
                         detector=DetectorConfig(profile="fast"))
    tracks = track_video(open_frames(write_folder(tmp_path / "frames", images)),
                         cam, config, progress=False)
    assert recall(ref, tracks, 1024) >= 0.98
    pairs = list(zip(tracks.frame.tolist(), tracks.marker.tolist(), strict=True))
    assert len(set(pairs)) == len(pairs)
    assert set((tracks.marker % 1024).tolist()) == set(range(1, 7))
    assert len(set(tracks.marker.tolist())) == 18
    # a marker number stays on one printed copy: its position on the sheet, from the
    # pose relative to copy 0 of id 1, is the same in every frame
    by_frame = {}
    for f, m, p in zip(tracks.frame, tracks.marker, tracks.position, strict=True):
        by_frame.setdefault(int(f), {})[int(m)] = p
    rel = {}
    for seen in by_frame.values():
        if 1 in seen:
            for m, p in seen.items():
                rel.setdefault(m, []).append(np.linalg.norm(p - seen[1]))
    spread = [np.ptp(d) for d in rel.values() if len(d) > 1]
    assert len(spread) >= 17 and max(spread) < 0.01, spread


# --------------------------------------------------------------------------- real inputs

def _apriltag_reference(path: Path) -> np.ndarray:
    """AprilTag 3's corners (k, 4, 2) in OpenCV's convention (pixel (0, 0)'s centre at 0)."""
    quads = []
    for line in path.read_text().splitlines():
        nums = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", line)]
        if len(nums) == 9:
            quads.append(np.array(nums[1:]).reshape(4, 2))
    return np.array(quads) - 0.5


@pytest.mark.parametrize("photo", ["33369213973_9d9bb4cc96_c", "34085369442_304b6bafd9_c",
                                   "34139872896_defdb2f8d9_c"])
@pytest.mark.real
def test_apriltag_photo_every_copy(tmp_path, data_dir, photo):
    """Every tag of the photo is id 0: each is reported, under its own number, as many
    as plain OpenCV finds and poses, corners within 0.5 px (median) of AprilTag 3's."""
    path = data_dir / "apriltag" / f"{photo}.jpg"
    img = cv2.imread(str(path))
    h, w = img.shape[:2]
    Kp = np.array([[w, 0, (w - 1) / 2], [0, w, (h - 1) / 2], [0, 0, 1.0]])  # assumed
    ref = opencv_poses([img], "DICT_APRILTAG_36h11", 0.1, Kp, np.zeros(5))
    d = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
    n_cv = len(d.detectMarkers(img)[0])
    det = detect_markers(img, make_detector("DICT_APRILTAG_36h11", kind="images"))
    assert len(det) >= n_cv and set(det.ids.tolist()) == {0}
    tracks = track_video(open_frames(path), CameraIntrinsics(Kp, np.zeros(5), w, h),
                         TrackConfig(dictionary="DICT_APRILTAG_36h11", marker_size_m=0.1),
                         progress=False)
    assert len(tracks) >= len(ref) and recall(ref, tracks, 587) == 1.0
    assert len(set(tracks.marker.tolist())) == len(tracks)
    assert set((tracks.marker % 587).tolist()) == {0}
    # the reference lacks a few tags OpenCV finds; of those it has, plain OpenCV's corners
    # are 0.8-1.2 px off (median), ours 0.27-0.44 px
    truth = _apriltag_reference(path.with_suffix(".txt"))
    errs = []
    for c in _corners(tracks):
        d = np.linalg.norm(truth.mean(axis=1) - c.mean(axis=0), axis=1)
        if d.min() <= 0.5 * side_px(c):
            errs.extend(np.linalg.norm(c[:, None] - truth[d.argmin()][None], axis=2).min(axis=1))
    assert len(errs) // 4 >= min(len(truth), len(tracks)) - 3  # tags matched
    assert np.median(errs) < 0.5 and np.percentile(errs, 90) < 1.0, errs


@pytest.mark.parametrize("profile", ["fast", "thorough"])
@pytest.mark.real
def test_sheet_video_no_false_poses(data_dir, profile):
    """The real hand-held sheet (markers 101, 601, ..., 1001): no other id is reported,
    and at least as many poses as plain OpenCV's (778 in 145 frames)."""
    folder = data_dir / "aruco_video"
    cam = read_calibration(folder / "intrinsics.yml")
    config = TrackConfig(dictionary="DICT_ARUCO_ORIGINAL", marker_size_m=0.05,
                         detector=DetectorConfig(profile=profile))
    tracks = track_video(open_frames(folder / "sheet.avi"), cam, config, progress=False)
    assert set(tracks.marker.tolist()) <= {101, 601, 701, 801, 901, 1001}
    assert len(tracks) >= 778
