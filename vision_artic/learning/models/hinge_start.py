"""The robust start of a hinge fit: hypotheses, their RANSAC scores, the Kasa circle.

Positions ``p`` (m, 3) [m] and rotations ``R`` (m, 3, 3) (None: positions alone) are
child poses in the parent frame; a hinge is (axis (3,) unit, centre (3,) [m], p0 (3,)
[m], R0 (3, 3)), the pose at angle 0 turned about the line (centre, axis).
"""

from __future__ import annotations

import math

import numpy as np

from vision_artic.geometry import cross, perpendicular_basis
from vision_artic.learning.models.hinge import (
    MAX_RADIUS_M,
    angles_from,
    cap_center,
    errors_at,
    hinge_errors,
    hinge_terms,
    pair_hinges,
)
from vision_artic.learning.models.robust import evenly_spaced, sample_tuples


def hinge_hypotheses(p: np.ndarray, R: np.ndarray | None, *, seed: int | None,
                     trials: int, hypotheses: int, triples: int, score_samples: int
                     ) -> tuple[np.ndarray, ...] | None:
    """Stacked hypotheses (axis, center, p0, R0) (k, ...) or None without motion.

    With orientations, the ``hypotheses`` of ``trials`` random pairs with the largest
    relative rotations (:func:`~vision_artic.learning.models.hinge.pair_hinges`) and
    circles through ``triples`` random triples of positions (both axis signs);
    positions alone, circles through ``6 triples`` triples; always also the circle of
    radius :data:`MAX_RADIUS_M` tangent to the principal line of the positions (of
    ``score_samples`` evenly spaced) at the observation nearest their mean (a straight
    motion). Drawn with ``seed``.
    """
    rng = np.random.default_rng(seed)
    axes, centers, refs, rots = [], [], [], []
    n = len(p)
    if R is not None:
        pairs = pair_hinges(p, R, rng, trials, hypotheses)
        if pairs is not None:
            a, ax, _, _, c = pairs
            axes.append(ax)
            centers.append(c)
            refs.append(a)
    n_triples = triples if R is not None else 6 * triples
    tri = sample_tuples(n, 3, n_triples, rng)
    if len(tri):
        pa, pb, pc = p[tri[:, 0]], p[tri[:, 1]], p[tri[:, 2]]
        u, v = pb - pa, pc - pa
        w = cross(u, v)
        w2 = np.sum(w * w, axis=1)
        ok = w2 > 1e-24
        if ok.any():
            u, v, w, w2, pa = u[ok], v[ok], w[ok], w2[ok], pa[ok]
            c = pa + (np.sum(u * u, axis=1)[:, None] * cross(v, w)
                      + np.sum(v * v, axis=1)[:, None] * cross(w, u)) / (2 * w2[:, None])
            ax = w / np.sqrt(w2)[:, None]
            c = cap_center(ax, c, pa)
            ia = tri[ok, 0]
            signs = (1.0, -1.0) if R is not None else (1.0,)
            for s in signs:
                axes.append(s * ax)
                centers.append(c)
                refs.append(ia)
    sub = p[evenly_spaced(n, score_samples)]
    mean = sub.mean(axis=0)
    _, sv, vt = np.linalg.svd(sub - mean, full_matrices=False)
    if len(sv) and sv[0] > 1e-12:
        d = vt[0]
        ax = vt[2] if len(vt) == 3 else perpendicular_basis(d)[0]
        i = int(np.argmin(np.linalg.norm(p - mean, axis=1)))
        c = p[i] + MAX_RADIUS_M * cross(ax, d)
        for s in ((1.0, -1.0) if R is not None else (1.0,)):
            axes.append(s * ax[None])
            centers.append(c[None])
            refs.append(np.array([i]))
    if not axes:
        return None
    ref = np.concatenate(refs)
    for idx in refs:
        rots.append(np.eye(3)[None].repeat(len(idx), 0) if R is None else R[idx])
    return (np.concatenate(axes), np.concatenate(centers), p[ref], np.concatenate(rots))


