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
from scipy.linalg import cho_solve, cholesky, lapack
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning, NotFittedError
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, Product, Sum, WhiteKernel
from sklearn.manifold import LocallyLinearEmbedding
from sklearn.neighbors import NearestNeighbors

import vision_artic.learning.models.lle as lle
from vision_artic.core.link_model import LinkModel
from vision_artic.core.selection_config import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
)
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms, make_transforms
from vision_artic.learning.threads import single_blas_thread

if TYPE_CHECKING:
    from vision_artic.core.selection_config import SelectionConfig

#: Latent units written into ``params_dict()``.
LATENT_UNITS = ("approximately metres along the manifold in feature space "
                "(rotations count sigma_position/sigma_orientation metres per radian)")

#: Grid points per latent dimension used by ``project`` (d = 1, 2, 3).
_GRID_SIZE = {1: 1024, 2: 96, 3: 32}
#: Fraction of the latent range added on each side of the projection grid.
_GRID_PAD = 0.1
#: Gauss-Newton iterations after the grid search.
_GN_ITERATIONS = 6
#: :meth:`LleGpLink.for_subsets_of`'s latest embedding choices by settings and data (the
#: selection asks again for the same pair's data when it compares candidates), oldest
#: dropped first beyond this many.
_EMBEDDING_CHOICES: dict[tuple, dict] = {}
_EMBEDDING_CHOICES_KEPT = 8
#: Most observations embedded by the dense eigensolver (ARPACK's sparse one above).
_DENSE_LLE_MAX = 2000


