"""Fisheye (equidistant) cameras through detection, pose, fusion and rendering."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from scipy.ndimage import map_coordinates
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import make_transforms, marker_corners, to_pq, transform_points
from vision_artic.io.calibration import read_calibration
from vision_artic.io.tracks import read_tracks
from vision_artic.io.video import open_frames
from vision_artic.parts import build_parts
from vision_artic.render import render_markers_image
from vision_artic.render.camera import Camera, fisheye_camera
from vision_artic.render.raster import Rasterizer
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.detector import make_detector
from vision_artic.tracking.poses import estimate_pose
from vision_artic.tracking.track import track_video

FLIP = Rotation.from_euler("x", 180, degrees=True)  # marker facing the camera


def facing_pose(euler_deg, t) -> np.ndarray:
    """cam_T_marker: a marker turned by ``euler_deg`` from facing the camera, at ``t``."""
    rot = Rotation.from_euler("xyz", euler_deg, degrees=True) * FLIP
    return make_transforms(rot, np.array([t], dtype=float))[0]


@pytest.fixture(scope="module")
def cam() -> Camera:
    return fisheye_camera(640, 480)


# markers at about 0, 35 and 45 degrees off the axis
POSES = [facing_pose([20, -30, 10], [0.0, 0.0, 0.5]),
         facing_pose([-35, 5, 60], [0.35, 0.3, 0.4]),
         facing_pose([40, 0, 0], [0.1, -0.35, 0.45])]


def test_fisheye_camera_keeps_its_lens_when_scaled():
    big = fisheye_camera(1280, 720)
    small = big.scaled(640, 360)
    assert small.intrinsics.model == "fisheye"
    assert np.array_equal(small.dist, big.dist)
    p = np.array([[0.4, -0.2, 0.3], [0.0, 0.0, 1.0]])  # one ray 55 degrees off the axis
    assert np.allclose(small.project(p), (big.project(p) + 0.5) / 2 - 0.5, atol=1e-9)


def test_rendered_fisheye_edges_are_curved_where_the_lens_puts_them(cam):
    """The image of a straight marker edge bends through the projected curve, not the chord."""
    img = render_markers_image(cam, [(i, 0.08, T) for i, T in enumerate(POSES)],
                               supersample=4, background=255, quiet_modules=3)
    g = img[..., 1].astype(float) / 255.0
    s = np.linspace(-1.5, 1.5, 401)
    bends = []
    for T in POSES:
        c3 = transform_points(T, marker_corners(0.08))
        for k in range(4):
            a, b = c3[k], c3[(k + 1) % 4]
            mid = cam.project(0.5 * (a + b))[0]
            tangent = cam.project(0.5 * (a + b) + 1e-4 * (b - a))[0] - mid
            normal = np.array([-tangent[1], tangent[0]]) / np.linalg.norm(tangent)
            w = map_coordinates(g, [mid[1] + s * normal[1], mid[0] + s * normal[0]], order=1)
            if w[0] > w[-1]:
                w = w[::-1]
            # the edge's offset from the projected midpoint (exact for an area-sampled step)
            assert abs(1.5 - np.trapezoid(w, s)) < 0.1
            ends = cam.project(np.stack([a, b]))
            bends.append(np.linalg.norm(mid - ends.mean(axis=0)))
    assert max(bends) > 0.5  # a warp of the corners alone would draw the chord there


def test_fisheye_corners_and_poses(cam):
    img = render_markers_image(cam, [(i, 0.08, T) for i, T in enumerate(POSES)],
                               supersample=4, seed=3)
    det = detect_markers(img, make_detector(intrinsics=cam.intrinsics))
    assert sorted(det.ids.tolist()) == [0, 1, 2]
    for m, c in zip(det.ids, det.corners, strict=True):
        T = POSES[m]
        assert np.abs(c - cam.project(transform_points(T, marker_corners(0.08)))).max() < 0.15
        cand = estimate_pose(c, 0.08, cam.intrinsics)
        assert np.linalg.norm(cand.cam_T_marker[0, :3, 3] - T[:3, 3]) < 0.004
        # the reprojection error is in the image as seen: the fisheye projection of the pose
        obj = marker_corners(0.08).reshape(-1, 1, 3)
        rvec = cv2.Rodrigues(cand.cam_T_marker[0, :3, :3])[0]
        proj, _ = cv2.fisheye.projectPoints(obj, rvec, cand.cam_T_marker[0, :3, 3], cam.K,
                                            cam.dist)
        rms = np.sqrt(np.mean((proj.reshape(4, 2) - c) ** 2))
        assert cand.reproj_err[0] == pytest.approx(rms, rel=1e-6)
        assert cand.reproj_err[0] < 0.1


def test_fisheye_pose_of_corners_past_90_degrees_is_none(cam):
    c = np.array([[2.0, 2.0], [-300.0, 2.0], [-300.0, -300.0], [2.0, -300.0]])
    cand = estimate_pose(c, 0.05, cam.intrinsics)
    assert not np.any(np.isfinite(cand.reproj_err))


def test_rasterizer_refuses_a_camera_seeing_past_90_degrees():
    wide = CameraIntrinsics(np.array([[150.0, 0, 319.5], [0, 150.0, 239.5], [0, 0, 1]]),
                            np.zeros(4), 640, 480, model="fisheye")
    with pytest.raises(VisionArticError, match="90 degrees"):
        Rasterizer(Camera(wide), 1)


def test_part_fusion_with_a_fisheye():
    """Joint PnP over a part's two markers, 40-55 degrees off the axis, exact corners: the
    part pose is recovered from tracked poses 1 cm off; with the corners taken for a
    pinhole camera it is not."""
    intr = fisheye_camera(640, 480).intrinsics
    rng = np.random.default_rng(4)
    part_T_m1 = make_transforms(Rotation.identity(), np.array([[0.12, 0.0, 0.0]]))[0]
    frames, markers, poses, corners = [], [], [], []
    truth = []
    for f in range(12):
        cam_T_part = facing_pose(rng.uniform(-15, 15, 3), [-0.45 + 0.01 * f, -0.2, 0.4])
        truth.append(cam_T_part)
        for m, part_T_m in ((0, np.eye(4)), (1, part_T_m1)):
            T = cam_T_part @ part_T_m
            frames.append(f)
            markers.append(m)
            off = np.eye(4)
            off[:3, 3] = [0.01, 0.0, 0.0]
            poses.append(off @ T)
            corners.append(intr.project_points(transform_points(T, marker_corners(0.05))))
    pos, quat = to_pq(np.asarray(poses))
    c = np.asarray(corners).reshape(-1, 8)
    extra = {f"c{i}{a}": c[:, 2 * i + j] for i in range(4) for j, a in enumerate("xy")}
    frames = np.asarray(frames)
    tracks = Tracks(frames, frames / 30.0, np.asarray(markers), pos, quat, extra)
    _, parts = build_parts(tracks, intr, 0.05)
    assert parts.ids == ["p0"]
    err = np.linalg.norm(parts.poses["p0"][:, :3, 3] - np.asarray(truth)[:, :3, 3], axis=1)
    assert err.max() < 1e-6
    pinhole = CameraIntrinsics(intr.camera_matrix, np.zeros(5), 640, 480)
    _, wrong = build_parts(tracks, pinhole, 0.05)
    err = np.linalg.norm(wrong.poses["p0"][:, :3, 3] - np.asarray(truth)[:, :3, 3], axis=1)
    assert np.median(err) > 0.005


@pytest.fixture(scope="module")
def fisheye_video(tmp_path_factory):
    from vision_artic.cli.render import render_to_folder
    from vision_artic.render.settings import RenderSettings

    out = tmp_path_factory.mktemp("fisheye_cabinet")
    st = RenderSettings(width=640, height=480, seconds=1.5, seed=1, lens="fisheye")
    return render_to_folder("cabinet", out, st, progress=False)


def _pose_errors(tracks: Tracks, gt: Tracks) -> tuple[np.ndarray, np.ndarray]:
    row = {(f, m): i for i, (f, m) in enumerate(zip(gt.frame, gt.marker, strict=True))}
    idx = np.array([row[(f, m)] for f, m in zip(tracks.frame, tracks.marker, strict=True)])
    dp = np.linalg.norm(tracks.position - gt.position[idx], axis=1)
    da = (Rotation.from_quat(tracks.quat_xyzw).inv()
          * Rotation.from_quat(gt.quat_xyzw[idx])).magnitude()
    return dp, np.degrees(da)


@pytest.mark.slow
def test_fisheye_video_tracked_with_its_calibration(fisheye_video):
    """Measured: with the fisheye calibration 111 observations, median errors 1.3 mm and
    1.6 deg (the pinhole render of the same scene: 3.5 mm, 2.1 deg); taken for an ideal
    pinhole, 29 mm and 4.2 deg."""
    calib = read_calibration(fisheye_video["calib"])
    assert calib.model == "fisheye" and len(calib.dist_coeffs) == 4
    gt_json = json.loads(fisheye_video["ground_truth"].read_text())
    assert gt_json["camera"]["model"] == "fisheye"
    gt = read_tracks(fisheye_video["tracks"])
    config = TrackConfig(dictionary=gt_json["dictionary"], marker_size_m=0.05,
                         marker_sizes={int(k): v for k, v in gt_json["marker_sizes"].items()})
    tracks = track_video(open_frames(fisheye_video["video"]), calib, config, progress=False)
    dp, da = _pose_errors(tracks, gt)
    assert len(tracks) >= 90
    for moving in (2, 3):  # the drawers
        assert (tracks.marker == moving).sum() >= 20
    assert np.median(dp) < 0.004 and np.median(da) < 2.5
    assert np.median(tracks.extra["reproj_err"]) < 0.1  # image pixels
    pinhole = CameraIntrinsics(calib.camera_matrix, np.zeros(5), calib.width, calib.height)
    wrong = track_video(open_frames(fisheye_video["video"]), pinhole, config, progress=False)
    dp_w, da_w = _pose_errors(wrong, gt)
    assert np.median(dp_w) > 0.015 and np.median(dp_w) > 5 * np.median(dp)
    assert np.median(da_w) > np.median(da)
