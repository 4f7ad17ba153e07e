"""The one small interface every link model shares (scikit-learn style).

A link model explains observations ``parent_T_child`` (n, 4, 4) of the pose of a
child part in its parent's frame (the paper's Δ_ij) through a latent action
``q`` of shape (n, n_dof): ``fit`` learns the model, ``project`` finds the most
likely latent value of each observation, ``forward`` maps latent values to poses,
``log_likelihood`` scores observations (Eq. 2 by Monte Carlo or Eq. 5 by the
maximum), ``sample`` draws poses for latent values inside the observed range.

Observation model (Eq. 4, with separate position and orientation noise and an
outlier term): for a predicted pose T̂ and an observation z,

    p(z | a) = (1 - γ) N(e_p; σ_p) N(e_r; σ_r) + γ U

where e_p is the position error (metres, an isotropic 3-D Gaussian), e_r the rotation
angle between T̂ and z (radians, treated as an isotropic 3-D Gaussian on the rotation
vector), γ = ``outlier_ratio`` and U a uniform density over a ball of radius
``OUTLIER_EXTENT_M`` for the position times the uniform density over SO(3). With
``position_only`` the orientation factors are dropped. The outlier term keeps one
flipped pose from dominating a cost: beyond about 5.5 σ an observation costs a
constant.

Subclasses implement ``_fit``, ``project``, ``forward`` and ``params_dict`` and set
``n_params_``; everything else is here. What the model selection and the model file need
to know of a family sits on its class: ``type_name``, ``dofs``, ``nonparametric``,
:meth:`LinkModel.from_config`, :meth:`LinkModel.candidate_dofs`,
:meth:`LinkModel.min_n_params`, :meth:`LinkModel.effective_n_params` and
:meth:`LinkModel.validate_params`; a class registered in
:data:`vision_artic.core.families.LINK_MODELS` is a candidate of every selection.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, ClassVar

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp
from scipy.stats import qmc
from sklearn.base import BaseEstimator, clone
from sklearn.exceptions import NotFittedError

from vision_artic.core.families import register_family
from vision_artic.core.selection_config import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
)
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms, pose_errors

if TYPE_CHECKING:
    from vision_artic.core.selection_config import SelectionConfig
    from vision_artic.core.urdf_types import UrdfJoint

#: Radius of the ball over which the outlier density spreads positions, metres.
OUTLIER_EXTENT_M = 1.0

_LOG_2PI = float(np.log(2.0 * np.pi))
_LOG_POS_UNIFORM = -float(np.log(4.0 / 3.0 * np.pi * OUTLIER_EXTENT_M**3))
_LOG_ROT_UNIFORM = -float(np.log(8.0 * np.pi**2))  # volume of SO(3) in rotation-vector measure



def gaussian_log_density(err: np.ndarray, sigma: float, dim: int = 3) -> np.ndarray:
    """Log density of an isotropic ``dim``-D Gaussian at a residual of norm ``err``."""
    return -0.5 * (err / sigma) ** 2 - dim * (np.log(sigma) + 0.5 * _LOG_2PI)


class LinkModel(BaseEstimator):
    """Base class of link models.

    Parameters
    ----------
    sigma_position : float, default=DEFAULT_SIGMA_POSITION
        Std. dev. of position noise, metres.
    sigma_orientation : float, default=DEFAULT_SIGMA_ORIENTATION
        Std. dev. of orientation noise, radians.
    outlier_ratio : float, default=DEFAULT_OUTLIER_RATIO
        Weight γ of the uniform outlier component in the likelihood.
    position_only : bool, default=False
        Observations carry no orientation; likelihoods use positions alone.

    Attributes (after fit)
    ----------------------
    latent_range_ : ndarray of shape (n_dof, 2)
        Min and max latent action seen during fit (units of the model's latent), over
        the inliers when the subclass sets a boolean ``inlier_mask_`` in ``_fit``.
    inlier_mask_ : ndarray of shape (n_train,), bool
        (Robust models) the observations the final fit used.
    n_params_ : int
        Number of free parameters (for the complexity penalty).
    n_train_ : int
        Number of observations the model was fitted on.
    """

    #: Name used in MODEL.json (``rigid``, ``prismatic``, ``rotational``, ``lle_gp``).
    type_name: ClassVar[str] = "base"
    #: Latent dimension; a class constant for parametric models.
    n_dof: int = 0
    #: Latent dimensions the family offers (a model of it has one of them as ``n_dof``).
    dofs: ClassVar[tuple[int, ...]] = (0,)
    #: Non-parametric family: its parameter count grows with the data (k_M of Eq. 8 is
    #: only known once fitted, see :meth:`effective_n_params`), it is fitted on the
    #: smaller samples of :class:`SelectionConfig` (``max_gp_samples``,
    #: ``max_cv_gp_samples``) and scored after the parametric families.
    nonparametric: ClassVar[bool] = False
    #: Place among the families, simplest first: :data:`LINK_MODELS` (and so the
    #: candidates' order of the selection and its one-SE rule) is sorted by it.
    rank: ClassVar[int] = 50
    #: The latent dimensions a selection tries when ``SelectionConfig.family_dofs`` does
    #: not name the family (None: all of ``dofs``); up to ``max_dof`` either way.
    default_dofs: ClassVar[tuple[int, ...] | None] = None
    #: Needs orientations: not a candidate of a position-only selection.
    needs_orientation: ClassVar[bool] = False
    #: Unit of each latent dimension, for reports: ``"rad"`` (an angle), ``"m"`` (a
    #: length) or ``""`` (no physical unit: described through :meth:`forward`'s poses). A
    #: family whose dimensions share a unit may give one entry for all of them.
    latent_units: ClassVar[tuple[str, ...]] = ()
    #: RGBA colour of the family in the recording (its cost plots).
    colour: ClassVar[tuple[int, int, int, int]] = (200, 200, 200, 255)

    #: The URDF joint this family stands for when the exporter approximates a link URDF
    #: cannot express by the nearest of them (``revolute``, ``prismatic``; None: not a
    #: stand-in).
    urdf_approximation: ClassVar[str | None] = None

    def __init_subclass__(cls, register: bool = True, **kwargs) -> None:
        """A subclass that sets its own ``type_name`` is a family: it joins
        :data:`LINK_MODELS` as it is defined (``register=False``: it does not)."""
        super().__init_subclass__(**kwargs)
        if register and "type_name" in cls.__dict__:
            register_family(cls)

    def __init__(self, *, sigma_position: float = DEFAULT_SIGMA_POSITION,
                 sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION,
                 outlier_ratio: float = DEFAULT_OUTLIER_RATIO,
                 position_only: bool = False) -> None:
        self.sigma_position = sigma_position
        self.sigma_orientation = sigma_orientation
        self.outlier_ratio = outlier_ratio
        self.position_only = position_only

    # ---- class facts ------------------------------------------------------------------
    @classmethod
    def from_config(cls, dof: int, config: SelectionConfig, *, cv: bool = False
                    ) -> LinkModel:
        """A new, unfitted model of latent dimension ``dof`` with the noise settings of
        ``config``; ``cv``: for a cross-validation fold rather than the final fit."""
        return cls(sigma_position=config.sigma_position,
                   sigma_orientation=config.sigma_orientation,
                   outlier_ratio=config.outlier_ratio, position_only=config.position_only)

    @classmethod
    def candidate_dofs(cls, config: SelectionConfig) -> tuple[int, ...]:
        """The latent dimensions of this family's candidates under ``config``:
        ``config.family_dofs[type_name]`` if given, else ``default_dofs`` (all of ``dofs``
        if None), up to ``config.max_dof`` (rigid is always one); none when the family
        ``needs_orientation`` and the selection is position-only."""
        if cls.needs_orientation and config.position_only:
            return ()
        dofs = config.family_dofs.get(cls.type_name)
        if dofs is None:
            dofs = cls.dofs if cls.default_dofs is None else cls.default_dofs
        return tuple(d for d in dofs if d in cls.dofs and (d == 0 or d <= config.max_dof))

    @classmethod
    def cost_colour(cls, dof: int) -> list[int]:
        """RGBA colour of this family's candidate of latent dimension ``dof`` in the
        recording's cost plots: ``colour`` (a family of several dimensions may vary it)."""
        return list(cls.colour)

    @classmethod
    def from_params(cls, params: Mapping, latent_range: np.ndarray, n_train: int, *,
                    init: Mapping) -> LinkModel | None:
        """The fitted model MODEL.json's ``params`` (validated) describe, restored
        exactly, with constructor arguments ``init``, ``latent_range_`` (n_dof, 2) and
        ``n_train_``; None: the family cannot be restored and is refitted on the stored
        poses (the base class's answer)."""
        return None

    def _restored(self, latent_range: np.ndarray, n_train: int, n_params: int) -> LinkModel:
        """Set the fitted attributes every restored model has; returns self."""
        self.latent_range_ = np.asarray(latent_range, dtype=np.float64).reshape(self.n_dof, 2)
        self.n_train_ = int(n_train)
        self.n_params_ = int(n_params)
        return self

    @classmethod
    def sim_motion(cls, q: np.ndarray, axis: np.ndarray | None, center: np.ndarray | None,
                   params: Mapping) -> np.ndarray:
        """Simulator ground truth of this family: transforms (n, 4, 4), in the parent
        frame, applied to the child's pose at q = 0 for latent values ``q`` (n, dof);
        ``axis`` (3,) unit, ``center`` (3,) metres, parent frame, ``params`` the joint's
        own numbers. NotImplementedError: the family has no simulator joint."""
        raise NotImplementedError(f"{cls.type_name}: no simulator joint")

    @classmethod
    def sim_truth(cls, axis: np.ndarray | None, center: np.ndarray | None,
                  params: Mapping) -> dict:
        """Extra ground-truth keys of a simulated joint of this family (beyond ``axis``
        and ``center``, which the simulator writes), in the units of ``params``."""
        return {}

    def unsupported_by(self, parent_T_child: np.ndarray) -> str | None:
        """Why observations (n, 4, 4) of one pair cannot show this family apart from a
        simpler one (a screw that does not advance, a ball turning about one axis), in
        one line; None (here always): go ahead. The selection asks once per pair and
        reports such a candidate as failed with the reason, instead of cross-validating
        a model that can only fit noise better."""
        return None

    def urdf_joints(self, name: str, parent: str, child: str) -> list[UrdfJoint] | None:
        """The URDF joints (parents before children) that reproduce this fitted link
        ``parent`` -> ``child``; frame links between them are named ``<child>_<role>``.
        None: URDF cannot express the family, the exporter approximates it."""
        return None

    def urdf_values(self, q: np.ndarray) -> np.ndarray:
        """The values (n, k) of the k moving, not mimicking, joints of
        :meth:`urdf_joints` (``UrdfJoint.latent_index`` picks the column) for latent
        values q (n, n_dof): here q itself (radians or metres)."""
        q = np.asarray(q, dtype=np.float64)
        return q.reshape(len(q) if q.ndim == 2 else -1, self.n_dof)

    def drawing(self, ref: np.ndarray | None) -> dict[str, np.ndarray]:
        """What the recording draws of this fitted link beyond its ghost poses and path,
        in the parent frame: ``axis`` (2, 3) an arrow's origin and vector, ``centre``
        (3,) a point to mark, ``anchor`` (3,) where the label sits; ``ref`` (k, 3) the
        child origins drawn (the path, else the observations), metres.

        Here: a ``params["axis"]`` as an arrow through ``params["center"]`` (a line, at
        the path's mean height) or, without a centre, along the path (a direction)."""
        params = self.params_dict()
        if "axis" not in params or ref is None or not len(ref):
            return {}
        a = np.asarray(params["axis"], dtype=np.float64)
        a = a / np.linalg.norm(a)
        if "center" in params:
            c = np.asarray(params["center"], dtype=np.float64)
            d = ref - c
            c = c + float(np.mean(d @ a)) * a
            radial = d - np.outer(d @ a, a)
            half = 0.7 * max(float(np.mean(np.linalg.norm(radial, axis=1))), 0.05)
            return {"axis": np.stack([c - half * a, 2.0 * half * a]), "anchor": c}
        s = ref @ a
        origin = np.mean(ref - np.outer(s, a), axis=0) + float(s.min()) * a
        return {"axis": np.stack([origin, 1.15 * max(float(np.ptp(s)), 0.05) * a])}

    # ---- uncertainty (vision_artic.learning.uncertainty) ------------------------------
    def uncertainty_deviations(self, params: Mapping) -> dict[str, np.ndarray]:
        """How far the parameters ``params`` (another fit's :meth:`params_dict`, or a
        ground truth's of the same keys) lie from this fitted model's, per key of the
        ``uncertainty`` dict (without its ``_95`` suffix): ``axis_deg`` (2,) degrees,
        ``center_mm`` (2,) or (3,) millimetres, ``pitch`` (1,) m/rad, ``position_mm``
        (3,), ``orientation_deg`` (3,); each a vector whose norm is the error. Here none
        (a family without parameters to bootstrap)."""
        return {}

    def for_bootstrap(self) -> LinkModel:
        """An unfitted clone for the bootstrap refits of this fitted model (a cheaper
        fit where the family can make one from this fit's choices). Here a plain clone."""
        return clone(self)

    def fit_sample_size(self, n: int) -> int:
        """How many of n observations a fit's estimate rests on (a fit that refines on
        an evenly spaced subsample: its size): the bootstrap resamples that many, evenly
        spaced, so that a refit's duplicates stand for what the estimate saw. Here n."""
        return n

    def uncertainty(self, parent_T_child: np.ndarray, config: object) -> dict | None:
        """A family's own ``uncertainty`` dict of this fitted model, given the
        observations (n, 4, 4) it was fitted on, in time order, and an
        ``UncertaintyConfig``. A family that does not override this gets the learner's
        block half-sampling bootstrap over :meth:`uncertainty_deviations`
        (:func:`vision_artic.learning.uncertainty.link_uncertainty`); here None."""
        return None

    @classmethod
    def min_n_params(cls, dof: int, position_only: bool) -> float:
        """A lower bound on k_M (Eq. 8) of a model of latent dimension ``dof``, known
        before fitting (the exact pruning bound); 0 unless a family knows better."""
        return 0.0

    @classmethod
    def validate_params(cls, params: Mapping) -> None:
        """Check the ``params`` object of a MODEL.json link of this family.

        Raises VisionArticError with one line naming the missing or bad key. The base
        class only requires an object; families add their own keys.
        """
        if not isinstance(params, Mapping):
            raise VisionArticError("'params' must be an object")

    # ---- to implement -------------------------------------------------------------
    def _fit(self, parent_T_child: np.ndarray) -> None:
        """Learn the model parameters from (n, 4, 4) observations; set ``n_params_``."""
        raise NotImplementedError

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Most likely latent action of each observation, (n, n_dof)."""
        raise NotImplementedError

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Expected pose ``parent_T_child`` (n, 4, 4) for latent actions q (n, n_dof)."""
        raise NotImplementedError

    def params_dict(self) -> dict:
        """JSON-ready parameters (lists, floats), frames and units as in CONTRACT.md."""
        raise NotImplementedError

    # ---- shared -------------------------------------------------------------------
    def fit(self, parent_T_child: np.ndarray, y: None = None) -> LinkModel:
        """Fit on observations ``parent_T_child`` (n, 4, 4); returns self."""
        T = check_transforms(parent_T_child, "parent_T_child")
        if len(T) < self.min_samples():
            raise ValueError(
                f"{type(self).__name__} needs at least {self.min_samples()} observations, "
                f"got {len(T)}")
        self._fit(T)
        self.n_train_ = len(T)
        self.latent_range_ = self._fit_latent_range(T)
        return self

    def _fit_latent_range(self, parent_T_child: np.ndarray) -> np.ndarray:
        """``latent_range_`` (n_dof, 2) of the fitted model: the projections of the
        training observations, of the inliers only when ``_fit`` set ``inlier_mask_``
        (outliers such as flipped poses must not widen the range)."""
        if not self.n_dof:
            return np.zeros((0, 2))
        T = parent_T_child
        inliers = getattr(self, "inlier_mask_", None)
        q = self.project(T if inliers is None or not np.any(inliers) else T[inliers])
        return np.stack([q.min(axis=0), q.max(axis=0)], axis=1)

    def min_samples(self) -> int:
        """Fewest observations this model can be fitted on."""
        return 1

    def for_subsets_of(self, parent_T_child: np.ndarray) -> LinkModel:
        """An unfitted clone ready to be fitted on many subsets of ``parent_T_child``
        (n, 4, 4), the cross-validation folds: choices a fit would make from the data
        and may share across subsets are fixed in its parameters. ``self`` is not
        changed. Here a plain clone; :class:`LleGpLink` fixes its embedding."""
        return clone(self)

    def for_other_folds(self, fitted: list[LinkModel]) -> LinkModel:
        """An unfitted clone for the further repeats of a cross-validation of one pair,
        given ``fitted``, this model fitted on each fold of the first repeat: a choice
        among alternatives that all of them made alike is fixed in its parameters (the
        other repeats split the same data again). ``self`` is not changed. Here a plain
        clone; :class:`RotationalLink` keeps the start its fits kept."""
        return clone(self)

    def effective_n_params(self) -> float:
        """k_M of Eq. 8's complexity penalty for the fitted model: ``n_params_``."""
        self._check_fitted()
        return float(self.n_params_)

    def _check_fitted(self) -> None:
        if not hasattr(self, "n_train_"):
            raise NotFittedError(f"{type(self).__name__} is not fitted yet; call fit first")

    def residuals(self, parent_T_child: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and orientation [rad] errors (n,) at the projected latent value."""
        self._check_fitted()
        T = check_transforms(parent_T_child, "parent_T_child")
        T_hat = self.forward(self.project(T)) if self.n_dof else self.forward(
            np.zeros((len(T), 0)))
        e_p, e_r = pose_errors(T_hat, T)
        if self.position_only:
            e_r = np.zeros_like(e_r)
        return e_p, e_r

    def log_obs(self, e_p: np.ndarray, e_r: np.ndarray) -> np.ndarray:
        """log p(z | a) of Eq. 4 with the outlier term, from position errors ``e_p`` [m]
        and orientation errors ``e_r`` [rad] of any (common) shape; needs no fit."""
        g = self.outlier_ratio
        log_in = gaussian_log_density(e_p, self.sigma_position)
        log_out = np.full_like(log_in, _LOG_POS_UNIFORM)
        if not self.position_only:
            log_in = log_in + gaussian_log_density(e_r, self.sigma_orientation)
            log_out = log_out + _LOG_ROT_UNIFORM
        if g <= 0:
            return log_in
        return np.logaddexp(np.log1p(-g) + log_in, np.log(g) + log_out)

    def log_likelihood(self, parent_T_child: np.ndarray, method: str = "max",
                       n_mc: int = 512, random_state: int | None = 0) -> np.ndarray:
        """Log-likelihood (n,) of each observation under the model.

        ``method="max"`` evaluates p(z | a) at the most likely latent value (Eq. 5);
        ``method="mc"`` integrates over a uniform prior on the latent range (Eq. 2) with
        ``n_mc`` scrambled-Sobol samples (the range widened by 5% on each side).
        """
        self._check_fitted()
        T = check_transforms(parent_T_child, "parent_T_child")
        if method == "max" or self.n_dof == 0:
            e_p, e_r = self.residuals(T)
            return self.log_obs(e_p, e_r)
        if method != "mc":
            raise ValueError(f"method must be 'max' or 'mc', got {method!r}")
        q = self._latent_grid(n_mc, random_state)
        T_hat = self.forward(q)  # (k, 4, 4)
        k = len(T_hat)
        # errors of every observation against every sample: (n, k)
        dp = np.linalg.norm(T[:, None, :3, 3] - T_hat[None, :, :3, 3], axis=-1)
        if self.position_only:
            dr = np.zeros_like(dp)
        else:
            tr = np.einsum("nij,kij->nk", T[:, :3, :3], T_hat[:, :3, :3])
            dr = np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))
        return logsumexp(self.log_obs(dp, dr), axis=1) - np.log(k)

    def log_occam_factor(self) -> float:
        """Laplace approximation of log(Eq. 2 / Eq. 5), in nats per observation (<= 0).

        Around the most likely latent value a*, p(z | a) is approximately Gaussian in a
        with the Fisher information I(a) = J_p^T J_p / σ_p² + J_r^T J_r / σ_r² (J: the
        derivative of the position and rotation of ``forward`` with respect to a), so
        with the uniform prior 1/V of Eq. 2 over the padded latent range,

            log p(z) ≈ log p(z | a*) + (d/2) log 2π − ½ log det I(a*) − log V.

        The last three terms are averaged over a grid of the latent range and clipped at
        0 (an Occam factor only penalises: a latent range within the noise costs nothing).
        Cached after the first call; 0 for rigid models.
        """
        self._check_fitted()
        if self.n_dof == 0:
            return 0.0
        cached = getattr(self, "_occam_cache", None)
        if cached is not None and cached[0] is self.latent_range_:
            return cached[1]
        d = self.n_dof
        lo, hi = self.latent_range_[:, 0], self.latent_range_[:, 1]
        width = hi - lo
        pad = 0.05 * width
        log_v = float(np.sum(np.log(np.maximum(width + 2 * pad, 1e-12))))
        per_dim = {1: 16, 2: 6, 3: 4}.get(d, 3)
        axes = [np.linspace(a + 0.1 * w, a + 0.9 * w, per_dim) for a, w in zip(lo, width,
                                                                                 strict=True)]
        q = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
        h = 1e-4 * np.maximum(width, 1e-6)
        J_p = np.empty((len(q), 3, d))
        J_r = np.empty((len(q), 3, d))
        for k in range(d):
            dq = np.zeros(d)
            dq[k] = h[k]
            Tp, Tm = self.forward(q + dq), self.forward(q - dq)
            J_p[:, :, k] = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h[k])
            R_rel = np.einsum("nji,njk->nik", Tm[:, :3, :3], Tp[:, :3, :3])
            J_r[:, :, k] = Rotation.from_matrix(R_rel).as_rotvec() / (2 * h[k])
        info = np.einsum("nik,nil->nkl", J_p, J_p) / self.sigma_position**2
        if not self.position_only:
            info += np.einsum("nik,nil->nkl", J_r, J_r) / self.sigma_orientation**2
        _, logdet = np.linalg.slogdet(info + 1e-12 * np.eye(d))
        term = 0.5 * d * _LOG_2PI - 0.5 * logdet - log_v
        value = float(min(0.0, np.mean(term)))
        self._occam_cache = (self.latent_range_, value)
        return value

    def _latent_grid(self, n: int, random_state: int | None) -> np.ndarray:
        lo, hi = self.latent_range_[:, 0], self.latent_range_[:, 1]
        pad = 0.05 * (hi - lo)
        u = qmc.Sobol(self.n_dof, scramble=True, seed=random_state).random(n)
        return (lo - pad) + u * ((hi - lo) + 2 * pad)

    def score(self, parent_T_child: np.ndarray, y: None = None) -> float:
        """Mean log-likelihood (max approximation), for scikit-learn's cross-validation."""
        return float(np.mean(self.log_likelihood(parent_T_child)))

    def sample(self, n_samples: int = 1, random_state: int | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """Latent values drawn uniformly in ``latent_range_`` (n, n_dof) and their poses."""
        self._check_fitted()
        rng = np.random.default_rng(random_state)
        lo, hi = self.latent_range_[:, 0], self.latent_range_[:, 1]
        q = lo + rng.random((n_samples, self.n_dof)) * (hi - lo)
        return q, self.forward(q)
