"""Fusion of each part's pose, per frame, from all its visible markers.

:func:`fuse_part_poses` computes one pose of each part (a group of a fitted
``RigidPartGrouping``) per frame: a joint PnP over all the image corners of its visible
markers when the tracks carry corners and the camera and marker sizes are known, else a
robust average of the part poses the markers imply. :func:`build_parts` groups and fuses
in one call: the learner's input.

Frames and conventions: poses in the tracks are ``cam_T_marker`` (any fixed frame works
as "cam" for the averaging fusion; the PnP fusion needs the camera's); part poses are
``cam_T_part``, the part frame being the frame of the part's lowest-id marker, and
``part_T_marker`` places each marker in it. Metres, radians, pixels.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.grouping_config import GroupingConfig
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import (
    check_transforms,
    invert,
    make_transforms,
    marker_corners,
    transform_points,
)
from vision_artic.parts.grouping import RigidPartGrouping, group_markers
from vision_artic.parts.rigidity import MarkerNoise
from vision_artic.tracking.poses import estimate_pose
from vision_artic.tracking.smoothing import smooth_track

__all__ = ["build_parts", "fuse_part_poses"]


def _sizes_lookup(marker_sizes: dict[int, float] | float, markers: list[int],
                  source: str) -> dict[int, float]:
    if isinstance(marker_sizes, dict):
        missing = [m for m in markers if m not in marker_sizes]
        if missing:
            raise VisionArticError(f"{source}: no marker size given for marker(s) {missing}")
        sizes = {m: float(marker_sizes[m]) for m in markers}
    else:
        sizes = {m: float(marker_sizes) for m in markers}
    bad = [m for m, s in sizes.items() if not (np.isfinite(s) and s > 0)]
    if bad:
        raise VisionArticError(f"{source}: marker size must be positive, marker(s) {bad}")
    return sizes


def _rvec_tvec(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return cv2.Rodrigues(T[:3, :3])[0], T[:3, 3].reshape(3, 1).copy()


def _from_rvec_tvec(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64).reshape(3, 1))[0]
    T[:3, 3] = np.asarray(tvec, dtype=np.float64).reshape(3)
    return T


class _Fuser:
    """Per-frame fusion of one part's marker observations."""

    def __init__(self, grouping: RigidPartGrouping, group: list[int], cfg: GroupingConfig,
                 intrinsics: CameraIntrinsics | None, sizes: dict[int, float] | None,
                 pixel_tolerance: float) -> None:
        self.part_T_m = {m: grouping.part_T_marker_[m] for m in group}
        self.m_T_part = {m: invert(T)[0] for m, T in self.part_T_m.items()}
        self.intrinsics, self.sizes, self.tol = intrinsics, sizes, pixel_tolerance
        self.obj = None  # each marker's corners in the part frame (4, 3), metres
        if sizes is not None:
            self.obj = {m: transform_points(self.part_T_m[m], marker_corners(sizes[m]))
                        for m in group}
        floor_t, floor_r = max(cfg.resolution_m, 1e-6), max(cfg.resolution_rad, 1e-6)
        self.sig_t, self.sig_r = {}, {}
        for m in group:
            nz = grouping.marker_noise_.get(m, MarkerNoise(pos_m=0.0, rot_rad=0.0, n_samples=0))
            lever = float(np.linalg.norm(self.m_T_part[m][:3, 3]))
            self.sig_r[m] = float(np.hypot(nz.rot_rad, floor_r))
            self.sig_t[m] = float(np.sqrt(nz.pos_m ** 2 + floor_t ** 2
                                          + (self.sig_r[m] * lever) ** 2))
        self.k = float(np.sqrt(chi2.ppf(cfg.outlier_level, 3)))

    # --- robust average of the marker-implied part poses
    def average(self, ms: list[int], cam_T_m: np.ndarray) -> tuple[np.ndarray, list[int]]:
        implied = np.stack([cam_T_m[i] @ self.m_T_part[m] for i, m in enumerate(ms)])
        if len(ms) == 1:
            return implied[0], list(ms)
        rots = Rotation.from_matrix(implied[:, :3, :3])
        n = len(ms)
        agree = np.zeros((n, n), dtype=bool)
        cost = np.zeros((n, n))
        for i in range(n):
            ang = (rots[i].inv() * rots).magnitude()
            dp = np.linalg.norm(implied[:, :3, 3] - implied[i, :3, 3], axis=1)
            for j in range(n):
                st = np.hypot(self.sig_t[ms[i]], self.sig_t[ms[j]])
                sr = np.hypot(self.sig_r[ms[i]], self.sig_r[ms[j]])
                cost[i, j] = (dp[j] / st) ** 2 + (ang[j] / sr) ** 2
                agree[i, j] = dp[j] <= self.k * st and ang[j] <= self.k * sr
        best = max(range(n), key=lambda i: (agree[i].sum(), -np.sum(np.minimum(cost[i], 1e6))))
        keep = np.flatnonzero(agree[best])
        wr = np.array([1.0 / self.sig_r[ms[j]] ** 2 for j in keep])
        wt = np.array([1.0 / self.sig_t[ms[j]] ** 2 for j in keep])
        rot = rots[keep].mean(weights=wr)
        t = (implied[keep, :3, 3] * wt[:, None]).sum(axis=0) / wt.sum()
        return make_transforms(rot, t[None])[0], [ms[j] for j in keep]

    # --- joint PnP over all visible corners
    def _errors(self, T: np.ndarray, ms: list[int], corners: list[np.ndarray]) -> np.ndarray:
        """RMS corner error (m,) of each marker under ``cam_T_part`` ``T``, pixels of the
        image as seen (the corners' own image, either lens model)."""
        rvec, tvec = _rvec_tvec(T)
        if tvec[2, 0] <= 0:
            return np.full(len(ms), np.inf)
        obj = np.concatenate([self.obj[m] for m in ms])
        if self.intrinsics.is_fisheye:
            proj = self.intrinsics.project_points(transform_points(T, obj))
        else:
            proj, _ = cv2.projectPoints(obj, rvec, tvec, self.intrinsics.camera_matrix,
                                        self.intrinsics.dist_coeffs)
        d = np.linalg.norm(proj.reshape(-1, 2) - np.concatenate(corners), axis=1)
        return np.sqrt(np.mean(d.reshape(len(ms), 4) ** 2, axis=1))

    def _refine(self, obj: np.ndarray, img: np.ndarray, T: np.ndarray) -> np.ndarray:
        """``cv2.solvePnPRefineLM`` from ``T`` on the :meth:`CameraIntrinsics.pnp_inputs`
        of the image corners ``img`` (a fisheye's undistorted: OpenCV's solver knows only
        the pinhole model)."""
        pts, K, D = self.intrinsics.pnp_inputs(img)
        rvec, tvec = _rvec_tvec(T)
        rvec, tvec = cv2.solvePnPRefineLM(obj, pts, K, D, rvec, tvec)
        return _from_rvec_tvec(rvec, tvec)

    def pnp(self, ms: list[int], cam_T_m: np.ndarray, corners: list[np.ndarray]
            ) -> tuple[np.ndarray, list[int], float]:
        seeds = [cam_T_m[i] @ self.m_T_part[m] for i, m in enumerate(ms)]
        for m, c in zip(ms, corners, strict=True):
            try:
                candidates = estimate_pose(c, self.sizes[m], self.intrinsics)
            except cv2.error:  # degenerate corners: no single-marker seed
                continue
            for cam_T_marker, err in zip(candidates.cam_T_marker, candidates.reproj_err,
                                         strict=True):
                if err != np.inf:  # inf: OpenCV gave only one solution
                    seeds.append(cam_T_marker @ self.m_T_part[m])
        obj_all = np.concatenate([self.obj[m] for m in ms])
        img_all = np.concatenate(corners)
        scored = []
        for seed in seeds:
            T = self._refine(obj_all, img_all, seed)
            e = self._errors(T, ms, corners)
            ok = e <= self.tol
            scored.append((int(ok.sum()), -float(np.sum(np.minimum(e, 1e3))), T, ok))
        n_ok, _, T, ok = max(scored, key=lambda x: (x[0], x[1]))
        if n_ok == 0:
            T, used = self.average(ms, cam_T_m)
            return T, used, float("nan")
        if not ok.all():  # leave out the markers that disagree with the joint pose
            obj = np.concatenate([self.obj[m] for m, o in zip(ms, ok, strict=True) if o])
            img = np.concatenate([c for c, o in zip(corners, ok, strict=True) if o])
            T = self._refine(obj, img, T)
        used = [m for m, o in zip(ms, ok, strict=True) if o]
        err = self._errors(T, used, [c for c, o in zip(corners, ok, strict=True) if o])
        return T, used, float(np.sqrt(np.mean(err ** 2)))


