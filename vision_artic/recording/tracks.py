"""The observations in a recording: the camera, 2D detections, marker and part poses
(``cam_T_marker``, ``cam_T_part``, metres) and their trails (paths: see
:mod:`vision_artic.recording.schema`)."""

from __future__ import annotations

from typing import Any

import numpy as np
import rerun as rr

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.model import KinematicModel
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.track_blocks import TrackBlocks, TrackSummary, tracks_in_blocks
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks, empty_tracks
from vision_artic.io.tracks import BASE_COLUMNS, QUAT_COLUMNS
from vision_artic.recording import schema
from vision_artic.recording.stream import Clock, clear_at, clear_in_gaps, gap_starts
from vision_artic.recording.style import (
    MARKER_AXIS_M,
    PART_AXIS_M,
    color_of,
    marker_label,
    part_colours,
    part_label,
)

#: Number of past frames a trail shows.
TRAIL_FRAMES = 60
#: Rows per ``send_columns``: what is built in memory at once for a long video.
ROWS_PER_SEND = 4096


def _row_blocks(n: int) -> list[slice]:
    """Consecutive slices of ``range(n)`` of at most :data:`ROWS_PER_SEND` rows."""
    return [slice(a, min(a + ROWS_PER_SEND, n)) for a in range(0, n, ROWS_PER_SEND)]


def log_camera(rec: rr.RecordingStream, intrinsics: CameraIntrinsics) -> None:
    """Static RDF view coordinates at ``camera`` and the pinhole at ``camera/image``."""
    rec.log(schema.CAMERA, rr.ViewCoordinates.RDF, static=True)  # X=Right, Y=Down, Z=Forward
    rec.log(schema.IMAGE, rr.Pinhole(image_from_camera=intrinsics.camera_matrix,
                                     resolution=[intrinsics.width, intrinsics.height],
                                     camera_xyz=rr.ViewCoordinates.RDF), static=True)


def marker_group_index(markers: list[int], groups: list[list[int]] | None) -> dict[int, int]:
    """Colour index of each marker: its group's position (groups sorted by lowest id;
    empty groups, such as a static camera's, take none)."""
    out: dict[int, int] = {}
    groups = [g for g in groups or [] if len(g)]
    for gi, g in enumerate(sorted((sorted(int(m) for m in g) for g in groups),
                                  key=lambda g: g[0])):
        for m in g:
            out[int(m)] = gi
    nxt = len(groups)
    for m in markers:
        if m not in out:
            out[m] = nxt
            nxt += 1
    return out


def _tracks_info(tracks: TrackSummary) -> rr.DynamicArchetype:
    columns = (BASE_COLUMNS + ([] if tracks.position_only else QUAT_COLUMNS)
               + list(tracks.extra_columns))
    info: dict[str, Any] = {schema.INFO_COLUMNS: columns,
                            schema.INFO_POSITION_ONLY: [bool(tracks.position_only)],
                            schema.INFO_SOURCE: [str(tracks.source)]}
    if tracks.names:
        named = sorted(tracks.names)
        info[schema.INFO_NAMED_MARKERS] = np.asarray(named, dtype=np.int64)
        info[schema.INFO_MARKER_NAMES] = [tracks.names[m] for m in named]
    return rr.DynamicArchetype(schema.TRACKS_INFO_ARCHETYPE, components=info)