def best_hypothesis(hyp: tuple[np.ndarray, ...], p: np.ndarray, R: np.ndarray | None, *,
                    wp: float, wr: float, position_threshold: float,
                    orientation_threshold: float, score_samples: int, min_samples: int
                    ) -> tuple[np.ndarray, ...]:
    """The hypothesis of ``hyp`` (:func:`hinge_hypotheses`) with the lowest truncated
    quadratic cost on ``score_samples`` evenly spaced observations (thresholds
    ``position_threshold`` [m] and ``orientation_threshold`` [rad]) and its inlier mask
    (m,) within those thresholds (all, if fewer than ``min_samples``):
    ``(axis, center, p0, R0, mask)``."""
    axes, centers, p0s, R0s = hyp
    idx = evenly_spaced(len(p), score_samples)
    terms = hinge_terms(axes, centers, p0s, R0s, p[idx], None if R is None else R[idx])
    e_p, e_r = errors_at(terms, angles_from(terms, wp, wr))
    tp, tr = position_threshold, orientation_threshold
    cost = np.minimum(e_p / tp, 1.0) ** 2
    if R is not None:
        cost = cost + np.minimum(e_r / tr, 1.0) ** 2
    cost = np.where(np.isfinite(cost), cost, 2.0).sum(axis=1)
    j = int(np.argmin(cost))
    axis, center, p0, R0 = axes[j], centers[j], p0s[j], R0s[j]
    e_p, e_r = hinge_errors(axis, center, p0, R0, p, R, wp, wr)
    mask = e_p <= tp
    if R is not None:
        mask &= e_r <= tr
    if mask.sum() < min_samples:
        mask = np.ones(len(p), dtype=bool)
    return axis, center, p0, R0, mask


def kasa_start(p: np.ndarray, axis: np.ndarray, center: np.ndarray, p0: np.ndarray,
               R0: np.ndarray, *, wp: float, threshold: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plane by PCA and circle by the algebraic (Kasa) fit of inlier positions (m, 3).

    Keeps the hypothesis (``axis``, ``center``, ``p0``) when the points do not define a
    plane or a sane circle, or when it explains the points better (truncated quadratic
    cost, ``threshold`` [m]).
    """
    n, c, q0 = kasa_circle(p, axis, center, p0)
    if n is axis:
        return axis, center, p0

    def cost(a, ce, pz):
        e_p, _ = hinge_errors(a, ce, pz, R0, p, None, wp, 0.0)
        return float(np.sum(np.minimum(e_p / threshold, 1.0) ** 2))

    return (n, c, q0) if cost(n, c, q0) < cost(axis, center, p0) else (axis, center, p0)


def kasa_circle(p: np.ndarray, axis: np.ndarray, center: np.ndarray, p0: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Kasa circle of positions (m, 3) in their PCA plane: (normal, centre, the
    first position moved onto the circle); the given (``axis``, ``center``, ``p0``)
    (``axis`` itself) when the points are not planar or the circle not sane."""
    m = p.mean(axis=0)
    _, s, vt = np.linalg.svd(p - m, full_matrices=False)
    if len(s) < 3 or not s[2] < 0.5 * s[1]:
        return axis, center, p0
    n = vt[2] if np.dot(vt[2], axis) >= 0 else -vt[2]
    u, v = perpendicular_basis(n)
    x, y = (p - m) @ u, (p - m) @ v
    A = np.column_stack([x, y, np.ones_like(x)])
    sol, *_ = np.linalg.lstsq(A, -(x * x + y * y), rcond=None)
    cx, cy = -0.5 * sol[0], -0.5 * sol[1]
    r2 = cx * cx + cy * cy - sol[2]
    if not (np.isfinite(r2) and 0 < r2 < MAX_RADIUS_M**2):
        return axis, center, p0
    c = m + cx * u + cy * v
    d = p[0] - c
    d_in = d - np.dot(d, n) * n
    nd = np.linalg.norm(d_in)
    if nd < 1e-12:
        return axis, center, p0
    return n, c, c + math.sqrt(r2) * d_in / nd
