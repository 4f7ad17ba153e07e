"""Smoothing of marker tracks on SE(3): a two-sided local quadratic fit over a window of
frames (no lag), its window cross-validated per track, restarting at gaps and jumps so
that it never smooths across a flip.

All poses are ``cam_T_marker``: the marker's pose in the camera frame, metres.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.tracks import Tracks
from vision_artic.geometry import rotation_angle
from vision_artic.tracking.poses import REPEAT_BLOCK

#: :func:`smooth_track`'s candidate half-windows, frames.
HALF_WINDOWS = (2, 4, 7, 10)
#: :func:`smooth_tracks` chooses the window per block of this many consecutive
#: observations of a marker (about a minute at 30 fps; the tracker's own blocks), so that
#: a long video is smoothed in bounded memory: a track up to this long is smoothed as one.
SMOOTH_BLOCK = REPEAT_BLOCK


def _segments(frames: np.ndarray, T: np.ndarray, max_gap_frames: int,
              reset_angle_rad: float, reset_dist_m: float) -> np.ndarray:
    """Start index of the segment of each observation: a new one after a gap or a jump."""
    if len(T) < 2:
        return np.zeros(len(T), dtype=np.int64)
    gap = np.diff(frames)
    ang = rotation_angle(T[:-1, :3, :3], T[1:, :3, :3])
    dist = np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1)
    cut = (gap > max_gap_frames) | (gap <= 0) | (ang > reset_angle_rad) | (dist > reset_dist_m)
    starts = np.r_[0, np.flatnonzero(cut) + 1]
    return starts[np.searchsorted(starts, np.arange(len(T)), side="right") - 1]


def _local_fits(frames: np.ndarray, seg: np.ndarray, pos: np.ndarray, rot: Rotation,
                half_window: int, rows: range | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local quadratic fits (tricube weights) at every observation (or at ``rows`` only:
    the other rows of the results are NaN).

    Returns the fitted value (k, 6) (position, then the rotation vector relative to the
    observation's own rotation), the leave-one-out residual (k, 6) and the variance
    factor (k,) of the fit's own residual under white noise (``1 - 2 H_ii + |H_i|^2``);
    rows without a fit (too few neighbours) are NaN.
    """
    k = len(frames)
    fit = np.full((k, 6), np.nan)
    loo = np.full((k, 6), np.nan)
    factor = np.full(k, np.nan)
    for i in rows if rows is not None else range(k):
        near = np.flatnonzero((seg == seg[i]) & (np.abs(frames - frames[i]) <= half_window))
        if len(near) < 4:
            continue
        dt = (frames[near] - frames[i]).astype(np.float64)
        w = (1.0 - (np.abs(dt) / (half_window + 1)) ** 3) ** 3
        X = np.c_[np.ones_like(dt), dt, dt ** 2]
        A = X.T @ (w[:, None] * X)
        if np.linalg.cond(A) > 1e9:
            continue
        h = np.linalg.solve(A, (w[:, None] * X).T)[0]  # hat row: fit_i = h @ y
        y = np.c_[pos[near], (rot[i].inv() * rot[near]).as_rotvec()]
        own = int(np.flatnonzero(near == i)[0])
        fit[i] = h @ y
        if h[own] < 1.0 - 1e-6:
            loo[i] = (y[own] - fit[i]) / (1.0 - h[own])
        factor[i] = 1.0 - 2.0 * h[own] + h @ h
    return fit, loo, factor


