"""Writing a vision-artic recording (.rrd): the entry points of ``track``, ``learn`` and
``process``.

What goes where is :mod:`vision_artic.recording.schema`; the pieces are written by
:mod:`~vision_artic.recording.tracks` (camera, detections, marker and part poses),
:mod:`~vision_artic.recording.video` (the video, re-encoded when rerun cannot play it)
and :mod:`~vision_artic.recording.model` (link drawings, graph, costs, summary), into a
stream of :mod:`~vision_artic.recording.stream`, laid out by
:mod:`~vision_artic.recording.blueprint`.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.model import KinematicModel
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.track_blocks import TrackBlocks, tracks_in_blocks
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.recording import video
from vision_artic.recording.model import log_models
from vision_artic.recording.stream import Clock, open_recording
from vision_artic.recording.tracks import log_camera, log_parts, log_tracks, parts_from_model


def _check_model(model: Any) -> KinematicModel:
    if not isinstance(model, KinematicModel):
        raise VisionArticError(f"model must be a KinematicModel, got {type(model).__name__}")
    return model


def write_track_recording(path: str | os.PathLike, video_path: str | os.PathLike | None,
                          intrinsics: CameraIntrinsics | None, tracks: Tracks | TrackBlocks,
                          *, recording_id: str | None = None,
                          groups: list[list[int]] | None = None) -> None:
    """Recording of a tracking run: camera, video, detections, marker poses and trails.

    Parameters
    ----------
    path : path-like
        The .rrd to write (atomically).
    video_path : path-like or None
        The tracked video file, image folder or image glob; embedded as a stream of H.264
        samples, re-encoded when it is not H.264 (:mod:`vision_artic.recording.video`).
        When OpenCV reads no frame of it, the rest is written (with a warning).
    intrinsics : CameraIntrinsics or None
        The camera (pinhole at ``camera/image``).
    tracks : Tracks or TrackBlocks
        Marker poses ``cam_T_marker`` (metres), with corner columns for the 2D overlay;
        a long video's as :class:`TrackBlocks` (read a block at a time).
    recording_id : str, optional
        Rerun recording id (random when None).
    groups : list of list of int, optional
        Marker groups for colouring.
    """
    _write(path, video_path=video_path, intrinsics=intrinsics, tracks=tracks, model=None,
           part_tracks=None, groups=groups, growth=None, recording_id=recording_id,
           with_parts=False)


def write_learn_recording(path: str | os.PathLike, tracks: Tracks, model: KinematicModel, *,
                          part_tracks: PartTracks | None = None,
                          growth: list[tuple[int, KinematicModel]] | None = None,
                          recording_id: str | None = None) -> None:
    """Recording of a learning run: marker and part poses, the model (drawings, graph,
    costs, summary), and the ``growth`` models at their frames. No camera or video."""
    _write(path, video_path=None, intrinsics=None, tracks=tracks, model=_check_model(model),
           part_tracks=part_tracks, groups=None, growth=growth, recording_id=recording_id)


def write_process_recording(path: str | os.PathLike, video_path: str | os.PathLike | None,
                            intrinsics: CameraIntrinsics | None,
                            tracks: Tracks | TrackBlocks, model: KinematicModel, *,
                            part_tracks: PartTracks | None = None,
                            groups: list[list[int]] | None = None,
                            growth: list[tuple[int, KinematicModel]] | None = None,
                            recording_id: str | None = None) -> None:
    """The full recording of ``vision-artic process``: everything of the track and learn
    recordings. ``groups`` (marker-id lists: the super-markers) colour the markers;
    without them the model's parts do. ``tracks`` as :class:`TrackBlocks` (a long
    video's) need ``part_tracks``."""
    _write(path, video_path=video_path, intrinsics=intrinsics, tracks=tracks,
           model=_check_model(model), part_tracks=part_tracks, groups=groups, growth=growth,
           recording_id=recording_id)


def _write(path: str | os.PathLike, *, video_path: Any, intrinsics: CameraIntrinsics | None,
           tracks: Tracks | TrackBlocks, model: KinematicModel | None,
           part_tracks: PartTracks | None,
           groups: list[list[int]] | None, growth: list[tuple[int, KinematicModel]] | None,
           recording_id: str | None, with_parts: bool = True) -> None:
    if isinstance(tracks, Tracks):
        blocks = tracks_in_blocks(tracks)
    elif isinstance(tracks, TrackBlocks):
        blocks = tracks
    else:
        raise VisionArticError(f"tracks must be a Tracks, got {type(tracks).__name__}")
    s = blocks.summary
    has_camera = intrinsics is not None or video_path is not None
    # the costs have a timeline to show only with models at two or more frames
    cost_timeline = len({int(f) for f, _ in growth or []}) > 1
    with open_recording(path, recording_id=recording_id, has_camera=has_camera,
                        has_model=model is not None, scene_points=s.scene_points,
                        cost_timeline=cost_timeline) as rec:
        clock = Clock.of(s.frames, s.times)
        n_frames = s.n_frames
        if intrinsics is not None:
            log_camera(rec, intrinsics)
        if video_path is not None:
            ts = video.log_video(rec, video_path, frame_times=clock)
            if ts is not None:
                n_frames = max(n_frames, len(ts))
                if len(clock.frames) == 0:
                    clock = Clock.of(np.arange(len(ts)), ts * 1e-9)
        if groups is None and model is not None:
            groups = [model.markers[p] for p in model.parts] or None
        log_tracks(rec, blocks, groups=groups, clock=clock, n_frames=n_frames)
        parts = None
        if with_parts:
            if part_tracks is None and not isinstance(tracks, Tracks):
                raise VisionArticError("tracks read in blocks need their part tracks given")
            parts = part_tracks if part_tracks is not None else parts_from_model(tracks, model)
            log_parts(rec, parts, clock, n_frames)
        if model is not None:
            log_models(rec, model, parts, clock=clock, growth=growth,
                       last_frame=max(n_frames - 1, 0))


__all__ = ["write_track_recording", "write_learn_recording", "write_process_recording"]
