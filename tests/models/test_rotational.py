"""RotationalLink recovers a hinge (axis, centre, angle range) from synthetic poses."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.models.model_classes import (
    NOISE_LEVELS,
    add_noise,
    axis_angle_deg,
    flip,
    make_hinge,
    make_slider,
    point_line_distance,
    position_only,
)
from vision_artic.geometry import from_pq, make_transforms, pose_errors
from vision_artic.learning.models.hinge import MAX_RADIUS_M
from vision_artic.learning.models.prismatic import PrismaticLink
from vision_artic.learning.models.rotational import RotationalLink

N = 300
#: noise level -> (axis error deg, centre distance m, latent error rad, held-out m, rad)
TOL = {"clean": (1e-4, 1e-6, 1e-6, 1e-6, 1e-6),
       "1mm": (0.5, 0.003, 0.02, 0.002, 0.01),
       "5mm": (2.0, 0.012, 0.06, 0.008, 0.04)}


def _data(seed: int, sp: float, sr: float, pos_only: bool, flipped: bool):
    rng = np.random.default_rng(seed)
    truth = make_hinge(rng, 2 * N)
    T = add_noise(truth["T"], sp, sr, rng)
    train, test = np.arange(0, 2 * N, 2), np.arange(1, 2 * N, 2)
    Ttr = T[train]
    flips = np.zeros(N, dtype=bool)
    if flipped:
        Ttr, flips = flip(Ttr, 0.05, rng)
    if pos_only:
        Ttr, T = position_only(Ttr), position_only(T)
    return truth, Ttr, flips, T[test], truth["T"][test], truth["q"][train]


@pytest.mark.parametrize("flipped", [False, True], ids=["inliers", "flipped5%"])
@pytest.mark.parametrize("pos_only", [False, True], ids=["6dof", "position_only"])
@pytest.mark.parametrize("level,sp,sr", NOISE_LEVELS, ids=[lv[0] for lv in NOISE_LEVELS])
def test_recovers_hinge(level, sp, sr, pos_only, flipped):
    truth, Ttr, flips, Tte, Tte_true, q_true = _data(7, sp, sr, pos_only, flipped)
    tol_axis, tol_c, tol_q, tol_p, tol_r = TOL[level]
    m = RotationalLink(sigma_position=max(sp, 0.002), sigma_orientation=max(sr, 0.01),
                       position_only=pos_only).fit(Ttr)
    assert axis_angle_deg(m.axis_, truth["axis"]) < tol_axis
    assert point_line_distance(truth["center"], m.center_, m.axis_) < tol_c
    assert abs(m.radius_ - np.hypot(truth["radius"], 0.0)) < tol_c
    # latent: q = 0 at the first (inlier) observation, the truth up to its sign
    q = m.project(Ttr)[:, 0]
    s = np.sign(np.dot(m.axis_, truth["axis"]))
    ok = ~flips
    assert np.max(np.abs(q[ok] - s * (q_true[ok] - q_true[0]))) < tol_q + 4 * sp / 0.3
    lo, hi = m.latent_range_[0]
    assert abs((hi - lo) - np.ptp(q_true)) < 2 * tol_q + 6 * sp / 0.3
    assert hi >= -lo  # mostly positive
    # held-out poses, projected then regenerated, match the noise-free truth
    e_p, e_r = pose_errors(m.forward(m.project(Tte)), Tte_true)
    assert np.mean(e_p) < tol_p
    if not pos_only:
        assert np.mean(e_r) < tol_r
        if flipped:
            assert not m.inlier_mask_[flips].any()


def test_params_dict_rebuilds_forward(rng):
    truth = make_hinge(rng, 100)
    m = RotationalLink().fit(add_noise(truth["T"], 0.001, 0.01, rng))
    par = json.loads(json.dumps(m.params_dict()))
    axis, center = np.array(par["axis"]), np.array(par["center"])
    assert abs(np.linalg.norm(axis) - 1) < 1e-12
    T0 = from_pq(np.array(par["zero_pose"]["translation"]),
                 np.array(par["zero_pose"]["quat_xyzw"]))[0]
    q = np.linspace(*m.latent_range_[0], 7)
    # T0 turned by q about the line (center, axis)
    A = make_transforms(Rotation.from_rotvec(q[:, None] * axis), np.zeros((7, 3)))
    A[:, :3, 3] = center - np.einsum("nij,j->ni", A[:, :3, :3], center)
    e_p, e_r = pose_errors(A @ T0, m.forward(q[:, None]))
    assert e_p.max() < 1e-9 and e_r.max() < 1e-7
    # Eq. 13 form: the offset sits at (radius, 0, h) in the hinge frame
    off = np.array(par["offset"]["translation"])
    assert abs(off[0] - par["radius"]) < 1e-9 and abs(off[1]) < 1e-9
    assert -2 * np.pi < par["latent_cut"] <= 0


def test_deterministic(rng):
    T = add_noise(make_hinge(rng, 150)["T"], 0.003, 0.02, rng)
    a, b = RotationalLink().fit(T), RotationalLink().fit(T.copy())
    assert a.params_dict() == b.params_dict()
    np.testing.assert_array_equal(a.latent_range_, b.latent_range_)


def test_large_range_beyond_pi_is_one_window(rng):
    """A hinge swept over 300 degrees: angles are unwrapped in one window, no jump."""
    truth = make_hinge(rng, 200, q_max=np.deg2rad(300))
    m = RotationalLink().fit(add_noise(truth["T"], 0.001, 0.005, rng))
    lo, hi = m.latent_range_[0]
    assert abs((hi - lo) - np.ptp(truth["q"])) < 0.02
    s = np.sign(np.dot(m.axis_, truth["axis"]))
    q = m.project(truth["T"])[:, 0]
    assert np.max(np.abs(q - s * (truth["q"] - truth["q"][0]))) < 0.02


def test_child_on_axis(rng):
    """The child origin on the axis (radius 0): the axis from the orientations alone."""
    truth = make_hinge(rng, 150, radius=0.0)
    T = add_noise(truth["T"], 0.001, 0.005, rng)
    m = RotationalLink().fit(T)
    assert axis_angle_deg(m.axis_, truth["axis"]) < 1.0
    assert m.radius_ < 0.005
    lo, hi = m.latent_range_[0]
    assert abs((hi - lo) - np.ptp(truth["q"])) < 0.05


@pytest.mark.parametrize("noisy", [False, True], ids=["clean", "noisy"])
@pytest.mark.parametrize("pos_only", [False, True], ids=["6dof", "position_only"])
def test_straight_motion_stays_sane(rng, pos_only, noisy):
    """A drawer fits a circle of capped radius that still reproduces the positions."""
    truth = make_slider(rng, 200)
    T = add_noise(truth["T"], 0.001, 0.005, rng) if noisy else truth["T"]
    if pos_only:
        T = position_only(T)
    m = RotationalLink(position_only=pos_only).fit(T)
    assert np.all(np.isfinite(m.axis_)) and np.all(np.isfinite(m.center_))
    assert m.radius_ <= MAX_RADIUS_M + 1e-6
    e_p, _ = pose_errors(m.forward(m.project(T)), truth["T"])
    assert np.median(e_p) < (0.002 if noisy else 0.0005)
    assert np.all(np.isfinite(m.log_likelihood(T)))
    lo, hi = m.latent_range_[0]
    assert abs((hi - lo) * m.radius_ - np.ptp(truth["q"])) < 0.01  # the travel, as an arc


@pytest.mark.parametrize("pos_only", [False, True], ids=["6dof", "position_only"])
def test_degenerate_inputs(pos_only):
    T = make_transforms(Rotation.from_rotvec([0.1, 0.2, 0.3]), np.array([[0.1, 0.2, 0.3]]))
    m = RotationalLink(position_only=pos_only)
    with pytest.raises(ValueError, match="at least"):
        m.fit(np.repeat(T, m.min_samples() - 1, axis=0))
    m.fit(np.repeat(T, 10, axis=0))  # no motion: a model, zero range, no crash
    np.testing.assert_allclose(m.latent_range_, 0.0, atol=1e-9)
    assert np.all(np.isfinite(m.forward(np.zeros((3, 1)))))


def _log(data_dir, name):
    a = np.loadtxt(data_dir / "articulation" / name, ndmin=2)
    return from_pq(a[:, :3], a[:, 3:7] if a.shape[1] >= 7 else None), a.shape[1] < 7


@pytest.mark.parametrize("name,tol_p", [("kitchen/M2U00389.log", 0.005),
                                        ("kitchen/M2U00393.log", 0.004),
                                        ("mechanisms_iros_2010/dishwasher/001.log", 0.002),
                                        ("mechanisms_iros_2010/left_door/001.log", 0.005)])
@pytest.mark.real
def test_real_doors(data_dir, name, tol_p):
    """Real door logs (the authors' data): held-out poses within millimetres, a radius of
    a door's width and an opening of tens of degrees; a prismatic fit is far worse."""
    T, pos_only = _log(data_dir, name)
    m = RotationalLink(position_only=pos_only).fit(T[::2])
    e_p, e_r = m.residuals(T[1::2])
    assert np.mean(e_p) < tol_p
    if not pos_only:
        assert np.mean(e_r) < np.deg2rad(2.0)
    assert 0.2 < m.radius_ < 1.0
    assert np.ptp(m.latent_range_) > np.deg2rad(40)
    lin = PrismaticLink(position_only=pos_only).fit(T[::2])
    assert np.mean(lin.residuals(T[1::2])[0]) > 3 * np.mean(e_p)


@pytest.mark.parametrize("pos_only", [False, True], ids=["6dof", "position_only"])
def test_analytic_jacobian_matches_finite_differences(rng, pos_only):
    """The refinement's Jacobian (the angles' dependence on the hinge included) equals
    central differences of its residuals, at a hinge away from the reference one."""
    from vision_artic.learning.models.hinge_problem import HingeProblem

    m = 40
    p = rng.normal(size=(m, 3)) * 0.3
    R = None if pos_only else Rotation.random(m, random_state=1).as_matrix()
    axis = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
    prob = HingeProblem(axis, np.array([0.1, 0.2, 0.0]), np.array([0.3, 0.1, 0.2]),
                         Rotation.from_rotvec([0.2, 0.1, -0.3]).as_matrix(), p, R,
                         1e4, 200.0, 0.01, 0.05)
    x = rng.normal(size=prob.n_params) * 0.1
    h = 1e-6
    J_fd = np.stack([(prob.residuals(x + h * e) - prob.residuals(x - h * e)) / (2 * h)
                     for e in np.eye(prob.n_params)], axis=1)
    J = prob.jacobian(x)
    assert J.shape == J_fd.shape == (len(prob.residuals(x)), 7 if pos_only else 10)
    np.testing.assert_allclose(J, J_fd, atol=1e-5 * np.abs(J_fd).max())



def test_closed_form_hypothesis_errors_match_the_predicted_poses(rng):
    """RANSAC scores hypotheses from matrix products of the observations
    (hinge_terms): the same angles, position and orientation errors as turning each
    hypothesis' pose and comparing it with every observation."""
    from vision_artic.geometry import rotation_angle
    from vision_artic.learning.models.hinge import (
        angles_from,
        errors_at,
        hinge_poses,
        hinge_terms,
    )

    k, m = 6, 40
    axis = rng.normal(size=(k, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    center, p0 = rng.normal(size=(k, 3)), rng.normal(size=(k, 3))
    R0 = Rotation.random(k, random_state=3).as_matrix()
    p, R = rng.normal(size=(m, 3)), Rotation.random(m, random_state=4).as_matrix()
    for wr in (0.0, 2.0):
        terms = hinge_terms(axis, center, p0, R0, p, R)
        th = angles_from(terms, 3.0, wr)
        # the angle minimises wp |p_hat - p|^2 + wr ||R_hat - R||_F^2 (grid check)
        grid = np.linspace(-np.pi, np.pi, 721)
        pos_g, rot_g = hinge_poses(axis, center, p0, R0, np.repeat(grid[None], k, 0))
        for j in range(3):
            f = (3.0 * np.sum((pos_g[:, :, None] - p[None, None]) ** 2, axis=-1)
                 + wr * np.sum((rot_g[:, :, None] - R[None, None]) ** 2, axis=(-1, -2)))
            f_best = f[:, :, j].min(axis=1)
            pos_t, rot_t = hinge_poses(axis, center, p0, R0, th[:, j:j + 1])
            f_t = (3.0 * np.sum((pos_t[:, 0] - p[j]) ** 2, axis=-1)
                   + wr * np.sum((rot_t[:, 0] - R[j]) ** 2, axis=(-1, -2)))
            assert np.all(f_t <= f_best + 1e-9)
        pos, rot = hinge_poses(axis, center, p0, R0, th)
        e_p, e_r = errors_at(terms, th)
        np.testing.assert_allclose(e_p, np.linalg.norm(pos - p[None], axis=-1), atol=1e-9)
        np.testing.assert_allclose(e_r, rotation_angle(rot, R[None]), atol=1e-9)
    e_p, e_r = errors_at(hinge_terms(axis, center, p0, None, p, None), th)
    assert e_r is None and e_p.shape == (k, m)


def test_one_start_refits_the_start_the_default_kept():
    """``starts`` limits the fit to one start: the one the default fit kept gives the same
    hinge; ``for_other_folds`` keeps a start only where every given fit kept it."""
    from sklearn.base import clone

    from vision_artic.errors import VisionArticError

    _, Ttr, *_ = _data(7, 0.002, 0.01, False, False)
    proto = RotationalLink(sigma_position=0.002, sigma_orientation=0.01)
    full = clone(proto).fit(Ttr)
    one = proto.for_other_folds([full])
    assert one.starts == (full.start_,) and proto.starts == ("joint", "positions")
    assert not hasattr(one, "axis_")
    one.fit(Ttr)
    np.testing.assert_array_equal(one.axis_, full.axis_)
    np.testing.assert_array_equal(one.parent_T_zero_, full.parent_T_zero_)
    other = "positions" if full.start_ == "joint" else "joint"
    mixed = clone(proto).set_params(starts=(other,)).fit(Ttr)
    assert mixed.start_ == other
    assert proto.for_other_folds([full, mixed]).starts == ("joint", "positions")
    with pytest.raises(VisionArticError, match="starts"):
        RotationalLink(starts=("both",)).fit(Ttr)
