"""LleGpLink against synthetic ground truth: a garage door, a planar table, a door, a drawer.

Every generator maps a true action u in [0, 1]^d to exact poses; held-out poses are
predicted as forward(project(T)) and compared with the truth or with an "oracle" that
projects each noisy observation onto the true manifold (the best any model can do).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

from vision_artic.errors import VisionArticError
from vision_artic.geometry import make_transforms, pose_errors
from vision_artic.learning.models.lle_embedding import default_n_neighbors
from vision_artic.learning.models.lle_gp import LleGpLink

NOISE = (0.01, np.deg2rad(1.0))  # the paper's noise experiment: 10 mm, 1 deg
#: Mean norm of 3-D Gaussian position noise of 10 mm per axis: sigma * sqrt(8 / pi).
NOISE_NORM = NOISE[0] * np.sqrt(8.0 / np.pi)

# ---- ground truth -------------------------------------------------------------------
R_ARC, L_VERT, L_HOR, H_PANEL = 0.3, 1.0, 1.5, 0.5
L_ARC = np.pi / 2 * R_ARC
L_RAIL = L_VERT + L_ARC + L_HOR


def _rail(s: np.ndarray) -> np.ndarray:
    """Point (n, 3) of a garage rail at arc length s: 1 m up, a 0.3 m radius bend,
    1.5 m along the ceiling."""
    x, z = np.zeros_like(s), np.zeros_like(s)
    a = s <= L_VERT
    z[a] = s[a]
    b = (s > L_VERT) & (s <= L_VERT + L_ARC)
    phi = (s[b] - L_VERT) / R_ARC
    x[b], z[b] = R_ARC * (1 - np.cos(phi)), L_VERT + R_ARC * np.sin(phi)
    c = s > L_VERT + L_ARC
    x[c], z[c] = R_ARC + s[c] - L_VERT - L_ARC, L_VERT + R_ARC
    return np.stack([x, np.zeros_like(s), z], axis=1)


def garage(u: np.ndarray) -> np.ndarray:
    """Garage-door panel: top roller rides the rail from 0.5 m to its end, bottom roller
    0.5 m of rail behind; the panel tilts from vertical to horizontal along the chord."""
    s = H_PANEL + np.ravel(u) * (L_RAIL - H_PANEL)
    top, bottom = _rail(s), _rail(s - H_PANEL)
    chord = top - bottom
    tilt = np.arctan2(chord[:, 0], chord[:, 2])
    return make_transforms(Rotation.from_rotvec(np.outer(tilt, [0, 1, 0])), top)


def table(u: np.ndarray) -> np.ndarray:
    """Table on the floor: translation over 1 m x 0.8 m, never turned."""
    t = np.column_stack([u[:, 0] * 1.0, u[:, 1] * 0.8, np.zeros(len(u))]) + [0.3, -0.2, 0]
    return make_transforms(Rotation.from_rotvec([0.1, 0.2, 0.3]), t)


def door(u: np.ndarray) -> np.ndarray:
    """Door turning 90 deg about a vertical axis; marker 0.7 m from the hinge."""
    rot = Rotation.from_rotvec(np.outer(np.ravel(u) * np.pi / 2, [0, 0, 1]))
    return make_transforms(rot, np.array([0.5, 0.2, 0.0]) + rot.apply([0.7, 0.0, 0.3]))


def drawer(u: np.ndarray) -> np.ndarray:
    """Drawer sliding 0.5 m along an oblique axis."""
    axis = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    t = np.array([0.1, 0.0, 0.4]) + np.outer(np.ravel(u) * 0.5, axis)
    return make_transforms(Rotation.from_rotvec([0.0, 0.3, 0.0]), t)


def noisy(T: np.ndarray, rng: np.random.Generator, sp: float, sr: float) -> np.ndarray:
    out = T.copy()
    out[:, :3, 3] += rng.normal(0, sp, (len(T), 3))
    out[:, :3, :3] = (Rotation.from_matrix(T[:, :3, :3])
                      * Rotation.from_rotvec(rng.normal(0, sr, (len(T), 3)))).as_matrix()
    return out


def dataset(gen, dim: int, seed: int, n_train: int = 150, n_test: int = 200,
            noise: tuple[float, float] = (0.0, 0.0)) -> dict:
    rng = np.random.default_rng(seed)
    u = rng.random((n_train, dim))
    u_test = rng.random((n_test, dim))
    T_test = gen(u_test)
    return {"train": noisy(gen(u), rng, *noise), "test_true": T_test,
            "test": noisy(T_test, rng, *noise)}


def oracle_error(gen, dim: int, T: np.ndarray, model: LleGpLink) -> float:
    """Mean position error of the best projection of T onto the true manifold (dense
    sampling, the model's own pose metric)."""
    n_g = 4000 if dim == 1 else 120
    axes = [np.linspace(0, 1, n_g)] * dim
    u = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, dim)
    G = gen(u)
    f_g, f = model._features(G), model._features(T)
    idx = np.argmin(((f[:, None, :] - f_g[None]) ** 2).sum(-1), axis=1)
    return float(pose_errors(G[idx], T)[0].mean())


