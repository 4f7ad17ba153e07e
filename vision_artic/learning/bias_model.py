"""The systematic term of a link's error bars: tracker errors that last the whole recording.

Resampling one recording sees the errors that vary within it; a marker's corner errors
that repeat in every frame (the same printed corner, edge refinement, blur and pixel
phase of a similar view: the tracker's own model of a still marker,
:func:`vision_artic.tracking.poses.repeated_views`) bias every pose of the recording
alike, and no half-sample differs from another by them. Modelled here from the tracking
geometry, no tuned factor:

- each marker corner carries one offset for the whole recording, normal, with the
  standard deviation of the part of its corner errors that repeats while it stands
  still in the image (:func:`persistent_corner_noise`: its reprojection residuals
  averaged over still stretches; sensor noise and motion blur, which vary from frame to
  frame, are the bootstrap's);
- a part's pose error in a frame is the least-squares pose change that explains those
  offsets at the part's corners seen from the camera there (the pose Jacobian of the
  projected corners): so it grows with distance (depth error ~ z² / (f · size) times the
  corner offset) and is largest in orientation for a small marker seen head-on, and it
  changes with the view over the recording as the real one does;
- the calibration's focal length error (a fraction of it, when the calibration states
  one) scales every depth alike;
- where the camera states the grid its image places edges on (``edge_step_px``: a
  point-sampled image), each still side's lasting offsets at its two corners
  (:mod:`vision_artic.learning.uncertainty_edge_phase`), which the pose absorbs;
- a one-marker part's pose is solved again by planar PnP for the offset corners (near
  head-on an aspect error is a tilt only to second order, which the linear change
  misses); a part of several markers takes the least-squares change.

A draw perturbs both parts of a link in every frame, the link is fitted again
(:meth:`LinkModel.for_bootstrap`'s clone) and its deviation from the refit of the
unperturbed poses is one sample of the systematic error; their second moments add to
the bootstrap's covariance (:func:`vision_artic.learning.uncertainty.summarise`).
"""

from __future__ import annotations

import dataclasses
import logging
import warnings
from collections.abc import Callable

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from sklearn.base import clone

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.link_model import LinkModel
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.pose_errors import PoseErrorModel
from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks
from vision_artic.geometry import marker_corners, relative
from vision_artic.learning.refits import refit_deviations
from vision_artic.learning.uncertainty_edge_phase import side_end_cov, side_to_corners

logger = logging.getLogger(__name__)

#: Draws of the systematic error per link by default.
DEFAULT_DRAWS = 8
#: Smallest corner noise taken, pixels (a track fitted exactly).
MIN_SIGMA_PX = 1e-3
#: Image speed (pixels per frame, mean over the corners) below which a marker counts as
#: still: its corners within the tracker's same-view radius of the last frame's
#: (:data:`vision_artic.tracking.poses.SAME_VIEW_PX`).
STILL_PX = 0.5
#: Still observations needed for a marker's own still corner noise.
MIN_STILL_OBS = 10
#: Whether a one-marker part's drawn poses are solved exactly (:func:`reported_poses`).
EXACT_SINGLE_MARKER = True
#: Largest distance (m) of a fit pose from the pair's pose it is taken to be (MODEL.json
#: stores poses rounded).
MATCH_M = 1e-5


# ---- the model of one recording ---------------------------------------------------------
def still_stretches(corners_px: np.ndarray, frames: np.ndarray) -> list[tuple[int, int]]:
    """The stretches ``[start, stop)`` of at least :data:`MIN_STILL_OBS` consecutive
    observations (corners (n, 4, 2) pixels, in frames ``frames`` (n,)) in which the
    marker stands still in the image: its corners move less than :data:`STILL_PX` per
    frame, frame after frame."""
    c = np.asarray(corners_px, dtype=np.float64)
    df = np.diff(np.asarray(frames))
    step = np.linalg.norm(np.diff(c, axis=0), axis=2).mean(axis=1)
    still = np.r_[False, (step / np.maximum(df, 1) < STILL_PX) & (df == 1)]
    # runs of still steps, each with the observation before it
    out, start = [], None
    for i in range(1, len(c) + 1):
        if i < len(c) and still[i]:
            start = i - 1 if start is None else start
            continue
        if start is not None and i - start >= MIN_STILL_OBS:
            out.append((start, i))
        start = None
    return out


