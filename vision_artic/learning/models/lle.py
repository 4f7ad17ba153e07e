"""Locally linear embedding with every point's local problem solved at once.

The same embeddings as :class:`sklearn.manifold.LocallyLinearEmbedding` with
``eigen_solver="dense"`` (standard, modified and LTSA; Roweis & Saul 2000, Zhang & Wang
2007, Zhang & Zha 2004), to rounding, from given neighbour indices: scikit-learn solves
each point's neighbourhood (a Gram solve, an SVD) in a Python loop and adds it into the
alignment matrix one point at a time; here the neighbourhoods are stacked into (n, k, m)
arrays, solved by NumPy's batched LAPACK calls and accumulated into the matrix in one
pass. The alignment matrix's null space is that
of scikit-learn's dense solver (``scipy.linalg.eigh`` of its eigenvalues 1 to d).

Each point's contribution is invariant to the choice of basis where its local
eigenvalues repeat (the zero ones of k > m neighbours in m features), so the matrix is
scikit-learn's to rounding, and so is its null space up to the sign of each column.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import eigh

#: Methods :func:`embed` implements.
METHODS = ("standard", "modified", "ltsa")


def _barycenter_weights(X: np.ndarray, nbrs: np.ndarray, reg: float) -> np.ndarray:
    """(n, k) weights reconstructing each row of X (n, m) from its neighbours
    ``X[nbrs]`` (n, k), summing to 1, the Gram matrix regularised by ``reg`` times its
    trace (``reg`` alone at zero trace), as scikit-learn's ``barycenter_weights``."""
    C = X[nbrs] - X[:, None, :]  # (n, k, m)
    G = np.einsum("nkm,nlm->nkl", C, C)
    k = nbrs.shape[1]
    tr = np.trace(G, axis1=1, axis2=2)
    G[:, np.arange(k), np.arange(k)] += np.where(tr > 0, reg * tr, reg)[:, None]
    w = np.linalg.solve(G, np.ones((len(X), k, 1)))[:, :, 0]
    return w / w.sum(axis=1, keepdims=True)


