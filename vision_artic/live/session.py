"""A live run: frames tracked as they arrive, the model re-learned as it grows, the
result written like ``process`` writes it.

:func:`run_live` takes frames from a :class:`~vision_artic.io.live_source.LiveSource`
(newest first, dropped frames counted), tracks each with a
:class:`~vision_artic.tracking.track.MarkerTracker`, sends the poses (then the image) to
the viewer and queues the frame for the captured video. Every ``update_every_s`` seconds
the tracks so far (ambiguity resolved) go to the
:class:`~vision_artic.live.learner.BackgroundLearner`; each model it returns is logged
on the viewer's timeline and its changes announced. When the source ends, is lost or
Ctrl-C is pressed, ``OUTDIR/tracks.csv``, ``OUTDIR/model.json`` (learned on every
frame), ``OUTDIR/video.mp4`` (the tracked frames) and ``OUTDIR/recording.rrd``
(``process``'s recording of them, the live models on its timeline as growth steps)
are written, each atomically; a lost source then raises
:class:`~vision_artic.io.live_source.SourceLost`.
"""

from __future__ import annotations

import logging
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.model import KinematicModel
from vision_artic.core.process_config import LiveConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import ensure_dir
from vision_artic.io.live_source import LiveSource, SourceLost
from vision_artic.live.changes import model_changes
from vision_artic.live.guidance import LinkVerdict, all_confident, assess
from vision_artic.live.learner import BackgroundLearner, LearnJob, parts_from_tracks
from vision_artic.progress import frame_bar
from vision_artic.recording.uncertainty import log_guidance

log = logging.getLogger(__name__)




@dataclass
class LiveStats:
    """What a live run measured (wall-clock seconds from ``time.perf_counter``).

    Attributes
    ----------
    frames_read, frames_tracked, frames_dropped : int
        Frames the source delivered, that were tracked, that were dropped unseen.
    latency_s : list of float
        Per tracked frame, seconds from its arrival to its poses logged (sent to the
        viewer's stream when there is one, else estimated).
    model_wall_s : list of float
        Seconds after the start at which each live model arrived.
    images_skipped : int
        Tracked frames whose image was not sent to the viewer because a newer frame
        was already waiting (their poses were sent).
    learns_skipped : int
        Re-learns skipped because the previous one still ran.
    wall_s : float
        Seconds from the start to the end of tracking.
    """

    frames_read: int = 0
    frames_tracked: int = 0
    frames_dropped: int = 0
    latency_s: list[float] = field(default_factory=list)
    model_wall_s: list[float] = field(default_factory=list)
    images_skipped: int = 0
    learns_skipped: int = 0
    wall_s: float = 0.0