def held_out(model: LleGpLink, T: np.ndarray, T_ref: np.ndarray) -> tuple[float, float]:
    """Mean position [m] and orientation [deg] error of forward(project(T)) vs T_ref."""
    e_p, e_r = pose_errors(model.forward(model.project(T)), T_ref)
    return float(e_p.mean()), float(np.degrees(e_r.mean()))


# ---- tests --------------------------------------------------------------------------
def test_default_n_neighbors_rule():
    """k = max(k_min, min(12, n // 3)), k_min = d + 2 (Hessian: d(d+3)/2 + 1), < n."""
    assert default_n_neighbors(150, 1, "standard") == 12
    assert default_n_neighbors(24, 1, "standard") == 8
    assert default_n_neighbors(8, 1, "modified") == 3
    assert default_n_neighbors(8, 3, "ltsa") == 5
    assert default_n_neighbors(20, 3, "hessian") == 10
    assert default_n_neighbors(5, 3, "standard") == 4
    m = LleGpLink(1).fit(dataset(drawer, 1, 0, n_train=30)["train"])
    assert m.n_neighbors_ in (10, 20)  # the rule's k, or twice it (candidate embeddings)
    assert m.min_samples() == 8 and LleGpLink(2).min_samples() == 13


def test_garage_noiseless_below_1cm_1deg():
    data = dataset(garage, 1, 0)
    m = LleGpLink(1).fit(data["train"])
    e_p, e_r = held_out(m, data["test"], data["test_true"])
    assert e_p < 0.002 and e_r < 0.3  # measured 0.5 mm, 0.1 deg (the paper: 8.5 mm)
    # the latent is approximately metres of arc length (rail 2.47 m + 1.57 rad tilt
    # at 0.2 m/rad, combined in feature space)
    assert 2.2 < np.ptp(m.latent_range_) < 2.8
    assert m.n_dof == 1 and m.inlier_mask_.all()


def test_garage_noisy_within_noise():
    data = dataset(garage, 1, 1, noise=NOISE)
    m = LleGpLink(1).fit(data["train"])
    e_p, e_r = held_out(m, data["test"], data["test"])
    best = oracle_error(garage, 1, data["test"], m)
    # measured 14.1 mm vs an oracle 13.6 mm; the paper reached 47.9 mm at this noise
    assert e_p < 1.15 * best
    assert e_p < 2 * NOISE_NORM
    e_true, r_true = held_out(m, data["test"], data["test_true"])
    assert e_true < 0.012 and r_true < 1.0


def test_table_needs_two_latent_dimensions():
    data = dataset(table, 2, 2)
    m2 = LleGpLink(2).fit(data["train"])
    m1 = LleGpLink(1).fit(data["train"])
    e2 = held_out(m2, data["test"], data["test_true"])[0]
    e1 = held_out(m1, data["test"], data["test_true"])[0]
    assert e2 < 0.003  # measured < 0.01 mm
    # measured 17 to 200 mm: the 1-D curve snakes through the area, which its
    # effective degrees of freedom show (about 100 against 6)
    assert e1 > 0.01 and e1 > 20 * e2
    assert m1.effective_dof_ > 5 * m2.effective_dof_
    # a non-degenerate 2-D chart in metres: the 1 m x 0.8 m area, up to a rotation
    span = np.sort(np.ptp(m2.latent_train_, axis=0))
    assert np.all(np.abs(span - [0.8, 1.0]) < 0.12), span
    assert m2.n_dof == 2 and m2.project(data["test"]).shape == (200, 2)