def lasting_side_offsets(tracks: Tracks, marker_id: int, step_px: float) -> np.ndarray:
    """Covariance (4, 2, 2) in px² of the lasting normal offsets of each side of a marker
    at its two corners, in an image whose edges lie on a grid of ``step_px``
    (:func:`~vision_artic.learning.uncertainty_edge_phase.side_end_cov` at its tracked
    corners), over its still observations (:func:`still_stretches`; a moving side's
    phase changes from frame to frame, which the bootstrap sees), times their share of
    its observations. Zeros without corner columns."""
    zero = np.zeros((4, 2, 2))
    if step_px <= 0 or not all(c in tracks.extra for c in CORNER_COLUMNS):
        return zero
    t = tracks.of_marker(marker_id)
    if not len(t):
        return zero
    c = np.stack([t.extra[k] for k in CORNER_COLUMNS], axis=1).astype(np.float64)
    c = c.reshape(-1, 4, 2)
    still = [i for a, b in still_stretches(c, t.frame) for i in range(a, b)]
    still = [i for i in still if np.isfinite(c[i]).all()]
    if not still:
        return zero
    return side_end_cov(c[still], step_px).sum(axis=0) / len(t)


def persistent_corner_noise(tracks: Tracks, marker_id: int, intrinsics: CameraIntrinsics,
                            size_m: float) -> tuple[float, int] | None:
    """The corner error of a marker that repeats from frame to frame, pixels, and the
    observations it rests on.

    Over each stretch of at least :data:`MIN_STILL_OBS` consecutive observations in which
    the marker stands still in the image (its corners moving less than :data:`STILL_PX`
    per frame), the reprojection residuals of its corners (tracked corners minus the
    tracked pose's projection, 8 coordinates) are averaged: the sensor noise averages
    out (its share, the residuals' variance over the stretch's length, is taken off),
    what repeats stays. The residual keeps 2 of a corner error's 8 coordinates (the pose
    absorbs 6), so the standard deviation per coordinate is twice the RMS of the mean
    residual. None without corner columns or such stretches.
    """
    if not all(c in tracks.extra for c in CORNER_COLUMNS) or tracks.position_only:
        return None
    t = tracks.of_marker(marker_id)
    if len(t) < MIN_STILL_OBS:
        return None
    c = np.stack([t.extra[k] for k in CORNER_COLUMNS], axis=1).astype(np.float64)
    c = c.reshape(-1, 4, 2)
    T = t.matrices()
    P = np.einsum("nij,kj->nki", T[:, :3, :3], marker_corners(size_m)) + T[:, None, :3, 3]
    with np.errstate(all="ignore"):
        res = (c - intrinsics.project_points(P)).reshape(len(t), 8)
    sums, weight = 0.0, 0
    for start, stop in still_stretches(c, t.frame):
        r = res[start:stop]
        r = r[np.isfinite(r).all(axis=1)]
        if len(r) >= MIN_STILL_OBS:
            mean_sq = float(np.mean(r.mean(axis=0) ** 2))
            noise_sq = float(np.mean(r.var(axis=0, ddof=1))) / len(r)
            sums += (mean_sq - noise_sq) * len(r)
            weight += len(r)
    if not weight:
        return None
    return max(2.0 * float(np.sqrt(max(sums / weight, 0.0))), MIN_SIGMA_PX), weight