def _local_eig(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left singular vectors (n, k, k), decreasing, and the squared singular values
    (n, min(k, m)) of the stacked neighbourhoods D (n, k, m), as scikit-learn's
    modified LLE takes them (an SVD for k > m, else the eigenvectors of D Dᵀ)."""
    n, k, m = D.shape
    if k > m:
        V, s, _ = np.linalg.svd(D, full_matrices=True)
        return V, s**2
    ev, V = np.linalg.eigh(np.einsum("nkm,nlm->nkl", D, D))
    return V[:, :, ::-1], ev[:, ::-1]


def _alignment_modified(X: np.ndarray, nbrs: np.ndarray, d: int,
                        modified_tol: float = 1e-12) -> np.ndarray:
    """Modified LLE's (n, n) alignment matrix (scikit-learn's construction)."""
    n, k = nbrs.shape
    V, evals = _local_eig(X[nbrs] - X[:, None, :])
    nev = evals.shape[1]
    reg = 1e-3 * evals.sum(axis=1)
    tmp = np.einsum("nkj,k->nj", V, np.ones(k))  # Vᵀ 1
    tmp[:, :nev] /= evals + reg[:, None]
    tmp[:, nev:] /= reg[:, None]
    w_reg = np.einsum("nkj,nj->nk", V, tmp)
    w_reg /= w_reg.sum(axis=1)[:, None]
    rho = evals[:, d:].sum(axis=1) / evals[:, :d].sum(axis=1)
    eta = np.median(rho)
    csum = np.cumsum(evals, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        eta_range = csum[:, -1:] / csum[:, :-1] - 1
    s = np.array([np.searchsorted(row[::-1], eta) for row in eta_range], dtype=int)
    s += k - nev
    # the bottom s_i eigenvectors of each point: the other columns masked out
    keep = np.arange(k)[None, :] >= (k - s)[:, None]  # (n, k) over columns
    Vi = V * keep[:, None, :]
    # (no columns where s_i = 0: alpha is then unused, as in scikit-learn's empty Vi)
    alpha = np.linalg.norm(Vi.sum(axis=1), axis=1) / np.sqrt(np.maximum(s, 1))
    h = alpha[:, None] * keep - np.einsum("nkj->nj", Vi)
    norm_h = np.linalg.norm(h, axis=1)
    h = np.where((norm_h < modified_tol)[:, None], 0.0,
                 h / np.where(norm_h < modified_tol, 1.0, norm_h)[:, None])
    Wi = (Vi - 2 * np.einsum("nkj,nj->nk", Vi, h)[:, :, None] * h[:, None, :]
          + (1 - alpha)[:, None, None] * w_reg[:, :, None] * keep[:, None, :])
    M = np.zeros((n, n))
    _add_blocks(M, nbrs, np.einsum("nkj,nlj->nkl", Wi, Wi))
    w_sum = Wi.sum(axis=2)  # (n, k)
    rows = np.repeat(np.arange(n), k)
    np.add.at(M, (rows, nbrs.ravel()), -w_sum.ravel())
    np.add.at(M, (nbrs.ravel(), rows), -w_sum.ravel())
    M[np.arange(n), np.arange(n)] += s
    return M


def _alignment_ltsa(X: np.ndarray, nbrs: np.ndarray, d: int) -> np.ndarray:
    """LTSA's (n, n) alignment matrix (scikit-learn's construction)."""
    n, k = nbrs.shape
    D = X[nbrs]
    D = D - D.mean(axis=1, keepdims=True)
    if k > X.shape[1]:
        v = np.linalg.svd(D, full_matrices=False)[0][:, :, :d]
    else:
        v = np.linalg.eigh(np.einsum("nkm,nlm->nkl", D, D))[1][:, :, ::-1][:, :, :d]
    G = np.concatenate([np.full((n, k, 1), 1.0 / np.sqrt(k)), v], axis=2)
    M = np.zeros((n, n))
    _add_blocks(M, nbrs, -np.einsum("nkj,nlj->nkl", G, G))
    np.add.at(M, (nbrs.ravel(), nbrs.ravel()), 1.0)
    return M


def _add_blocks(M: np.ndarray, nbrs: np.ndarray, B: np.ndarray) -> None:
    """M[nbrs[i][a], nbrs[i][b]] += B[i, a, b] for every i (repeated indices summed)."""
    n, k = nbrs.shape
    r = np.repeat(nbrs, k, axis=1).ravel()
    c = np.tile(nbrs, (1, k)).ravel()
    M += np.bincount(r * len(M) + c, weights=B.ravel(),
                     minlength=M.size).reshape(M.shape)


def embed(X: np.ndarray, nbrs: np.ndarray, n_components: int, method: str,
          reg: float = 1e-3) -> np.ndarray:
    """LLE embedding (n, d) of X (n, m) with neighbour indices ``nbrs`` (n, k) (each
    row's k nearest other rows, nearest first).

    Parameters
    ----------
    X : ndarray of shape (n, m)
        The points.
    nbrs : ndarray of shape (n, k)
        Neighbour indices, the point itself excluded.
    n_components : int
        Latent dimension d.
    method : {"standard", "modified", "ltsa"}
        As :class:`sklearn.manifold.LocallyLinearEmbedding`'s.
    reg : float
        Regularisation of standard LLE's Gram matrices (relative to their trace).

    Returns
    -------
    ndarray of shape (n, d)
        The eigenvectors of the alignment matrix's eigenvalues 1 to d (the 0th, the
        constant vector, skipped), ordered by eigenvalue; their signs are arbitrary.

    Raises
    ------
    ValueError
        An unknown method, d larger than m, k not below n or (modified) below d.
    numpy.linalg.LinAlgError
        A singular local problem.
    """
    X = np.asarray(X, dtype=np.float64)
    nbrs = np.asarray(nbrs, dtype=np.intp)
    n, m = X.shape
    d = int(n_components)
    k = nbrs.shape[1]
    if method not in METHODS:
        raise ValueError(f"unknown LLE method {method!r} (one of {', '.join(METHODS)})")
    if d > m:
        raise ValueError("output dimension must be less than or equal to input dimension")
    if k >= n:
        raise ValueError(f"Expected n_neighbors < n_samples, but n_samples = {n}, "
                         f"n_neighbors = {k}")
    if method == "standard":
        W = np.zeros((n, n))
        np.put_along_axis(W, nbrs, _barycenter_weights(X, nbrs, reg), axis=1)
        M = W.T @ W - W.T - W
        M[np.arange(n), np.arange(n)] += 1.0
    elif method == "modified":
        if k < d:
            raise ValueError("modified LLE requires n_neighbors >= n_components")
        M = _alignment_modified(X, nbrs, d)
    else:
        M = _alignment_ltsa(X, nbrs, d)
    values, vectors = eigh(M, subset_by_index=(1, d), overwrite_a=True)
    return vectors[:, np.argsort(np.abs(values))]
