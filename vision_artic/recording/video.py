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
import time
from collections.abc import Callable, Iterable, Iterator
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np
import rerun as rr

from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import atomic_path
from vision_artic.io.video import open_frames
from vision_artic.recording import schema

log = logging.getLogger(__name__)

#: Entity path of the video asset and its frame references (the pinhole's entity).
VIDEO_ENTITY = schema.IMAGE
#: Codecs (PyAV/FFmpeg names) streamed from an MP4 without re-encoding.
PLAYABLE_CODECS = frozenset({"h264"})
#: H.264 pixel formats every H.264 decoder (browsers' included) plays: 8-bit 4:2:0.
PLAYABLE_H264_PIXEL_FORMATS = frozenset({"yuv420p", "yuvj420p"})
#: File name endings of MP4 files streamed as they are.
MP4_SUFFIXES = (".mp4", ".m4v")
#: Video samples (one a frame) per ``send_columns`` to the recording: what is held at once.
SAMPLES_PER_SEND = 30
#: x264 constant rate factor of the re-encoding (0 lossless .. 51; 23 is x264's default,
#: visually close to the source; each +6 roughly halves the size).
CRF = 23
#: Bit-rate cap of the re-encoding, bits per second per pixel of the frame, whatever the
#: frame rate (capped CRF: x264 spends fewer bits than the CRF asks where it must, on
#: noisy or fast-moving footage). 3 is 2.8 Mbit/s at 1280x720: at most about 10.4 MB for
#: 30 s.
MAX_BITS_PER_PIXEL_SECOND = 3.0
#: Seconds of the cap's rate the encoder may spend ahead (the rate-control buffer).
VBV_BUFFER_S = 2.0
#: x264 speed preset of the re-encoding.
PRESET = "veryfast"
#: Seconds between key frames: seeking on the timeline decodes from the key frame before.
KEYFRAME_INTERVAL_S = 1.0
#: Time base of the re-encoded video's timestamps, seconds per tick (90 kHz, exact for
#: 24, 25, 30, 50, 60 fps and their NTSC variants).
TIME_BASE = Fraction(1, 90_000)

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
        x264 constant rate factor of the re-encoding (see :data:`CRF`).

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
    if _plays_as_is(src):
        return src
    name = re.sub(r"[^\w.-]+", "_", src.stem).strip("_") or "video"  # a glob's "*" too
    out = Path(workdir) / f"{name}.h264.mp4"
    return out if encode_h264(src, out, crf=crf) > 0 else None


def encode_h264(source: str | os.PathLike, out_path: str | os.PathLike, *, crf: int = CRF
                ) -> int:
    """Re-encode every frame OpenCV reads from ``source`` to an H.264 MP4 at ``out_path``.

    Frame ``i`` gets the timestamp ``i / fps`` seconds (see the module's docstring).
    Frames of odd width or height are padded by one pixel at the right or bottom (4:2:0
    needs even sizes), so pixel coordinates are unchanged. ``out_path`` is written
    atomically and only when at least one frame was read.

    Returns
    -------
    int
        Number of frames written; 0 (with a warning, no file) when OpenCV read none.
        A source that stops early (truncated file, a frame of another size) keeps the
        frames before, with a warning.
    """
    t0 = time.perf_counter()
    try:
        source_frames = open_frames(source)
    except VisionArticError as exc:
        log.warning("%s; the recording holds no video", exc)
        return 0
    fps = source_frames.fps
    ticks_per_frame = 1 / (TIME_BASE * Fraction(fps).limit_denominator(100_000))
    with contextlib.closing(_frames_until_error(source_frames)) as frames:
        first = next(frames, None)
        if first is None:
            log.warning("%s: OpenCV reads no frame; the recording holds no video", source)
            return 0
        size = first[2].shape[:2]
        n = 0
        with atomic_path(out_path, suffix=".mp4") as tmp, \
                av.open(str(tmp), "w", format="mp4") as container:
            stream = _h264_stream(container, size[1], size[0], fps, crf)
            for i, _, bgr in itertools.chain([first], frames):
                if bgr.shape[:2] != size:
                    log.warning("%s: frame %d is %dx%d, not %dx%d like the frames before; "
                                "the recording's video stops there", source, i,
                                bgr.shape[1], bgr.shape[0], size[1], size[0])
                    break
                frame = av.VideoFrame.from_ndarray(_even(bgr), format="bgr24")
                frame.pts = round(i * ticks_per_frame)
                frame.time_base = TIME_BASE
                container.mux(stream.encode(frame))
                n += 1
            container.mux(stream.encode())
    log.info("%s: re-encoded %d frames to H.264 (%s) in %.1f s", source, n, out_path,
             time.perf_counter() - t0)
    return n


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


