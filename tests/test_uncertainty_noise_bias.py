"""The error bars' bias term: a fit's bias by its parts' frame-to-frame pose noise."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.models.model_classes import MODEL_CLASSES, add_noise, make_hinge
from vision_artic.core.learn_config import UncertaintyConfig
from vision_artic.geometry import invert, make_transforms
from vision_artic.learning.models import LINK_MODELS
from vision_artic.learning.uncertainty import CameraPoses, link_uncertainty
from vision_artic.learning.uncertainty_noise_bias import (
    bias_second_moment,
    frame_noise,
    noise_bias_deviations,
    noisy_poses,
)
from vision_artic.sim.joints import rotational_motion


def smooth_poses(n: int) -> np.ndarray:
    """A part drifting and turning smoothly 1 m in front of the camera (30 fps-like)."""
    t = np.linspace(0.0, 1.0, n)
    R = Rotation.from_rotvec(np.c_[0.3 * np.sin(2 * t), 0.2 * t, np.pi + 0.1 * t])
    return make_transforms(R, np.c_[0.05 * t, 0.02 * np.sin(3 * t), 1.0 + 0.1 * t])


def test_frame_noise_measures_white_noise_on_a_smooth_motion():
    n = 400
    sigma = np.array([0.002, 0.001, 0.004, 0.01, 0.02, 0.005])
    T = noisy_poses(smooth_poses(n), sigma, np.random.default_rng(1))
    got = frame_noise(T, np.arange(n))
    assert np.allclose(got, sigma, rtol=0.15), got
    assert np.all(frame_noise(smooth_poses(n), np.arange(n)) < 1e-4)
    # only consecutive frames count: every other frame missing leaves none
    assert frame_noise(T, 2 * np.arange(n)) is None


def test_squared_bias_takes_off_the_spread_of_the_mean_of_few_draws():
    rng = np.random.default_rng(2)
    b = np.array([1.0, 0.0])
    M = np.mean([bias_second_moment(b + rng.normal(size=(8, 2))) for _ in range(3000)], axis=0)
    assert abs(M[0, 0] - 1.0) < 0.1
    # where there is none, less than the mean's plain square (1 / 8 of the variance; the
    # clipping to a positive semi-definite matrix keeps some of it)
    assert M[1, 1] < 0.125
    zero = np.mean([np.trace(bias_second_moment(rng.normal(size=(8, 2)))) for _ in range(500)])
    assert zero < 0.2  # no bias at all: plain square 2 / 8


def lever_case(n=80, seed=0, sr=0.04):
    """A door of 0.15 m radius whose hinge is 0.3 m from the parent marker, both parts'
    poses turned by noise of ``sr`` rad per axis (a lever arm couples the parent's turn
    with the child's relative position)."""
    rng = np.random.default_rng(seed)
    parent = np.repeat(make_transforms(Rotation.from_rotvec([np.pi, 0, 0]),
                                       [0.0, 0.0, 1.0]), n, axis=0)
    hinge = np.array([0.3, 0.0, 0.0])
    offset = make_transforms(Rotation.identity(), hinge + [0.15, 0.0, 0.0])[0]
    rel = rotational_motion(np.linspace(0.0, 1.2, n), np.array([0, 0, 1.0]), hinge) @ offset
    sigma = np.r_[np.full(3, 0.002), np.full(3, sr)]
    P = noisy_poses(parent, sigma, rng)
    C = noisy_poses(parent @ rel, sigma, rng)
    return P, C, sigma


def test_bias_term_finds_the_lever_arm_bias_and_widens_the_bars():
    P, C, sigma = lever_case(sr=0.08)
    rel = invert(P) @ C
    model = LINK_MODELS["rotational"](sigma_position=0.01, sigma_orientation=0.05).fit(rel)
    devs = noise_bias_deviations(model, P, C, sigma, sigma)
    assert set(devs) >= {"axis_deg", "center_mm"} and devs["center_mm"].shape == (8, 2)
    mean, se = devs["center_mm"].mean(0), devs["center_mm"].std(0, ddof=1) / np.sqrt(8)
    assert np.max(np.abs(mean) / se) > 2.0  # a bias the draws' spread cannot explain
    assert noise_bias_deviations(model, P, C, None, np.zeros(6)) == {}
    P, C, sigma = lever_case()
    rel = invert(P) @ C
    model = LINK_MODELS["rotational"](sigma_position=0.01, sigma_orientation=0.05).fit(rel)
    cfg = UncertaintyConfig(n_boot=4)
    plain = link_uncertainty(model, rel, cfg, CameraPoses("a", "b", P, C))
    with_bias = link_uncertainty(model, rel, cfg, CameraPoses("a", "b", P, C, sigma, sigma))
    assert plain["method"] == "block_bootstrap"
    assert with_bias["method"] == "block_bootstrap+noise_bias"
    assert with_bias["n_noise_bias"] == 8
    assert with_bias["center_mm_95"] > plain["center_mm_95"]


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_every_family_takes_the_bias_term(cls, kw):
    """With the parts' camera poses and their noise, each family's bars stay finite, the
    bootstrapped ones saying they carry the term."""
    rng = np.random.default_rng(5)
    T = add_noise(make_hinge(rng, 60)["T"], 0.002, 0.01, rng)
    dof = cls.dofs[-1] if cls.dofs != (0,) else 0
    model = cls(sigma_position=0.004, sigma_orientation=0.02,
                **({"n_components": dof} if "n_components" in cls._get_param_names() else {}))
    model.fit(T)
    parent = np.repeat(make_transforms(Rotation.from_rotvec([np.pi, 0, 0]),
                                       [0.0, 0.0, 1.0]), len(T), axis=0)
    sigma = np.r_[np.full(3, 0.002), np.full(3, 0.01)]
    cam = CameraPoses("a", "b", parent, parent @ T, sigma, sigma)
    u = link_uncertainty(model, T, UncertaintyConfig(n_boot=4), cam)
    assert u, f"{cls.type_name}: no uncertainty"
    if u["method"].startswith("block_bootstrap"):
        assert u["method"].endswith("+noise_bias") and u["n_noise_bias"] >= 4
    radii = [v for k, v in u.items() if k.endswith("_95") and not isinstance(v, list)]
    assert radii and all(v is not None and math.isfinite(v) for v in radii)
