"""A new link-model family is one new class: registered with ``register_link_model``
alone, the model selection builds it, scores it and can select it."""

from __future__ import annotations

import inspect
from collections.abc import Iterator, Mapping

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from tests.models.model_classes import add_noise
from tests.models.test_model_api import CONTRACT_CHECKS
from vision_artic.core.json_values import is_number
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms, make_transforms
from vision_artic.learning.models import LINK_MODELS, LinkModel, register_link_model
from vision_artic.learning.models.cross_validation import candidate_specs, make_model
from vision_artic.learning.models.selection import select_model


def _screw(q: np.ndarray, pitch: float) -> np.ndarray:
    """Screw motions (n, 4, 4) about the z axis through the origin: turn by q [rad],
    advance ``pitch * q`` metres along z."""
    q = np.asarray(q, dtype=np.float64).reshape(-1)
    rot = Rotation.from_rotvec(q[:, None] * np.array([0.0, 0.0, 1.0]))
    return make_transforms(rot, np.column_stack([np.zeros((len(q), 2)), pitch * q]))


class ToyScrewLink(LinkModel, register=False):
    """Toy family: the child screws about the parent's z axis through its origin.

    ``parent_T_child(q) = screw(q) @ parent_T_zero_``, q [rad], with the pitch [m/rad]
    fitted by least squares; q is read off the rotation about z relative to the first
    observation. Nothing robust: a test fixture, not a model to ship.
    """

    type_name = "toy_screw"
    n_dof = 1
    dofs = (1,)
    latent_units = ("rad",)

    def min_samples(self) -> int:
        return 2

    def _fit(self, parent_T_child: np.ndarray) -> None:
        self.parent_T_zero_ = parent_T_child[0].copy()
        q = self._angle(parent_T_child)
        dz = parent_T_child[:, 2, 3] - self.parent_T_zero_[2, 3]
        self.pitch_ = float(q @ dz / max(float(q @ q), 1e-12))
        self.n_params_ = 7

    def _angle(self, T: np.ndarray) -> np.ndarray:
        M = T[:, :3, :3] @ self.parent_T_zero_[:3, :3].T
        return np.arctan2(M[:, 1, 0], M[:, 0, 0])

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        self._check_fitted()
        return self._angle(check_transforms(parent_T_child, "parent_T_child"))[:, None]

    def forward(self, q: np.ndarray) -> np.ndarray:
        self._check_fitted()
        return _screw(q, self.pitch_) @ self.parent_T_zero_

    def params_dict(self) -> dict:
        self._check_fitted()
        return {"pitch": self.pitch_, "zero_translation": self.parent_T_zero_[:3, 3].tolist(),
                "zero_quat_xyzw": Rotation.from_matrix(self.parent_T_zero_[:3, :3]).as_quat(
                ).tolist()}

    @classmethod
    def from_params(cls, params, latent_range, n_train, *, init):
        m = cls(**init)
        m.pitch_ = float(params["pitch"])
        m.parent_T_zero_ = make_transforms(Rotation.from_quat(params["zero_quat_xyzw"]),
                                           np.asarray(params["zero_translation"]))
        m.parent_T_zero_ = m.parent_T_zero_.reshape(4, 4)
        return m._restored(latent_range, n_train, 7)

    @classmethod
    def validate_params(cls, params: Mapping) -> None:
        super().validate_params(params)
        if not is_number(params.get("pitch")):
            raise VisionArticError("params.pitch must be a number")


@pytest.fixture
def toy_registered() -> Iterator[type[LinkModel]]:
    assert ToyScrewLink.type_name not in LINK_MODELS
    register_link_model(ToyScrewLink)
    try:
        yield ToyScrewLink
    finally:
        LINK_MODELS.pop(ToyScrewLink.type_name, None)


def _screw_poses(n: int = 120, pitch: float = 0.12) -> np.ndarray:
    rng = np.random.default_rng(3)
    T0 = make_transforms(Rotation.from_rotvec([0.3, -0.2, 0.5]), np.array([[0.3, 0.0, 0.1]]))
    q = np.sort(rng.uniform(0.0, 1.5, n))
    return add_noise(_screw(q, pitch) @ T0, 0.002, 0.01, rng)


def test_a_registered_class_is_a_candidate_that_can_win(toy_registered):
    T = _screw_poses()
    config = SelectionConfig()
    assert ("toy_screw", 1) in candidate_specs(config)
    assert isinstance(make_model("toy_screw", 1, config), ToyScrewLink)
    # (the shipped screw family, which would fit it as well, left out)
    r = select_model(T, SelectionConfig(candidates=tuple(t for t in LINK_MODELS
                                                         if t != "helical")))
    toy = next(c for c in r.candidates if c.type == "toy_screw")
    assert toy.ok and np.isfinite(toy.cost) and toy.n_params == 7
    # a hinge cannot advance along its axis: the screw explains the data far better
    rot = next(c for c in r.candidates if c.type == "rotational")
    assert not rot.ok or rot.cost > toy.cost + 1.0
    assert (r.best.type, r.best.dof) == ("toy_screw", 1), [
        (c.type, c.dof, c.cost) for c in r.candidates]
    assert isinstance(r.model, ToyScrewLink) and r.model.pitch_ == pytest.approx(0.12, abs=0.01)
    ToyScrewLink.validate_params(r.model.params_dict())
    with pytest.raises(VisionArticError, match="params.pitch"):
        ToyScrewLink.validate_params({})


def test_unregistered_again_it_is_gone():
    assert "toy_screw" not in LINK_MODELS
    assert "toy_screw" not in SelectionConfig().candidates
    assert all(t != "toy_screw" for t, _ in candidate_specs(SelectionConfig()))
    with pytest.raises(VisionArticError, match="candidates names an unknown model 'toy_screw'"):
        SelectionConfig(candidates=("rigid", "toy_screw")).validate()


@pytest.mark.parametrize("check", CONTRACT_CHECKS, ids=lambda f: f.__name__)
def test_the_toy_family_gets_every_contract_check(check, toy_registered):
    args = {"cls": toy_registered, "kw": {}, "poses": _screw_poses(60)}
    check(**{k: args[k] for k in inspect.signature(check).parameters})


def test_a_subclass_defining_its_type_name_registers_itself():
    class Defined(ToyScrewLink):
        type_name = "toy_defined"

    try:
        assert LINK_MODELS["toy_defined"] is Defined
        assert ("toy_defined", 1) in candidate_specs(SelectionConfig())
    finally:
        LINK_MODELS.pop("toy_defined", None)
    assert "toy_defined" not in LINK_MODELS