def h264_samples(path: str | os.PathLike) -> Iterator[tuple[bytes, int, bool]]:
    """The frames of the H.264 MP4 ``path`` as rerun's video samples, in order, read lazily.

    Yields
    ------
    (bytes, int, bool)
        One frame's sample (Annex B: start codes, the parameter sets before each key
        frame), its presentation time (nanoseconds) and whether it is a key frame. A
        file that cannot be read on ends them, with a warning.
    """
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        bsf = av.bitstream.BitStreamFilterContext("h264_mp4toannexb", stream)
        tb = stream.time_base
        packets = (p for p in container.demux(stream) if p.size)
        try:
            for packet in itertools.chain(packets, [None]):
                for out in bsf.filter(packet):
                    yield bytes(out), round(float(out.pts * tb) * 1e9), bool(out.is_keyframe)
        except av.FFmpegError:
            log.warning("%s: cannot be read on; the recording's video keeps the frames "
                        "before", path)


def _log_samples(rec: rr.RecordingStream, path: Path, frame_times: FrameTimes | None,
                 source: object) -> np.ndarray | None:
    """Stream the samples of the H.264 MP4 ``path`` into ``rec``; their timestamps (ns)."""
    if frame_times is not None and not callable(frame_times):
        with av.open(str(path)) as container:
            n_header = container.streams.video[0].frames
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
        rec.flush()  # wait until the block is in the file: its sink's queue has no bound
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


def _plays_as_is(path: Path) -> bool:
    """Whether ``path`` streams to rerun as it is: an MP4 of 8-bit 4:2:0 H.264 without
    B-frames holding as many frames as OpenCV reads."""
    if not (path.is_file() and path.suffix.lower() in MP4_SUFFIXES):
        return False
    try:
        with av.open(str(path)) as container:
            if not container.streams.video:
                return False
            stream = container.streams.video[0]
            ctx = stream.codec_context
            codec, pix_fmt, b_frames, n_mp4 = (ctx.name, ctx.pix_fmt, ctx.has_b_frames,
                                               stream.frames)
    except av.FFmpegError:
        return False
    if codec not in PLAYABLE_CODECS or pix_fmt not in PLAYABLE_H264_PIXEL_FORMATS \
            or b_frames:
        log.info("%s: %s (%s%s) is not streamed as it is; re-encoding to H.264", path, codec,
                 pix_fmt, ", B-frames" if b_frames else "")
        return False
    n_opencv = len(open_frames(path))
    if n_mp4 != n_opencv:
        log.warning("%s: the MP4 holds %d frames, OpenCV reads %d; re-encoding to H.264 so "
                    "that the video's frames match the tracks'", path, n_mp4, n_opencv)
        return False
    return True


def _h264_stream(container: av.container.OutputContainer, width: int, height: int,
                 fps: float, crf: int) -> av.video.stream.VideoStream:
    stream = container.add_stream("libx264", rate=Fraction(fps).limit_denominator(100_000))
    stream.width, stream.height = width + width % 2, height + height % 2
    stream.pix_fmt = "yuv420p"
    stream.time_base = TIME_BASE
    ctx = stream.codec_context
    ctx.time_base = TIME_BASE
    ctx.gop_size = max(1, round(KEYFRAME_INTERVAL_S * fps))
    ctx.max_b_frames = 0  # decode order = presentation order: the simplest stream to seek
    max_rate = round(MAX_BITS_PER_PIXEL_SECOND * stream.width * stream.height)
    stream.options = {"crf": str(crf), "preset": PRESET, "maxrate": str(max_rate),
                      "bufsize": str(round(VBV_BUFFER_S * max_rate))}
    return stream


def _even(bgr: np.ndarray) -> np.ndarray:
    """``bgr`` padded by replicating its last column / row to an even width and height."""
    h, w = bgr.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return bgr
    return cv2.copyMakeBorder(bgr, 0, h % 2, 0, w % 2, cv2.BORDER_REPLICATE)


def _frames_until_error(frames: Iterable[tuple[int, float, np.ndarray]]
                        ) -> Iterator[tuple[int, float, np.ndarray]]:
    """The frames of ``frames``; a read error ends them with a warning instead."""
    try:
        yield from frames
    except VisionArticError as exc:
        log.warning("%s; the recording's video keeps the frames before", exc)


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
