"""The helical (screw) family: it recovers a screw's axis and pitch, the selection picks
it for a screw and leaves hinges rotational and slides prismatic."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.models.model_classes import add_noise, axis_angle_deg, make_hinge, make_slider
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.geometry import make_transforms
from vision_artic.learning.models.helical import HelicalLink
from vision_artic.learning.models.screw import screw_test
from vision_artic.learning.models.selection import select_model

AXIS = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
CENTER = np.array([0.1, 0.2, 0.3])


def _screw(rng: np.random.Generator, n: int, pitch: float, q_max: float = 5.2
           ) -> np.ndarray:
    """Poses (n, 4, 4) of a child screwing about AXIS through CENTER, 0 -> q_max [rad]."""
    q = q_max * np.sin(np.linspace(0, np.pi, n)) ** 2
    T0 = make_transforms(Rotation.from_rotvec([0.2, 0.5, -0.1]), np.array([[0.15, 0.25, 0.35]]))
    return HelicalLink.sim_motion(q[:, None], AXIS, CENTER, {"pitch": pitch}) @ T0


@pytest.mark.parametrize("pitch", [0.0015, -0.004], ids=["right", "left"])
def test_recovers_axis_and_pitch(pitch):
    rng = np.random.default_rng(1)
    clean = _screw(rng, 300, pitch)
    exact = HelicalLink(sigma_position=0.001, sigma_orientation=0.01).fit(clean)
    assert exact.pitch_ == pytest.approx(pitch, rel=1e-6)
    np.testing.assert_allclose(exact.forward(exact.project(clean)), clean, atol=1e-7)
    T = add_noise(clean, 0.001, np.deg2rad(0.5), rng)
    m = HelicalLink(sigma_position=0.001, sigma_orientation=0.01).fit(T)
    assert axis_angle_deg(m.axis_, AXIS) < 2.0
    assert m.pitch_ == pytest.approx(pitch, rel=0.1)
    d = m.center_ - CENTER
    assert np.linalg.norm(d - np.dot(d, AXIS) * AXIS) < 0.005
    assert np.ptp(m.latent_range_) == pytest.approx(5.2, abs=0.1)


def test_a_hinge_keeps_no_pitch_and_the_quick_test_sees_none():
    rng = np.random.default_rng(2)
    T = add_noise(make_hinge(rng, 200)["T"], 0.003, 0.02, rng)
    m = HelicalLink(sigma_position=0.003, sigma_orientation=0.02).fit(T)
    assert m.pitch_ == 0.0
    h, se, _ = screw_test(T)
    assert abs(h) < 4 * se
    assert "no advance" in m.unsupported_by(T)
    h, se, _ = screw_test(add_noise(_screw(rng, 200, 0.002), 0.001, 0.01, rng))
    assert abs(h - 0.002) < 3 * se and abs(h) > 4 * se


@pytest.mark.parametrize("kind", ["screw", "hinge", "slide"])
def test_selection_picks_helical_for_a_screw_only(kind):
    rng = np.random.default_rng(3)
    if kind == "screw":
        T = _screw(rng, 200, 0.003)
    elif kind == "hinge":
        T = make_hinge(rng, 200)["T"]
    else:
        T = make_slider(rng, 200)["T"]
    T = add_noise(T, 0.002, 0.01, rng)
    r = select_model(T, SelectionConfig(repeats=1, sigma_position=0.002,
                                        sigma_orientation=0.01))
    want = {"screw": "helical", "hinge": "rotational", "slide": "prismatic"}[kind]
    assert r.best.type == want, [(c.type, c.dof, c.cost, c.failed) for c in r.candidates]
    helical = next(c for c in r.candidates if c.type == "helical")
    assert helical.ok == (kind == "screw") or helical.pruned


@pytest.mark.parametrize("seed", [0, 1])
def test_at_the_default_noise_a_fine_thread_is_helical_and_a_hinge_stays(seed):
    """5 mm per turn under the default 10 mm noise: the screw and the hinge it nests
    are judged at the noise of the data (1 mm), where its advance shows and a hinge's
    noise does not pass for one."""
    rng = np.random.default_rng(10 + seed)
    screw = add_noise(_screw(rng, 150, 0.005 / (2 * np.pi)), 0.001, 0.005, rng)
    hinge = add_noise(make_hinge(rng, 150, radius=0.05)["T"], 0.001, 0.005, rng)
    for T, want in ((screw, "helical"), (hinge, "rotational")):
        r = select_model(T, SelectionConfig(repeats=1))
        assert r.best.type == want, [(c.type, c.cost, c.failed) for c in r.candidates]
        if want == "helical":
            assert r.model.pitch_ == pytest.approx(0.005 / (2 * np.pi), rel=0.1)