def default_n_neighbors(n: int, n_components: int, method: str) -> int:
    """The neighbourhood size used when ``n_neighbors`` is None.

    ``k = max(k_min, min(12, n // 3))``, capped at ``n - 1``, with ``k_min = d + 2``
    (``d (d + 3) / 2 + 1`` for Hessian LLE, which needs more than ``d (d + 3) / 2``
    neighbours). Twelve neighbours keep LLE's neighbourhoods local on curved manifolds;
    ``n // 3`` keeps them from spanning the whole data set when it is small.

    Parameters
    ----------
    n : int
        Number of observations LLE is run on.
    n_components : int
        Latent dimension d.
    method : str
        LLE method (``standard``, ``modified``, ``hessian``, ``ltsa``).

    Returns
    -------
    int
    """
    d = int(n_components)
    k_min = d * (d + 3) // 2 + 1 if method == "hessian" else d + 2
    return int(min(max(k_min, min(12, n // 3)), n - 1))


def _denoise(F: np.ndarray, k: int, d: int) -> tuple[np.ndarray, np.ndarray]:
    """Local-PCA denoising: each point projected onto the d-dimensional affine plane
    fitted to itself and its k nearest neighbours. Returns the denoised features (n, m)
    and the neighbour indices (n, k) (without the point itself)."""
    _, idx = cKDTree(F).query(F, k + 1)
    P = F[idx]  # (n, k + 1, m)
    mu = P.mean(axis=1)
    _, _, Vt = np.linalg.svd(P - mu[:, None, :], full_matrices=False)
    U = Vt[:, :d, :]  # (n, d, m)
    c = np.einsum("ndm,nm->nd", U, F - mu)
    return mu + np.einsum("nd,ndm->nm", c, U), idx[:, 1:]


def _latent_neighbour_error(Q: np.ndarray, F: np.ndarray, k: int) -> float:
    """Mean distance (metres) between each feature row and the mean of the features of
    its k nearest neighbours in the latent Q (itself excluded)."""
    k = min(k, len(Q) - 1)
    _, idx = cKDTree(Q).query(Q, k + 1)
    pred = F[idx[:, 1:]].mean(axis=1)
    return float(np.mean(np.linalg.norm(F - pred, axis=1)))


class _LatentGp(GaussianProcessRegressor):
    """:class:`GaussianProcessRegressor` with the log marginal likelihood and its gradient
    for this module's kernel ``C * RBF + White`` written out in closed form.

    Same values as scikit-learn's generic kernel algebra (to rounding), which took most of
    an LLE/GP fit: its per-output gradient tensors and kernel bookkeeping cost about 4 ms
    per optimiser step on 120 samples. For theta = log [C, length scales, noise level],
    with K_f = C exp(-r²/2), W = α αᵀ - m K⁻¹ (m outputs) and dK/dθ_l the kernel's
    derivative, the gradient is ½ Σ_ij W_ij dK_ij/dθ_l (Rasmussen & Williams, Eq. 5.9).
    :meth:`fit` takes scikit-learn's steps without its input validation and kernel
    bookkeeping (a sixth of a fit of 120 samples, measured).
    """

    def _closed_form(self, kern) -> bool:
        """``kern`` is this module's ``C * RBF + White``."""
        return (isinstance(kern, Sum) and isinstance(kern.k2, WhiteKernel)
                and isinstance(kern.k1, Product) and isinstance(kern.k1.k1, ConstantKernel)
                and isinstance(kern.k1.k2, RBF))

    def fit(self, X: np.ndarray, y: np.ndarray) -> _LatentGp:
        """:meth:`GaussianProcessRegressor.fit` on latent values X (n, d) and outputs y
        (n, m): the same steps (the optimiser from the kernel's theta, then
        ``n_restarts_optimizer`` from log-uniform draws of ``random_state``, the best
        kept; the Cholesky factor ``L_`` and ``alpha_`` of the kernel at the optimum),
        without the input validation, for this module's kernel and settings (no
        normalisation of y, L-BFGS-B, a scalar ``alpha``); else scikit-learn's."""
        if (self.normalize_y or self.optimizer != "fmin_l_bfgs_b" or np.iterable(self.alpha)
                or self.n_targets is not None or not self._closed_form(self.kernel)):
            return super().fit(X, y)
        self.kernel_ = clone(self.kernel)
        self._rng = np.random.RandomState(self.random_state) if (
            self.random_state is None or isinstance(self.random_state, int)) else None
        if self._rng is None:
            return super().fit(X, y)
        X = np.asarray(X, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if X.ndim != 2 or y.ndim != 2 or len(X) != len(y):
            return super().fit(X, y)
        self.n_features_in_ = X.shape[1]
        self._y_train_mean = np.zeros(y.shape[1])
        self._y_train_std = np.ones(y.shape[1])
        self.X_train_ = np.copy(X) if self.copy_X_train else X
        self.y_train_ = np.copy(y) if self.copy_X_train else y

        def obj_func(theta, eval_gradient=True):
            lml, grad = self.log_marginal_likelihood(theta, eval_gradient=True,
                                                     clone_kernel=False)
            return -lml, -grad

        bounds = self.kernel_.bounds
        optima = [self._constrained_optimization(obj_func, self.kernel_.theta, bounds)]
        for _ in range(self.n_restarts_optimizer):
            optima.append(self._constrained_optimization(
                obj_func, self._rng.uniform(bounds[:, 0], bounds[:, 1]), bounds))
        lml_values = [f for _, f in optima]
        self.kernel_.theta = optima[int(np.argmin(lml_values))][0]
        self.log_marginal_likelihood_value_ = -float(np.min(lml_values))
        K = self.kernel_(self.X_train_)
        K[np.diag_indices_from(K)] += self.alpha
        self.L_ = cholesky(K, lower=True, check_finite=False)
        self.alpha_ = cho_solve((self.L_, True), self.y_train_, check_finite=False)
        return self

    def log_marginal_likelihood(self, theta: np.ndarray | None = None,
                                eval_gradient: bool = False, clone_kernel: bool = True):
        """See :meth:`GaussianProcessRegressor.log_marginal_likelihood`."""
        kern = self.kernel_
        X = self.X_train_
        if (theta is None or not eval_gradient or len(theta) != X.shape[1] + 2
                or not self._closed_form(kern)):
            return super().log_marginal_likelihood(theta, eval_gradient, clone_kernel)
        # (kernel_ is not updated with theta: fit sets it to the optimum afterwards)
        amp, ls, noise = np.exp(theta[0]), np.exp(theta[1:-1]), np.exp(theta[-1])
        n, d = X.shape
        cached = getattr(self, "_sq_diff", None)
        if cached is None or cached[0] is not X:  # the optimiser's steps share X
            # squared differences per latent dimension, (d, n, n)
            cached = (X, np.ascontiguousarray(np.moveaxis(
                (X[:, None, :] - X[None, :, :]) ** 2, 2, 0)))
            self._sq_diff = cached
        D = cached[1]
        inv_ls2 = ls**-2
        K_f = D[0] * inv_ls2[0]  # amp exp(-0.5 r^2), in place
        for j in range(1, d):
            K_f += D[j] * inv_ls2[j]
        K_f *= -0.5
        np.exp(K_f, out=K_f)
        K_f *= amp
        K = K_f.copy()
        K[np.diag_indices(n)] += noise + self.alpha
        L, info = lapack.dpotrf(K, lower=1, clean=1, overwrite_a=1)
        if info != 0:
            return -np.inf, np.zeros_like(theta)
        Y = self.y_train_ if self.y_train_.ndim == 2 else self.y_train_[:, None]
        m = Y.shape[1]
        a, info = lapack.dpotrs(L, Y, lower=1)
        if info != 0:
            return -np.inf, np.zeros_like(theta)
        ll = (-0.5 * float(np.sum(Y * a)) - m * float(np.sum(np.log(np.diag(L))))
              - m * n / 2 * np.log(2 * np.pi))
        K_inv, info = lapack.dpotri(L, lower=1)  # from the factor: half cho_solve's cost
        if info != 0:
            return -np.inf, np.zeros_like(theta)
        # dpotri fills the lower triangle only (L's upper one is zero): K⁻¹ = Kl + Klᵀ -
        # diag(Kl), so against the symmetric K_f and D every sum equals one over 2 Kl with
        # Kl's own diagonal (no symmetrised copy of K⁻¹, a fifth of this function's time)
        K_inv *= 2.0
        K_inv[np.diag_indices(n)] *= 0.5
        W = a @ a.T - m * K_inv
        WK = W * K_f
        grad = np.empty(len(theta))
        grad[0] = 0.5 * np.sum(WK)
        grad[1:-1] = 0.5 * (D.reshape(d, -1) @ WK.ravel()) * inv_ls2
        grad[-1] = 0.5 * noise * np.trace(W)
        return ll, grad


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
        predict the observations (see ``_embed``); a named method is tried alone.
    sigma_position : float, default=DEFAULT_SIGMA_POSITION
        Std. dev. of position noise, metres. Also the lower bound of the GP noise.
    sigma_orientation : float, default=DEFAULT_SIGMA_ORIENTATION
        Std. dev. of orientation noise, radians.
    outlier_ratio : float, default=DEFAULT_OUTLIER_RATIO
        Weight of the uniform outlier term in the likelihood.
    position_only : bool, default=False
        Observations carry no orientation (rotations are ignored).
    n_restarts_optimizer : int, default=1
        Restarts of the GP hyperparameter optimiser (one from the initial kernel, one
        random: enough on these smooth, low-dimensional problems).
    neighbor_scales : tuple of int, default=(1, 2)
        With ``n_neighbors`` None, the neighbourhood sizes tried are these multiples of
        :func:`default_n_neighbors` (capped at n - 1).
    denoise : tuple of bool, default=(False, True)
        Embed the raw features (False) and/or the locally denoised ones (True).
        :meth:`choose_embedding` gives the single ``method``, ``neighbor_scales`` and
        ``denoise`` of the embedding "auto" keeps on some data, to reuse on similar data
        (the cross-validation folds of one pair, :meth:`for_subsets_of`) at a twelfth of
        the embedding cost.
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
        per output: about 6 for a planar table in 2-D, over 80 when a 1-D curve snakes
        through a 2-D area (a sign of the wrong latent dimension).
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
        """Fit on observations ``parent_T_child`` (n, 4, 4) in the parent frame.

        ``latent_range_`` spans the inliers' training latents and their projections
        (outliers are not allowed to stretch it into the extrapolated region).
        """
        return super().fit(parent_T_child)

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
        fixed, so each subset embeds once instead of twelve times; else a plain clone.
        The choice is remembered for the same settings (the GP's optimiser restarts
        aside: the embedding does not depend on them) and data (the last few)."""
        model = clone(self)
        if self.method == "auto":
            T = np.ascontiguousarray(parent_T_child, dtype=np.float64)
            params = self.get_params()
            params.pop("n_restarts_optimizer")
            key = (repr(sorted(params.items())), T.shape, hashlib.sha1(T.tobytes()).hexdigest())
            if key not in _EMBEDDING_CHOICES:
                if len(_EMBEDDING_CHOICES) >= _EMBEDDING_CHOICES_KEPT:
                    del _EMBEDDING_CHOICES[next(iter(_EMBEDDING_CHOICES))]
                _EMBEDDING_CHOICES[key] = self.choose_embedding(T)
            model.set_params(**_EMBEDDING_CHOICES[key])
        return model

    def effective_n_params(self) -> float:
        """k_M of Eq. 8's penalty: the larger of ``n_params_`` and the GP's effective
        degrees of freedom m tr(K_f (K_f + s I)^-1), m = number of outputs, s the GP's
        noise level plus its ``alpha`` (``n_params_`` alone if it cannot be computed).

        The trace is ``n - s tr(K^-1)`` with K = K_f + s I the matrix the GP factored
        (its Cholesky factor ``L_``, so ``tr(K^-1) = ||L^-1||_F^2``): a triangular inverse
        instead of an eigendecomposition of K_f, the same value to rounding. Cached per
        fit (the whole-graph search asks again for every mechanism a link is part of).
        """
        self._check_fitted_gp()
        gp = self.gp_
        cached = getattr(self, "_k_eff_cache", None)
        if cached is not None and cached[0] is gp:
            return cached[1]
        k = float(self.n_params_)
        try:
            s = float(gp.kernel_.k2.noise_level) + float(np.mean(np.atleast_1d(gp.alpha)))
            L_inv, info = lapack.dtrtri(gp.L_, lower=1)
            if info != 0:
                raise np.linalg.LinAlgError("singular GP Cholesky factor")
            m = gp.y_train_.shape[1] if gp.y_train_.ndim == 2 else 1
            trace = len(gp.L_) - s * float(np.sum(np.tril(L_inv) ** 2))
            value = max(k, float(m * trace))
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
        mask = self._inliers(F, d)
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
        grid, _, tree = self._grid()
        # the grid point whose GP mean is nearest: a k-d tree over the grid's means (a
        # tenth of the dense distance matrix's time)
        q = grid[tree.query(Y)[1]]
        return self._gauss_newton(q, Y)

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

        from vision_artic.learning.uncertainty import residual_autocorrelation_time
        self._check_fitted_gp()
        lo, hi = self._x_train.min(axis=0), self._x_train.max(axis=0)
        per_dim = {1: 64, 2: 12, 3: 6}.get(self.n_dof, 4)
        axes = [np.linspace(a, b, per_dim) for a, b in zip(lo, hi, strict=True)]
        q = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
        _, std = self.gp_.predict(q, return_std=True)
        std = np.asarray(std, dtype=np.float64).reshape(len(q), -1)[:, 0]
        var_f = np.maximum(std**2 - float(self.kernel_.k2.noise_level), 0.0)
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

    @staticmethod
    def _inliers(F: np.ndarray, d: int) -> np.ndarray:
        """Drop observations whose (d+2)-th neighbour is far (flipped poses).

        Threshold on the distance r to the (d+2)-th nearest neighbour: above
        ``max(3 median(r), median(r) + 8 · 1.4826 · MAD(r))``.
        """
        k = min(d + 2, len(F) - 1)
        dist, _ = cKDTree(F).query(F, k + 1)
        r = dist[:, k]
        med = float(np.median(r))
        mad = 1.4826 * float(np.median(np.abs(r - med)))
        return r <= max(3.0 * med, med + 8.0 * mad)

    def _embed(self, F: np.ndarray, d: int, k0: int
               ) -> tuple[np.ndarray, int, str, float, bool, int]:
        """LLE embedding of centred features F (n, m), rescaled to metres.

        LLE is brittle: at some neighbourhood sizes it returns an eigenvector localised
        on a few points (measured: |Spearman rho| with the true action 0.17 for one noisy
        door at k = 12, 0.999 at k = 8 or 20). So unless ``method`` and ``n_neighbors``
        are both given, several candidates are embedded (methods modified, LTSA and
        standard; k0 and 2 k0 neighbours; raw and locally denoised features) and the
        one whose latent neighbours best predict each observation is kept: the score is
        the mean leave-one-out error (metres) of predicting a point's features by the
        mean of its d + 2 nearest neighbours in the latent.

        Returns the latent (n, d), the k and method used, that score, whether the
        features were denoised and the entry of ``neighbor_scales`` that gave k.
        """
        n = len(F)
        methods = ("modified", "ltsa", "standard") if self.method == "auto" else (self.method,)
        ks = ([k0] if self.n_neighbors else
              sorted({min(int(sc) * k0, n - 1) for sc in self.neighbor_scales}))
        variants = []
        if False in self.denoise:
            variants.append((False, F))
        if True in self.denoise:
            variants.append((True, _denoise(F, k0, d)[0]))
        best = None
        # one neighbour query of the largest k per feature variant, shared by every
        # method and k (nearest first: a smaller k's neighbours are its first columns)
        k_max = max(ks)
        neighbours = {denoised: NearestNeighbors(n_neighbors=k_max).fit(G).kneighbors(
            G, n_neighbors=k_max + 1, return_distance=False)[:, 1:]
            for denoised, G in variants}
        for method in methods:
            for k in ks:
                if method == "hessian" and k <= d * (d + 3) // 2:
                    continue
                for denoised, G in variants:
                    nbr = neighbours[denoised][:, :k]
                    try:
                        Q = self._lle(G, nbr, d, method)
                    except (ValueError, np.linalg.LinAlgError):
                        continue
                    Q = self._metric_rescale(Q, G, nbr)
                    if not np.all(np.isfinite(Q)) or np.ptp(Q, axis=0).min() <= 0:
                        continue
                    err = _latent_neighbour_error(Q, F, d + 2)
                    if best is None or err < best[3]:
                        scale = next((int(sc) for sc in sorted(self.neighbor_scales)
                                      if min(int(sc) * k0, n - 1) == k), 1)
                        best = (Q, k, method, err, denoised, scale)
        if best is None:
            raise VisionArticError("LleGpLink: LLE failed on every candidate embedding "
                                   "(too few or degenerate observations)")
        return best

    def _lle(self, G: np.ndarray, nbr: np.ndarray, d: int, method: str) -> np.ndarray:
        """LLE coordinates (n, d) of features G (n, m) with neighbours ``nbr`` (n, k):
        :func:`vision_artic.learning.models.lle.embed` (scikit-learn's dense solver, all
        points at once) for its methods up to :data:`_DENSE_LLE_MAX` points, else
        :class:`sklearn.manifold.LocallyLinearEmbedding` (ARPACK above that size)."""
        n, k = nbr.shape
        if method in lle.METHODS and n <= _DENSE_LLE_MAX:
            return lle.embed(G, nbr, d, method, reg=1e-3)
        return LocallyLinearEmbedding(
            n_neighbors=k, n_components=d, method=method, reg=1e-3,
            eigen_solver="dense" if n <= _DENSE_LLE_MAX else "arpack",
            random_state=self.random_state).fit_transform(G)

    @staticmethod
    def _metric_rescale(Q: np.ndarray, F: np.ndarray, nbr: np.ndarray) -> np.ndarray:
        """Map LLE coordinates to approximately metres along the manifold.

        Local Jacobians J_i (d, m) from each point's neighbours by least squares
        (dF ≈ dQ J_i); the latent is centred and multiplied by the symmetric square
        root of the mean metric Σ J_i J_iᵀ / n, then turned onto its principal axes
        with signs fixed by the feature principal directions.
        """
        Q = Q - Q.mean(axis=0)
        dQ = Q[nbr] - Q[:, None, :]  # (n, k, d)
        dF = F[nbr] - F[:, None, :]  # (n, k, m)
        d = Q.shape[1]
        A = np.einsum("nki,nkj->nij", dQ, dQ) + 1e-12 * np.eye(d)
        B = np.einsum("nki,nkj->nij", dQ, dF)
        J = np.linalg.solve(A, B)  # (n, d, m)
        G = np.einsum("nij,nkj->ik", J, J) / len(Q)
        w, V = np.linalg.eigh(G)
        Q = Q @ (V * np.sqrt(np.maximum(w, 0.0))) @ V.T
        # principal axes of the rescaled latent, deterministic signs
        _, _, Vt = np.linalg.svd(Q, full_matrices=False)
        Q = Q @ Vt.T
        _, _, Ft = np.linalg.svd(F, full_matrices=False)
        for j in range(d):
            c = Q[:, j] @ (F @ Ft[j])
            if c < 0:
                Q[:, j] = -Q[:, j]
        return Q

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
        """GP from latent Q (n, d) to features F / output_scale_ (n, m).

        Kernel ``C * RBF(per-dimension length scale) + White``: length scales within
        [1e-3, 10] x the latent span, initially span / 5 (or the previous fit's, scaled
        with the span); noise variance bounded below by (0.1 sigma_position)^2 and above
        by max(4 sigma_position^2, (output_scale_ / 4)^2), in units of output_scale_^2,
        so the optimiser can neither interpolate the noise nor call the motion noise.
        """
        d = Q.shape[1]
        span = np.maximum(np.ptp(Q, axis=0), 1e-9)
        noise0 = (self.sigma_position / self.output_scale_) ** 2
        amp0, ls0 = 1.0, span / 5.0
        if previous is not None:
            Q_old, k_old = previous
            amp0 = float(k_old.k1.k1.constant_value)
            ls0 = (np.asarray(k_old.k1.k2.length_scale, dtype=float)
                   * span / np.maximum(np.ptp(Q_old, axis=0), 1e-9))
            noise0 = float(k_old.k2.noise_level)
        lo_ls, hi_ls = float(span.min()) * 1e-3, float(span.max()) * 10
        ls0 = np.clip(ls0, lo_ls * 1.001, hi_ls * 0.999)
        n_lo = 1e-2 * (self.sigma_position / self.output_scale_) ** 2
        n_hi = max(0.0625, 4 * (self.sigma_position / self.output_scale_) ** 2)
        noise0 = float(np.clip(noise0, n_lo * 1.001, n_hi * 0.999))
        kernel = (ConstantKernel(amp0, (1e-3, 1e3))
                  * RBF(length_scale=ls0, length_scale_bounds=(lo_ls, hi_ls))
                  + WhiteKernel(noise0, noise_level_bounds=(n_lo, n_hi)))
        Y = F / self.output_scale_
        gp = _LatentGp(kernel=kernel, normalize_y=False,
                                      n_restarts_optimizer=restarts,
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
        """GP mean (n, m) in scaled units and optionally its Jacobian (n, m, d).

        Per latent dimension on (n, N) arrays (N training latents): no (n, N, d) stack
        to sum over, and each Jacobian column one matrix product."""
        x, ls = self._x_train, self._ls
        diffs = []
        for j in range(q.shape[1]):
            dj = q[:, j, None] - x[None, :, j]
            dj /= ls[j]
            diffs.append(dj)
        # K = amp exp(-0.5 sum_j dj^2), the same operations in place (fewer large arrays)
        K = diffs[0] * diffs[0]
        for dj in diffs[1:]:
            K += dj * dj
        K *= -0.5
        np.exp(K, out=K)
        K *= self._amp  # (n, N)
        mean = K @ self._alpha
        if not jacobian:
            return mean, None
        return mean, np.stack([((K * dj) @ self._alpha) * (-1.0 / ls[j])
                               for j, dj in enumerate(diffs)], axis=2)

    def _grid(self) -> tuple[np.ndarray, np.ndarray, cKDTree]:
        """The projection grid over the padded latent range (n_g^d, d), the GP mean at
        its points (n_g^d, m) and a k-d tree over those means; cached per GP."""
        if self._grid_cache is None:
            lo, hi = self._padded_range()
            n_g = _GRID_SIZE[self.n_dof]
            axes = [np.linspace(a, b, n_g) for a, b in zip(lo, hi, strict=True)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, self.n_dof)
            g_mean = self._gp_mean(grid)[0]
            self._grid_cache = (grid, g_mean, cKDTree(g_mean))
            self._grid_step = (hi - lo) / (n_g - 1)
        return self._grid_cache

    def _padded_range(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self._x_train.min(axis=0), self._x_train.max(axis=0)
        pad = _GRID_PAD * (hi - lo)
        return lo - pad, hi + pad

    def _gauss_newton(self, q: np.ndarray, Y: np.ndarray) -> np.ndarray:
        lo, hi = self._padded_range()
        step_max = 2.0 * self._grid_step
        d = self.n_dof
        mean, J = self._gp_mean(q, jacobian=True)
        r = Y - mean
        cost = np.sum(r**2, axis=1)
        # an observation whose step did not lower its residual would take the same step
        # again: only those that improved go on
        act = np.arange(len(q))
        for _ in range(_GN_ITERATIONS):
            J_a = J[act]
            JtJ = np.einsum("nmi,nmj->nij", J_a, J_a) + 1e-9 * np.eye(d)
            Jtr = np.einsum("nmi,nm->ni", J_a, r[act])
            dq = np.linalg.solve(JtJ, Jtr[:, :, None])[:, :, 0]
            dq = np.clip(dq, -step_max, step_max)
            q_new = np.clip(q[act] + dq, lo, hi)
            mean_n, J_n = self._gp_mean(q_new, jacobian=True)
            r_n = Y[act] - mean_n
            cost_n = np.sum(r_n**2, axis=1)
            better = cost_n < cost[act]
            act = act[better]
            q[act], r[act], J[act], cost[act] = (
                q_new[better], r_n[better], J_n[better], cost_n[better])
            if not len(act):
                break
        return q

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
