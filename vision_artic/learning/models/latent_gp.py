"""The Gaussian process of an LLE/GP link: latent values (n, d) to scaled pose features.

The kernel is ``C * RBF(per-dimension length scale) + White`` on latent values
(approximately metres along the manifold); outputs are the centred features divided by
the link's ``output_scale_`` (metres).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import cho_solve, cholesky, lapack
from scipy.spatial import cKDTree
from sklearn.base import clone
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import (
    RBF,
    ConstantKernel,
    Kernel,
    Product,
    Sum,
    WhiteKernel,
)


class LatentGp(GaussianProcessRegressor):
    """:class:`GaussianProcessRegressor` with the log marginal likelihood and its gradient
    for the kernel ``C * RBF + White`` of :func:`gp_kernel` written out in closed form.

    Same values as scikit-learn's generic kernel algebra (to rounding). For theta =
    log [C, length scales, noise level], with K_f = C exp(-r²/2), W = α αᵀ - m K⁻¹ (m
    outputs) and dK/dθ_l the kernel's derivative, the gradient is ½ Σ_ij W_ij dK_ij/dθ_l
    (Rasmussen & Williams, Eq. 5.9). :meth:`fit` takes scikit-learn's steps without its
    input validation and kernel bookkeeping.
    """

    def _closed_form(self, kern) -> bool:
        """``kern`` is this module's ``C * RBF + White``."""
        return (isinstance(kern, Sum) and isinstance(kern.k2, WhiteKernel)
                and isinstance(kern.k1, Product) and isinstance(kern.k1.k1, ConstantKernel)
                and isinstance(kern.k1.k2, RBF))

    def fit(self, X: np.ndarray, y: np.ndarray) -> LatentGp:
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
        K_inv, info = lapack.dpotri(L, lower=1)  # from the factor
        if info != 0:
            return -np.inf, np.zeros_like(theta)
        # dpotri fills the lower triangle only (L's upper one is zero): K⁻¹ = Kl + Klᵀ -
        # diag(Kl), so against the symmetric K_f and D every sum equals one over 2 Kl with
        # Kl's own diagonal (no symmetrised copy of K⁻¹)
        K_inv *= 2.0
        K_inv[np.diag_indices(n)] *= 0.5
        W = a @ a.T - m * K_inv
        WK = W * K_f
        grad = np.empty(len(theta))
        grad[0] = 0.5 * np.sum(WK)
        grad[1:-1] = 0.5 * (D.reshape(d, -1) @ WK.ravel()) * inv_ls2
        grad[-1] = 0.5 * noise * np.trace(W)
        return ll, grad


def gp_kernel(Q: np.ndarray, sigma_position: float, output_scale: float,
              previous: tuple[np.ndarray, Kernel] | None = None) -> Kernel:
    """The initial kernel of a GP from latent values Q (n, d) to features divided by
    ``output_scale`` [m].

    Length scales within [1e-3, 10] x the latent span, initially span / 5 (or
    ``previous`` = (its latent values, its fitted kernel)'s, scaled with the span);
    noise variance bounded below by (0.1 sigma_position)^2 and above by
    max(4 sigma_position^2, (output_scale / 4)^2), in units of output_scale^2, so the
    optimiser can neither interpolate the noise nor call the motion noise.
    """
    span = np.maximum(np.ptp(Q, axis=0), 1e-9)
    noise0 = (sigma_position / output_scale) ** 2
    amp0, ls0 = 1.0, span / 5.0
    if previous is not None:
        Q_old, k_old = previous
        amp0 = float(k_old.k1.k1.constant_value)
        ls0 = (np.asarray(k_old.k1.k2.length_scale, dtype=float)
               * span / np.maximum(np.ptp(Q_old, axis=0), 1e-9))
        noise0 = float(k_old.k2.noise_level)
    lo_ls, hi_ls = float(span.min()) * 1e-3, float(span.max()) * 10
    ls0 = np.clip(ls0, lo_ls * 1.001, hi_ls * 0.999)
    n_lo = 1e-2 * (sigma_position / output_scale) ** 2
    n_hi = max(0.0625, 4 * (sigma_position / output_scale) ** 2)
    noise0 = float(np.clip(noise0, n_lo * 1.001, n_hi * 0.999))
    return (ConstantKernel(amp0, (1e-3, 1e3))
            * RBF(length_scale=ls0, length_scale_bounds=(lo_ls, hi_ls))
            + WhiteKernel(noise0, noise_level_bounds=(n_lo, n_hi)))