def log_tracks(rec: rr.RecordingStream, tracks: Tracks | TrackBlocks, *,
               groups: list[list[int]] | None = None, clock: Clock | None = None,
               n_frames: int | None = None) -> None:
    """Marker poses (exact and drawable), trails and 2D detections of ``tracks``, a block
    of whole frames at a time (:class:`TrackBlocks`: a long video's rows are never all in
    memory; tracks in memory are served the same way).

    ``groups`` (marker-id lists, e.g. the super-markers) pick each marker's colour;
    markers are labelled with their id and, when ``tracks.names`` has one, their name.
    """
    blocks = tracks if isinstance(tracks, TrackBlocks) else tracks_in_blocks(tracks)
    s = blocks.summary
    clock = clock or Clock.of(s.frames, s.times)
    n_frames = max(n_frames or 0, s.n_frames)
    markers = sorted(s.markers)
    colour = marker_group_index(markers, groups)
    rec.log(schema.MARKERS, _tracks_info(s), static=True)
    has_corners = all(c in s.extra_columns for c in CORNER_COLUMNS)
    trails: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # marker: last frames, positions
    last: dict[int, int] = {}  # marker: its last frame so far
    next_frame = 0  # the first frame whose detections row is not sent yet
    for block in blocks.blocks():
        for m in np.unique(block.marker).tolist():
            t = block.select(np.flatnonzero(block.marker == m))
            path = schema.marker_path(m)
            for rows in _row_blocks(len(t)):
                _send_marker(rec, path, t.select(rows), clock, colour[m], s.names)
            prev, prev_pos = trails.get(m, (np.empty(0, np.int64), np.empty((0, 3))))
            frames = np.concatenate([prev, t.frame])
            positions = np.concatenate([prev_pos, t.position])
            gaps = _gaps(last.get(m), t.frame)
            clear_at(rec, path, gaps, clock)
            send_trail(rec, schema.marker_trail_path(m), frames, positions,
                       color_of(colour[m], 160), clock, n_frames, radius=-1.0,
                       new=len(t), gaps=gaps)
            keep = frames > frames[-1] - TRAIL_FRAMES
            trails[m] = frames[keep], positions[keep]
            last[m] = int(t.frame[-1])
        if has_corners:
            stop = int(block.frame[-1]) + 1
            _log_detections(rec, block, colour, clock, next_frame, stop)
            next_frame = stop
    for m, f in last.items():  # cleared after the marker's last frame
        if f + 1 < n_frames:
            clear_at(rec, schema.marker_path(m), np.array([f + 1]), clock)
            clear_at(rec, schema.marker_trail_path(m), np.array([f + 1]), clock)
    if has_corners and next_frame < n_frames:  # empty rows to the end
        _log_detections(rec, empty_tracks(extra_columns=CORNER_COLUMNS), colour, clock,
                        next_frame, n_frames)


def _gaps(last: int | None, frames: np.ndarray) -> np.ndarray:
    """Frames right after each run of consecutive observed frames ended, up to ``frames``
    (the marker's next ones; ``last`` its frame before them, None for none): the gaps
    :func:`gap_starts` finds, but the one after the last run (more frames may follow)."""
    f = frames if last is None else np.concatenate([[last], frames])
    return gap_starts(f, np.iinfo(np.int64).max)[:-1]


def _send_marker(rec: rr.RecordingStream, path: str, t: Tracks, clock: Clock, colour: int,
                 names: dict[int, str] | None) -> None:
    """The exact and drawable poses of the rows ``t`` of one marker."""
    m = int(t.marker[0])
    k = len(t)
    idx = clock.indexes(t.frame)
    exact: dict[str, Any] = {"time": t.time, "tx": t.position[:, 0],
                             "ty": t.position[:, 1], "tz": t.position[:, 2]}
    if not t.position_only:
        for i, name in enumerate(QUAT_COLUMNS):
            exact[name] = t.quat_xyzw[:, i]
    for name, v in t.extra.items():
        exact[name] = np.asarray(v, dtype=np.float64)
    cols = [*rr.DynamicArchetype.columns(schema.POSE_ARCHETYPE, components=exact)]
    if t.position_only:
        cols += [*rr.Transform3D.columns(translation=t.position)]
    else:
        cols += [*rr.Transform3D.columns(translation=t.position, quaternion=t.quat_xyzw)]
    cols += [*rr.TransformAxes3D.columns(axis_length=np.full(k, MARKER_AXIS_M))]
    cols += [*rr.Points3D.columns(positions=np.zeros((k, 3)),
                                  colors=np.tile(color_of(colour), (k, 1)),
                                  labels=[marker_label(m, names)] * k,
                                  radii=np.full(k, -3.0))]
    rec.send_columns(path, indexes=idx, columns=cols)


def send_trail(rec: rr.RecordingStream, path: str, frames: np.ndarray, positions: np.ndarray,
               rgba: list[int], clock: Clock, n_frames: int, radius: float, *,
               new: int | None = None, gaps: np.ndarray | None = None) -> None:
    """At each of ``frames``, the line through the last :data:`TRAIL_FRAMES` of
    ``positions`` ((k, 3), metres); cleared in the gaps. With ``new``: only the last
    ``new`` frames are sent (the ones before are context), cleared at ``gaps`` (the
    caller's, up to them; the end is the caller's too)."""
    if len(frames) == 0:
        return
    first = 0 if new is None else len(frames) - new
    starts = np.searchsorted(frames, frames - TRAIL_FRAMES + 1, side="left")
    for rows in _row_blocks(len(frames) - first):
        rows = slice(rows.start + first, rows.stop + first)
        strips = [positions[s:i + 1] for i, s in enumerate(starts[rows], start=rows.start)]
        k = len(strips)
        rec.send_columns(path, indexes=clock.indexes(frames[rows]),
                         columns=rr.LineStrips3D.columns(strips=strips,
                                                         colors=np.tile(rgba, (k, 1)),
                                                         radii=np.full(k, radius)))
    if new is None:
        clear_in_gaps(rec, path, frames, clock, n_frames)
    elif gaps is not None:
        clear_at(rec, path, gaps, clock)


