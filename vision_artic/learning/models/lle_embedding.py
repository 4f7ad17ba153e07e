"""The embedding of an LLE/GP link: which observations, which LLE, which neighbourhood.

Features ``F`` (n, m) are the centred pose features of
:mod:`vision_artic.learning.models.lle_gp` (metres); latent values ``Q`` (n, d) are
rescaled to approximately metres along the manifold (:func:`metric_rescale`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree
from sklearn.manifold import LocallyLinearEmbedding
from sklearn.neighbors import NearestNeighbors

import vision_artic.learning.models.lle as lle
from vision_artic.errors import VisionArticError

#: Most observations embedded by the dense eigensolver (ARPACK's sparse one above).
DENSE_LLE_MAX = 2000
#: Embedding choices kept by :func:`remembered` (the oldest dropped first).
CHOICES_KEPT = 8
_CHOICES: dict[tuple, dict] = {}


def remembered(key: tuple, choose: Callable[[], dict]) -> dict:
    """The embedding choice stored under ``key`` (settings and data), else ``choose()``
    stored: the selection asks again for the same pair's data when it compares
    candidates."""
    if key not in _CHOICES:
        if len(_CHOICES) >= CHOICES_KEPT:
            del _CHOICES[next(iter(_CHOICES))]
        _CHOICES[key] = choose()
    return _CHOICES[key]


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


def denoise_features(F: np.ndarray, k: int, d: int) -> tuple[np.ndarray, np.ndarray]:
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


def latent_neighbour_error(Q: np.ndarray, F: np.ndarray, k: int) -> float:
    """Mean distance (metres) between each feature row and the mean of the features of
    its k nearest neighbours in the latent Q (itself excluded)."""
    k = min(k, len(Q) - 1)
    _, idx = cKDTree(Q).query(Q, k + 1)
    pred = F[idx[:, 1:]].mean(axis=1)
    return float(np.mean(np.linalg.norm(F - pred, axis=1)))


def feature_inliers(F: np.ndarray, d: int) -> np.ndarray:
    """Inlier mask (n,) of features F (n, m): False where the (d+2)-th neighbour is far
    (flipped poses).

    Threshold on the distance r to the (d+2)-th nearest neighbour: above
    ``max(3 median(r), median(r) + 8 · 1.4826 · MAD(r))``.
    """
    k = min(d + 2, len(F) - 1)
    dist, _ = cKDTree(F).query(F, k + 1)
    r = dist[:, k]
    med = float(np.median(r))
    mad = 1.4826 * float(np.median(np.abs(r - med)))
    return r <= max(3.0 * med, med + 8.0 * mad)


def best_embedding(F: np.ndarray, d: int, k0: int, *, method: str, n_neighbors: int | None,
                   neighbor_scales: tuple[int, ...], denoise: tuple[bool, ...],
                   random_state: int | None) -> tuple[np.ndarray, int, str, float, bool, int]:
    """LLE embedding (n, d) of centred features F (n, m), rescaled to metres, from base
    neighbourhood size ``k0``.

    LLE is brittle: at some neighbourhood sizes it returns an eigenvector localised on
    a few points. So unless ``method`` and ``n_neighbors`` are both given, several
    candidates are embedded (methods modified, LTSA and standard; ``neighbor_scales``
    times k0 neighbours; raw and/or locally denoised features, ``denoise``) and the
    one whose latent neighbours best predict each observation is kept: the score is
    the mean leave-one-out error (metres) of predicting a point's features by the
    mean of its d + 2 nearest neighbours in the latent.

    Returns the latent (n, d), the k and method used, that score, whether the
    features were denoised and the entry of ``neighbor_scales`` that gave k.
    """
    n = len(F)
    methods = ("modified", "ltsa", "standard") if method == "auto" else (method,)
    ks = ([k0] if n_neighbors else
          sorted({min(int(sc) * k0, n - 1) for sc in neighbor_scales}))
    variants = []
    if False in denoise:
        variants.append((False, F))
    if True in denoise:
        variants.append((True, denoise_features(F, k0, d)[0]))
    best = None
    # one neighbour query of the largest k per feature variant, shared by every
    # method and k (nearest first: a smaller k's neighbours are its first columns)
    k_max = max(ks)
    neighbours = {denoised: NearestNeighbors(n_neighbors=k_max).fit(G).kneighbors(
        G, n_neighbors=k_max + 1, return_distance=False)[:, 1:]
        for denoised, G in variants}
    for name in methods:
        for k in ks:
            if name == "hessian" and k <= d * (d + 3) // 2:
                continue
            for denoised, G in variants:
                nbr = neighbours[denoised][:, :k]
                try:
                    Q = lle_coordinates(G, nbr, d, name, random_state)
                except (ValueError, np.linalg.LinAlgError):
                    continue
                Q = metric_rescale(Q, G, nbr)
                if not np.all(np.isfinite(Q)) or np.ptp(Q, axis=0).min() <= 0:
                    continue
                err = latent_neighbour_error(Q, F, d + 2)
                if best is None or err < best[3]:
                    scale = next((int(sc) for sc in sorted(neighbor_scales)
                                  if min(int(sc) * k0, n - 1) == k), 1)
                    best = (Q, k, name, err, denoised, scale)
    if best is None:
        raise VisionArticError("LleGpLink: LLE failed on every candidate embedding "
                               "(too few or degenerate observations)")
    return best


def lle_coordinates(G: np.ndarray, nbr: np.ndarray, d: int, method: str,
                    random_state: int | None) -> np.ndarray:
    """LLE coordinates (n, d) of features G (n, m) with neighbours ``nbr`` (n, k):
    :func:`vision_artic.learning.models.lle.embed` (scikit-learn's dense solver, all
    points at once) for its methods up to :data:`DENSE_LLE_MAX` points, else
    :class:`sklearn.manifold.LocallyLinearEmbedding` (ARPACK above that size)."""
    n, k = nbr.shape
    if method in lle.METHODS and n <= DENSE_LLE_MAX:
        return lle.embed(G, nbr, d, method, reg=1e-3)
    return LocallyLinearEmbedding(
        n_neighbors=k, n_components=d, method=method, reg=1e-3,
        eigen_solver="dense" if n <= DENSE_LLE_MAX else "arpack",
        random_state=random_state).fit_transform(G)


def metric_rescale(Q: np.ndarray, F: np.ndarray, nbr: np.ndarray) -> np.ndarray:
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