def smooth_track(frames: np.ndarray, cam_T_marker: np.ndarray,
                 half_windows: tuple[int, ...] = HALF_WINDOWS, max_gap_frames: int = 5,
                 reset_angle_rad: float = 0.35, reset_dist_m: float = 0.1,
                 own: slice | None = None) -> np.ndarray:
    """Two-sided smoothing on SE(3) along one marker track (offline, no lag).

    Each pose is replaced by a local quadratic fit (tricube weights) of the positions and
    of the rotation vectors relative to it over the observations within a half-window
    of frames on either side. The fit is centred, so motion at constant velocity or
    acceleration comes out unchanged (no lag, no overshoot at turns). The half-window
    is chosen per track, separately for positions and rotations, by leave-one-out
    cross-validation among ``half_windows``: the one with the smallest median squared
    leave-one-out error, used only if its estimated error (that minus the noise
    variance, estimated from the smallest window's residuals) is below the noise
    variance; otherwise that part is left as observed (medians, so that a left-over flip
    or a mis-detection does not decide). Slow motion is thus smoothed over many frames, fast motion
    over few or none. A track is cut into independent segments at gaps and jumps, so a
    flip or a fast move is never smoothed over. Biases constant over the window (a
    corner bias of a static marker) are not reduced.

    Parameters
    ----------
    frames : ndarray of shape (k,), int
        Increasing frame indices.
    cam_T_marker : ndarray of shape (k, 4, 4)
        Poses, metres.
    half_windows : tuple of int
        Candidate half-windows, frames, smallest first (empty: return the input).
    max_gap_frames, reset_angle_rad, reset_dist_m : float
        A new segment starts after a gap longer than ``max_gap_frames``, or where
        consecutive observations differ by more than ``reset_angle_rad`` radians or
        ``reset_dist_m`` metres.
    own : slice or None
        Smooth only these rows, the window chosen on them alone: the others are their
        context (a window of a long track, :func:`smooth_context`). None: all rows.

    Returns
    -------
    ndarray of shape (k, 4, 4), or of the ``own`` rows
        Smoothed poses; always proper rotations.
    """
    frames = np.asarray(frames)
    T = np.asarray(cam_T_marker, dtype=np.float64)
    own = slice(0, len(T)) if own is None else own
    out = T[own].copy()
    rows = range(len(T))[own]
    if len(rows) < 5 or not half_windows:
        return out
    seg = _segments(frames, T, max_gap_frames, reset_angle_rad, reset_dist_m)
    rot = Rotation.from_matrix(T[:, :3, :3])
    fits = {h: [a[own] for a in _local_fits(frames, seg, T[:, :3, 3], rot, h, rows)]
            for h in half_windows}
    T, rot = T[own], rot[own]
    fit0, _, factor0 = fits[half_windows[0]]
    y = np.c_[T[:, :3, 3], np.zeros((len(T), 3))]
    smoothed = np.full((len(T), 6), np.nan)
    for cols in (slice(0, 3), slice(3, 6)):
        ok = np.isfinite(factor0) & (factor0 > 1e-6)
        if ok.sum() < 5:
            continue
        # medians, not means: a left-over flip or a mis-detection must not decide
        noise = np.median(np.sum((y[ok, cols] - fit0[ok, cols]) ** 2, axis=1) / factor0[ok])
        loo = {}
        for h, (_, res, _) in fits.items():
            e = np.sum(res[:, cols] ** 2, axis=1)
            if np.isfinite(e).sum() >= 5:
                loo[h] = np.nanmedian(e)
        if not loo:
            continue
        best = min(loo, key=loo.get)
        if loo[best] - noise < noise:
            smoothed[:, cols] = fits[best][0][:, cols]
    for i in range(len(T)):
        if np.all(np.isfinite(smoothed[i, :3])):
            out[i, :3, 3] = smoothed[i, :3]
        if np.all(np.isfinite(smoothed[i, 3:])):
            out[i, :3, :3] = (rot[i] * Rotation.from_rotvec(smoothed[i, 3:])).as_matrix()
    return out


def smooth_tracks(tracks: Tracks) -> Tracks:
    """The tracks with each marker's poses smoothed by
    :func:`smooth_track` (what ``TrackConfig(smoothing="cv")``
    does inside the tracker: a two-sided local quadratic fit, its window cross-validated
    per track, no lag), in blocks of :data:`SMOOTH_BLOCK` observations per marker (each
    block's window chosen on it, its neighbours within a half-window as context).
    Frames, times, markers and extra columns are kept. Position-only tracks are
    returned as they are."""
    if tracks.position_only or len(tracks) == 0:
        return tracks
    position, quat = tracks.position.copy(), tracks.quat_xyzw.copy()
    for m in tracks.markers:
        idx = np.flatnonzero(tracks.marker == m)
        idx = idx[np.argsort(tracks.frame[idx], kind="stable")]
        frames = tracks.frame[idx]
        for lo, hi in _blocks(len(idx), SMOOTH_BLOCK):
            a, b = smooth_context(frames, lo, hi)
            T = tracks.select(idx[a:b]).matrices()
            T = smooth_track(frames[a:b], T, own=slice(lo - a, hi - a))
            position[idx[lo:hi]] = T[:, :3, 3]
            quat[idx[lo:hi]] = Rotation.from_matrix(T[:, :3, :3]).as_quat()
    return Tracks(frame=tracks.frame, time=tracks.time, marker=tracks.marker,
                  position=position, quat_xyzw=quat,
                  extra=dict(tracks.extra), names=dict(tracks.names), source=tracks.source)


def _blocks(n: int, size: int) -> list[tuple[int, int]]:
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def smooth_context(frames: np.ndarray, lo: int, hi: int,
                   half_windows: tuple[int, ...] = HALF_WINDOWS) -> tuple[int, int]:
    """The rows ``[a, b)`` of a track (``frames`` increasing) that smoothing its rows
    ``[lo, hi)`` looks at: those within the largest half-window of them."""
    reach = max(half_windows, default=0)
    a = int(np.searchsorted(frames, frames[lo] - reach, side="left"))
    b = int(np.searchsorted(frames, frames[hi - 1] + reach, side="right"))
    return a, b
