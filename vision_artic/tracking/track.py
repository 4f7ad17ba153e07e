"""The tracker: calibrated monocular video -> per-frame 6-DOF marker poses.

:func:`track_video` takes the frames of a :class:`~vision_artic.io.video.FrameSource`
the caller opened, detects the markers with refined corners
(:mod:`vision_artic.tracking.detect`), keeps both planar pose
solutions per observation (:mod:`vision_artic.tracking.poses`) and, once the frames are read,
resolves the two-fold ambiguity along each marker's track, optionally smooths, and
returns the contract's tracks (``camera <- marker``) with the extra columns
``c0x..c3y`` (corners, pixels), ``reproj_err`` (pixels) and ``ambiguity``.

An id printed several times is tracked once per copy: copy ``k`` of id ``m`` is reported
as marker ``m + k * n_ids`` (``n_ids``: the dictionary's size), the copies told apart by
their image positions from frame to frame.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import quad_side_lengths
from vision_artic.io.video import FrameSource
from vision_artic.progress import frame_bar
from vision_artic.tracking.detect import detect_markers
from vision_artic.tracking.detector import Detections, make_detector
from vision_artic.tracking.online import EXTRA_COLUMNS as ONLINE_EXTRA_COLUMNS
from vision_artic.tracking.online import Collector
from vision_artic.tracking.poses import estimate_pose

log = logging.getLogger(__name__)

#: Columns of the tracks beyond the contract's: corners (pixels), reprojection error
#: (pixels) and the planar-ambiguity ratio.
EXTRA_COLUMNS = ONLINE_EXTRA_COLUMNS


class _CopyNumbering:
    """Numbers the printed copies of an id so that each copy keeps its own track.

    An id seen once per frame so far is copy 0, reported as the id itself. Once it is
    seen several times in a frame, its copies are matched to those seen in the last
    ``max_gap_frames`` frames by image position (Hungarian assignment on the distance
    between centres in marker sides, matched when under :attr:`GATE_SIDES`); an
    unmatched copy takes the smallest free number. Copy ``k`` of id ``m`` is reported as
    marker ``m + k * n_ids`` (``n_ids``: the dictionary's size, so no printed id is
    taken).
    """

    #: Largest distance between a copy's centres in consecutive sightings, marker sides.
    GATE_SIDES = 3.0

    def __init__(self, n_ids: int, max_gap_frames: int) -> None:
        self.n_ids = n_ids
        self.max_gap = max_gap_frames
        # id -> copy number -> (frame last seen, centre (2,) pixels, mean side pixels)
        self.last: dict[int, dict[int, tuple[int, np.ndarray, float]]] = {}
        self.repeated: set[int] = set()  # ids seen several times in one frame

    def numbers(self, frame: int, marker: int, corners: np.ndarray) -> list[int]:
        """Reported marker numbers of the copies (k, 4, 2) of id ``marker`` in ``frame``."""
        slots = self.last.setdefault(marker, {})
        for k in [k for k, (f, _, _) in slots.items() if frame - f > self.max_gap]:
            del slots[k]
        centre = corners.mean(axis=1)
        side = quad_side_lengths(corners).mean(axis=1)
        if len(corners) == 1 and marker not in self.repeated:
            slots[0] = (frame, centre[0], float(side[0]))
            return [marker]
        self.repeated.add(marker)
        copy = np.full(len(corners), -1)
        live = sorted(slots)
        if live:
            cost = np.array([[np.linalg.norm(centre[j] - slots[k][1]) / max(slots[k][2], 1.0)
                              for k in live] for j in range(len(corners))])
            for j, i in zip(*linear_sum_assignment(cost), strict=True):
                if cost[j, i] < self.GATE_SIDES:
                    copy[j] = live[i]
        for j in np.flatnonzero(copy < 0):
            taken = set(slots) | set(copy.tolist())
            copy[j] = min(set(range(len(taken) + 1)) - taken)
        for j, k in enumerate(copy):
            slots[int(k)] = (frame, centre[j], float(side[j]))
        return [marker + int(k) * self.n_ids for k in copy]


@dataclass
class TrackSnapshot:
    """A :class:`MarkerTracker`'s observations at one moment, picklable, to be resolved
    into tracks elsewhere (``live`` resolves them in its learning process, so the
    tracking thread does not pay the ambiguity resolution, which grows with the run)."""

    observations: Collector
    config: TrackConfig
    source: str
    last_frame: int
    kind: str = "video"

    def finish(self) -> Tracks:
        """The tracks of these observations (as :meth:`MarkerTracker.finish`)."""
        return self.observations.close()


class MarkerTracker:
    """Frame-by-frame tracking state: feed images with :meth:`add_frame`, then :meth:`finish`.

    :func:`track_video` drives it over a frame source (``smoothing="auto"`` there: "cv" for a
    video); ``vision-artic live`` over a camera ("auto" is "none" here: a two-sided
    smoother needs the frames after the latest). Each
    frame's detections and both pose candidates per marker go to
    :class:`~vision_artic.tracking.online.Collector`, which resolves the planar ambiguity
    along each track (and smooths) as the frames come, in blocks, keeping a bounded
    number of observations; the poses :meth:`add_frame` returns are provisional (the
    candidate with the lower reprojection error).

    Parameters
    ----------
    intrinsics : CameraIntrinsics
        The camera's calibration; every image must have its size.
    config : TrackConfig
        Validated here (:class:`~vision_artic.core.params.ParameterError` when a
        setting is bad).
    kind : str
        ``"video"`` (consecutive frames: rejected candidates are searched only while the
        last frame gave no quads) or ``"images"``. Either way the last quad of every
        track seen within ``config.max_gap_frames`` frames is a detection hint.
    source : str
        The input's name, for messages and the tracks' ``source``.
    on_rows : callable or None
        ``on_rows(tracks)`` with each batch of finished rows, in (frame, marker) order
        over the whole run.
    keep : bool
        Keep the finished rows (compactly) for :meth:`finish` / :meth:`close`; False:
        they only go to ``on_rows``.
    on_raw_rows : callable or None
        The same rows unsmoothed, batch by batch (see :func:`track_video`).
    """

    def __init__(self, intrinsics: CameraIntrinsics, config: TrackConfig,
                 kind: str = "video", source: str = "",
                 on_rows: Callable[[Tracks], None] | None = None, keep: bool = True,
                 on_raw_rows: Callable[[Tracks], None] | None = None) -> None:
        config.validate()
        self.intrinsics = intrinsics
        self.config = config
        self.kind = kind
        self.source = source
        self.detector = make_detector(config.dictionary, config.detector, kind=kind,
                                      allowed_ids=config.tracked_ids(), intrinsics=intrinsics)
        self._collector = Collector(config, kind, source, sink=on_rows, keep=keep,
                                    raw_sink=on_raw_rows)
        self._copies = _CopyNumbering(self.detector.n_ids, config.max_gap_frames)
        self._previous = None  # the last frame's quads
        # reported marker number -> (frame last seen, its quad (4, 2)): hints for the detector
        self._last_quads: dict[int, tuple[int, np.ndarray]] = {}

    def __len__(self) -> int:
        """Observations kept so far."""
        return len(self._collector)

    def add_frame(self, i: int, t: float, image: np.ndarray
                  ) -> tuple[Detections, dict[int, np.ndarray]]:
        """Detect and estimate the markers of one frame.

        Parameters
        ----------
        i : int
            Frame index (increasing).
        t : float
            Time of the frame, seconds.
        image : np.ndarray
            (H, W, 3) BGR uint8 or (H, W) grey image.

        Returns
        -------
        detections : Detections
            What the detector found in this frame.
        poses : dict
            Reported marker number -> provisional ``cam_T_marker`` (4, 4), metres, for
            each accepted observation of this frame.
        """
        intr = self.intrinsics
        if image.shape[1] != intr.width or image.shape[0] != intr.height:
            raise VisionArticError(
                f"{self.source}: frame {i} is {image.shape[1]}x{image.shape[0]} but the "
                f"calibration is for {intr.width}x{intr.height}")
        previous = self._previous
        # a track lost for a few frames is looked for where it was last seen: a marker at
        # the edge of readability (a grazing view, 2 px a cell) comes and goes, and is
        # read in a crop when the whole image's pass misses it
        self._last_quads = {k: (f, q) for k, (f, q) in self._last_quads.items()
                            if i - f <= self.config.max_gap_frames}
        hints = np.array([q for _, q in self._last_quads.values()]).reshape(-1, 4, 2)
        # around the first pass's rejected candidates: in every image of a folder; in
        # a video only while the last frame gave no quads to look around (the cost in
        # every frame is more than the speed budget)
        det = detect_markers(image, self.detector, hints=hints, search_rejected=(
            self.kind != "video" or previous is None or len(previous) == 0))
        self._previous = det.corners
        numbers = det.ids.copy()
        for m in np.unique(det.ids):
            idx = np.flatnonzero(det.ids == m)
            numbers[idx] = self._copies.numbers(i, int(m), det.corners[idx])
        self._last_quads.update((int(k), (i, q)) for k, q in zip(numbers, det.corners,
                                                                 strict=True))
        poses: dict[int, np.ndarray] = {}
        for mid, number, corners in zip(det.ids, numbers, det.corners, strict=True):
            size = self.config.size_of(int(mid))
            if size is None:
                continue
            cand = estimate_pose(corners, size, intr)
            if not np.isfinite(cand.reproj_err[0]) or \
                    cand.reproj_err[0] > self.config.max_reproj_err_px:
                continue
            self._collector.add(i, t, int(number), cand, corners)
            poses[int(number)] = cand.cam_T_marker[int(np.argmin(cand.reproj_err))]
        self._collector.advance(i)
        return det, poses

    @property
    def held(self) -> int:
        """Observations and rows held until they are finished (bounded; not the kept rows)."""
        return self._collector.held

    def finish(self) -> Tracks:
        """All observations so far with the ambiguity resolved along each track, as if the
        input ended here (the tracker goes on)."""
        return self._collector.finish()

    def close(self) -> Tracks:
        """End of the input: the last rows go out (to ``on_rows``); the kept tracks."""
        return self._collector.close()

    def snapshot(self) -> TrackSnapshot:
        """The observations so far, to :meth:`TrackSnapshot.finish` later or elsewhere
        (packed into arrays; the tracker goes on)."""
        return TrackSnapshot(self._collector.packed(), self.config, self.source,
                             self._collector.last_frame, self.kind)


def track_video(frames: FrameSource, intrinsics: CameraIntrinsics, config: TrackConfig,
                progress: bool | None = None,
                on_frame: Callable[[int, np.ndarray, Detections], None] | None = None,
                on_stop: Callable[[Tracks], None] | None = None,
                on_rows: Callable[[Tracks], None] | None = None, keep: bool = True,
                on_raw_rows: Callable[[Tracks], None] | None = None) -> Tracks:
    """Track the markers of a stream of frames (a video, a folder or a glob of images).

    Parameters
    ----------
    frames : FrameSource
        The opened input (:func:`vision_artic.io.video.open_frames`, with
        ``fps=config.fps``); its ``kind`` picks the smoothing and the detector profile.
    intrinsics : CameraIntrinsics
        The camera's calibration; its image size must match the frames.
    config : TrackConfig
        Dictionary, marker sizes, allow-list, detector, smoothing; validated here
        (:class:`~vision_artic.core.params.ParameterError` when a setting is bad).
    progress : bool or None
        A progress bar with frames per second on stderr; None: only on a terminal.
    on_frame : callable or None
        ``on_frame(frame_index, image_bgr, detections)`` after each frame.
    on_stop : callable or None
        ``on_stop(tracks_so_far)`` on Ctrl-C or a truncated or corrupt input, before the
        exception is re-raised, so that the caller can keep what was tracked (with
        ``on_rows``, the rows so far have all been sent to it before).
    on_rows : callable or None
        ``on_rows(tracks)`` with each batch of finished rows as they come, in (frame,
        marker) order over the whole run (a long video is written as it is tracked).
    keep : bool
        Also keep all rows to return them (compactly); False: the tracks returned are
        empty and the rows only go to ``on_rows`` (memory flat in the video's length).
    on_raw_rows : callable or None
        ``on_raw_rows(tracks)`` with the same rows unsmoothed (as tracked with
        ``smoothing="none"``), each batch right after its ``on_rows`` one.

    Returns
    -------
    Tracks
        One row per marker per frame seen: ``cam_T_marker`` as position (metres) and
        ``quat_xyzw``, extra columns ``c0x..c3y``, ``reproj_err``, ``ambiguity``; copy
        ``k`` of an id printed several times is marker ``id + k * n_ids``.
    """
    config.validate()
    source = frames.path
    # the tracker needs no colour (converted in the reading thread); on_frame gets BGR
    frames = dataclasses.replace(frames, gray=on_frame is None)
    if frames.width is not None and (frames.width, frames.height) != (intrinsics.width,
                                                                        intrinsics.height):
        raise VisionArticError(
            f"{source}: frames are {frames.width}x{frames.height} but the calibration is for "
            f"{intrinsics.width}x{intrinsics.height}; use the calibration of this camera mode")
    config = dataclasses.replace(config, smoothing=config.smoothing_for(frames.kind))
    tracker = MarkerTracker(intrinsics, config, kind=frames.kind, source=source,
                            on_rows=on_rows, keep=keep, on_raw_rows=on_raw_rows)
    bar = frame_bar("track", frames.n_frames, progress)
    try:
        for i, t, image in frames:
            det, _ = tracker.add_frame(i, t, image)
            if on_frame is not None:
                on_frame(i, image, det)
            if bar is not None:
                bar.update(1)
    except (KeyboardInterrupt, VisionArticError):
        so_far = tracker.close()
        if on_stop is not None:
            on_stop(so_far)
        raise
    finally:
        if bar is not None:
            bar.close()
    return tracker.close()
