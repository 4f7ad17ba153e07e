"""track_video on the shipped rendered videos (videos/<scene>/) against tracks_gt.csv.

Each whole video is tracked (the planar ambiguity is resolved over the sequence, so no
frame subsampling): no flip left (no observation more than 10 deg off), every marker
the ground truth calls visible detected in nearly every frame, nothing reported where
the ground truth sees no marker, and small median errors. Measured on the shipped renders
(all five scenes, about 3 s each): 0 flips, worst rotation error 3.1 deg; detection rate
99.5% of the visible observations (100% up to 45 deg from frontal, 97% at 45-60 deg,
100% at 60-80 deg, 53% at 80-85 deg: the microwave door opened to ~100 deg); per-marker
median position error 0.5-1.9 mm, median rotation error 0.07-0.40 deg. Views more
oblique than TrackConfig.max_view_angle_deg (75 deg) are dropped: their depth is
ill-determined (median 55 mm off beyond 80 deg on the microwave door).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from vision_artic.core.track_config import TrackConfig
from vision_artic.geometry import pose_errors, view_angles
from vision_artic.io.calibration import read_calibration
from vision_artic.io.tracks import read_tracks
from vision_artic.io.video import open_frames
from vision_artic.tracking.track import track_video

pytestmark = pytest.mark.slow

VIDEOS = Path(__file__).resolve().parents[1] / "videos"
SCENES = ["table_on_floor", "cabinet", "microwave", "garage_door", "yard_stick"]


@pytest.fixture(scope="module", params=SCENES)
def tracked(request, shipped_tracks):
    """(scene, tracks, ground-truth tracks) for one shipped video, whole sequence."""
    d = VIDEOS / request.param
    tracks = shipped_tracks(request.param)
    return request.param, tracks, read_tracks(d / "tracks_gt.csv")


def _matched(tracks, gt, marker):
    e, g = tracks.of_marker(marker), gt.of_marker(marker)
    _, ig, ie = np.intersect1d(g.frame, e.frame, return_indices=True)
    return e, g, ig, ie


def test_no_flip_left(tracked):
    scene, tracks, gt = tracked
    assert set(tracks.markers) <= set(gt.markers), scene
    for m in gt.markers:
        e, g, ig, ie = _matched(tracks, gt, m)
        assert len(ie) == len(e), f"{scene} marker {m}: frames not in the ground truth"
        _, dr = pose_errors(e.matrices()[ie], g.matrices()[ig])
        worst = np.degrees(dr.max()) if len(dr) else 0.0
        assert worst < 10.0, f"{scene} marker {m}: orientation off by {worst:.1f} deg"
        R = e.matrices()[:, :3, :3]
        assert np.all(np.isfinite(R)) and np.allclose(np.linalg.det(R), 1.0, atol=1e-6)


def test_visible_markers_detected(tracked):
    scene, tracks, gt = tracked
    for m in gt.markers:
        e, g, ig, _ = _matched(tracks, gt, m)
        vis = g.extra["visible"] > 0
        det = np.zeros(len(g), bool)
        det[ig] = True
        assert not np.any(det & ~vis), f"{scene} marker {m}: reported while not visible"
        ang = np.degrees(view_angles(g.matrices()))
        # clear of the grazing-view cut (TrackConfig.max_view_angle_deg, 75 deg), essentially
        # every visible frame; beyond it, grazing views are dropped on purpose
        near = vis & (ang < TrackConfig.max_view_angle_deg - 3.0)
        rate_near = det[near].mean()
        assert rate_near >= 0.95, f"{scene} marker {m}: {rate_near:.1%} below 72 deg"
        assert not np.any(det & (ang > TrackConfig.max_view_angle_deg + 5.0)), \
            f"{scene} marker {m}: a grazing view (> 80 deg) was reported"


def test_median_errors_small(tracked):
    scene, tracks, gt = tracked
    for m in gt.markers:
        e, g, ig, ie = _matched(tracks, gt, m)
        dp, dr = pose_errors(e.matrices()[ie], g.matrices()[ig])
        assert np.median(dp) < 2.5e-3, f"{scene} marker {m}: {1e3 * np.median(dp):.2f} mm"
        assert np.degrees(np.median(dr)) < 0.6, f"{scene} marker {m}"
        assert np.percentile(dp, 90) < 0.015, f"{scene} marker {m}"


def test_edge_fit_refits_quads_that_started_far():
    """Motion-blurred quads the detector hands over 1-5 px off (the shipped table's
    moving top at about 10 px a frame, frames 326-426) are fitted again from the first
    fit's corners: each corner ends within 0.4 px of the truth (measured: 0.3 px at
    most, 0.11 px median), where a single fit leaves some about a pixel off (1.06)."""
    import cv2

    from vision_artic.core.track_config import DetectorConfig
    from vision_artic.geometry import marker_corners, transform_points
    from vision_artic.tracking.detect import detect_markers
    from vision_artic.tracking.detector import make_detector
    from vision_artic.tracking.edges import refine_corners_edge

    d = VIDEOS / "table_on_floor"
    if not (d / "video.mp4").is_file():
        pytest.skip(f"{d}/video.mp4 not shipped")
    info = json.loads((d / "ground_truth.json").read_text())
    cam = read_calibration(d / "calib.yaml")
    gt = read_tracks(d / "tracks_gt.csv").of_marker(1)
    truth = dict(zip(gt.frame.tolist(), gt.matrices(), strict=True))
    plain = make_detector(info["dictionary"], DetectorConfig(refinement="none"))
    size = float(info["marker_sizes"]["1"])
    once, twice, start = [], [], []
    video = cv2.VideoCapture(str(d / "video.mp4"))
    for i in range(427):
        ok, frame = video.read()
        assert ok
        if i < 326 or i % 3 or i not in truth:
            continue
        found = detect_markers(frame, plain)
        k = np.flatnonzero(found.ids == 1)
        if len(k) == 0:
            continue
        gray = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        c0 = found.corners[k[:1]]
        true = cam.project_points(transform_points(truth[i], marker_corners(size)))
        start.append(np.linalg.norm(c0[0] - true, axis=1).max())
        for out, refit in ((once, np.inf), (twice, 1.0)):
            c = refine_corners_edge(gray, c0, 8, cam, refit_px=refit)[0]
            out.append(np.linalg.norm(c - true, axis=1))
    once, twice = np.array(once), np.array(twice)
    assert len(twice) >= 25 and np.median(start) > 1.0
    assert twice.max() < 0.4 and np.median(twice) < 0.2, (twice.max(), np.median(twice))
    assert once.max() > 0.8  # what the refit is for


@pytest.mark.real
def test_validation_slider_frame_marker_stays_off_the_mirror(data_dir):
    """The independent renderer's slider (tests/data/validation_renders: 8 cm markers
    2.5 m away, mp4v): the frame's marker stands still about 7 degrees off head-on, its
    two solutions 6-14 degrees apart and fitting within hundredths of a pixel of each
    other. Its corner errors repeat in every frame; weighed frame by frame, stretches of
    them led the track onto the mirrored solution (54 observations more than 10 degrees
    off, 58 of the frame marker's 240 on the mirror); counted once per distinct view,
    none. The panel's marker keeps its orientation noise (measured 2 single frames
    10-12 degrees off, both solutions as far)."""
    folder = data_dir / "validation_renders"
    if not (folder / "slider.mp4").is_file():
        pytest.skip("validation render not in the test data")
    info = json.loads((folder / "slider.truth.json").read_text())
    config = TrackConfig(dictionary=info["dictionary"], marker_size_m=info["marker_size"])
    tracks = track_video(open_frames(folder / "slider.mp4"),
                         read_calibration(folder / "camera.yaml"),
                         config, progress=False)
    gt = read_tracks(folder / "slider.truth.csv")
    e, g, ig, ie = _matched(tracks, gt, 79)
    assert len(ie) >= 230
    _, dr = pose_errors(e.matrices()[ie], g.matrices()[ig])
    assert np.degrees(dr).max() < 6.0, np.degrees(dr).max()
    e, g, ig, ie = _matched(tracks, gt, 80)
    _, dr = pose_errors(e.matrices()[ie], g.matrices()[ig])
    assert np.sum(np.degrees(dr) > 10.0) <= 3
