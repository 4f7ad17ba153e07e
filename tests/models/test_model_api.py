"""The interface contract every link model keeps (scikit-learn style, on pose arrays).

sklearn's ``check_estimator`` assumes 2-D features, so the relevant checks are written
out here and run over every model class of ``model_classes.MODEL_CLASSES``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from sklearn.base import clone
from sklearn.exceptions import NotFittedError

from tests.models.model_classes import MODEL_CLASSES, add_noise, make_hinge, position_only
from vision_artic.learning.models import LINK_MODELS, LinkModel, PrismaticLink, RotationalLink


@pytest.fixture(scope="module")
def poses() -> np.ndarray:
    rng = np.random.default_rng(5)
    return add_noise(make_hinge(rng, 80)["T"], 0.002, 0.01, rng)


def _model(cls, kw, **more):
    return cls(**kw, sigma_position=0.004, sigma_orientation=0.02, **more)


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_clone_and_get_params_round_trip(cls, kw):
    m = _model(cls, kw, outlier_ratio=0.1, position_only=True)
    params = m.get_params()
    assert params["sigma_position"] == 0.004 and params["position_only"] is True
    c = clone(m)
    assert c is not m and c.get_params() == params
    assert cls(**params).get_params() == params
    c.set_params(sigma_orientation=0.5)
    assert c.get_params()["sigma_orientation"] == 0.5 and m.sigma_orientation == 0.02


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_not_fitted_errors(cls, kw, poses):
    m = _model(cls, kw)
    for call in (lambda: m.project(poses), lambda: m.log_likelihood(poses),
                 lambda: m.sample(3), lambda: m.residuals(poses)):
        with pytest.raises(NotFittedError):
            call()


@pytest.mark.parametrize("pos_only", [False, True], ids=["6dof", "position_only"])
@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_fit_and_shapes(cls, kw, poses, pos_only):
    T = position_only(poses) if pos_only else poses
    m = _model(cls, kw, position_only=pos_only)
    assert m.fit(T) is m
    d = m.n_dof
    assert LINK_MODELS.get(m.type_name) is cls
    assert m.n_train_ == len(T)
    assert isinstance(m.n_params_, int | np.integer) and m.n_params_ > 0
    assert m.latent_range_.shape == (d, 2)
    assert np.all(m.latent_range_[:, 0] <= m.latent_range_[:, 1])
    q = m.project(T[:7])
    assert q.shape == (7, d) and np.all(np.isfinite(q))
    F = m.forward(q)
    assert F.shape == (7, 4, 4) and np.all(np.isfinite(F))
    np.testing.assert_allclose(F[:, 3], np.tile([0.0, 0.0, 0.0, 1.0], (7, 1)), atol=1e-12)
    R = F[:, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-9)
    for method in ("max", "mc"):
        ll = m.log_likelihood(T[:9], method=method, n_mc=64)
        assert ll.shape == (9,) and np.all(np.isfinite(ll))
    assert isinstance(m.score(T), float)
    e_p, e_r = m.residuals(T[:5])
    assert e_p.shape == e_r.shape == (5,)
    qs, Ts = m.sample(11, random_state=0)
    assert qs.shape == (11, d) and Ts.shape == (11, 4, 4)
    lo, hi = m.latent_range_[:, 0], m.latent_range_[:, 1]
    assert np.all((qs >= lo - 1e-12) & (qs <= hi + 1e-12))
    np.testing.assert_allclose(Ts, m.forward(qs), atol=1e-12)
    json.dumps(m.params_dict())  # JSON-ready


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_fit_is_deterministic_and_leaves_input_alone(cls, kw, poses):
    T = poses.copy()
    a = _model(cls, kw).fit(T)
    np.testing.assert_array_equal(T, poses)
    b = _model(cls, kw).fit(poses)
    assert a.params_dict() == b.params_dict()
    np.testing.assert_array_equal(a.latent_range_, b.latent_range_)


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_too_few_observations_is_a_value_error(cls, kw, poses):
    m = _model(cls, kw)
    with pytest.raises(ValueError, match="at least"):
        m.fit(poses[: m.min_samples() - 1])


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_sensible_on_the_hinge(cls, kw, poses):
    """The hinge is explained closely by the rotational and LLE/GP models, not by rigid."""
    m = _model(cls, kw).fit(poses)
    e_p, _ = m.residuals(poses)
    if m.type_name in ("rotational", "lle_gp"):
        assert np.median(e_p) < 0.01
    elif m.type_name == "rigid":
        assert np.median(e_p) > 0.05  # a moving child is not rigid


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_class_facts_and_params_validation(cls, kw, poses):
    """``dofs`` holds the fitted latent dimension; a fitted model's ``params_dict`` passes
    ``validate_params``; a non-object is refused with one line."""
    from vision_artic.errors import VisionArticError

    m = _model(cls, kw).fit(poses)
    assert m.n_dof in cls.dofs
    params = json.loads(json.dumps(m.params_dict()))
    cls.validate_params(params)
    with pytest.raises(VisionArticError, match="'params' must be an object"):
        cls.validate_params([1, 2, 3])


@pytest.mark.parametrize("type_name, params, match", [
    ("prismatic", {"origin": [0, 0, 0]}, "params.axis must be a unit 3-vector"),
    ("prismatic", {"axis": [0.0, 0.0, 2.0]}, "params.axis must be a unit 3-vector"),
    ("rotational", {"axis": [1.0, 0.0, 0.0]}, "params.center must be a 3-vector"),
    ("rotational", {"axis": [1.0, 0.0], "center": [0, 0, 0]}, "params.axis"),
])
def test_validate_params_names_the_bad_key(type_name, params, match):
    from vision_artic.errors import VisionArticError
    from vision_artic.learning.models import LINK_MODELS

    with pytest.raises(VisionArticError, match=match):
        LINK_MODELS[type_name].validate_params(params)


@pytest.mark.parametrize("cls, kw", [
    (PrismaticLink,
     dict(ransac_trials=64, ransac_hypotheses=16, ransac_score_samples=50, n_sigma=3.0)),
    (RotationalLink,
     dict(ransac_trials=64, ransac_hypotheses=16, ransac_triples=8,
          ransac_score_samples=50, refine_samples=60, n_sigma=3.0)),
])
def test_ransac_settings_are_parameters(cls, kw, poses):
    """RANSAC sizes, seed and threshold are constructor parameters, recorded by
    get_params and clone; one setting fits one model."""
    m = cls(**kw, ransac_seed=3)
    assert {**kw, "ransac_seed": 3}.items() <= m.get_params().items()
    assert clone(m).get_params() == m.get_params()
    assert cls().get_params()["ransac_seed"] == 0
    a, b = clone(m).fit(poses), clone(m).fit(poses)
    np.testing.assert_array_equal(a.forward(a.project(poses)), b.forward(b.project(poses)))
    assert np.array_equal(a.inlier_mask_, b.inlier_mask_) and a.inlier_mask_.any()


def joint_chain_poses(joints, values: np.ndarray) -> np.ndarray:
    """``parent_T_child`` (n, 4, 4) of a family's URDF joints at joint values (n, k)
    (``LinkModel.urdf_values``): each joint's origin, then its motion by its value (its
    ``latent_index`` column, or its ``mimic`` of an earlier joint's value), chained
    parent to child."""
    from vision_artic.geometry import make_transforms, rot_about

    n = len(values)
    T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    seen = {}
    for j in joints:
        if j.mimic is not None:
            other, mult, offset = j.mimic
            v = mult * seen[other] + offset
        else:
            v = values[:, j.latent_index] if j.type != "fixed" else np.zeros(n)
        seen[j.name] = v
        if j.type in ("revolute", "continuous"):
            a = j.axis / np.linalg.norm(j.axis)
            M = make_transforms(rot_about(a, v), np.zeros((n, 3)))
        elif j.type == "prismatic":
            a = j.axis / np.linalg.norm(j.axis)
            M = make_transforms(None, v[:, None] * a)
        else:
            assert j.type == "fixed", j.type
            M = np.broadcast_to(np.eye(4), (n, 4, 4))
        T = T @ j.origin @ M
    return T


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_family_hooks(cls, kw, poses):
    """The hooks every family answers: restored from its params (forward poses identical
    to 1e-12), its URDF joints reproduce its poses, its drawing and colour, its simulator
    joint (identity at q = 0), its candidate dimensions."""
    from vision_artic.core.selection_config import SelectionConfig

    m = _model(cls, kw).fit(poses)
    d = m.n_dof
    q = m.sample(9, random_state=1)[0]
    params = json.loads(json.dumps(m.params_dict()))
    r = cls.from_params(params, m.latent_range_, m.n_train_, init=m.get_params(deep=False))
    if r is None:
        assert cls.nonparametric, "a parametric family restores itself from its params"
    else:
        assert type(r) is cls and r.get_params() == m.get_params()
        np.testing.assert_allclose(r.forward(q), m.forward(q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.project(poses), m.project(poses), rtol=0, atol=1e-9)
        assert r.effective_n_params() == m.effective_n_params()
    joints = m.urdf_joints("a__b", "a", "b")
    if joints is not None:
        assert joints[0].parent == "a" and joints[-1].child == "b"
        np.testing.assert_allclose(joint_chain_poses(joints, m.urdf_values(q)), m.forward(q),
                                   atol=1e-9)
    drawn = m.drawing(poses[:, :3, 3])
    assert set(drawn) <= {"axis", "centre", "anchor"}
    assert all(np.all(np.isfinite(v)) for v in drawn.values())
    assert len(cls.cost_colour(cls.dofs[0])) == 4
    assert len(cls.latent_units) >= max(cls.dofs)
    try:
        M = cls.sim_motion(np.zeros((3, d)), np.array([0.0, 0.0, 1.0]), np.zeros(3),
                           {"pitch": 0.01})
    except NotImplementedError:
        pass
    else:
        np.testing.assert_allclose(M, np.broadcast_to(np.eye(4), (3, 4, 4)), atol=1e-12)
    dofs = cls.candidate_dofs(SelectionConfig())
    assert set(dofs) <= set(cls.dofs)
    if cls.needs_orientation:
        assert cls.candidate_dofs(SelectionConfig(position_only=True)) == ()


#: The contract checks of one family (class, keywords, poses), for a family defined in
#: another test (a toy) to run them all.
CONTRACT_CHECKS = [test_clone_and_get_params_round_trip, test_not_fitted_errors,
                   test_fit_is_deterministic_and_leaves_input_alone,
                   test_too_few_observations_is_a_value_error,
                   test_class_facts_and_params_validation, test_family_hooks]


def test_registry_is_every_family_once_in_rank_order():
    ranks = [cls.rank for cls in LINK_MODELS.values()]
    assert ranks == sorted(ranks) and list(LINK_MODELS)[0] == "rigid"
    assert all(issubclass(c, LinkModel) and c.type_name == t for t, c in LINK_MODELS.items())
