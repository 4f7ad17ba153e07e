"""Planar pose estimation, ambiguity resolution over time, smoothing."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_detect import camera_720p, marker_corners_3d, pose, project

from vision_artic.errors import VisionArticError
from vision_artic.geometry import marker_corners, pose_errors, rotation_angle
from vision_artic.tracking.poses import (
    NOISE_PRIOR_OBS,
    corner_noise,
    estimate_pose,
    is_valid_pose,
    repeated_views,
    resolve_ambiguity,
)
from vision_artic.tracking.smoothing import smooth_track


def test_object_points_match_contract():
    pts = marker_corners(0.1)
    assert np.allclose(pts, marker_corners_3d(0.1))
    assert np.allclose(pts[0], [-0.05, 0.05, 0])  # top-left, y up


def test_exact_corners_give_exact_pose():
    cam = camera_720p(np.array([-0.2, 0.05, 0.001, -0.001, 0.0]))
    T = pose((0.1, -0.05, 1.0), (25, -10, 40))
    c = project(cam, T, marker_corners_3d(0.06))
    cand = estimate_pose(c, 0.06, cam)
    dp, dr = pose_errors(cand.cam_T_marker[:1], T)
    assert dp[0] < 1e-6 and dr[0] < 1e-6
    assert cand.reproj_err[0] < 1e-6 and 0 <= cand.ambiguity <= 1
    # the second solution is the mirrored one: a clearly different rotation
    assert rotation_angle(cand.cam_T_marker[1, :3, :3], T[:3, :3]) > np.radians(10)
    with pytest.raises(VisionArticError, match="positive"):
        estimate_pose(c, 0.0, cam)


def _noisy_sequence(n=150, distance=2.0, size=0.06, noise_px=0.3, seed=0):
    """A small marker swinging slowly at ``distance``: ground truth and both solutions."""
    rng = np.random.default_rng(seed)
    cam = camera_720p()
    frames = np.arange(n)
    gt, cands, errs = [], [], []
    for i in frames:
        a = 25 * np.sin(2 * np.pi * i / 90)
        T = pose((0.15, 0.05, distance), (a, 12 + 0.2 * a, 5 + i * 0.5))
        c = project(cam, T, marker_corners_3d(size)) + rng.normal(0, noise_px, (4, 2))
        cand = estimate_pose(c, size, cam)
        gt.append(T)
        cands.append(cand.cam_T_marker)
        errs.append(cand.reproj_err)
    return frames, np.array(gt), np.array(cands), np.array(errs)


def _flips(T_hat, T_gt, thr_deg=15.0):
    return int(np.sum(np.degrees(pose_errors(T_hat, T_gt)[1]) > thr_deg))


def test_temporal_resolution_removes_flips():
    frames, gt, cands, errs = _noisy_sequence()
    baseline = cands[:, 0]  # the lower reprojection error
    n_base = _flips(baseline, gt)
    assert n_base >= 5  # the ambiguity is real at this size
    choice = resolve_ambiguity(frames, cands, errs)
    ours = cands[np.arange(len(frames)), choice]
    assert _flips(ours, gt) == 0
    # with a gap in the middle the two halves are still resolved
    keep = np.r_[0:60, 100:150]
    choice = resolve_ambiguity(frames[keep], cands[keep], errs[keep])
    assert _flips(cands[keep, choice], gt[keep]) == 0


def test_resolution_follows_clear_evidence():
    """A single observation, or clear reprojection errors, pick the better solution."""
    frames, gt, cands, errs = _noisy_sequence(n=5, distance=0.5, noise_px=0.05)
    choice = resolve_ambiguity(frames, cands, errs)
    assert np.all(choice == 0)
    assert resolve_ambiguity(frames[:0], cands[:0], errs[:0]).shape == (0,)


def test_near_frontal_track_follows_the_better_fit():
    """A marker swinging through nearly head-on (1.4-7.7 degrees off its line of sight),
    sharp corners (0.03 px noise): the two solutions are within a few degrees of each
    other near head-on, so continuity cannot tell the branches apart there; the
    reprojection errors can, once weighed by the true corner noise."""
    rng = np.random.default_rng(0)
    cam = camera_720p()
    frames = np.arange(60)
    gt, cands, errs = [], [], []
    for i in frames:
        a = 6 * np.sin(2 * np.pi * i / 30)
        T = pose((0.0, 0.0, 2.0), (a + 1.0, 0.7 * a - 1.0, i))
        cand = estimate_pose(project(cam, T, marker_corners_3d(0.06))
                             + rng.normal(0, 0.03, (4, 2)), 0.06, cam)
        gt.append(T)
        cands.append(cand.cam_T_marker)
        errs.append(cand.reproj_err)
    gt, cands, errs = np.array(gt), np.array(cands), np.array(errs)
    chosen = cands[frames, resolve_ambiguity(frames, cands, errs)]
    assert _flips(chosen, gt, thr_deg=10.0) == 0
    # weighed as 0.5 px noise, the errors hardly count and the mirrored branch is taken
    chosen = cands[frames, resolve_ambiguity(frames, cands, errs, sigma_px=0.5)]
    assert _flips(chosen, gt, thr_deg=10.0) > 0


def test_corner_noise_grows_with_image_speed():
    frames = np.array([0, 1, 2, 10, 50])
    quad = np.array([[0, 0], [20, 0], [20, 20], [0, 20]], np.float64)
    shift = np.array([0.0, 0.0, 10.0, 26.0, 26.0])  # pixels along x
    corners = quad[None] + shift[:, None, None] * np.array([1.0, 0.0])
    sigma = corner_noise(frames, corners, sigma_px=0.1, sigma_blur=0.1, max_gap_frames=30)
    # still to frame 1, 10 px a frame to frame 2, 2 px a frame over 8 frames to frame 10;
    # frame 50 is too far from 10 to measure its speed
    speed = np.array([0.0, 10.0, 10.0, 2.0, 0.0])
    assert np.allclose(sigma, np.sqrt(0.1 ** 2 + (0.1 * speed) ** 2))
    assert np.allclose(corner_noise(frames, corners, 0.2, 0.0), 0.2)
    assert corner_noise(frames[:1], corners[:1], 0.1, 0.1).tolist() == [0.1]


def test_invalid_candidates_never_chosen():
    frames, gt, cands, errs = _noisy_sequence(n=10)
    cands = cands.copy()
    cands[3, 0, :3, :3] = -cands[3, 0, :3, :3]  # det -1
    cands[5, 0, 0, 0] = np.nan
    choice = resolve_ambiguity(frames, cands, errs)
    assert choice[3] == 1 and choice[5] == 1
    assert not is_valid_pose(cands[3, 0]) and not is_valid_pose(cands[5, 0])
    assert is_valid_pose(cands[3, 1])


def test_smoothing_no_lag_and_resets_on_jump():
    n = 60
    frames = np.arange(n)
    rots = Rotation.from_rotvec(np.outer(frames * 0.01, [0.3, 1.0, 0.2]) /
                                np.linalg.norm([0.3, 1.0, 0.2]))
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = rots.as_matrix()
    T[:, :3, 3] = np.c_[0.002 * frames, np.zeros(n), 1.0 + 0.001 * frames]
    rng = np.random.default_rng(1)
    noisy = T.copy()
    noisy[:, :3, 3] += rng.normal(0, 0.001, (n, 3))
    sm = smooth_track(frames, noisy)
    dp_raw, _ = pose_errors(noisy[20:], T[20:])
    dp_sm, dr_sm = pose_errors(sm[20:], T[20:])
    assert np.mean(dp_sm) < 0.8 * np.mean(dp_raw)  # less noise
    # no lag: the mean signed error along the motion stays small
    assert abs(np.mean((sm - T)[20:, 0, 3])) < 3e-4
    # a jump (a flip-sized rotation) restarts the filter: the output follows at once
    jumped = T.copy()
    flip = Rotation.from_euler("x", 40, degrees=True).as_matrix()
    jumped[30:, :3, :3] = flip @ jumped[30:, :3, :3]
    sj = smooth_track(frames, jumped)
    assert pose_errors(sj[30:31], jumped[30:31])[1][0] < 1e-6
    assert np.all(is_valid_pose(sj))


def test_smoothing_follows_curved_motion_without_lag_and_shrinks_noise():
    """A hand-held wobble (3 deg, 2 s period) and a 5 cm sway: the smoother reproduces
    the noiseless motion (no lag or overshoot at the turns) and cuts white orientation
    and position noise by more than half."""
    n = 120
    frames = np.arange(n)
    u = 2 * np.pi * frames / 60
    rots = Rotation.from_euler("xyz", np.c_[3 * np.sin(u), 2 * np.cos(1.3 * u), 0.2 * frames],
                               degrees=True)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = rots.as_matrix()
    T[:, :3, 3] = np.c_[0.05 * np.sin(0.7 * u), np.zeros(n), 1.8 + 0.03 * np.sin(1.1 * u)]
    dp, dr = pose_errors(smooth_track(frames, T), T)
    assert dp.max() < 5e-4 and np.degrees(dr.max()) < 0.05  # 1% of the 5 cm sway
    rng = np.random.default_rng(3)
    noisy = T.copy()
    noisy[:, :3, :3] = (Rotation.from_rotvec(rng.normal(0, np.deg2rad(1.0), (n, 3)))
                        * rots).as_matrix()
    noisy[:, :3, 3] += rng.normal(0, 0.002, (n, 3))
    dp_raw, dr_raw = pose_errors(noisy, T)
    dp_sm, dr_sm = pose_errors(smooth_track(frames, noisy), T)
    assert np.median(dr_sm) < 0.5 * np.median(dr_raw)
    assert np.median(dp_sm) < 0.5 * np.median(dp_raw)


def test_smoothing_keeps_segments_apart():
    """A gap longer than max_gap_frames starts a new segment: poses on either side are
    fitted from their own side only (a constant pose on each side comes back exactly)."""
    frames = np.r_[np.arange(10), np.arange(30, 40)]
    T = np.tile(np.eye(4), (20, 1, 1))
    T[10:, :3, 3] = [0.05, 0.0, 0.0]  # moved 5 cm while unseen
    T[10:, :3, :3] = Rotation.from_euler("z", 15, degrees=True).as_matrix()
    sm = smooth_track(frames, T)
    dp, dr = pose_errors(sm, T)
    assert dp.max() < 1e-9 and dr.max() < 1e-9


def test_corner_noise_of_a_noisy_track_comes_from_its_reprojection_errors():
    """A track whose corners fit their poses to 0.3 px RMS is weighed as 0.6 px noise (twice
    the median residual of 8 coordinates after 6 fitted parameters), a clean one keeps the
    floor, and a non-finite error does not count."""
    frames = np.arange(5)
    corners = np.zeros((5, 4, 2))
    noisy = corner_noise(frames, corners, 0.1, 0.0, reproj_err=np.full(5, 0.3))
    assert np.allclose(noisy, 0.6)
    # a clean one is pooled with the floor: sigma_px counts as prior_obs observations
    clean = corner_noise(frames, corners, 0.1, 0.0, reproj_err=np.full(5, 0.01))
    assert np.allclose(clean, np.sqrt((10 * 0.1 ** 2 + 5 * 0.02 ** 2) / 15))
    assert np.allclose(corner_noise(frames, corners, 0.1, 0.0, reproj_err=np.full(5, 0.01),
                                    prior_obs=np.inf), 0.1)
    assert np.allclose(corner_noise(frames, corners, 0.1, 0.0, reproj_err=np.full(5, 0.01),
                                    prior_obs=0.0), 0.02)
    err = np.array([0.3, 0.3, np.inf, 0.3, 0.3])
    assert np.allclose(corner_noise(frames, corners, 0.1, 0.0, reproj_err=err), 0.6)


def _crossing_track(seed: int, noise_px: float = 0.03, speed_deg: float = 2.5,
                    miss_deg: float = 0.5, n_before: int = 25, n_after: int = 5):
    """A 6 cm marker at 1.8 m whose tilt off its line of sight passes linearly within
    ``miss_deg`` of head-on at ``speed_deg`` a frame (in a random direction), the track
    ending ``n_after`` frames after the crossing; it drifts 1 mm a frame sideways and
    rolls. Returns frames, true poses, both IPPE solutions of the noisy corners, their
    reprojection errors and the corners."""
    rng = np.random.default_rng(seed)
    cam = camera_720p()
    p = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3), 1.8])
    z = -p / np.linalg.norm(p)  # the marker's normal at zero tilt: towards the camera
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    facing = np.c_[x, np.cross(z, x), z]
    a = rng.uniform(0, 2 * np.pi)
    u, w = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
    k0 = n_before + rng.uniform(0, 1)
    frames = np.arange(n_before + n_after)
    gt, cands, errs, corners = [], [], [], []
    for k in frames:
        tilt = speed_deg * (k - k0) * u + miss_deg * w
        T = np.eye(4)
        T[:3, :3] = (facing @ Rotation.from_rotvec(np.radians(np.r_[tilt, 0.0])).as_matrix()
                     @ Rotation.from_euler("z", 30 + 0.5 * k, degrees=True).as_matrix())
        T[:3, 3] = p + [0.001 * k, 0.0, 0.0]
        c = project(cam, T, marker_corners_3d(0.06)) + rng.normal(0, noise_px, (4, 2))
        cand = estimate_pose(c, 0.06, cam)
        gt.append(T)
        cands.append(cand.cam_T_marker)
        errs.append(cand.reproj_err)
        corners.append(c)
    return frames, np.array(gt), np.array(cands), np.array(errs), np.array(corners)


def test_head_on_crossing_passes_through_with_sharp_corners():
    """Tracks whose tilt passes through head-on, ending 5 frames after, with sharp
    corners (0.03 px): the two solutions swap at the crossing, and a bounce onto the
    mirrored one costs the rotation's random walk little. Weighed by the tracks' own
    noise (pooled with the 0.1 px floor) the reprojection errors keep every track on the
    true branch; with the floor held at 0.1 px one of these tracks bounces."""
    flipped = {}
    for prior in (NOISE_PRIOR_OBS, np.inf):
        flipped[prior] = []
        for seed in range(12):
            frames, gt, cands, errs, corners = _crossing_track(seed)
            sigma = corner_noise(frames, corners, 0.1, 0.1, 30, reproj_err=errs[:, 0],
                                 prior_obs=prior)
            chosen = cands[frames, resolve_ambiguity(frames, cands, errs, sigma)]
            flipped[prior].append(_flips(chosen, gt, thr_deg=10.0))
    assert sum(flipped[NOISE_PRIOR_OBS]) == 0, flipped
    assert sum(flipped[np.inf]) > 0, flipped


def test_still_marker_does_not_follow_stretches_of_repeated_errors():
    """A still marker 2.5 m away, 7 degrees off head-on: its corners are the same in every
    frame of a stretch (the same pixels: on a still marker the sampling, blur and codec
    errors repeat), and the stretches' errors lean towards the mirrored solution by
    different amounts, in three of eight more than halfway (the mirrored solution fits
    those 30 frames better), in all eight together less. Counted frame by frame as
    independent evidence, 30 repeats of one error outweighed the continuity and the
    track followed the mirror through those stretches and the weaker ones between
    (150 of the 240 frames; the failure of the validation slider's frame marker);
    counted once per distinct view (repeated_views), the track stays on the true
    branch."""
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.tracking.online import Collector

    rng = np.random.default_rng(3)
    cam = camera_720p()
    T = pose((0.05, -0.03, 2.5), (7.0, 0.0, 20.0))
    true_uv = project(cam, T, marker_corners_3d(0.06))
    first = estimate_pose(true_uv, 0.06, cam)
    mirror = first.cam_T_marker[int(np.argmax(pose_errors(first.cam_T_marker,
                                                           np.stack([T, T]))[1]))]
    lean = project(cam, mirror, marker_corners_3d(0.06)) - true_uv  # towards the mirror
    obs = Collector(TrackConfig(marker_size_m=0.06), "video", "still")
    for s, a in enumerate([0.2, 0.75, 0.3, 0.7, 0.1, 0.8, 0.25, 0.3]):
        uv = true_uv + a * lean + rng.normal(0, 0.01, (4, 2))  # this stretch's error
        for i in range(30 * s, 30 * s + 30):
            corners = uv + rng.normal(0, 0.001, (4, 2))  # the same pixels, again
            obs.add(i, i / 30, 5, estimate_pose(corners, 0.06, cam), corners)
    tracks = obs.close()
    err = np.degrees(pose_errors(tracks.matrices(), np.broadcast_to(T, (len(tracks), 4, 4)))[1])
    assert len(tracks) == 240
    assert np.sum(err > 5.0) == 0, np.flatnonzero(err > 5.0)


def test_repeated_views_counts_views_on_the_same_pixels():
    """n views on the same pixels count n each, a view a pixel from all others 1, and
    views a quarter of the radius apart count part of each other (the triangle)."""
    quad = np.array([[100.0, 100.0], [140.0, 100.0], [140.0, 140.0], [100.0, 140.0]])
    same = np.stack([quad] * 5 + [quad + 1.0])
    assert repeated_views(same).tolist() == [5.0] * 5 + [1.0]
    near = np.stack([quad, quad + 0.25 / np.sqrt(2)])  # 0.25 px apart (RMS)
    w = repeated_views(near, radius_px=0.5)
    assert np.allclose(w, 1.5)
    assert repeated_views(np.zeros((0, 4, 2))).shape == (0,)
    nan = np.stack([quad, np.full((4, 2), np.nan)])
    assert repeated_views(nan).tolist() == [1.0, 1.0]
    # a long still track is counted in blocks of consecutive observations
    assert repeated_views(np.stack([quad] * 7), block=3).tolist() == [3.0] * 6 + [1.0]