def _log_detections(rec: rr.RecordingStream, tracks: Tracks, colour: dict[int, int],
                    clock: Clock, start: int, stop: int) -> None:
    """Quads and corners over the image, one row per frame of ``start .. stop - 1`` (empty
    rows clear the view); ``tracks`` the rows of those frames, in (frame, marker) order."""
    finite = np.all([np.isfinite(tracks.extra[c]) for c in CORNER_COLUMNS], axis=0)
    at = np.flatnonzero(finite)
    frame = tracks.frame[at]
    all_lengths = np.bincount(frame - start, minlength=stop - start)[:stop - start]
    bounds = np.searchsorted(frame, np.arange(start, stop + ROWS_PER_SEND, ROWS_PER_SEND))
    for b, rows in enumerate(_row_blocks(stop - start)):  # frames: one row each
        obs = at[bounds[b]:bounds[b + 1]]
        corners = np.stack([tracks.extra[c][obs] for c in CORNER_COLUMNS], 1).reshape(-1, 4, 2)
        marker, lengths = tracks.marker[obs], all_lengths[rows]
        quads = [np.vstack([c, c[:1]]) for c in corners]
        rgba = np.array([color_of(colour[int(m)]) for m in marker],
                        dtype=np.uint8).reshape(-1, 4)
        labels = [marker_label(m, tracks.names) for m in marker]
        idx = clock.indexes(np.arange(start + rows.start, start + rows.stop))
        rec.send_columns(schema.DETECTIONS, indexes=idx,
                         columns=rr.LineStrips2D.columns(strips=quads, colors=rgba,
                                                         labels=labels,
                                                         radii=np.full(len(quads), -2.5)
                                                         ).partition(lengths))
        radii = np.tile([-5.0, -2.5, -2.5, -2.5], len(corners))
        rec.send_columns(schema.DETECTION_CORNERS, indexes=idx,
                         columns=rr.Points2D.columns(positions=corners.reshape(-1, 2),
                                                     colors=np.repeat(rgba, 4, axis=0),
                                                     radii=radii).partition(lengths * 4))


def parts_from_model(tracks: Tracks, model: KinematicModel | None) -> PartTracks:
    """Part poses when none are given: each model part's pose is its lowest-id marker's
    pose (the part frame), a part without markers (a static camera) the identity in every
    frame of ``tracks``; without a model, one part per marker."""
    if model is None or not model.parts:
        return PartTracks.from_tracks(tracks)
    out = PartTracks(ids=[], markers={}, frames={}, poses={},
                     position_only=tracks.position_only, source=tracks.source,
                     names={p: n for p, n in model.names.items() if p in model.parts})
    for pid in model.parts:
        ms = sorted(int(m) for m in model.markers[pid])
        if ms:
            f, T = tracks.marker_poses(ms[0])
        else:
            f = np.unique(np.asarray(tracks.frame, dtype=np.int64))
            T = np.broadcast_to(np.eye(4), (len(f), 4, 4)).copy()
        out.ids.append(pid)
        out.markers[pid], out.frames[pid], out.poses[pid] = ms, f, T
    return out


def log_parts(rec: rr.RecordingStream, parts: PartTracks, clock: Clock, n_frames: int) -> None:
    """Each part's pose ``cam_T_part`` with axes and label, and its trail (none for a part
    without markers: the fixed frame does not move)."""
    colours = part_colours(parts.ids, parts.markers)
    for pid in parts.ids:
        f, T = parts.frames[pid], parts.poses[pid]
        k = len(f)
        if k == 0:
            continue
        markers = parts.markers.get(pid, [])
        path = schema.part_path(pid)
        for rows in _row_blocks(k):
            n = rows.stop - rows.start
            cols = [*rr.Transform3D.columns(translation=T[rows, :3, 3],
                                            mat3x3=T[rows, :3, :3])]
            cols += [*rr.TransformAxes3D.columns(axis_length=np.full(n, PART_AXIS_M))]
            cols += [*rr.Points3D.columns(positions=np.zeros((n, 3)),
                                          colors=np.tile(colours[pid], (n, 1)),
                                          labels=[part_label(pid, markers, parts.names)] * n,
                                          radii=np.full(n, -5.0))]
            rec.send_columns(path, indexes=clock.indexes(f[rows]), columns=cols)
        clear_in_gaps(rec, path, f, clock, n_frames)
        if len(markers):
            send_trail(rec, schema.part_trail_path(pid), f, T[:, :3, 3], colours[pid], clock,
                       n_frames, radius=-2.0)
