"""Real camera images of markers (tests/data): ids, corners, relative poses."""

from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.track_config import DetectorConfig
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.detector import make_detector
from vision_artic.tracking.poses import estimate_pose

pytestmark = pytest.mark.real

SINGLE = {  # OpenCV's own test expectations (pixels, +-1 px, corner order as detected)
    40: [(359, 310), (404, 310), (410, 350), (362, 350)],
    98: [(427, 255), (469, 256), (477, 289), (434, 288)],
    62: [(233, 273), (190, 273), (196, 241), (237, 241)],
    23: [(298, 185), (334, 186), (335, 212), (297, 211)],
    124: [(425, 163), (430, 186), (394, 186), (390, 162)],
    203: [(195, 155), (230, 155), (227, 178), (190, 178)],
}


def test_singlemarkersoriginal(data_dir):
    img = cv2.imread(str(data_dir / "opencv_aruco" / "singlemarkersoriginal.jpg"))
    det = detect_markers(img, make_detector("DICT_6X6_250"))
    assert sorted(det.ids.tolist()) == sorted(SINGLE)
    # OpenCV's expected corners are its own unrefined ones, rounded: they sit inside the
    # edge, where ours (on the edge) do not. All but one coordinate of 48 are within
    # 1 px; the worst is 1.08 px.
    errs = np.array([np.abs(c - np.array(SINGLE[int(mid)]))
                     for mid, c in zip(det.ids, det.corners, strict=True)])
    assert np.median(errs) < 0.5
    assert np.mean(errs <= 1.0) >= 0.95 and errs.max() < 1.25
    plain = detect_markers(img, make_detector("DICT_6X6_250", DetectorConfig(refinement="none")))
    assert sorted(plain.ids.tolist()) == sorted(SINGLE)


def _read_apriltag_reference(path):
    quads = []
    for line in path.read_text().splitlines():
        nums = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?", line)]
        if len(nums) == 9:
            quads.append(np.array(nums[1:]).reshape(4, 2))
    return np.array(quads)


@pytest.mark.parametrize("profile, rate", [("fast", 0.7), ("thorough", 0.85)])
def test_apriltag_photos(data_dir, profile, rate):
    """Tags matched to AprilTag 3's reference corners.

    AprilTag puts the centre of pixel (0, 0) at (0.5, 0.5), OpenCV at (0, 0): the
    reference is shifted by -0.5 px before comparing. We do not find every tiny tag
    (reference tags down to ~10 px a side: of 47, "fast" finds 35, "thorough" 41, OpenCV's
    defaults 36); those we find match to well under 1 px.
    """
    n_ref = n_found = 0
    errs, sides = [], []
    detector = make_detector(config=DetectorConfig(profile=profile))
    for img_path in sorted((data_dir / "apriltag").glob("*.jpg")):
        ref = _read_apriltag_reference(img_path.with_suffix(".txt")) - 0.5
        det = detect_markers(cv2.imread(str(img_path)), detector)
        n_ref += len(ref)
        for q in ref:
            if len(det) == 0:
                continue
            k = np.argmin(np.linalg.norm(det.corners.mean(axis=1) - q.mean(axis=0), axis=1))
            if np.linalg.norm(det.corners[k].mean(axis=0) - q.mean(axis=0)) > 3:
                continue
            n_found += 1
            # the reference winds the other way round: best cyclic match of either order
            errs.append(min(np.abs(np.roll(det.corners[k][::s], r, axis=0) - q).max()
                            for r in range(4) for s in (1, -1)))
            sides.append(np.linalg.norm(q[1] - q[0]))
    assert n_found >= rate * n_ref, (n_found, n_ref)
    errs, sides = np.asarray(errs), np.asarray(sides)
    assert np.median(errs) < 0.6, np.median(errs)
    # tags of 20 px and more match closely; the tiniest ones only "thorough" finds do not
    assert np.percentile(errs[sides >= 20], 90) < 1.5


def duckietown_yaw_errors(data_dir, refinement: str = "edge") -> np.ndarray:
    """|relative yaw to the 0-degree image - the image's angle| (degrees) of the real
    Duckietown turntable images, with the given corner refinement."""
    folder = data_dir / "duckietown"
    K = np.array([329.8729619143081, 0.0, 528.0, 0.0, 332.94611303946357, 396.0,
                  0.0, 0.0, 1.0]).reshape(3, 3)
    cam = CameraIntrinsics(K, np.zeros(5), 1056, 792)
    det = make_detector("DICT_APRILTAG_36h11", DetectorConfig(refinement=refinement))
    R = {}
    for f in folder.glob("test_image_rotation_*.png"):
        angle = int(re.findall(r"rotation_(-?\d+)", f.name)[0])
        d = detect_markers(cv2.imread(str(f)), det)
        if len(d):
            R[angle] = estimate_pose(d.corners[0], 0.065, cam).cam_T_marker[0, :3, :3]
    assert 0 in R and len(R) >= 13
    return np.array([abs(np.degrees(Rotation.from_matrix(Ra @ R[0].T).magnitude()) - abs(a))
                     for a, Ra in R.items() if a != 0])


def test_duckietown_relative_yaw(data_dir):
    """Relative yaw to the 0-degree image within 2 deg (median), worst no worse than 6.2."""
    errs = duckietown_yaw_errors(data_dir)
    assert np.median(errs) < 2.0, np.median(errs)
    assert np.max(errs) <= 6.2, np.max(errs)


def test_duckietown_yaw_pattern_refinement(data_dir):
    """The opt-in pattern refinement lowers the median yaw error and keeps the worst no
    worse than 6.2 degrees."""
    edge = duckietown_yaw_errors(data_dir, "edge")
    pattern = duckietown_yaw_errors(data_dir, "pattern")
    assert np.median(pattern) < 0.85 * np.median(edge), (np.median(edge), np.median(pattern))
    assert np.max(pattern) <= 6.2
