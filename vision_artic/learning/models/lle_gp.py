"""The non-parametric LLE/GP link model (Sturm et al. 2009, Sec. III.D.4).

Locally linear embedding (scikit-learn's :class:`sklearn.manifold.LocallyLinearEmbedding`,
computed for all points at once by :mod:`vision_artic.learning.models.lle`) finds a
``d``-dimensional latent action of the observations ``parent_T_child``; a Gaussian
process (:class:`sklearn.gaussian_process.GaussianProcessRegressor`) maps latent values
back to poses.

Feature vector of a pose (what LLE embeds and what the GP predicts), shape (m,) with
m = 6 (m = 3 with ``position_only``):

    f = [t - t̄,  s · log(R̄ᵀ R) - r̄]

with t the translation [m], R̄ the (chordal) mean rotation of the training inliers,
``log`` the rotation vector [rad], s = ``sigma_position / sigma_orientation`` [m/rad]
so that one standard deviation of orientation noise weighs as much as one of position
noise, and (t̄, r̄) the feature mean of the training inliers (features are centred).

Latent units: the raw LLE coordinates have an arbitrary scale, so they are rescaled
by the square root of the mean metric tensor Jᵀ J of the local Jacobians J (feature
change per latent change, from each training point's neighbourhood). One latent unit
is then on average one metre along the manifold in feature space ("approximately
metres along the manifold", rotations counting s metres per radian). For d = 1 the
latent is further reparametrised by the arc length of the GP mean curve, so it is
metres of arc length (in feature space) up to the GP's accuracy.
"""

from __future__ import annotations

import hashlib
import warnings
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning, NotFittedError

from vision_artic.core.link_model import LinkModel
from vision_artic.core.selection_config import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
)
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms, make_transforms
from vision_artic.learning.autocorrelation import residual_autocorrelation_time
from vision_artic.learning.models.latent_gp import (
    LatentGp,
    gp_kernel,
    gp_mean,
    mean_variance,
    project_onto_mean,
    projection_grid,
    smoother_trace,
)
from vision_artic.learning.models.lle_embedding import (
    best_embedding,
    default_n_neighbors,
    feature_inliers,
    remembered,
)
from vision_artic.learning.threads import single_blas_thread

if TYPE_CHECKING:
    from vision_artic.core.selection_config import SelectionConfig

#: Latent units written into ``params_dict()``.
LATENT_UNITS = ("approximately metres along the manifold in feature space "
                "(rotations count sigma_position/sigma_orientation metres per radian)")