def test_table_noisy_two_d():
    data = dataset(table, 2, 3, noise=NOISE)
    m = LleGpLink(2).fit(data["train"])
    e_p = held_out(m, data["test"], data["test"])[0]
    assert e_p < 1.15 * oracle_error(table, 2, data["test"], m)  # measured 8.4 vs 8.0 mm


@pytest.mark.parametrize("gen", [door, drawer], ids=["door", "drawer"])
def test_door_and_drawer_reproduced_within_noise(gen):
    clean = dataset(gen, 1, 4)
    m = LleGpLink(1).fit(clean["train"])
    e_p, e_r = held_out(m, clean["test"], clean["test_true"])
    assert e_p < 0.001 and e_r < 0.05
    data = dataset(gen, 1, 5, noise=NOISE)
    m = LleGpLink(1).fit(data["train"])
    e_p = held_out(m, data["test"], data["test"])[0]
    assert e_p < 1.15 * oracle_error(gen, 1, data["test"], m)  # measured ~12.5 vs ~12 mm


def test_sample_lies_on_manifold_and_range_covers_training():
    data = dataset(garage, 1, 6)
    m = LleGpLink(1).fit(data["train"])
    lo, hi = m.latent_range_[:, 0], m.latent_range_[:, 1]
    assert np.all(m.latent_train_ >= lo - 1e-12) and np.all(m.latent_train_ <= hi + 1e-12)
    q, T = m.sample(300, random_state=0)
    assert q.shape == (300, 1) and T.shape == (300, 4, 4)
    assert np.all((q >= lo) & (q <= hi))
    G = garage(np.linspace(0, 1, 5000))
    d = np.linalg.norm(T[:, None, :3, 3] - G[None, :, :3, 3], axis=-1)
    nearest = np.argmin(d, axis=1)
    assert d.min(axis=1).max() < 0.005
    assert np.degrees(pose_errors(G[nearest], T)[1]).max() < 1.0
    # samples cover the rail end to end, not a piece of it
    assert np.ptp(G[nearest][:, 0, 3]) > 1.6 and np.ptp(G[nearest][:, 2, 3]) > 0.7


def test_flipped_outliers_are_dropped():
    rng = np.random.default_rng(7)
    data = dataset(garage, 1, 7)
    T = data["train"].copy()
    idx = rng.choice(len(T), size=8, replace=False)  # about 5%
    axes = np.column_stack([rng.normal(size=(8, 2)), np.zeros(8)])
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    T[idx, :3, :3] = T[idx, :3, :3] @ Rotation.from_rotvec(axes * np.deg2rad(150)).as_matrix()
    T[idx, :3, 3] += rng.normal(size=(8, 3)) * 0.03
    m = LleGpLink(1).fit(T)
    assert not m.inlier_mask_[idx].any()
    assert m.inlier_mask_.sum() >= len(T) - 8 - 3
    e_p, e_r = held_out(m, data["test"], data["test_true"])
    assert e_p < 0.002 and e_r < 0.3
    assert np.ptp(m.latent_range_) < 2.8  # outliers do not stretch the range


def test_position_only_variant():
    data = dataset(garage, 1, 8, noise=(0.002, 0.0))
    T = make_transforms(None, data["train"][:, :3, 3])
    m = LleGpLink(1, position_only=True).fit(T)
    T_test = make_transforms(None, data["test"][:, :3, 3])
    T_hat = m.forward(m.project(T_test))
    assert np.allclose(T_hat[:, :3, :3], np.eye(3))
    e_true = np.linalg.norm(T_hat[:, :3, 3] - data["test_true"][:, :3, 3], axis=1).mean()
    assert e_true < 0.003
    assert m.n_params_ == 3 + 3 + 3  # offset, kernel (amplitude, length, noise), 3 x d
    assert np.all(m.residuals(T_test)[1] == 0)


