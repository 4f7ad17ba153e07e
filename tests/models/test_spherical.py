"""The spherical (ball) family: it recovers a ball's centre in both frames, the
selection picks it for a ball and leaves a hinge, even over a narrow range, rotational;
its URDF (three revolute joints through the centre) moves as the model does."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation

from tests.models.model_classes import add_noise, make_hinge
from vision_artic.core.model import KinematicModel, Link
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.export.urdf_model import urdf_model
from vision_artic.geometry import make_transforms, pose_errors
from vision_artic.io.urdf import write_urdf
from vision_artic.learning.models.selection import select_model
from vision_artic.learning.models.spherical import SphericalLink

CENTER = np.array([0.1, -0.05, 0.3])
#: The child origin at rest, 0.15 m from the centre.
REST = make_transforms(Rotation.from_rotvec([0.1, -0.3, 0.2]), np.array([[0.2, 0.05, 0.4]]))[0]


def _ball(rng: np.random.Generator, n: int, spread: float = 0.4) -> np.ndarray:
    """Poses (n, 4, 4) of a child turning about CENTER by random rotation vectors."""
    q = rng.uniform(-spread, spread, (n, 3))
    return SphericalLink.sim_motion(q, None, CENTER, {}) @ REST


def test_recovers_the_centre_in_both_frames():
    rng = np.random.default_rng(0)
    clean = _ball(rng, 200)
    exact = SphericalLink().fit(clean)
    np.testing.assert_allclose(exact.center_, CENTER, atol=1e-9)
    np.testing.assert_allclose(exact.forward(exact.project(clean)), clean, atol=1e-9)
    T = add_noise(clean, 0.002, 0.01, rng)
    m = SphericalLink(sigma_position=0.002, sigma_orientation=0.01).fit(T)
    assert np.linalg.norm(m.center_ - CENTER) < 0.005
    child_centre = np.linalg.inv(REST) @ np.r_[CENTER, 1.0]
    assert np.linalg.norm(m.center_child_ - child_centre[:3]) < 0.005
    assert m.unsupported_by(T) is None


@pytest.mark.parametrize("kind", ["ball", "narrow hinge", "hinge"])
def test_selection_picks_spherical_for_a_ball_only(kind):
    rng = np.random.default_rng(1)
    if kind == "ball":
        T = _ball(rng, 200)
    else:
        T = make_hinge(rng, 200, q_max=0.35 if kind == "narrow hinge" else 1.5)["T"]
    T = add_noise(T, 0.002, 0.01, rng)
    r = select_model(T, SelectionConfig(repeats=1, sigma_position=0.002,
                                        sigma_orientation=0.01))
    want = "spherical" if kind == "ball" else "rotational"
    assert r.best.type == want, [(c.type, c.dof, c.cost, c.failed) for c in r.candidates]
    ball = next(c for c in r.candidates if c.type == "spherical")
    if kind == "ball":
        assert ball.ok and np.linalg.norm(r.model.center_ - CENTER) < 0.005
    else:
        assert not ball.ok and (ball.pruned or "one axis" in ball.failed)


def test_urdf_of_three_revolute_joints_moves_as_the_model(tmp_path):
    rng = np.random.default_rng(2)
    T = _ball(rng, 100)
    m = SphericalLink().fit(T)
    link = Link(parent="p0", child="p1", model=m, cost=float("nan"), error={},
                candidates=[], n=len(T), fit_poses=T)
    model = KinematicModel(parts=["p0", "p1"], markers={"p0": [0], "p1": [1]}, root="p0",
                           links=[link])
    path = tmp_path / "ball.urdf"
    write_urdf(path, urdf_model(model, "ball"))
    robot = yourdfpy.URDF.load(str(path), load_meshes=False)
    assert robot.validate()
    revolute = [j.name for j in robot.robot.joints if j.type == "revolute"]
    assert revolute == ["p0__p1", "p1_ball_x__p1_ball_y", "p1_ball_y__p1_ball"]
    q, _ = m.sample(10, random_state=3)
    for qi, vi in zip(q, m.urdf_values(q), strict=True):
        robot.update_cfg(dict(zip(revolute, map(float, vi), strict=True)))
        got = robot.get_transform(frame_to="p1", frame_from="p0")
        e_p, e_r = pose_errors(got[None], m.forward(qi[None]))
        assert e_p[0] < 1e-9 and e_r[0] < 1e-7
