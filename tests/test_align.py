"""Dense pattern alignment of marker quads (vision_artic.tracking.align)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.geometry import make_transforms, marker_corners, pose_errors, transform_points
from vision_artic.render import default_camera, render_markers_image
from vision_artic.render.camera import fisheye_camera
from vision_artic.render.raster import Rasterizer
from vision_artic.render.video import VideoWriter, read_video_frames
from vision_artic.tracking.align import (
    MAX_CELL_PX,
    MIN_CELL_PX,
    QUIET_MODULES,
    marker_template,
    refine_corners_dense,
)
from vision_artic.tracking.config import DetectorConfig, TrackConfig
from vision_artic.tracking.detect import detect_markers, make_detector
from vision_artic.tracking.track import MarkerTracker

DICT = "DICT_APRILTAG_36h11"
SIZE = 0.06
FACING = Rotation.from_euler("x", 180, degrees=True)


def frontal_pose(i: int, distance: float = 1.8, x: float = 0.1) -> np.ndarray:
    """A marker within a few degrees of head-on, wobbling (frame ``i``)."""
    R = FACING * Rotation.from_euler("xyz", [3 * np.sin(0.3 * i), 2.5 * np.cos(0.4 * i),
                                             10 + 3 * i], degrees=True)
    return make_transforms(R, [[x, -0.05, distance]])[0]


def true_quad(cam, T: np.ndarray) -> np.ndarray:
    return cam.project(transform_points(T, marker_corners(SIZE)))


def shape_noise(quad: np.ndarray, sigma: float, rng) -> np.ndarray:
    """``quad`` with Gaussian corner noise that keeps its centroid and mean radius (the
    part the alignment replaces)."""
    q = quad + rng.normal(0, sigma, quad.shape)
    c0, r0 = quad.mean(axis=0), np.linalg.norm(quad - quad.mean(axis=0), axis=1).mean()
    r = np.linalg.norm(q - q.mean(axis=0), axis=1).mean()
    return c0 + (q - q.mean(axis=0)) * r0 / r


def test_template_shape_mask_and_corners():
    tpl, mask, corners = marker_template(DICT, 7, 4)
    modules = 8 + 2 * QUIET_MODULES
    assert tpl.shape == mask.shape == (modules * 4, modules * 4)
    # the black square's corner pixels are black, the quiet zone white
    lo, hi = int(corners[0, 0] + 0.5), int(corners[2, 0] - 0.5)
    assert tpl[lo, lo] == 0 and tpl[hi, hi] == 0 and tpl[lo - 1, lo + 4] == 255
    # compared: the black square and the quiet zone's inner half, not its corners
    assert mask[lo, lo] == 255 and mask[lo - 1, lo + 4] == 255
    assert mask[0, lo + 4] == 0 and mask[lo - 1, lo - 1] == 0
    assert marker_template(DICT, 7, 4) is marker_template(DICT, 7, 4)  # cached


@pytest.mark.parametrize("camera", ["pinhole", "fisheye"])
def test_alignment_recovers_the_quads_shape(camera):
    """From outline corners with 0.15 px of shape noise, the alignment brings the quad
    within a third of that of the true one, with the lens's distortion (the default
    camera's barrel or a fisheye) handled in the undistorted crop."""
    cam = default_camera() if camera == "pinhole" else fisheye_camera()
    rast = Rasterizer(cam, 2)
    rng = np.random.default_rng(3)
    before, after = [], []
    for i in range(8):
        T = frontal_pose(i, distance=1.2 if camera == "fisheye" else 1.8, x=0.3)
        img = render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=1.0, seed=i,
                                   rasterizer=rast)
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        truth = true_quad(cam, T)
        noisy = shape_noise(truth, 0.15, rng)
        out, refined = refine_corners_dense(gray, noisy[None], np.array([5]), DICT,
                                            cam.intrinsics)
        assert refined[0]
        before.append(np.linalg.norm(noisy - truth, axis=1).mean())
        after.append(np.linalg.norm(out[0] - truth, axis=1).mean())
    assert np.median(after) < np.median(before) / 3, (np.median(before), np.median(after))


def test_not_kept_for_the_wrong_pattern_or_size():
    cam = default_camera()
    T = frontal_pose(0)
    img = render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=1.0, seed=0)
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    quad = true_quad(cam, T)[None]
    # another id's pattern does not correlate: the quad is returned as given
    out, refined = refine_corners_dense(gray, quad, np.array([6]), DICT, cam.intrinsics)
    assert not refined[0] and np.array_equal(out, quad)
    # cells outside [MIN_CELL_PX, MAX_CELL_PX] are left to the outline fit
    modules = 8
    for factor in (0.9 * MIN_CELL_PX, 1.1 * MAX_CELL_PX):
        centre = quad[0].mean(axis=0)
        r = np.linalg.norm(quad[0] - centre, axis=1).mean() / np.sqrt(2)
        scaled = centre + (quad - centre) * (factor * modules / 2) / r
        _, refined = refine_corners_dense(gray, scaled, np.array([5]), DICT, cam.intrinsics)
        assert not refined[0]
    # nothing in, nothing out
    out, refined = refine_corners_dense(gray, np.zeros((0, 4, 2)), np.zeros(0), DICT)
    assert out.shape == (0, 4, 2) and refined.shape == (0,)


def test_detector_refinement_pattern_is_opt_in():
    cam = default_camera()
    T = frontal_pose(2)
    img = render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=1.0, seed=2)
    assert DetectorConfig().refinement == "edge"
    a = detect_markers(img, make_detector(DICT, DetectorConfig(refinement="pattern"),
                                          intrinsics=cam.intrinsics))
    b = detect_markers(img, make_detector(DICT, intrinsics=cam.intrinsics))
    assert a.ids.tolist() == b.ids.tolist() == [5]
    # the outline's centroid is kept, the shape moves by hundredths of a pixel
    assert np.allclose(a.corners[0].mean(axis=0), b.corners[0].mean(axis=0), atol=1e-9)
    assert 0 < np.abs(a.corners - b.corners).max() < 0.3


def test_head_on_orientation_through_the_codec():
    """A marker nearly head-on at 1.8 m through H.264 (crf 26), tracks smoothed: the
    pattern's median orientation error is well below the outline fit's (here about 6
    against 0.8 degrees; 1.55 against 0.87 on the benchmark's 60-frame scene), no flips."""
    cam = default_camera()
    rast = Rasterizer(cam, 2)
    n = 24
    truth = [frontal_pose(i) for i in range(n)]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "frontal.mp4"
        w = VideoWriter(path, cam.width, cam.height, cam.fps, crf=26)
        for i, T in enumerate(truth):
            w.write(render_markers_image(cam, [(5, SIZE, T)], supersample=2, noise=1.5,
                                         seed=i, lighting=0.3, rasterizer=rast))
        w.close()
        frames = read_video_frames(path)
    err = {}
    for ref in ("edge", "pattern"):
        tracker = MarkerTracker(cam.intrinsics, TrackConfig(
            marker_size_m=SIZE, smoothing="cv", detector=DetectorConfig(refinement=ref)),
            kind="video")
        for i, img in enumerate(frames):
            tracker.add_frame(i, i / cam.fps, img)
        tracks = tracker.finish()
        assert len(tracks.frame) == n
        _, dr = pose_errors(tracks.matrices(), np.array([truth[f] for f in tracks.frame]))
        err[ref] = np.degrees(dr)
    assert np.all(err["pattern"] < 10.0)
    assert np.median(err["pattern"]) < 0.9 * np.median(err["edge"]), (
        np.median(err["edge"]), np.median(err["pattern"]))
