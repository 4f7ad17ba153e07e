"""H.264 MP4 files for the recording: re-encoding what OpenCV reads, reading the samples.

rerun 0.41 plays an ``rr.VideoStream`` of H.264 samples (Annex B, no B-frames).
:func:`plays_as_is` says whether an MP4 already holds such a video; :func:`encode_h264`
re-encodes anything OpenCV reads (frame ``i`` at ``i / fps`` seconds on a 90 kHz clock);
:func:`h264_samples` reads an MP4's samples lazily, in Annex B framing.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import time
from collections.abc import Iterable, Iterator
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np

from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import atomic_path
from vision_artic.io.video import open_frames

log = logging.getLogger(__name__)

#: Codecs (PyAV/FFmpeg names) streamed from an MP4 without re-encoding.
PLAYABLE_CODECS = frozenset({"h264"})
#: H.264 pixel formats every H.264 decoder (browsers' included) plays: 8-bit 4:2:0.
PLAYABLE_H264_PIXEL_FORMATS = frozenset({"yuv420p", "yuvj420p"})
#: File name endings of MP4 files streamed as they are.
MP4_SUFFIXES = (".mp4", ".m4v")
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


def mp4_frame_count(path: str | os.PathLike) -> int:
    """Frames the MP4 ``path``'s header announces (0 when it does not say)."""
    with av.open(str(path)) as container:
        return int(container.streams.video[0].frames or 0)


def plays_as_is(path: Path) -> bool:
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
