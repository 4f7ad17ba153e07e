"""The video of a recording: a stream of H.264 samples, re-encoded when the input is not.

rerun 0.41 plays an ``rr.VideoStream`` of H.264 samples (Annex B, no B-frames). An MP4
holding such a video is streamed as it is (its samples rewritten from MP4's AVCC framing
to Annex B, not re-encoded); OpenCV's default ``mp4v`` (MPEG-4 Part 2), the MJPEG AVIs
webcams write, folders of images and H.264 with B-frames are first re-encoded by
:func:`playable_video` to an H.264 MP4 on disk, from whatever OpenCV reads (through
:func:`vision_artic.io.video.open_frames`, the tracker's own frame source), with PyAV.

Times
-----
The re-encoded video gives frame ``i`` the time the tracker gives it, ``i / fps``
seconds, with ``fps`` the video header's frame rate (30 for images,
:data:`vision_artic.io.video.DEFAULT_IMAGE_FPS`), on a 90 kHz clock. :func:`log_video`
puts the sample of frame ``i`` at sequence ``i`` of the ``frame`` timeline and at
``frame_times`` (the tracks' times, when given) or the video's own timestamps on the
``time`` timeline.

Where the video lives
---------------------
Embedded: the samples are inside the .rrd, so a recording is one self-contained file
that can be moved, mailed or opened in a web viewer. They are sent to the recording's
sink :data:`SAMPLES_PER_SEND` at a time while the MP4 is read, so memory does not grow
with the video's length (an ``rr.AssetVideo`` would hold the whole file in memory).
"""

from __future__ import annotations

import contextlib
import glob
import itertools
import logging
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np
import rerun as rr

from vision_artic.errors import VisionArticError
from vision_artic.io.h264 import CRF, encode_h264, h264_samples, mp4_frame_count, plays_as_is
from vision_artic.io.rrd_file import flush_rrd
from vision_artic.recording import schema

log = logging.getLogger(__name__)

#: Entity path of the video asset and its frame references (the pinhole's entity).
VIDEO_ENTITY = schema.IMAGE
#: Video samples (one a frame) per ``send_columns`` to the recording: what is held at once.
SAMPLES_PER_SEND = 30
FrameTimes = np.ndarray | Callable[[np.ndarray], np.ndarray | None]


def playable_video(source: str | os.PathLike, *, workdir: str | os.PathLike, crf: int = CRF
                   ) -> Path | None:
    """An H.264 MP4 of ``source`` that streams to rerun 0.41: the original, or a copy.

    Parameters
    ----------
    source : str or path
        A video file, a folder of images or a glob pattern of images, as
        :func:`vision_artic.io.video.open_frames` takes.
    workdir : str or path
        Folder for the re-encoded copy, ``<source name>.h264.mp4`` (written atomically, replacing
        an older one); created when missing; unused when the original plays.
    crf : int
        x264 constant rate factor of the re-encoding (see :data:`vision_artic.io.h264.CRF`).

    Returns
    -------
    Path or None
        ``source`` itself when it is an MP4 of H.264 (8-bit 4:2:0, no B-frames) with as
        many frames as OpenCV announces; else the re-encoded copy;
        None (with a warning) when OpenCV reads no frame of it.

    Raises
    ------
    VisionArticError
        ``source`` is no file, folder or image pattern.
    """
    src = _check_source(source)
    if plays_as_is(src):
        return src
    name = re.sub(r"[^\w.-]+", "_", src.stem).strip("_") or "video"  # a glob's "*" too
    out = Path(workdir) / f"{name}.h264.mp4"
    return out if encode_h264(src, out, crf=crf) > 0 else None


