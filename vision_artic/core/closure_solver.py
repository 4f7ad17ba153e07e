"""Batched Levenberg-Marquardt over many small least-squares problems at once.

Used by :class:`~vision_artic.core.mechanism.Mechanism` to find the configuration of a
closed chain frame by frame: every frame is one problem, solved side by side.
"""

from __future__ import annotations

import numpy as np

#: Finite-difference step of the closure Jacobian, relative to each latent's range.
_FD_STEP = 1e-4
#: Iterations of :func:`batched_levenberg_marquardt` at most.
MAX_ITERATIONS = 30
#: Most rows (frames times finite-difference steps) one call of a residual function
#: evaluates: bounds the stacked arrays (an LLE/GP link's GP mean over 1000 training
#: frames builds one of rows x 1000 x d floats, about 65 MB per latent dimension).
MAX_ROWS = 8192




def _rows_in_chunks(fun, x: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``fun(x, rows)`` evaluated at most :data:`MAX_ROWS` rows at a time."""
    if len(x) <= MAX_ROWS:
        return fun(x, rows)
    return np.vstack([fun(x[s:s + MAX_ROWS], rows[s:s + MAX_ROWS])
                      for s in range(0, len(x), MAX_ROWS)])


def forward_differences(fun, x: np.ndarray, rows: np.ndarray, r: np.ndarray,
                        step: np.ndarray | float) -> np.ndarray:
    """Jacobians (m, R, D) of ``fun`` at the rows x (m, D) of the problems ``rows`` (m,),
    whose residuals are r (m, R): forward differences of ``step`` (scalar or (D,)) per
    column, the D steps of every row evaluated in one call of ``fun``."""
    m, D = x.shape
    if D == 0 or m == 0:
        return np.zeros((m, r.shape[1], D))
    h = np.broadcast_to(np.asarray(step, dtype=np.float64), (D,))
    X = x[None, :, :] + h[:, None, None] * np.eye(D)[:, None, :]  # (D, m, D)
    F = _rows_in_chunks(fun, X.reshape(D * m, D), np.tile(rows, D)).reshape(D, m, -1)
    return np.moveaxis((F - r[None]) / h[:, None, None], 0, -1)


def batched_levenberg_marquardt(fun, x0: np.ndarray, max_iter: int = MAX_ITERATIONS,
                                step: float = 1e-6, tol: float = 1e-9, jac=None
                                ) -> np.ndarray:
    """Minimise ``sum(r[i] ** 2)`` for every row i of x independently.

    The configurations of different frames do not interact, so each frame's small
    problem (a few latents) is solved by its own Levenberg-Marquardt iteration, all
    frames at once: ``fun(x, rows)`` maps the rows x (m, D) of the problems ``rows``
    (m,), indices into the n rows of x0, to their residuals r (m, R); the Jacobian is
    taken by forward differences of ``step`` (:func:`forward_differences`: the D steps
    of all rows still moving in one call); a row stops moving once its cost falls by
    less than ``tol`` relatively. (``scipy.optimize.least_squares`` sees one problem of
    n * D unknowns and solves its block-diagonal system by LSMR, about 5x slower here.)
    ``jac(x, rows, r, step)``, if given, returns those forward differences (m, R, D)
    itself (a caller that knows which residuals each column moves).
    """
    x = np.array(x0, dtype=np.float64)
    n, D = x.shape
    r = _rows_in_chunks(fun, x, np.arange(n))
    cost = np.sum(r * r, axis=1)
    lam = np.full(n, 1e-3)
    active = np.ones(n, dtype=bool)
    for _ in range(max_iter):
        act = np.flatnonzero(active)
        if not len(act):
            break
        J = (forward_differences(fun, x[act], act, r[act], step) if jac is None
             else jac(x[act], act, r[act], step))
        A = np.einsum("nrd,nre->nde", J, J)
        g = np.einsum("nrd,nr->nd", J, r[act])
        damp = lam[act, None] * (np.diagonal(A, axis1=1, axis2=2) + 1e-12)
        A[:, np.arange(D), np.arange(D)] += damp
        dx = -np.linalg.solve(A, g[..., None])[..., 0]
        r_new = _rows_in_chunks(fun, x[act] + dx, act)
        c_new = np.sum(r_new * r_new, axis=1)
        c_old = cost[act]
        better = c_new < c_old
        done = better & (c_old - c_new <= tol * np.maximum(c_old, 1e-30))
        moved = act[better]
        x[moved] += dx[better]
        r[moved], cost[moved] = r_new[better], c_new[better]
        lam[act] = np.where(better, lam[act] * 0.3, lam[act] * 10.0)
        active[act] = ~done & (lam[act] < 1e6) & (np.max(np.abs(dx), axis=1) > 1e-10)
    return x
