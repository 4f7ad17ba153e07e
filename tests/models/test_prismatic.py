"""PrismaticLink recovers a slider (axis, orientation, travel) from synthetic poses."""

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
    make_slider,
    point_line_distance,
    position_only,
)
from vision_artic.geometry import from_pq, make_transforms, pose_errors, rotation_angle
from vision_artic.learning.models.prismatic import PrismaticLink

N = 300
#: noise level -> (axis error deg, line distance m, orientation rad, latent m, held-out m)
TOL = {"clean": (1e-6, 1e-9, 1e-9, 1e-9, 1e-9),
       "1mm": (0.3, 0.001, 0.003, 0.007, 0.0015),
       "5mm": (1.0, 0.004, 0.01, 0.035, 0.006)}


@pytest.mark.parametrize("flipped", [False, True], ids=["inliers", "flipped5%"])
@pytest.mark.parametrize("pos_only", [False, True], ids=["6dof", "position_only"])
@pytest.mark.parametrize("level,sp,sr", NOISE_LEVELS, ids=[lv[0] for lv in NOISE_LEVELS])
def test_recovers_slider(level, sp, sr, pos_only, flipped):
    rng = np.random.default_rng(3)
    truth = make_slider(rng, 2 * N)
    T = add_noise(truth["T"], sp, sr, rng)
    Ttr, Tte, Tte_true = T[0::2], T[1::2], truth["T"][1::2]
    q_true = truth["q"][0::2]
    flips = np.zeros(N, dtype=bool)
    if flipped:
        Ttr, flips = flip(Ttr, 0.05, rng)
    if pos_only:
        Ttr, Tte = position_only(Ttr), position_only(Tte)
    tol_axis, tol_line, tol_rot, tol_q, tol_p = TOL[level]
    m = PrismaticLink(sigma_position=max(sp, 0.002), sigma_orientation=max(sr, 0.01),
                      position_only=pos_only).fit(Ttr)
    assert m.fit(Ttr) is m
    assert abs(np.linalg.norm(m.axis_) - 1) < 1e-12
    assert axis_angle_deg(m.axis_, truth["axis"]) < tol_axis
    assert point_line_distance(m.parent_T_zero_[:3, 3], truth["origin"], truth["axis"]) < tol_line
    if not pos_only:
        assert rotation_angle(m.parent_T_zero_[:3, :3], truth["rotation"]) < tol_rot
    # q = 0 at the first observation, increasing towards the later (opened) ones
    q = m.project(Ttr)[:, 0]
    assert np.dot(m.axis_, truth["axis"]) > 0
    ok = ~flips
    assert np.max(np.abs(q[ok] - (q_true[ok] - q_true[0]))) < tol_q
    lo, hi = m.latent_range_[0]
    assert abs((hi - lo) - np.ptp(q_true)) < tol_q and hi >= -lo
    e_p, e_r = pose_errors(m.forward(m.project(Tte)), Tte_true)
    assert np.mean(e_p) < tol_p
    if not pos_only:
        assert np.mean(e_r) < tol_rot
        if flipped:
            assert not m.inlier_mask_[flips].any()


def test_params_dict(rng):
    truth = make_slider(rng, 50)
    m = PrismaticLink().fit(truth["T"])
    par = json.loads(json.dumps(m.params_dict()))
    assert set(par) == {"axis", "origin", "quat_xyzw"}
    axis, origin = np.array(par["axis"]), np.array(par["origin"])
    np.testing.assert_allclose(origin, truth["T"][0, :3, 3], atol=1e-12)  # q = 0: first
    R = Rotation.from_quat(par["quat_xyzw"]).as_matrix()
    q = np.array([[0.0], [0.1], [0.25]])
    expect = make_transforms(R, origin + q * axis)
    np.testing.assert_allclose(m.forward(q), expect, atol=1e-12)


def test_sign_follows_later_observations(rng):
    """The same slider observed closing instead of opening flips the axis, not the range."""
    truth = make_slider(rng, 100)
    T = truth["T"][:50]  # opening: 0 -> length
    a = PrismaticLink().fit(T)
    b = PrismaticLink().fit(T[::-1])  # closing: length -> 0
    assert np.dot(a.axis_, truth["axis"]) > 0.999
    assert np.dot(b.axis_, truth["axis"]) < -0.999
    assert a.latent_range_[0, 0] > -1e-9 and b.latent_range_[0, 0] > -1e-9


def test_identical_observations_do_not_crash():
    T = make_transforms(Rotation.from_rotvec([0.3, -0.2, 0.1]), np.array([[0.5, 0.1, 0.2]]))
    m = PrismaticLink().fit(np.repeat(T, 20, axis=0))
    np.testing.assert_array_equal(m.axis_, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(m.latent_range_, [[0.0, 0.0]])
    np.testing.assert_allclose(m.forward(np.zeros((1, 1))), T, atol=1e-12)
    m2 = PrismaticLink(position_only=True).fit(np.repeat(T, 2, axis=0))
    np.testing.assert_array_equal(m2.axis_, [1.0, 0.0, 0.0])


def test_too_few_observations():
    with pytest.raises(ValueError, match="at least 2"):
        PrismaticLink().fit(np.eye(4)[None])


def _log(data_dir, name):
    a = np.loadtxt(data_dir / "articulation" / name, ndmin=2)
    return from_pq(a[:, :3], a[:, 3:7] if a.shape[1] >= 7 else None), a.shape[1] < 7


@pytest.mark.parametrize("name,tol_p", [("kitchen/M2U00394.log", 0.0015),
                                        ("kitchen/M2U00407.log", 0.0015),
                                        ("mechanisms_iros_2010/drawer/001.log", 0.003)])
@pytest.mark.real
def test_real_drawers(data_dir, name, tol_p):
    """Real drawer logs (the authors' data; the kitchen ones hold orientation outliers):
    held-out poses within about a millimetre or two, a stroke of a few decimetres."""
    T, pos_only = _log(data_dir, name)
    m = PrismaticLink(position_only=pos_only).fit(T[::2])
    e_p, e_r = m.residuals(T[1::2])
    assert np.mean(e_p) < tol_p
    if not pos_only:
        assert np.median(e_r) < np.deg2rad(1.0)
    assert 0.3 < np.ptp(m.latent_range_) < 0.6
    assert m.latent_range_[0, 1] >= -m.latent_range_[0, 0]