def pose_error_model(tracks: Tracks, intrinsics: CameraIntrinsics,
                     part_markers: dict[str, list[int]], marker_size: Callable[[int], float],
                     default_sigma_px: float = 0.1, n_draws: int = DEFAULT_DRAWS,
                     edge_step_px: float | None = None) -> PoseErrorModel:
    """The :class:`PoseErrorModel` of tracked ``tracks`` (``fixed_T_marker`` in the
    camera frame, with the tracker's ``reproj_err`` and corner columns) whose markers
    form the parts ``part_markers`` (part id -> marker ids, the first the part frame);
    ``marker_size(id)`` in metres. A marker's corner noise is its
    :func:`persistent_corner_noise`; a marker never still takes the recording's others'
    (pooled over their still observations: the corner errors that persist are of the
    camera and the detector, not of one marker), ``default_sigma_px`` (pixels) when
    none has one. A
    part's other markers sit at their mean pose relative to its first. The focal
    length's standard deviation is the calibration's ``fx_std`` (pixels) when it states
    one, else 0. Each marker's sides carry :func:`lasting_side_offsets` for the image's
    edge-placement step ``edge_step_px`` (pixels; default the calibration's
    ``edge_step_px``, else 0: edges area-sampled, no such offsets)."""
    K = np.asarray(intrinsics.camera_matrix, dtype=np.float64)
    own = {m: persistent_corner_noise(tracks, m, intrinsics, marker_size(int(m)))
           for ms in part_markers.values() for m in ms}
    known = [v for v in own.values() if v is not None]
    fallback = (float(np.sqrt(sum(s * s * w for s, w in known) / sum(w for _, w in known)))
                if known else default_sigma_px)
    own = {m: None if v is None else v[0] for m, v in own.items()}
    if edge_step_px is None:
        edge_step_px = float(intrinsics.extra.get("edge_step_px", 0.0) or 0.0)
    corners, sigmas, sides = {}, {}, {}
    for pid, markers in part_markers.items():
        if not markers:
            continue
        f0, T0 = tracks.marker_poses(markers[0])
        pts, sig, side = [], [], []
        for m in markers:
            X = marker_corners(marker_size(int(m)))
            if m != markers[0]:
                f, T = tracks.marker_poses(m)
                _, i0, i = np.intersect1d(f0, f, return_indices=True)
                if not len(i):
                    continue
                rel = relative(T0[i0], T[i])
                R = Rotation.from_matrix(rel[:, :3, :3]).mean().as_matrix()
                X = X @ R.T + np.median(rel[:, :3, 3], axis=0)
            pts.append(X)
            sig.append(np.full(4, fallback if own[m] is None else own[m]))
            side.append(lasting_side_offsets(tracks, m, edge_step_px))
        corners[pid] = np.concatenate(pts)
        sigmas[pid] = np.concatenate(sig)
        if edge_step_px > 0:
            sides[pid] = np.stack(side)
    fx_std = float(intrinsics.extra.get("fx_std", 0.0) or 0.0)
    return PoseErrorModel(camera_matrix=K, part_corners=corners, corner_sigma_px=sigmas,
                          side_cov_px2=sides,
                          focal_rel_std=fx_std / K[0, 0] if K[0, 0] > 0 else 0.0,
                          n_draws=n_draws)


def link_camera_poses(parts: PartTracks, parent: str, child: str, fit_poses: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray] | None:
    """Camera-frame poses (m, 4, 4) of ``parent`` and ``child`` in the frames of a link's
    ``fit_poses`` (m, 4, 4) (rows of ``parts.pair(parent, child)``), None where they
    cannot all be found."""
    frames, T = parts.pair(parent, child)
    if not len(T) or not len(fit_poses):
        return None
    dist, rows = cKDTree(T[:, :3, 3]).query(np.asarray(fit_poses)[:, :3, 3])
    if np.any(dist > MATCH_M):
        return None
    f = frames[rows]

    def at(pid: str) -> np.ndarray:
        return parts.poses[pid][np.searchsorted(parts.frames[pid], f)]

    return at(parent), at(child)