def gp_mean(q: np.ndarray, x: np.ndarray, ls: np.ndarray, amp: float, alpha: np.ndarray,
            jacobian: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """Mean (n, m) of the GP with training latents ``x`` (N, d), length scales ``ls``
    (d,), amplitude ``amp`` and weights ``alpha`` (N, m) (the kernel's RBF part) at
    latent values ``q`` (n, d), in scaled units, and optionally its Jacobian (n, m, d).

    Per latent dimension on (n, N) arrays: no (n, N, d) stack to sum over, and each
    Jacobian column one matrix product."""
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
    K *= amp  # (n, N)
    mean = K @ alpha
    if not jacobian:
        return mean, None
    return mean, np.stack([((K * dj) @ alpha) * (-1.0 / ls[j])
                           for j, dj in enumerate(diffs)], axis=2)


#: Grid points per latent dimension of the projection's start (d = 1, 2, 3).
GRID_SIZE = {1: 1024, 2: 96, 3: 32}
#: Fraction of the latent range added on each side of the projection grid.
GRID_PAD = 0.1
#: Gauss-Newton iterations after the grid search.
GN_ITERATIONS = 6

#: ``mean_fn(q, jacobian)``: a GP mean (n, m) and its Jacobian (n, m, d) or None.
MeanFn = Callable[..., tuple[np.ndarray, np.ndarray | None]]


def padded_range(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The range (d,), (d,) of training latents ``x`` (N, d) widened by
    :data:`GRID_PAD` of its width on each side."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    pad = GRID_PAD * (hi - lo)
    return lo - pad, hi + pad


def projection_grid(x: np.ndarray, mean_fn: MeanFn
                    ) -> tuple[np.ndarray, np.ndarray, cKDTree, np.ndarray]:
    """The projection grid over the padded range of training latents ``x`` (N, d)
    (n_g^d, d), the GP mean ``mean_fn`` at its points (n_g^d, m), a k-d tree over those
    means and the grid step (d,)."""
    d = x.shape[1]
    lo, hi = padded_range(x)
    n_g = GRID_SIZE[d]
    axes = [np.linspace(a, b, n_g) for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
    g_mean = mean_fn(grid)[0]
    return grid, g_mean, cKDTree(g_mean), (hi - lo) / (n_g - 1)


def project_onto_mean(Y: np.ndarray, grid: tuple, x: np.ndarray, mean_fn: MeanFn
                      ) -> np.ndarray:
    """Latent values (n, d) whose GP mean ``mean_fn`` is nearest to the outputs Y (n, m):
    the nearest point of the :func:`projection_grid` ``grid`` (over training latents
    ``x``), then :data:`GN_ITERATIONS` Gauss-Newton steps, each kept only where it
    lowers the residual."""
    g, _, tree, step = grid
    q = g[tree.query(Y)[1]]
    lo, hi = padded_range(x)
    step_max = 2.0 * step
    d = x.shape[1]
    mean, J = mean_fn(q, jacobian=True)
    r = Y - mean
    cost = np.sum(r**2, axis=1)
    # an observation whose step did not lower its residual would take the same step
    # again: only those that improved go on
    act = np.arange(len(q))
    for _ in range(GN_ITERATIONS):
        J_a = J[act]
        JtJ = np.einsum("nmi,nmj->nij", J_a, J_a) + 1e-9 * np.eye(d)
        Jtr = np.einsum("nmi,nm->ni", J_a, r[act])
        dq = np.linalg.solve(JtJ, Jtr[:, :, None])[:, :, 0]
        dq = np.clip(dq, -step_max, step_max)
        q_new = np.clip(q[act] + dq, lo, hi)
        mean_n, J_n = mean_fn(q_new, jacobian=True)
        r_n = Y[act] - mean_n
        cost_n = np.sum(r_n**2, axis=1)
        better = cost_n < cost[act]
        act = act[better]
        q[act], r[act], J[act], cost[act] = (
            q_new[better], r_n[better], J_n[better], cost_n[better])
        if not len(act):
            break
    return q


def smoother_trace(gp: GaussianProcessRegressor) -> float:
    """Effective degrees of freedom m tr(K_f (K_f + s I)^-1) of a fitted GP, m its
    outputs, s its noise level plus its ``alpha``: ``n - s tr(K^-1)`` with K the matrix
    it factored (``tr(K^-1) = ||L^-1||_F^2`` from its Cholesky factor ``L_``).
    LinAlgError for a singular factor."""
    s = float(gp.kernel_.k2.noise_level) + float(np.mean(np.atleast_1d(gp.alpha)))
    L_inv, info = lapack.dtrtri(gp.L_, lower=1)
    if info != 0:
        raise np.linalg.LinAlgError("singular GP Cholesky factor")
    m = gp.y_train_.shape[1] if gp.y_train_.ndim == 2 else 1
    trace = len(gp.L_) - s * float(np.sum(np.tril(L_inv) ** 2))
    return float(m * trace)


def mean_variance(gp: GaussianProcessRegressor, x: np.ndarray) -> np.ndarray:
    """Predictive variance (k,) of a fitted GP's mean, its white-noise term left out, in
    scaled output units squared (first output), on a grid of k points over the range
    of its training latents ``x`` (N, d)."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    per_dim = {1: 64, 2: 12, 3: 6}.get(x.shape[1], 4)
    axes = [np.linspace(a, b, per_dim) for a, b in zip(lo, hi, strict=True)]
    q = np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
    _, std = gp.predict(q, return_std=True)
    std = np.asarray(std, dtype=np.float64).reshape(len(q), -1)[:, 0]
    return np.maximum(std**2 - float(gp.kernel_.k2.noise_level), 0.0)