class LleGpLink(LinkModel):
    """Non-parametric link: LLE latent action, Gaussian-process pose map.

    Parameters
    ----------
    n_components : int, default=1
        Latent dimension d (1, 2 or 3): the link's degrees of freedom.
    n_neighbors : int or None, default=None
        LLE neighbourhood size; None picks :func:`default_n_neighbors`.
    method : str, default="auto"
        LLE method (``standard``, ``modified``, ``hessian``, ``ltsa``). "auto" embeds
        with modified LLE, LTSA and standard LLE at k and 2 k neighbours, on raw and on
        locally denoised features, and keeps the embedding whose latent neighbours best
        predict the observations (:func:`~.lle_embedding.best_embedding`); a named method
        is tried alone.
    sigma_position : float, default=DEFAULT_SIGMA_POSITION
        Std. dev. of position noise, metres. Also the lower bound of the GP noise.
    sigma_orientation : float, default=DEFAULT_SIGMA_ORIENTATION
        Std. dev. of orientation noise, radians.
    outlier_ratio : float, default=DEFAULT_OUTLIER_RATIO
        Weight of the uniform outlier term in the likelihood.
    position_only : bool, default=False
        Observations carry no orientation (rotations are ignored).
    n_restarts_optimizer : int, default=1
        Restarts of the GP hyperparameter optimiser from random kernels.
    neighbor_scales : tuple of int, default=(1, 2)
        With ``n_neighbors`` None, the neighbourhood sizes tried are these multiples of
        :func:`default_n_neighbors` (capped at n - 1).
    denoise : tuple of bool, default=(False, True)
        Embed the raw features (False) and/or the locally denoised ones (True).
        :meth:`choose_embedding` gives the single ``method``, ``neighbor_scales`` and
        ``denoise`` of the embedding "auto" keeps, to reuse on similar data
        (:meth:`for_subsets_of`).
    random_state : int or None, default=0
        Seed for LLE's eigensolver and the GP optimiser restarts.

    Attributes
    ----------
    inlier_mask_ : ndarray of shape (n_train,)
        Observations kept for LLE and the GP (far-from-neighbours poses dropped).
    mean_rotation_ : ndarray of shape (3, 3)
        Chordal mean rotation R̄ of the inliers, in the parent frame.
    feature_mean_ : ndarray of shape (m,)
        Mean feature of the inliers (metres).
    latent_train_ : ndarray of shape (n_inliers, d)
        Latent values of the inliers the GP was trained on.
    n_neighbors_ : int
        LLE neighbourhood size used.
    method_ : str
        LLE method used.
    embedding_error_ : float
        Selection score of the kept embedding: mean leave-one-out error (metres) of
        predicting a feature vector from its d + 2 latent neighbours.
    kernel_ : Kernel
        The fitted GP kernel (on features divided by ``output_scale_``).
    output_scale_ : float
        Common scale (metres) dividing all centred features before the GP.
    latent_range_ : ndarray of shape (d, 2)
        Min and max latent value of the training inliers and their projections.
    effective_dof_ : float
        Effective degrees of freedom of the GP smoother, trace(K_f (K_f + σ² I)⁻¹),
        per output (large when a 1-D curve snakes through a 2-D area).
    n_params_ : int
        ``m + len(kernel_.theta) + m * d``: the feature offset, the optimised kernel
        hyperparameters (amplitude, d length scales, noise) and a linear map's worth
        of shape parameters per latent dimension.
    """

    type_name = "lle_gp"
    dofs = (1, 2, 3)
    #: 3-D only when ``SelectionConfig.family_dofs`` asks for it (its cost).
    default_dofs = (1, 2)
    nonparametric = True
    rank = 100
    latent_units = ("", "", "")
    colour = (255, 127, 14, 255)
    #: Cost-plot colour of each latent dimension.
    COLOURS_BY_DOF = {1: (255, 127, 14, 255), 2: (214, 39, 40, 255), 3: (148, 103, 189, 255)}

    def __init__(self, n_components: int = 1, *, n_neighbors: int | None = None,
                 method: str = "auto",
                 sigma_position: float = DEFAULT_SIGMA_POSITION,
                 sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION,
                 outlier_ratio: float = DEFAULT_OUTLIER_RATIO,
                 position_only: bool = False, n_restarts_optimizer: int = 1,
                 neighbor_scales: tuple[int, ...] = (1, 2),
                 denoise: tuple[bool, ...] = (False, True),
                 random_state: int | None = 0) -> None:
        super().__init__(sigma_position=sigma_position, sigma_orientation=sigma_orientation,
                         outlier_ratio=outlier_ratio, position_only=position_only)
        self.n_components = n_components
        self.n_neighbors = n_neighbors
        self.method = method
        self.n_restarts_optimizer = n_restarts_optimizer
        self.neighbor_scales = neighbor_scales
        self.denoise = denoise
        self.random_state = random_state

    # ---- class facts --------------------------------------------------------------
    @classmethod
    def from_config(cls, dof: int, config: SelectionConfig, *, cv: bool = False
                    ) -> LleGpLink:
        """A model of ``n_components = dof`` with the noise settings of ``config``, seeded
        by ``config.seed``; for a cross-validation fold (``cv``) with
        ``config.cv_gp_restarts`` optimiser restarts unless that is None."""
        kw = {}
        if cv and config.cv_gp_restarts is not None:
            kw["n_restarts_optimizer"] = config.cv_gp_restarts
        return cls(n_components=dof, random_state=config.seed,
                   sigma_position=config.sigma_position,
                   sigma_orientation=config.sigma_orientation,
                   outlier_ratio=config.outlier_ratio, position_only=config.position_only,
                   **kw)

    @classmethod
    def cost_colour(cls, dof: int) -> list[int]:
        """One colour per latent dimension (:data:`COLOURS_BY_DOF`)."""
        return list(cls.COLOURS_BY_DOF.get(int(dof), cls.colour))

    @classmethod
    def from_params(cls, params, latent_range, n_train, *, init):
        """None: an LLE/GP model is refitted on its stored ``fit`` poses. Its state is
        the GP's training set (latent values and features of every inlier) and the
        embedding chosen from them, which ``params`` does not hold; the fit is
        deterministic (seeded), so refitting the same poses rebuilds the same model."""
        return None

    @classmethod
    def min_n_params(cls, dof: int, position_only: bool) -> float:
        """Smallest k_M a model of latent dimension ``dof`` can be given: its
        ``n_params_ = m + (d + 2) + m d`` (m = 3 or 6 features; the effective degrees of
        freedom only raise it, see :meth:`effective_n_params`)."""
        m = 3 if position_only else 6
        return float(m + dof + 2 + m * dof)

    # ---- interface ----------------------------------------------------------------
    @property
    def n_dof(self) -> int:  # type: ignore[override]
        """Latent dimension, equal to ``n_components``."""
        return int(self.n_components)

    def min_samples(self) -> int:
        """Fewest observations: ``5 d + 3`` (LLE needs a few neighbours per point)."""
        return 5 * int(self.n_components) + 3

    @single_blas_thread()
    def fit(self, parent_T_child: np.ndarray, y: None = None) -> LleGpLink:
        """Fit on observations ``parent_T_child`` (n, 4, 4) in the parent frame;
        ``latent_range_`` spans the inliers' training latents and their projections."""
        return super().fit(parent_T_child)

    def _embed(self, F: np.ndarray, d: int, k0: int
               ) -> tuple[np.ndarray, int, str, float, bool, int]:
        """:func:`~.lle_embedding.best_embedding` of features F (n, m), these settings."""
        return best_embedding(F, d, k0, method=self.method, n_neighbors=self.n_neighbors,
                              neighbor_scales=self.neighbor_scales, denoise=self.denoise,
                              random_state=self.random_state)

    def _fit_latent_range(self, parent_T_child: np.ndarray) -> np.ndarray:
        q = np.vstack([self.latent_train_, self.project(parent_T_child[self.inlier_mask_])])
        return np.stack([q.min(axis=0), q.max(axis=0)], axis=1)

    def choose_embedding(self, parent_T_child: np.ndarray) -> dict:
        """The embedding :meth:`fit` would keep on ``parent_T_child`` (n, 4, 4), as
        parameters for :meth:`set_params`: ``{"method": str, "neighbor_scales": (s,),
        "denoise": (bool,)}``. Runs the outlier test and the embedding candidates only
        (no GP), on a clone: ``self`` is not changed."""
        T = check_transforms(parent_T_child, "parent_T_child")
        work = clone(self)
        with single_blas_thread():
            F, d, k0 = work._prepare(T)
            _, _, method, _, denoised, scale = work._embed(F, d, k0)
        return {"method": method, "neighbor_scales": (scale,), "denoise": (denoised,)}

    def for_subsets_of(self, parent_T_child: np.ndarray) -> LleGpLink:
        """An unfitted clone for fitting subsets of ``parent_T_child`` (n, 4, 4): with
        ``method="auto"``, the embedding :meth:`choose_embedding` keeps on all of them is
        fixed, so each subset embeds once instead of once per candidate; else a plain
        clone.
        The choice is remembered for the same settings (the GP's optimiser restarts
        aside: the embedding does not depend on them) and data (the last few)."""
        model = clone(self)
        if self.method == "auto":
            T = np.ascontiguousarray(parent_T_child, dtype=np.float64)
            params = self.get_params()
            params.pop("n_restarts_optimizer")
            key = (repr(sorted(params.items())), T.shape, hashlib.sha1(T.tobytes()).hexdigest())
            model.set_params(**remembered(key, lambda: self.choose_embedding(T)))
        return model

    def effective_n_params(self) -> float:
        """k_M of Eq. 8's penalty: the larger of ``n_params_`` and the GP's effective
        degrees of freedom (:func:`~vision_artic.learning.models.latent_gp.smoother_trace`;
        ``n_params_`` alone if it cannot be computed). Cached per fit (the whole-graph
        search asks again for every mechanism a link is part of)."""
        self._check_fitted_gp()
        gp = self.gp_
        cached = getattr(self, "_k_eff_cache", None)
        if cached is not None and cached[0] is gp:
            return cached[1]
        k = float(self.n_params_)
        try:
            value = max(k, smoother_trace(gp))
        except (ValueError, np.linalg.LinAlgError):
            value = k
        self._k_eff_cache = (gp, value)
        return value

    def _prepare(self, parent_T_child: np.ndarray) -> tuple[np.ndarray, int, int]:
        """Features of the inliers, centred (n_in, m); d; the base neighbourhood size."""
        d = int(self.n_components)
        if d not in (1, 2, 3):
            raise VisionArticError(f"LleGpLink: n_components must be 1, 2 or 3, got {d}")
        method = "modified" if self.method == "auto" else self.method
        if method not in ("standard", "modified", "hessian", "ltsa"):
            raise VisionArticError(f"LleGpLink: unknown LLE method {self.method!r}")
        T = parent_T_child
        n = len(T)
        self.rotation_scale_ = float(self.sigma_position / self.sigma_orientation)

        # features relative to a first mean rotation, outliers, then the inliers' mean
        self.mean_rotation_ = self._mean_rotation(T)
        self.feature_mean_ = np.zeros(3 if self.position_only else 6)
        F = self._features(T)
        mask = feature_inliers(F, d)
        if mask.sum() < self.min_samples():
            mask = np.ones(n, dtype=bool)
        self.inlier_mask_ = mask
        self.mean_rotation_ = self._mean_rotation(T[mask])
        F = self._features(T[mask])
        self.feature_mean_ = F.mean(axis=0)
        F = F - self.feature_mean_
        n_in = len(F)
        k0 = int(min(self.n_neighbors or default_n_neighbors(n_in, d, method), n_in - 1))
        return F, d, k0

    def _fit(self, parent_T_child: np.ndarray) -> None:
        F, d, k0 = self._prepare(parent_T_child)
        Q, self.n_neighbors_, self.method_, self.embedding_error_ = self._embed(F, d, k0)[:4]

        self.output_scale_ = float(np.sqrt(np.mean(F**2))) or 1.0
        Y = F / self.output_scale_
        self._fit_gp(Q, F, restarts=self.n_restarts_optimizer)
        # one principal-curve step: each training latent becomes the projection of its
        # own observation onto the GP mean (what a held-out observation gets), then
        # (d = 1) arc length of the mean curve; refit the GP from the previous kernel
        Q_new = self._project_features(Y)
        if d == 1:
            Q_new = self._arc_length(Q_new)
        self._fit_gp(Q_new, F, restarts=0, previous=(Q, self.kernel_))
        Q = Q_new
        self.latent_train_ = Q
        m = F.shape[1]
        self.n_params_ = int(m + len(self.kernel_.theta) + m * d)

    @property
    def effective_dof_(self) -> float:
        """Effective degrees of freedom of the GP smoother, trace(K_f (K_f + σ² I)⁻¹), per
        output (see the class doc); computed when first asked for (the selection does not
        need it: an n x n solve per fit)."""
        self._check_fitted_gp()
        cached = getattr(self, "_effective_dof", None)
        if cached is None or cached[0] is not self.gp_:
            Q = self.latent_train_
            K_f = self.kernel_.k1(Q)
            cached = (self.gp_, float(np.trace(np.linalg.solve(K_f + self.kernel_.k2(Q), K_f))))
            self._effective_dof = cached
        return cached[1]

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Most likely latent value (n, d) of each observation (n, 4, 4).

        Nearest point of the GP mean on a dense grid over the padded latent range, then
        a few vectorised Gauss-Newton steps on the feature residual (metres; a rotation
        counts ``sigma_position / sigma_orientation`` metres per radian), each kept only
        where it lowers the residual.
        """
        self._check_fitted_gp()
        T = check_transforms(parent_T_child, "parent_T_child")
        with single_blas_thread():
            return self._project_features((self._features(T) - self.feature_mean_)
                                          / self.output_scale_)

    def _project_features(self, Y: np.ndarray) -> np.ndarray:
        """Latent values (n, d) of centred features divided by ``output_scale_`` (n, m)."""
        if self._grid_cache is None:
            self._grid_cache = projection_grid(self._x_train, self._gp_mean)
        return project_onto_mean(Y, self._grid_cache, self._x_train, self._gp_mean)

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Expected pose ``parent_T_child`` (n, 4, 4) for latent values q (n, d).

        The GP mean gives the feature vector; translation is its first three entries
        plus the feature mean, rotation ``R̄ · exp(rotation feature / s)``.
        """
        self._check_fitted_gp()
        q = self._check_latent(q)
        f = self._gp_mean(q)[0] * self.output_scale_ + self.feature_mean_
        t = f[:, :3]
        if self.position_only:
            return make_transforms(None, t)
        rot = Rotation.from_matrix(self.mean_rotation_) * Rotation.from_rotvec(
            f[:, 3:] / self.rotation_scale_)
        return make_transforms(rot, t)

    def params_dict(self) -> dict:
        """JSON-ready parameters: enough to rebuild the GP mean (training latents and
        features, kernel hyperparameters) plus descriptive entries."""
        self._check_fitted_gp()
        return {
            "n_components": int(self.n_components),
            "n_neighbors": int(self.n_neighbors_),
            "method": self.method_,
            "kernel": str(self.kernel_),
            "kernel_theta": [float(v) for v in self.kernel_.theta],
            "latent_units": LATENT_UNITS,
            "n_train": int(self.n_train_),
            "n_inliers": int(self.inlier_mask_.sum()),
            "effective_dof": self.effective_dof_,
            "embedding_error_m": self.embedding_error_,
            "position_only": bool(self.position_only),
            "mean_rotation_xyzw": Rotation.from_matrix(self.mean_rotation_).as_quat(
                canonical=True).tolist(),
            "feature_mean": self.feature_mean_.tolist(),
            "rotation_scale_m_per_rad": self.rotation_scale_,
            "output_scale_m": self.output_scale_,
            "latent_train": self.latent_train_.tolist(),
            "features_train": (self._y_train * self.output_scale_).tolist(),
        }

    # ---- uncertainty ----------------------------------------------------------------
    def uncertainty(self, parent_T_child: np.ndarray, config: object) -> dict | None:
        """The GP's predictive spread of its mean curve over the latent range (no
        bootstrap: the model has no parameters of a person's units): ``position_mm_95``
        / ``_68`` the radius of the region of the predicted child position at the
        latent value where it is widest, ``position_mm_95_mean`` its mean over the
        range, and ``orientation_deg_*`` alike; the variance of the GP mean (its noise
        term left out) times the autocorrelation time of the fit's position residuals
        (correlated poses are fewer independent ones than the GP assumes)."""
        from scipy.stats import chi2

        self._check_fitted_gp()
        var_f = mean_variance(self.gp_, self._x_train)
        with np.errstate(all="ignore"):
            tau = residual_autocorrelation_time(self, np.asarray(parent_T_child))
        sd = np.sqrt(var_f * tau) * self.output_scale_  # feature units, per coordinate
        out: dict = {"method": "gp_predictive", "tau": float(tau)}
        for suffix, level in (("95", 0.95), ("68", 0.68)):
            r = float(np.sqrt(chi2.ppf(level, 3)))
            out[f"position_mm_{suffix}"] = 1000.0 * r * float(sd.max())
            if suffix == "95":
                out["position_mm_95_mean"] = 1000.0 * r * float(sd.mean())
            if not self.position_only:
                out[f"orientation_deg_{suffix}"] = float(
                    np.degrees(r * float(sd.max()) / self.rotation_scale_))
        return out

    # ---- features -----------------------------------------------------------------
    def _mean_rotation(self, T: np.ndarray) -> np.ndarray:
        if self.position_only:
            return np.eye(3)
        return Rotation.from_matrix(T[:, :3, :3]).mean().as_matrix()

    def _features(self, T: np.ndarray) -> np.ndarray:
        """Uncentred-by-``feature_mean_`` features (n, m), metres."""
        t = T[:, :3, 3]
        if self.position_only:
            return t.copy()
        R_rel = np.einsum("ji,njk->nik", self.mean_rotation_, T[:, :3, :3])
        rv = Rotation.from_matrix(R_rel).as_rotvec() * self.rotation_scale_
        return np.hstack([t, rv])

    def _arc_length(self, Q: np.ndarray) -> np.ndarray:
        """d = 1: latent -> arc length (feature metres) of the GP mean curve from its start."""
        lo, hi = Q.min(), Q.max()
        g = np.linspace(lo, hi, 2048)[:, None]
        f = self._gp_mean(g)[0] * self.output_scale_
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(f, axis=0), axis=1))])
        s_q = np.interp(Q[:, 0], g[:, 0], s)
        return (s_q - s_q.mean())[:, None]

    # ---- the GP ---------------------------------------------------------------------
    def _fit_gp(self, Q: np.ndarray, F: np.ndarray, restarts: int,
                previous: tuple[np.ndarray, object] | None = None) -> None:
        """GP from latent Q (n, d) to features F / output_scale_ (n, m), the kernel of
        :func:`~vision_artic.learning.models.latent_gp.gp_kernel`."""
        d = Q.shape[1]
        kernel = gp_kernel(Q, self.sigma_position, self.output_scale_, previous)
        Y = F / self.output_scale_
        gp = LatentGp(kernel=kernel, normalize_y=False, n_restarts_optimizer=restarts,
                      random_state=self.random_state)
        with warnings.catch_warnings():
            # hyperparameters at a bound are expected (e.g. noise at its floor on clean
            # data, length scale at its cap on a flat manifold)
            warnings.simplefilter("ignore", ConvergenceWarning)
            gp.fit(Q, Y)
        self.gp_ = gp
        self.kernel_ = gp.kernel_
        self._x_train = Q.copy()
        self._y_train = Y
        k1 = gp.kernel_.k1  # ConstantKernel * RBF
        self._amp = float(k1.k1.constant_value)
        self._ls = np.broadcast_to(np.asarray(k1.k2.length_scale, dtype=float), (d,)).copy()
        self._alpha = gp.alpha_.reshape(len(Q), -1)
        self._grid_cache = None

    def _gp_mean(self, q: np.ndarray, jacobian: bool = False
                 ) -> tuple[np.ndarray, np.ndarray | None]:
        """GP mean (n, m) in scaled units and optionally its Jacobian (n, m, d)
        (:func:`~vision_artic.learning.models.latent_gp.gp_mean`)."""
        return gp_mean(q, self._x_train, self._ls, self._amp, self._alpha, jacobian)

    # ---- checks ---------------------------------------------------------------------
    def _check_fitted_gp(self) -> None:
        if not hasattr(self, "gp_"):
            raise NotFittedError("LleGpLink is not fitted yet; call fit first")

    def _check_latent(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 1 and self.n_dof == 1:
            q = q[:, None]
        if q.ndim != 2 or q.shape[1] != self.n_dof:
            raise VisionArticError(
                f"latent values must have shape (n, {self.n_dof}), got {q.shape}")
        return q