# ---- one draw ---------------------------------------------------------------------------
def corner_jacobian(cam_T_part: np.ndarray, X: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Jacobian (n, 2k, 6) of the projected corners ``X`` (k, 3) (part frame, metres) in
    pixels with respect to a change (rotation vector rad, translation m; both in the
    part's frame) of each pose ``cam_T_part`` (n, 4, 4); pinhole ``K``."""
    R, t = cam_T_part[:, :3, :3], cam_T_part[:, :3, 3]
    P = np.einsum("nij,kj->nki", R, X) + t[:, None]
    x, y, z = P[..., 0], P[..., 1], np.maximum(P[..., 2], 1e-6)
    fx, fy = K[0, 0], K[1, 1]
    A = np.zeros(P.shape[:2] + (2, 3))
    A[..., 0, 0], A[..., 0, 2] = fx / z, -fx * x / z ** 2
    A[..., 1, 1], A[..., 1, 2] = fy / z, -fy * y / z ** 2
    # d P / d(omega, v) = R [-[X]x, I]
    Xx = np.zeros((len(X), 3, 3))
    Xx[:, 0, 1], Xx[:, 0, 2], Xx[:, 1, 2] = -X[:, 2], X[:, 1], -X[:, 0]
    Xx[:, 1, 0], Xx[:, 2, 0], Xx[:, 2, 1] = X[:, 2], -X[:, 1], X[:, 0]
    M = np.concatenate([-Xx, np.broadcast_to(np.eye(3), Xx.shape)], axis=2)  # (k, 3, 6)
    J = np.einsum("nkab,nbc,kcd->nkad", A, R, M)
    return J.reshape(len(P), -1, 6)


def biased_poses(cam_T_part: np.ndarray, X: np.ndarray, K: np.ndarray,
                 offsets_px: np.ndarray, focal_scale: float = 0.0) -> np.ndarray:
    """The poses (n, 4, 4) a tracker reports for ``cam_T_part`` (n, 4, 4) when the
    corners ``X`` (k, 3) are off by ``offsets_px`` pixels, (k, 2) the same in every
    frame or (n, k, 2) per frame (the least-squares pose change), and the focal length
    by the fraction ``focal_scale`` (depths scaled by 1 + it)."""
    T = np.array(cam_T_part, dtype=np.float64)
    if len(X):
        J = corner_jacobian(T, X, K)
        JtJ = np.einsum("nai,naj->nij", J, J) + 1e-12 * np.eye(6)
        b = np.broadcast_to(np.asarray(offsets_px, dtype=np.float64).reshape(
            (-1, 2 * len(X)) if np.ndim(offsets_px) == 3 else (1, 2 * len(X))),
            (len(T), 2 * len(X)))
        Jtb = np.einsum("nai,na->ni", J, b)
        d = np.linalg.solve(JtJ, Jtb[..., None])[..., 0]
        T[:, :3, :3] = T[:, :3, :3] @ Rotation.from_rotvec(d[:, :3]).as_matrix()
        T[:, :3, 3] += np.einsum("nij,nj->ni", cam_T_part[:, :3, :3], d[:, 3:])
    T[:, 2, 3] *= 1.0 + focal_scale
    return T


def reported_poses(cam_T_part: np.ndarray, X: np.ndarray, K: np.ndarray,
                   offsets_px: np.ndarray, focal_scale: float = 0.0) -> np.ndarray:
    """:func:`biased_poses`, except that a part of one marker (``X`` its 4 corners, (4,
    3)) gets the pose planar PnP (``cv2`` IPPE) finds for the offset corners projected
    by pinhole ``K``, of its two solutions the one nearer the least-squares change: near
    head-on an aspect error of the image is a tilt only to second order, which the
    least-squares change (first order) misses. Without :data:`EXACT_SINGLE_MARKER`,
    :func:`biased_poses`."""
    lin = biased_poses(cam_T_part, X, K, offsets_px, 0.0)
    if not EXACT_SINGLE_MARKER or len(X) != 4:
        lin[:, 2, 3] *= 1.0 + focal_scale
        return lin
    import cv2
    T = np.asarray(cam_T_part, dtype=np.float64)
    off = np.broadcast_to(np.asarray(offsets_px, dtype=np.float64).reshape(-1, 4, 2),
                          (len(T), 4, 2))
    P = np.einsum("nij,kj->nki", T[:, :3, :3], X) + T[:, None, :3, 3]
    uv = P[..., :2] / np.maximum(P[..., 2:], 1e-6) * [K[0, 0], K[1, 1]] + K[:2, 2] + off
    out = lin.copy()
    Xc = np.ascontiguousarray(X, dtype=np.float64)
    for i in range(len(T)):
        try:
            n, rvecs, tvecs, _ = cv2.solvePnPGeneric(Xc, np.ascontiguousarray(uv[i]), K,
                                                     None, flags=cv2.SOLVEPNP_IPPE)
        except cv2.error:
            continue
        best = None
        for rv, tv in zip(rvecs[:n], tvecs[:n], strict=True):
            R = cv2.Rodrigues(rv)[0]
            closeness = float(np.einsum("ij,ij->", lin[i, :3, :3], R))  # 1 + 2 cos(angle)
            if best is None or closeness > best[0]:
                best = (closeness, R, tv.reshape(3))
        if best is not None:
            out[i, :3, :3], out[i, :3, 3] = best[1], best[2]
    out[:, 2, 3] *= 1.0 + focal_scale
    return out


def side_offsets(cam_T_part: np.ndarray, X: np.ndarray, K: np.ndarray,
                 side_cov_px2: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Corner offsets (n, k, 2) pixels in each frame of ``cam_T_part`` (n, 4, 4) from one
    draw of the lasting normal offsets of the sides of each marker at their two corners
    (covariances ``side_cov_px2`` (k // 4, 4, 2, 2)) whose corners ``X`` (k, 3) are in
    the part frame; the sides' directions are those of the corners projected by pinhole
    ``K`` there."""
    w, V = np.linalg.eigh(side_cov_px2)                             # (m, 4, 2), (m, 4, 2, 2)
    z = rng.normal(size=w.shape) * np.sqrt(np.maximum(w, 0.0))
    d = np.einsum("mkij,mkj->mki", V, z).reshape(len(side_cov_px2), 8)  # (side, end)
    P = np.einsum("nij,kj->nki", cam_T_part[:, :3, :3], X) + cam_T_part[:, None, :3, 3]
    uv = P[..., :2] / np.maximum(P[..., 2:], 1e-6) * [K[0, 0], K[1, 1]] + K[:2, 2]
    out = np.zeros(P.shape[:2] + (2,))
    for m in range(len(d)):
        A = side_to_corners(uv[:, 4 * m:4 * m + 4])                     # (n, 8, 8)
        out[:, 4 * m:4 * m + 4] = (A @ d[m]).reshape(-1, 4, 2)
    return out


def systematic_deviations(model: LinkModel, cam_T_parent: np.ndarray, cam_T_child: np.ndarray,
                          parent: str, child: str, pem: PoseErrorModel, seed: int = 0,
                          proto: LinkModel | None = None) -> dict[str, np.ndarray]:
    """Samples (D, k) per key of :meth:`LinkModel.uncertainty_deviations` of the error of
    ``model``'s parameters by the systematic tracker errors of ``pem`` (module doc), from
    the camera-frame poses (m, 4, 4) of the link's parts in the frames it was fitted on
    (time order); empty when there is nothing to draw or the refits fail."""
    K = np.asarray(pem.camera_matrix, dtype=np.float64)
    Xp = pem.part_corners.get(parent, np.zeros((0, 3)))
    Xc = pem.part_corners.get(child, np.zeros((0, 3)))
    if pem.n_draws < 1 or (not len(Xp) and not len(Xc) and pem.focal_rel_std <= 0):
        return {}
    sp = pem.corner_sigma_px.get(parent, np.zeros(0))
    sc = pem.corner_sigma_px.get(child, np.zeros(0))
    dp, dc = pem.side_cov_px2.get(parent), pem.side_cov_px2.get(child)
    dp = dp if dp is not None and len(dp) == len(Xp) // 4 and np.any(dp > 0) else None
    dc = dc if dc is not None and len(dc) == len(Xc) // 4 and np.any(dc > 0) else None
    proto = model.for_bootstrap() if proto is None else proto
    rng = np.random.default_rng(seed)
    side_rng = np.random.default_rng([seed, 1])  # its own stream: the others' unchanged
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            ref = clone(proto).fit(relative(cam_T_parent, cam_T_child))
        except Exception as exc:  # no reference refit: no systematic term
            logger.info("systematic refit of %s failed: %s", model.type_name, exc)
            return {}

        def draws():
            for _ in range(pem.n_draws):
                eps = (float(rng.normal(scale=pem.focal_rel_std)) if pem.focal_rel_std > 0
                       else 0.0)
                op = rng.normal(size=(len(Xp), 2)) * sp[:, None]
                oc = rng.normal(size=(len(Xc), 2)) * sc[:, None]
                if dp is not None:
                    op = op + side_offsets(cam_T_parent, Xp, K, dp, side_rng)
                if dc is not None:
                    oc = oc + side_offsets(cam_T_child, Xc, K, dc, side_rng)
                P = reported_poses(cam_T_parent, Xp, K, op, eps)
                C = reported_poses(cam_T_child, Xc, K, oc, eps)
                yield P, C

        return refit_deviations(proto, ref, draws(), max(2, pem.n_draws // 2), "systematic")


def with_pose_errors(config: LearnConfig, tracks: Tracks, intrinsics: CameraIntrinsics,
                     track_config: TrackConfig, parts: PartTracks) -> LearnConfig:
    """``config`` with the :class:`PoseErrorModel` of tracked ``tracks`` (the tracker's
    raw ``cam_T_marker``) and their ``parts`` as its uncertainty's ``tracker`` (unchanged
    when no error bars are computed, it already has one, or the camera is a fisheye: the
    pose Jacobian here is the pinhole's)."""
    ucfg = config.uncertainty
    if ucfg.n_boot <= 0 or ucfg.tracker is not None or intrinsics.model != "pinhole":
        return config
    sizes = {m: track_config.size_of(m) for m in tracks.markers}
    part_markers = {p: [m for m in parts.markers[p] if sizes.get(m)] for p in parts.ids}
    pem = pose_error_model(tracks, intrinsics, part_markers, lambda m: sizes[m],
                           default_sigma_px=track_config.sigma_px)
    return dataclasses.replace(config, uncertainty=dataclasses.replace(ucfg, tracker=pem))