@dataclass
class LiveResult:
    """What a live run wrote.

    ``growth`` holds (last frame, model learned on the frames up to it) of each live
    model; ``model`` is learned on every frame (None when there was too little to learn,
    ``error`` says why); ``stopped`` is ``"end"``, ``"interrupted"``, ``"lost"`` or
    ``"confident"`` (``stop_when_confident``); ``guidance`` the final model's verdicts.
    """

    outdir: Path
    tracks: Tracks
    model: KinematicModel | None
    growth: list[tuple[int, KinematicModel]]
    stats: LiveStats
    stopped: str
    rrd_path: Path | None = None
    error: str | None = None
    guidance: list[LinkVerdict] = field(default_factory=list)


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def run_live(source: str, intrinsics: CameraIntrinsics, outdir: str | Path, config: LiveConfig,
             *, announce: Callable[[str], None] = _stderr) -> LiveResult:
    """Track ``source`` live, re-learn as it goes, then write ``process``'s outputs.

    Parameters
    ----------
    source : str
        A camera index (``"0"``), a stream URL OpenCV opens, or a video file.
    intrinsics : CameraIntrinsics
        The camera; its image size must be the source's.
    outdir : path
        Receives ``tracks.csv``, ``model.json``, ``video.mp4`` and ``recording.rrd``.
    config : LiveConfig
        Validated here.
    announce : callable
        Called with each line about a new model (default: printed on stderr).

    Raises
    ------
    SourceLost
        The camera or stream was lost (after the outputs were written).
    VisionArticError
        Bad settings, a source that cannot be opened or has another size than the
        calibration, no marker seen at all, or too little to learn (after the tracks and
        the recording were written).
    """
    from vision_artic.io.capture_video import CaptureWriter
    from vision_artic.recording.live import LiveStream, open_viewer_stream
    from vision_artic.tracking.track import MarkerTracker

    config.validate()
    outdir = Path(outdir)
    src = LiveSource(source, realtime=config.realtime, stall_timeout_s=config.stall_timeout_s)
    if (src.width, src.height) != (intrinsics.width, intrinsics.height):
        src.stop()
        raise VisionArticError(
            f"{source}: frames are {src.width}x{src.height} but the calibration is for "
            f"{intrinsics.width}x{intrinsics.height}; use the calibration of this camera mode")
    proc = config.process
    job = LearnJob(intrinsics, proc.track, proc.grouping, proc.learn, proc.static_camera)
    learner = BackgroundLearner(job)  # first: its worker may be forked (no threads yet)
    try:
        tracker = MarkerTracker(intrinsics, proc.track, kind="video", source=str(source))
        ensure_dir(outdir)
        rec = open_viewer_stream(config.viewer, config.connect_url)
    except BaseException:
        src.stop()
        learner.close()
        raise
    stream = LiveStream(rec, intrinsics) if rec is not None else None
    capture = CaptureWriter(outdir / "video.mp4", src.width, src.height, src.fps)
    stats = LiveStats()
    growth: list[tuple[int, KinematicModel]] = []
    times: list[float] = []
    stopped, lost = "end", None
    bar = frame_bar("live", src.n_frames if not src.drops else None, proc.progress)
    t_start = time.perf_counter()
    next_learn = t_start + config.update_every_s
    last_model: KinematicModel | None = None
    seen: Counter[int] = Counter()  # frames in which each marker was tracked
    said: dict[str, str] = {}  # the last guidance announced per link
    src.start()
    try:
        while True:
            frame = src.get()
            now = time.perf_counter()
            if frame is not None:
                i = stats.frames_tracked
                det, poses = tracker.add_frame(i, frame.time_s, frame.image)
                seen.update(int(m) for m in poses)
                if stream is not None:
                    stream.log_poses(i, frame.time_s, det, poses)
                stats.latency_s.append(time.perf_counter() - frame.arrival)
                if stream is not None:  # the image only when no newer frame waits
                    if src.drops and src.pending:
                        stats.images_skipped += 1
                    else:
                        stream.log_image(i, frame.time_s, frame.image)
                capture.write(frame.image, frame.time_s)
                times.append(frame.time_s)
                stats.frames_tracked += 1
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(dropped=src.frames_dropped, refresh=False)
            elif src.finished:
                break
            done = learner.poll()
            if done is not None:
                f, model, why = done
                if model is None:
                    log.info("no model at frame %d yet: %s", f, why)
                else:
                    stats.model_wall_s.append(time.perf_counter() - t_start)
                    growth.append((f, model))
                    for line in model_changes(last_model, model):
                        announce(f"live: frame {f} ({times[f]:.1f} s): {line}")
                    last_model = model
                    if stream is not None:
                        stream.log_model(f, times[f], model)
                    verdicts = assess(model, config.targets, seen, f + 1)
                    if stream is not None:
                        log_guidance(stream.rec, f, times[f],
                                     [(v.name, v.line(), v.confident) for v in verdicts])
                    for v in verdicts:
                        if said.get(v.name) != (line := v.line()):
                            said[v.name] = line
                            announce(f"live: frame {f} ({times[f]:.1f} s): {line}")
                    if config.stop_when_confident and all_confident(verdicts):
                        stopped = "confident"
                        announce(f"live: every link within its targets at frame {f}; "
                                 "stopping")
                        break
            if now >= next_learn and stats.frames_tracked:
                next_learn = now + config.update_every_s
                if len(tracker):
                    learner.submit(tracker.snapshot)
    except KeyboardInterrupt:
        stopped = "interrupted"
    except SourceLost as exc:
        stopped, lost = "lost", exc
    finally:
        stats.wall_s = time.perf_counter() - t_start
        src.stop()
        learner.close()
        if bar is not None:
            bar.close()
        if stream is not None:
            stream.close()
        video = capture.close()
    stats.frames_read, stats.frames_dropped = src.frames_read, src.frames_dropped
    stats.learns_skipped = learner.skipped
    try:
        result = _write_outputs(source, intrinsics, outdir, tracker.finish(), job, growth,
                                video, stats, stopped)
    except VisionArticError as exc:
        if lost is None:
            raise
        raise SourceLost(f"{lost}; {exc}") from None
    if lost is not None:
        raise SourceLost(f"{lost}; wrote what was recorded to {outdir}")
    if result.model is not None:
        result.guidance = assess(result.model, config.targets, seen, stats.frames_tracked)
    return result


def _write_outputs(source: str, intrinsics: CameraIntrinsics, outdir: Path, tracks: Tracks,
                   job: LearnJob, growth: list[tuple[int, KinematicModel]],
                   video: Path | None, stats: LiveStats, stopped: str) -> LiveResult:
    """tracks.csv, then model.json (learned on every frame), then recording.rrd."""
    from vision_artic.io.model_file import write_model
    from vision_artic.io.tracks import write_tracks
    from vision_artic.learning.bias_model import with_pose_errors
    from vision_artic.learning.learn import learn
    from vision_artic.recording.writer import write_process_recording, write_track_recording

    write_tracks(outdir / "tracks.csv", tracks)
    rrd = outdir / "recording.rrd"
    if len(tracks) == 0:
        write_track_recording(rrd, video, intrinsics, tracks)
        raise VisionArticError(f"{source}: no markers of {job.track.dictionary} were seen in "
                               f"{stats.frames_tracked} frames; check the dictionary and the "
                               "camera")
    try:
        grouping, parts = parts_from_tracks(tracks, job)
        model = learn(parts, with_pose_errors(job.learn, tracks, job.intrinsics, job.track,
                                              parts))
    except VisionArticError as exc:
        write_track_recording(rrd, video, intrinsics, tracks)
        raise VisionArticError(f"{exc} (tracks.csv and recording.rrd written to {outdir})"
                               ) from None
    write_model(outdir / "model.json", model)
    write_process_recording(rrd, video, intrinsics, tracks, model, part_tracks=parts,
                            groups=grouping.groups_, growth=growth or None)
    return LiveResult(outdir, tracks, model, growth, stats, stopped, rrd)


__all__ = ["LiveConfig", "LiveResult", "LiveStats", "run_live"]