def log_video(rec: rr.RecordingStream, source: str | os.PathLike, *,
              frame_times: FrameTimes | None = None,
              workdir: str | os.PathLike | None = None) -> np.ndarray | None:
    """Log the video of ``source`` as an H.264 video stream, one sample per frame.

    The codec goes to ``camera/image``, static; the samples (of the original file when
    it plays as it is, else of an H.264 re-encoding, see :func:`playable_video`) to the
    same entity, frame ``i`` at sequence ``i`` of the ``frame`` timeline and at its time
    on the ``time`` timeline (duration, seconds), :data:`SAMPLES_PER_SEND` at a time.

    Parameters
    ----------
    rec : rr.RecordingStream
        The recording.
    source : str or path
        A video file, a folder of images or a glob pattern of images.
    frame_times : ndarray of shape (n_frames,), callable or None
        Seconds of frames ``0 .. n_frames - 1`` on the ``time`` timeline, or a function
        from frame indices to seconds that may return None (the recording writer's
        clock). None (or a function returning None): the video's own timestamps.
    workdir : str or path or None
        Where the re-encoded copy is kept; None: a temporary folder, removed afterwards
        (the samples are embedded in the recording either way).

    Returns
    -------
    ndarray of int64 or None
        Timestamps of the video's frames in nanoseconds (the re-encoded video's frame
        ``i`` at ``i / fps`` seconds), or None (with a warning) when there is no frame to
        show: the rest of the recording can still be written.

    Raises
    ------
    VisionArticError
        ``source`` is no file, folder or image pattern, or ``frame_times`` has the wrong
        length.
    """
    with contextlib.ExitStack() as stack:
        if workdir is None:
            workdir = stack.enter_context(tempfile.TemporaryDirectory(prefix="vision_artic_"))
        path = playable_video(source, workdir=workdir)
        if path is None:
            return None
        return _log_samples(rec, path, frame_times, source)


def _log_samples(rec: rr.RecordingStream, path: Path, frame_times: FrameTimes | None,
                 source: object) -> np.ndarray | None:
    """Stream the samples of the H.264 MP4 ``path`` into ``rec``; their timestamps (ns)."""
    if frame_times is not None and not callable(frame_times):
        n_header = mp4_frame_count(path)
        if n_header:  # fail before anything is sent when the MP4 says how many
            _times(frame_times, np.arange(n_header), source)
    rec.log(VIDEO_ENTITY, rr.VideoStream(codec=rr.VideoCodec.H264), static=True)
    stamps: list[np.ndarray] = []
    n = 0
    for block in _batched(h264_samples(path), SAMPLES_PER_SEND):
        samples, ts, keys = zip(*block, strict=True)
        ts = np.asarray(ts, dtype=np.int64)
        frames = np.arange(n, n + len(block))
        t = _times(frame_times, frames, source, partial=True)
        rec.send_columns(VIDEO_ENTITY,
                         indexes=[rr.TimeColumn(schema.FRAME_TIMELINE, sequence=frames),
                                  rr.TimeColumn(schema.TIME_TIMELINE,
                                                duration=ts * 1e-9 if t is None else t)],
                         columns=rr.VideoStream.columns(sample=list(samples),
                                                        is_keyframe=list(keys)))
        flush_rrd(rec)  # wait until the block is in the file: its sink's queue has no bound
        stamps.append(ts)
        n += len(block)
    if n == 0:
        log.warning("%s: no video sample in %s; the recording holds no video", source, path)
        return None
    _times(frame_times, np.arange(n), source)  # the whole length, once known
    return np.concatenate(stamps)


# --------------------------------------------------------------------------- helpers


def _check_source(source: str | os.PathLike) -> Path:
    src = Path(source)
    if not (src.exists() or glob.has_magic(str(source))):
        raise VisionArticError(
            f"{source}: video file not found (nor a folder or image pattern)")
    return src


def _batched(items: Iterable, n: int) -> Iterator[tuple]:
    """Tuples of ``n`` consecutive items (the last one shorter); itertools.batched of 3.12."""
    it = iter(items)
    while block := tuple(itertools.islice(it, n)):
        yield block


def _times(frame_times: FrameTimes | None, frames: np.ndarray, source: object, *,
           partial: bool = False) -> np.ndarray | None:
    """Seconds of ``frames`` from ``frame_times`` (None: the video's own); an array must
    hold one time per frame of the video (with ``partial``: at least up to ``frames``)."""
    if callable(frame_times):
        t = frame_times(frames)
    elif frame_times is not None and partial:
        t = np.asarray(frame_times)[frames] if len(frame_times) >= frames[-1] + 1 else None
        if t is None:
            raise VisionArticError(f"{source}: frame_times holds {len(frame_times)} times "
                                   f"for a video of more than {frames[-1]} frames")
    else:
        t = frame_times
    if t is None:
        return None
    t = np.asarray(t, dtype=np.float64)
    if t.shape != frames.shape:
        raise VisionArticError(f"{source}: frame_times holds {t.size} times for a video of "
                               f"{len(frames)} frames")
    return t


__all__ = ["encode_h264", "h264_samples", "log_video", "playable_video"]
