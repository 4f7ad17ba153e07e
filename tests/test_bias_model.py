"""The systematic term of the error bars: tracker errors that last a whole recording."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.learn_config import UncertaintyConfig
from vision_artic.core.pose_errors import PoseErrorModel
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks
from vision_artic.geometry import make_transforms, marker_corners
from vision_artic.learning.bias_model import (
    biased_poses,
    corner_jacobian,
    persistent_corner_noise,
    pose_error_model,
    reported_poses,
    systematic_deviations,
)
from vision_artic.learning.models import LINK_MODELS
from vision_artic.learning.uncertainty import CameraPoses, link_uncertainty, region_radius

K = np.array([[900.0, 0, 640], [0, 900.0, 360], [0, 0, 1]])


def project(T, X):
    P = X @ T[:3, :3].T + T[:3, 3]
    return (P[:, :2] / P[:, 2:]) * [K[0, 0], K[1, 1]] + K[:2, 2]


def poses(n, z=1.0, tilt=0.4, seed=0):
    rng = np.random.default_rng(seed)
    R = Rotation.from_rotvec(rng.normal(scale=tilt, size=(n, 3)) + [np.pi, 0, 0])
    return make_transforms(R, np.c_[rng.normal(scale=0.1, size=(n, 2)), np.full(n, z)])


def test_corner_jacobian_is_the_derivative_of_the_projection():
    T = poses(1)[0]
    X = marker_corners(0.05)
    J = corner_jacobian(T[None], X, K)[0]
    h = 1e-6
    for i in range(6):
        d = np.zeros(6)
        d[i] = h
        Tp = T.copy()
        Tp[:3, :3] = T[:3, :3] @ Rotation.from_rotvec(d[:3]).as_matrix()
        Tp[:3, 3] = T[:3, 3] + T[:3, :3] @ d[3:]
        num = (project(Tp, X) - project(T, X)).reshape(-1) / h
        assert np.allclose(J[:, i], num, rtol=1e-3, atol=1e-3)


def test_a_corner_offset_moves_the_pose_to_explain_it():
    T = poses(1)[0]
    X = marker_corners(0.05)
    b = np.random.default_rng(1).normal(scale=0.2, size=(4, 2))
    Tb = biased_poses(T[None], X, K, b)[0]
    # the biased pose reprojects closer to the offset corners than the true pose does
    target = project(T, X) + b
    assert np.linalg.norm(project(Tb, X) - target) < 0.7 * np.linalg.norm(b)


def test_depth_error_grows_with_the_square_of_the_distance():
    X = marker_corners(0.05)
    rng = np.random.default_rng(2)
    spread = []
    for z in (0.5, 1.0, 2.0):
        T = poses(1, z=z, tilt=0.0)[0]
        dz = [biased_poses(T[None], X, K, rng.normal(scale=0.1, size=(4, 2)))[0, 2, 3]
              - z for _ in range(400)]
        spread.append(np.std(dz))
    assert spread[1] / spread[0] == pytest.approx(4.0, rel=0.25)
    assert spread[2] / spread[1] == pytest.approx(4.0, rel=0.25)


def test_an_aspect_error_tilts_a_head_on_marker_to_second_order():
    X = marker_corners(0.08)
    T = make_transforms(Rotation.from_rotvec([np.pi, 0, 0]), [0.0, 0.0, 2.0])  # head-on
    eps = 0.002                                            # the height 0.2% too large
    off = np.array([[0, -1], [0, -1], [0, 1], [0, 1]]) * eps * 36 / 2
    exact = reported_poses(T, X, K, off)[0]
    tilt = np.linalg.norm(Rotation.from_matrix(T[0, :3, :3].T @ exact[:3, :3]).as_rotvec())
    assert tilt == pytest.approx(np.arccos(1 / (1 + eps)), rel=0.15)   # foreshortened
    lin = biased_poses(T, X, K, off)[0]
    assert np.linalg.norm(Rotation.from_matrix(T[0, :3, :3].T @ lin[:3, :3]).as_rotvec()) \
        < 0.05 * tilt
    oblique = poses(1, z=2.0, tilt=0.3, seed=3)            # far from head-on: they agree
    small = np.random.default_rng(1).normal(scale=0.02, size=(4, 2))
    a, b = reported_poses(oblique, X, K, small)[0], biased_poses(oblique, X, K, small)[0]
    d = np.linalg.norm(Rotation.from_matrix(a[:3, :3].T @ b[:3, :3]).as_rotvec())
    assert d < 0.1 * np.linalg.norm(Rotation.from_matrix(
        oblique[0, :3, :3].T @ b[:3, :3]).as_rotvec())


def test_focal_error_scales_depth_only():
    T = poses(3)
    Tb = biased_poses(T, np.zeros((0, 3)), K, np.zeros((0, 2)), focal_scale=0.01)
    assert np.allclose(Tb[:, 2, 3], 1.01 * T[:, 2, 3])
    assert np.allclose(Tb[:, :2, 3], T[:, :2, 3])
    assert np.allclose(Tb[:, :3, :3], T[:, :3, :3])


INTR = CameraIntrinsics(camera_matrix=K, dist_coeffs=np.zeros(5), width=1280, height=720)


def tracks_of(T, corners, marker):
    n = len(T)
    extra = {k: corners.reshape(n, 8)[:, i] for i, k in enumerate(CORNER_COLUMNS)}
    extra["reproj_err"] = np.full(n, 0.1)
    return Tracks(frame=np.arange(n), time=np.arange(n) / 30.0, marker=np.full(n, marker),
                  position=T[:, :3, 3], quat_xyzw=Rotation.from_matrix(T[:, :3, :3]).as_quat(),
                  extra=extra)


def test_persistent_corner_noise_is_what_repeats_while_a_marker_stands_still():
    n, rng = 80, np.random.default_rng(4)
    X = marker_corners(0.05)
    still = np.repeat(poses(1), n, axis=0)
    r0 = rng.normal(scale=0.05, size=(4, 2))  # repeats in every frame
    c0 = np.stack([project(T, X) for T in still]) + r0 + rng.normal(scale=0.1, size=(n, 4, 2))
    moving = poses(n, tilt=0.3, seed=5)  # jumps every frame: never still
    c1 = np.stack([project(T, X) for T in moving])
    tracks = Tracks.concatenate([tracks_of(still, c0, 0), tracks_of(moving, c1, 1)])
    s, used = persistent_corner_noise(tracks, 0, INTR, 0.05)
    assert used == n
    assert s == pytest.approx(2 * np.sqrt(np.mean(r0 ** 2)), rel=0.2)
    assert persistent_corner_noise(tracks, 1, INTR, 0.05) is None
    pem = pose_error_model(tracks, INTR, {"p0": [0], "p1": [1]}, lambda m: 0.05)
    assert np.allclose(pem.corner_sigma_px["p0"], s)
    assert np.allclose(pem.corner_sigma_px["p1"], s)  # the recording's still markers'
    assert pem.part_corners["p0"].shape == (4, 3)
    assert pem.focal_rel_std == 0.0
    alone = pose_error_model(tracks.of_marker(1), INTR, {"p1": [1]}, lambda m: 0.05,
                             default_sigma_px=0.2)
    assert np.allclose(alone.corner_sigma_px["p1"], 0.2)


def hinge_case(n=60, seed=0):
    """A door turning about a vertical axis 1.2 m from the camera, both parts seen."""
    from vision_artic.sim.joints import rotational_motion
    base = make_transforms(Rotation.from_rotvec([np.pi, 0, 0]), [0.0, 0.0, 1.2])
    q = np.linspace(0, 1.2, n)
    offset = make_transforms(Rotation.identity(), [0.2, 0.0, 0.0])[0]
    rel = rotational_motion(q, np.array([0, 1.0, 0]), np.zeros(3)) @ offset
    child = base[0] @ rel
    parent = np.repeat(base, n, axis=0)
    rng = np.random.default_rng(seed)
    rel_noisy = rel.copy()
    rel_noisy[:, :3, 3] += rng.normal(scale=5e-4, size=(n, 3))
    return parent, child, rel_noisy


def test_systematic_term_widens_the_bars_and_grows_with_the_corner_noise():
    parent, child, rel = hinge_case()
    model = LINK_MODELS["rotational"](sigma_position=5e-4).fit(rel)
    X = marker_corners(0.05)

    def pem(s):
        return PoseErrorModel(camera_matrix=K, part_corners={"a": X, "b": X},
                              corner_sigma_px={"a": np.full(4, s), "b": np.full(4, s)},
                              n_draws=3)

    small = systematic_deviations(model, parent, child, "a", "b", pem(0.05))
    large = systematic_deviations(model, parent, child, "a", "b", pem(0.5))
    assert set(small) >= {"axis_deg", "center_mm"}
    # the parent is head-on: its tilt grows about as the square root of the noise
    assert np.sqrt((large["axis_deg"] ** 2).sum(1)).mean() > 2 * np.sqrt(
        (small["axis_deg"] ** 2).sum(1)).mean()
    cam = CameraPoses("a", "b", parent, child)
    plain = link_uncertainty(model, rel, UncertaintyConfig(n_boot=4))
    with_bias = link_uncertainty(model, rel, UncertaintyConfig(n_boot=4, tracker=pem(0.5)),
                                 cam)
    assert plain["method"] == "block_bootstrap"
    assert with_bias["method"] == "block_bootstrap+tracker_bias" and with_bias["n_bias"] == 3
    assert with_bias["axis_deg_95"] > plain["axis_deg_95"]
    assert with_bias["center_mm_95"] > plain["center_mm_95"]


def test_region_radius_adds_the_systematic_second_moment():
    rng = np.random.default_rng(3)
    D = rng.normal(size=(200, 2))
    E = rng.normal(scale=2.0, size=(200, 2))
    r = region_radius(D, 0.95, systematic=E)
    # N(0, (1 + 4) I) in 2-D: radius sqrt(5 chi2_2(0.95))
    assert r == pytest.approx(np.sqrt(5 * 5.991), rel=0.08)
    assert region_radius(D, 0.95) == pytest.approx(np.sqrt(5.991), rel=0.08)
