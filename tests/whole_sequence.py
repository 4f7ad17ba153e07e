"""The tracker's former whole-sequence resolution (before the online one), kept as the
reference the online :class:`~vision_artic.tracking.online.Collector` must reproduce:
every observation held until the end, then per marker the corner noise, the repeated
views, the Viterbi and the smoothing over the whole track at once."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks, empty_tracks
from vision_artic.geometry import view_angles
from vision_artic.tracking.online import EXTRA_COLUMNS, Collector
from vision_artic.tracking.poses import (
    PoseCandidates,
    corner_noise,
    is_valid_pose,
    repeated_views,
    resolve_ambiguity,
)
from vision_artic.tracking.smoothing import smooth_track


class Recorder:
    """The observations a tracker's collector was given: (frame, time, marker, both
    candidates (2, 4, 4), their errors (2,), corners (4, 2), ambiguity)."""

    def __init__(self) -> None:
        self.rows: list[tuple] = []

    def add(self, frame, t, marker, cand, corners) -> None:
        self.rows.append((frame, t, marker, cand.cam_T_marker.copy(), cand.reproj_err.copy(),
                          np.array(corners, dtype=np.float64), cand.ambiguity))


def online_tracks(rows: list[tuple], config: TrackConfig, kind: str = "video",
                  **kw) -> Tracks:
    """The tracks of ``rows`` (:class:`Recorder`'s) through the online
    :class:`~vision_artic.tracking.online.Collector`, frame by frame as a tracker feeds it
    (``kw``: the collector's own options)."""
    c = Collector(config, kind, "seq", **kw)
    frame = -1
    for r in rows:
        if r[0] != frame:
            if frame >= 0:
                c.advance(frame)
            frame = r[0]
        c.add(r[0], r[1], r[2], PoseCandidates(r[3], r[4]), r[5])
    c.advance(frame)
    return c.close()


def whole_sequence_tracks(rows: list[tuple], config: TrackConfig, source: str = "",
                          kind: str = "video", noise_block: int | None = None) -> Tracks:
    """The tracks of ``rows`` (:class:`Recorder`'s) resolved over each whole track.

    ``noise_block``: the noise level and the smoothing window per block of this many
    observations of a marker (the online collector's blocks) instead of per track; the
    Viterbi still over the whole track."""
    if not rows:
        return empty_tracks(source=source, extra_columns=EXTRA_COLUMNS)
    frame = np.array([r[0] for r in rows], dtype=np.int64)
    time = np.array([r[1] for r in rows])
    marker = np.array([r[2] for r in rows], dtype=np.int64)
    cands = np.stack([r[3] for r in rows])
    err = np.stack([r[4] for r in rows])
    corners = np.stack([r[5] for r in rows])
    ambiguity = np.array([r[6] for r in rows])
    n = len(rows)
    position, quat = np.empty((n, 3)), np.empty((n, 4))
    chosen_err, invalid, grazing = np.empty(n), np.zeros(n, bool), np.zeros(n, bool)
    for m in np.unique(marker):
        idx = np.flatnonzero(marker == m)
        idx = idx[np.argsort(frame[idx], kind="stable")]
        k = len(idx)
        blocks = [(0, k)] if noise_block is None else \
            [(a, min(a + noise_block, k)) for a in range(0, k, noise_block)]
        sigma = np.empty(k)
        for a, b in blocks:
            full = corner_noise(frame[idx], corners[idx], config.sigma_px,
                                config.sigma_blur if kind == "video" else 0.0,
                                config.max_gap_frames, reproj_err=None)
            s = corner_noise(frame[idx[a:b]], corners[idx[a:b]], config.sigma_px,
                             config.sigma_blur if kind == "video" else 0.0,
                             config.max_gap_frames, reproj_err=err[idx[a:b], 0])
            if noise_block is None:
                sigma[a:b] = s
            else:  # the block's level, the speed from the whole track
                floor = corner_noise(frame[idx[a:a + 1]], corners[idx[a:a + 1]],
                                     config.sigma_px, 0.0, config.max_gap_frames,
                                     reproj_err=err[idx[a:b], 0])[0]
                speed2 = (full[a:b] ** 2 - config.sigma_px ** 2)
                sigma[a:b] = np.sqrt(floor ** 2 + np.maximum(speed2, 0.0))
            sigma[a:b] *= np.sqrt(repeated_views(corners[idx[a:b]]))
        cand = cands[idx]
        choice = resolve_ambiguity(frame[idx], cand, err[idx], sigma,
                                   config.sigma_rot_rad, config.max_gap_frames)
        Tm = cand[np.arange(k), choice]
        if config.smoothing == "cv":
            if noise_block is None:
                Tm = smooth_track(frame[idx], Tm)
            else:
                out = Tm.copy()
                for a, b in blocks:
                    out[a:b] = smooth_track(frame[idx], Tm, own=slice(a, b))
                Tm = out
        chosen_err[idx] = err[idx, choice]
        ok = is_valid_pose(Tm) & np.isfinite(chosen_err[idx])
        invalid[idx] = ~ok
        grazing[idx] = ok & (view_angles(Tm) > np.deg2rad(config.max_view_angle_deg))
        position[idx] = Tm[:, :3, 3]
        quat[idx] = Rotation.from_matrix(np.where(ok[:, None, None], Tm[:, :3, :3],
                                                  np.eye(3))).as_quat()
    keep = np.flatnonzero(~invalid & ~grazing)
    keep = keep[np.lexsort((marker[keep], frame[keep]))]
    corners = corners.reshape(-1, 8)[keep]
    extra = {name: corners[:, j] for j, name in enumerate(CORNER_COLUMNS)}
    extra["reproj_err"] = chosen_err[keep]
    extra["ambiguity"] = ambiguity[keep]
    return Tracks(frame=frame[keep], time=time[keep], marker=marker[keep],
                  position=position[keep], quat_xyzw=quat[keep], extra=extra, source=source)
