"""The end-to-end job: video -> tracks -> parts (super-markers) -> model (refined on the
markers' corners) -> recording.

Each stage's output is written as soon as the stage is done, atomically, so an
interrupted or failed run keeps what it already computed:
``OUTDIR/tracks.csv`` after tracking, ``OUTDIR/model.json`` after learning,
``OUTDIR/recording.rrd`` at the end.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from vision_artic.checks import distance_problem, marker_size_problem, moving_camera_problem
from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.grouping_config import GroupingConfig
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.model import KinematicModel
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.process_config import DEFAULT_GROWTH, ProcessConfig
from vision_artic.core.track_blocks import TrackBlocks
from vision_artic.core.track_config import TrackConfig
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import ensure_dir
from vision_artic.learning.bias_model import with_pose_errors
from vision_artic.learning.learn import learn
from vision_artic.parts import RigidPartGrouping, build_parts
from vision_artic.refine import ModelRefinement, refine_model
from vision_artic.tracking.frame_sample import FrameSample

log = logging.getLogger(__name__)




#: Sources already warned of a moving camera (``live`` builds its parts at every update).
_WARNED_MOVING: set[str] = set()


@dataclass
class ProcessResult:
    """What ``process`` produced, with the time spent in each stage (seconds).

    ``tracks`` are the rows grouped and learned from, unsmoothed (every row of a video of
    up to :data:`~vision_artic.tracking.frame_sample.MAX_FRAMES` frames, a sample of a
    longer one; all rows, smoothed, are in ``outdir/tracks.csv``);
    ``growth`` holds (last frame, model learned on the frames up to it) per growth step;
    ``n_frames`` the frames the input announced (None when it does not say);
    ``refinement`` what the joint-constrained refinement found per link (its parts'
    refined poses among them; None when ``ProcessConfig.refine`` is off); ``n_rows`` the
    rows written to ``tracks.csv``.
    """

    outdir: Path
    tracks: Tracks
    parts: PartTracks
    model: KinematicModel
    growth: list[tuple[int, KinematicModel]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)
    rrd_path: Path | None = None
    n_frames: int | None = None
    refinement: ModelRefinement | None = None
    n_rows: int = 0


def learn_growth(parts: PartTracks, learn_config: LearnConfig,
                 fractions: tuple[float, ...] = DEFAULT_GROWTH
                 ) -> list[tuple[int, KinematicModel]]:
    """Learn on the first 10%, 20%, ... of the frames; returns (last_frame, model) of each
    step that had enough frames."""
    last = max(int(f[-1]) for f in parts.frames.values() if len(f))
    out: list[tuple[int, KinematicModel]] = []
    for frac in fractions:
        cut = int(round(frac * last))
        sub = parts.truncated(cut)
        try:
            model = learn(sub, dataclasses.replace(learn_config, progress=False))
        except VisionArticError as exc:  # too few frames yet: nothing to show at this step
            log.info("growth step %.0f%% skipped: %s", 100 * frac, exc)
            continue
        out.append((cut, model))
    return out


def build_learnable_parts(tracks: Tracks, intrinsics: CameraIntrinsics,
                          track_config: TrackConfig, grouping_config: GroupingConfig, *,
                          static_camera: bool = False, source: str | None = None,
                          smooth: bool = False) -> tuple[RigidPartGrouping, PartTracks]:
    """The parts (super-markers) of video tracks, checked to be learnable.

    Parameters
    ----------
    tracks : Tracks
        ``cam_T_marker`` per marker per frame (metres).
    intrinsics : CameraIntrinsics
        The camera (joint PnP of each super-marker's corners).
    track_config : TrackConfig
        The tracker's settings (each marker's side, metres: ``size_of``).
    grouping_config : GroupingConfig
        The rigidity test.
    static_camera : bool
        The camera stood still: it becomes the part ``camera``, the model's root.
    source : str or None
        The parts' ``source`` (default: the tracks').
    smooth : bool
        Smooth each part's fused poses along its track (``fuse_part_poses(...,
        smooth=True)``); the grouping is found on ``tracks`` as they are, which should
        be the raw ones (the rigidity test measures their noise).

    Raises
    ------
    VisionArticError
        Fewer than two parts (naming ``--static-camera``) or too few frames to learn.
    """
    grouping, parts = build_parts(
        tracks, intrinsics=intrinsics,
        marker_sizes={m: track_config.size_of(m) for m in tracks.markers},
        config=grouping_config, smooth=smooth)
    parts.source = str(tracks.source) if source is None else source
    if static_camera:
        parts = parts.with_static_camera()
        problem = moving_camera_problem(parts)
        if problem and parts.source not in _WARNED_MOVING:  # once: live re-learns often
            _WARNED_MOVING.add(parts.source)
            log.warning("%s: %s", parts.source, problem)
    parts.check_learnable()
    return grouping, parts


def process_video(video: str | Path, intrinsics: CameraIntrinsics, outdir: str | Path,
                  config: ProcessConfig, *, write_recording: bool = True,
                  rrd_path: str | Path | None = None) -> ProcessResult:
    """Track, group, learn and record one video into ``outdir``.

    Parameters
    ----------
    video : path
        Video file, image folder or glob.
    intrinsics : CameraIntrinsics
        The calibrated camera.
    outdir : path
        Receives ``tracks.csv``, ``model.json`` and ``recording.rrd``.
    config : ProcessConfig
        Validated here, before anything runs.
    write_recording : bool
        Write the rerun recording (default ``outdir/recording.rrd``, or ``rrd_path``).
    """
    from vision_artic.io.tracks import TracksWriter
    from vision_artic.io.tracks_spill import TracksSpill
    from vision_artic.io.video import open_frames
    from vision_artic.tracking.track import EXTRA_COLUMNS, track_video

    config.validate()
    learn_config = dataclasses.replace(config.learn, progress=config.progress)
    outdir = Path(outdir)
    ensure_dir(outdir)
    timings: dict[str, float] = {}

    # with smoothing, the markers are grouped on the raw tracks (the rigidity test
    # measures their noise: on smoothed tracks the rendered cabinet's two body markers
    # were no longer grouped), then the fused part poses smoothed; the written tracks
    # are the tracker's smoothed ones
    kind = "images" if Path(video).is_dir() or any(c in str(video) for c in "*?[") \
        else "video"
    smooth = config.track.smoothing_for(kind) == "cv"
    t0 = time.perf_counter()
    # the rows go to tracks.csv and (for the recording) to a temporary file as they
    # are finished; a bounded sample of the raw ones is kept for grouping and learning
    writer = TracksWriter(outdir / "tracks.csv", EXTRA_COLUMNS)
    spill = TracksSpill() if write_recording else None
    sample = FrameSample()
    done = False

    def on_rows(t: Tracks) -> None:
        writer.write(t)
        if spill is not None:
            spill.append(t)
        if not smooth:
            sample.add(t)

    def keep_so_far(_: Tracks) -> None:  # Ctrl-C or a truncated video
        nonlocal done
        writer.commit()
        done = True
        log.warning("%s: stopped early; %d observations so far written to %s", video,
                    writer.rows, outdir / "tracks.csv")

    try:
        frames = open_frames(video, fps=config.track.fps)
        track_video(frames, intrinsics, config.track, progress=config.progress,
                    on_stop=keep_so_far, on_rows=on_rows, keep=False,
                    on_raw_rows=sample.add if smooth else None)
        writer.commit()
        done = True
        timings["track"] = time.perf_counter() - t0
        return _learn_and_record(video, intrinsics, outdir, config, learn_config, sample,
                                 spill, smooth, timings, frames.n_frames or None,
                                 writer.rows, rrd_path)
    finally:
        if not done:
            writer.abort()
        if spill is not None:
            spill.close()


def _learn_and_record(video: str | Path, intrinsics: CameraIntrinsics, outdir: Path,
                      config: ProcessConfig, learn_config: LearnConfig, sample: FrameSample,
                      spill: TrackBlocks | None, smooth: bool, timings: dict[str, float],
                      n_frames: int | None, n_rows: int, rrd_path: str | Path | None
                      ) -> ProcessResult:
    """:func:`process_video` after tracking: group, learn, refine, write the model and
    the recording (from ``spill``; none without it)."""
    from vision_artic.io.model_file import write_model

    raw = sample.tracks()
    if n_rows == 0:
        raise VisionArticError(f"{video}: no markers of {config.track.dictionary} were found "
                               "in any frame; check the dictionary and the video")
    if sample.thinned:
        log.warning("%s: %d frames; grouped and learned on %d of them, stretches of %d "
                    "consecutive frames spread over the whole video (memory stays bounded)",
                    video, sample.n_frames, sample.n_frames_kept, sample.chunk_frames)
    far = distance_problem(raw)
    if far:
        sizes = marker_size_problem([config.track.size_of(m) for m in raw.markers])
        if sizes:  # the marker size is in the wrong unit: no model in metres can come out
            raise VisionArticError(f"{video}: {far}; {sizes}; {outdir / 'tracks.csv'} is "
                                   "written, nothing was learned")
        log.warning("%s: %s", video, far)

    t0 = time.perf_counter()
    grouping, parts = build_learnable_parts(raw, intrinsics, config.track, config.grouping,
                                            static_camera=config.static_camera,
                                            source=str(video), smooth=smooth)
    timings["group"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    learn_config = with_pose_errors(learn_config, raw, intrinsics, config.track, parts)
    model = learn(parts, learn_config)
    timings["learn"] = time.perf_counter() - t0
    refinement = None
    if config.refine:
        t0 = time.perf_counter()
        refinement = refine_model(model, raw, parts, grouping.part_T_marker_,
                                  {m: config.track.size_of(m) for m in raw.markers},
                                  intrinsics)
        model = refinement.model
        timings["refine"] = time.perf_counter() - t0
    write_model(outdir / "model.json", model)

    growth_models: list[tuple[int, KinematicModel]] = []
    if config.growth:
        t0 = time.perf_counter()
        growth_models = learn_growth(parts, config.learn, config.growth)
        timings["growth"] = time.perf_counter() - t0

    if spill is not None:
        from vision_artic.recording.writer import write_process_recording

        t0 = time.perf_counter()
        rrd_path = Path(rrd_path) if rrd_path is not None else outdir / "recording.rrd"
        write_process_recording(rrd_path, video, intrinsics, spill, model, part_tracks=parts,
                                groups=grouping.groups_, growth=growth_models or None)
        timings["record"] = time.perf_counter() - t0
    return ProcessResult(outdir, raw, parts, model, growth_models, timings,
                         rrd_path if spill is not None else None, n_frames, refinement,
                         n_rows)