def test_gp_mean_matches_sklearn_and_params_are_json():
    data = dataset(door, 1, 9, noise=(0.002, 0.01))
    m = LleGpLink(1).fit(data["train"])
    q = np.linspace(*m.latent_range_[0], 50)[:, None]
    assert np.allclose(m._gp_mean(q)[0], m.gp_.predict(q), atol=1e-9)
    p = json.loads(json.dumps(m.params_dict()))
    assert p["n_components"] == 1 and p["n_train"] == 150
    assert p["n_neighbors"] == m.n_neighbors_ and "metres" in p["latent_units"]
    assert len(p["latent_train"]) == m.inlier_mask_.sum() == len(p["features_train"])
    assert m.n_params_ == 6 + 3 + 6
    ll = m.log_likelihood(data["test"])
    assert ll.shape == (200,) and np.all(np.isfinite(ll))


def test_estimator_contract():
    m = LleGpLink(2, n_neighbors=9, sigma_position=0.02)
    c = clone(m)
    assert c.get_params() == m.get_params() and c.n_dof == 2
    with pytest.raises(NotFittedError):
        m.project(np.eye(4)[None])
    with pytest.raises(ValueError, match="at least 13"):
        m.fit(np.tile(np.eye(4), (12, 1, 1)))
    with pytest.raises(VisionArticError, match="n_components"):
        LleGpLink(4).fit(dataset(drawer, 1, 0, n_train=40)["train"])
    fitted = LleGpLink(1).fit(dataset(drawer, 1, 0, n_train=40)["train"])
    with pytest.raises(VisionArticError, match="shape"):
        fitted.forward(np.zeros((3, 2)))


def test_choose_embedding_is_what_auto_keeps():
    data = dataset(garage, 1, 2, n_train=60, noise=NOISE)
    auto = LleGpLink(1).fit(data["train"])
    proto = LleGpLink(1)
    choice = proto.choose_embedding(data["train"])
    # the estimator it was asked is left unfitted and unchanged
    assert not [k for k in vars(proto) if k.endswith("_")]
    assert proto.get_params() == LleGpLink(1).get_params()
    assert choice["method"] == auto.method_ and len(choice["denoise"]) == 1
    folds = proto.for_subsets_of(data["train"])
    assert folds is not proto and folds.get_params() == {**proto.get_params(), **choice}
    fixed = LleGpLink(1).set_params(**choice).fit(data["train"])
    assert fixed.method_ == auto.method_ and fixed.n_neighbors_ == auto.n_neighbors_
    np.testing.assert_allclose(fixed.latent_train_, auto.latent_train_, atol=1e-9)


def test_for_subsets_of_reuses_the_choice_on_the_same_data(monkeypatch):
    data = dataset(garage, 1, 3, n_train=60, noise=NOISE)
    first = LleGpLink(1).for_subsets_of(data["train"])
    calls = []
    monkeypatch.setattr(LleGpLink, "choose_embedding",
                        lambda self, T: calls.append(1) or {})
    again = LleGpLink(1).for_subsets_of(data["train"].copy())
    assert not calls and again.get_params() == first.get_params()
    # other data or other settings choose afresh
    LleGpLink(1).for_subsets_of(data["train"][:-1])
    LleGpLink(1, sigma_position=0.02).for_subsets_of(data["train"])
    assert len(calls) == 2


@pytest.mark.parametrize("d", [1, 2])
def test_closed_form_marginal_likelihood_is_scikit_learns(d):
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    from vision_artic.learning.models.latent_gp import LatentGp
    rng = np.random.default_rng(d)
    X, Y = rng.normal(size=(60, d)), rng.normal(size=(60, 6))
    kernel = ConstantKernel(1.3) * RBF(np.full(d, 0.7)) + WhiteKernel(0.1)
    ref = GaussianProcessRegressor(kernel, optimizer=None).fit(X, Y)
    ours = LatentGp(kernel, optimizer=None).fit(X, Y)
    theta = np.log(np.r_[0.8, np.linspace(0.4, 0.6, d), 0.05])
    ll_ref, g_ref = ref.log_marginal_likelihood(theta, eval_gradient=True)
    ll, g = ours.log_marginal_likelihood(theta, eval_gradient=True)
    assert ll == pytest.approx(ll_ref, rel=1e-12)
    np.testing.assert_allclose(g, g_ref, rtol=1e-9, atol=1e-9)
    # and the optimised fit lands on scikit-learn's hyperparameters
    fit_ref = GaussianProcessRegressor(kernel, random_state=0).fit(X, Y)
    fit = LatentGp(kernel, random_state=0).fit(X, Y)
    np.testing.assert_allclose(fit.kernel_.theta, fit_ref.kernel_.theta, atol=1e-5)