def fuse_part_poses(tracks: Tracks, grouping: RigidPartGrouping,
                    intrinsics: CameraIntrinsics | None = None,
                    marker_sizes: dict[int, float] | float | None = None, *,
                    pixel_tolerance: float | None = None, smooth: bool = False) -> PartTracks:
    """One pose per part and frame from all the part's visible markers.

    A frame in which only one of the part's markers is seen takes that marker's tracked
    pose (mapped through ``part_T_marker_``): the tracker already chose between the two
    planar solutions over time, and a re-solve from four corners would undo that.
    With ``intrinsics``, ``marker_sizes`` and the corner columns ``c0x..c3y`` in the
    tracks: a joint PnP per frame over all visible corners of the part (object points =
    the marker corners mapped into the part frame by ``part_T_marker_``). Seeds are the
    marker-implied part poses ``cam_T_marker @ inv(part_T_marker)`` of the tracker and of
    both IPPE solutions of each marker (``vision_artic.tracking.poses.estimate_pose``);
    each is refined by ``cv2.solvePnPRefineLM`` over all the part's visible corners, and
    the result that agrees (RMS corner error <= ``pixel_tolerance``, pixels of the image
    as seen, either lens model; a fisheye's corners are undistorted for OpenCV's solver,
    :meth:`~vision_artic.core.camera.CameraIntrinsics.pnp_inputs`) with the most
    markers wins (ties: smallest total error), which resolves each marker's planar
    ambiguity by the others' agreement; markers that still disagree (mis-detections) are
    left out of a last refinement. Otherwise (no corners, camera or sizes; or a row whose
    corners are NaN): the markers' implied part poses are averaged robustly: the largest
    set of mutually consistent ones (within the chi-square ``outlier_level`` bound of the
    measured marker noise) is averaged with inverse-variance weights (``Rotation.mean``
    for the rotations). Position-only tracks: the part's position is its frame marker's
    (identity rotations), in the frames where that marker is seen.

    Parameters
    ----------
    tracks : Tracks
        ``cam_T_marker`` observations, metres (and optionally the image corners,
        pixels). Without corners "cam" may be any fixed frame.
    grouping : RigidPartGrouping
        A fitted grouping of (at least) the markers in ``tracks``.
    intrinsics : CameraIntrinsics, optional
        The camera that produced the corners.
    marker_sizes : dict of int to float, or float, optional
        Side of each marker's black square, metres (one value for all markers).
    pixel_tolerance : float, optional
        RMS corner error (pixels) under which a marker agrees with a pose; default
        ``max(2, 5 * median(reproj_err))`` (2 px without a ``reproj_err`` column).
    smooth : bool
        Pass each part's fused poses through
        :func:`vision_artic.tracking.smoothing.smooth_track` (a two-sided fit over +-10
        frames, no lag; what ``TrackConfig(smoothing="cv")`` does to marker tracks, which
        a joint PnP from the corners would otherwise undo).

    Returns
    -------
    PartTracks
        Ids ``p0, p1, ...`` in the order of ``grouping.groups_``; poses ``cam_T_part``
        (k, 4, 4), metres, per part in the frames where at least one of its markers was
        seen (the part frame is its lowest-id marker's).
    """
    if not hasattr(grouping, "groups_"):
        raise VisionArticError("fuse_part_poses: the grouping is not fitted; call fit first")
    cfg = grouping.config if grouping.config is not None else GroupingConfig()
    unknown = sorted(set(tracks.markers) - set(grouping.labels_))
    if unknown:
        raise VisionArticError(f"{tracks.source}: marker(s) {unknown} are not in the grouping")
    has_corners = all(c in tracks.extra for c in CORNER_COLUMNS)
    use_pnp = (intrinsics is not None and marker_sizes is not None and has_corners
               and not tracks.position_only)
    sizes = None
    if use_pnp:
        sizes = _sizes_lookup(marker_sizes, tracks.markers, tracks.source)
        if pixel_tolerance is None:
            rep = tracks.extra.get("reproj_err")
            med = float(np.nanmedian(rep)) if rep is not None and np.isfinite(rep).any() else 0.0
            pixel_tolerance = max(2.0, 5.0 * med)
    ids = grouping.part_ids()
    out = PartTracks(ids=ids, markers={}, frames={}, poses={},
                     position_only=tracks.position_only, source=tracks.source)
    corners_all = (np.stack([tracks.extra[c] for c in CORNER_COLUMNS], axis=1).astype(float)
                   if has_corners else None)
    for pid, g in zip(ids, grouping.groups_, strict=True):
        out.markers[pid] = list(g)
        if tracks.position_only:
            fr, T = tracks.marker_poses(g[0])
            out.frames[pid], out.poses[pid] = fr, T
            continue
        rows = np.flatnonzero(np.isin(tracks.marker, g))
        rows = rows[np.lexsort((tracks.marker[rows], tracks.frame[rows]))]
        fuser = _Fuser(grouping, g, cfg, intrinsics if use_pnp else None, sizes,
                       pixel_tolerance or 2.0)
        Tm = check_transforms(tracks.select(rows).matrices())
        frames_out, poses_out = [], []
        starts = np.flatnonzero(np.r_[True, np.diff(tracks.frame[rows]) != 0])
        ends = np.r_[starts[1:], len(rows)]
        for s, e in zip(starts, ends, strict=True):
            ms = [int(m) for m in tracks.marker[rows[s:e]]]
            cam_T_m = Tm[s:e]
            T = None
            if len(ms) == 1:
                # one marker in view: its tracked pose (the tracker resolved the planar
                # ambiguity over time; re-solving from 4 corners alone would bring the
                # mirrored solution back) mapped into the part frame
                T = cam_T_m[0] @ invert(grouping.part_T_marker_[ms[0]])[0]
            elif use_pnp:
                cs = corners_all[rows[s:e]]
                # NaN corners, or a fisheye's 90 degrees or more off the axis: no PnP input
                pts = intrinsics.pnp_inputs(cs.reshape(-1, 4, 2))[0].reshape(len(cs), 8)
                good = np.flatnonzero(np.all(np.isfinite(pts), axis=1))
                if len(good):
                    T, _, _ = fuser.pnp([ms[i] for i in good], cam_T_m[good],
                                        [cs[i].reshape(4, 2) for i in good])
            if T is None:
                T, _ = fuser.average(ms, cam_T_m)
            frames_out.append(int(tracks.frame[rows[s]]))
            poses_out.append(T)
        out.frames[pid] = np.asarray(frames_out, dtype=np.int64)
        out.poses[pid] = np.asarray(poses_out).reshape(-1, 4, 4)
        if smooth:
            out.poses[pid] = smooth_track(out.frames[pid], out.poses[pid])
    return out


def build_parts(tracks: Tracks, intrinsics: CameraIntrinsics | None = None,
                marker_sizes: dict[int, float] | float | None = None,
                config: GroupingConfig | None = None, *, smooth: bool = False
                ) -> tuple[RigidPartGrouping, PartTracks]:
    """Group the markers into parts and fuse each part's poses (the learner's input).

    ``group_markers(tracks, config)`` then ``fuse_part_poses(tracks, grouping, intrinsics,
    marker_sizes, smooth=smooth)``; see those for the arguments (``cam_T_marker`` tracks,
    metres; marker sides in metres).

    Returns
    -------
    grouping : RigidPartGrouping
        The fitted grouping (``part_T_marker_``: each marker in its part frame).
    parts : PartTracks
        ``cam_T_part`` per part and frame, metres.
    """
    grouping = group_markers(tracks, config)
    return grouping, fuse_part_poses(tracks, grouping, intrinsics, marker_sizes,
                                     smooth=smooth)
