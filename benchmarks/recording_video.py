"""Size and time of the recording's video: what is kept, what is re-encoded to H.264.

    python benchmarks/recording_video.py [--seconds 30] [--crf 23] [--fast]

Builds 720p clips of ``--seconds`` at 30 fps in a temporary folder, as users have them
(OpenCV's default ``mp4v``, an MJPEG AVI as webcams write, a folder of PNG images, an
H.264 MP4), from the shipped rendered cabinet video (looped), the same with camera-like
sensor noise (Gaussian, sigma 2 grey levels: the hard case for a codec), and the real
hand-held ArUco video of tests/data/aruco_video (native, and scaled to 720p). Each row: what
:func:`vision_artic.recording.video.playable_video` does with it, its time, the size of
the video embedded in the recording, and the mean absolute difference to the source
frames (grey levels, 0..255; the 4:2:0 colour subsampling alone gives about 1.7 to 2.2
on these clips, measured at CRF 0).
"""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from measurements import Section  # noqa: E402

from benchmarks.common import parser, quiet, table  # noqa: E402
from vision_artic.io import h264  # noqa: E402
from vision_artic.io.video import open_frames  # noqa: E402
from vision_artic.recording import video as rv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RENDERED = ROOT / "videos" / "cabinet" / "video.mp4"
REAL = ROOT / "tests" / "data" / "aruco_video" / "sheet.avi"
FPS = 30.0
SIZE = (1280, 720)


def looped(path: Path, n: int, size: tuple[int, int], noise: float = 0.0,
           seed: int = 0) -> Iterator[np.ndarray]:
    """``n`` frames of ``path`` (looped, resized to ``size``), with Gaussian noise."""
    rng = np.random.default_rng(seed)
    frames = [img for _, _, img in open_frames(path)]
    for i in range(n):
        img = cv2.resize(frames[i % len(frames)], size, interpolation=cv2.INTER_AREA)
        if noise > 0:
            img = np.clip(img + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
        yield img


def write_opencv(path: Path, fourcc: str, frames: Iterator[np.ndarray]) -> Path:
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), FPS, SIZE)
    for img in frames:
        w.write(img)
    w.release()
    return path


def write_images(folder: Path, frames: Iterator[np.ndarray]) -> Path:
    folder.mkdir()
    for i, img in enumerate(frames):
        cv2.imwrite(str(folder / f"{i:05d}.png"), img)
    return folder


def write_h264(path: Path, frames: Iterator[np.ndarray]) -> Path:
    import av

    with av.open(str(path), "w") as c:
        s = c.add_stream("libx264", rate=int(FPS))
        s.width, s.height, s.pix_fmt = *SIZE, "yuv420p"
        for img in frames:
            c.mux(s.encode(av.VideoFrame.from_ndarray(img, format="bgr24")))
        c.mux(s.encode())
    return path


def mean_abs_diff(video: Path, source: Path, every: int = 30) -> float:
    """Mean absolute difference (grey levels) between ``video`` and ``source``, every
    ``every``-th frame."""
    a = open_frames(video)
    b = open_frames(source)
    diffs = [np.abs(x.astype(np.float32) - y[:x.shape[0], :x.shape[1]]).mean()
             for (i, _, x), (_, _, y) in zip(a, b, strict=False) if i % every == 0]
    return float(np.mean(diffs))


def main() -> int:
    ap = parser(__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="clip length (30)")
    ap.add_argument("--crf", type=int, default=h264.CRF, help=f"x264 CRF ({h264.CRF})")
    args = ap.parse_args()
    page = Section("recording_video", args)
    quiet()
    seconds = 5.0 if args.fast else args.seconds
    n = round(seconds * FPS)
    tag = f"{SIZE[0]}x{SIZE[1]}, {seconds:g} s"
    cases: list[tuple[str, str, Callable[[Path], Path]]] = [
        ("H.264 mp4 (PyAV)", f"rendered {tag}",
         lambda d: write_h264(d / "h264.mp4", looped(RENDERED, n, SIZE))),
        ("mp4v mp4 (OpenCV)", f"rendered {tag}",
         lambda d: write_opencv(d / "mp4v.mp4", "mp4v", looped(RENDERED, n, SIZE))),
        ("MJPEG avi", f"rendered {tag}",
         lambda d: write_opencv(d / "mjpeg.avi", "MJPG", looped(RENDERED, n, SIZE))),
        ("PNG folder", f"rendered {tag}",
         lambda d: write_images(d / "png", looped(RENDERED, n, SIZE))),
        ("mp4v mp4 (OpenCV)", f"rendered + noise {tag}",
         lambda d: write_opencv(d / "noisy.mp4", "mp4v", looped(RENDERED, n, SIZE, 2.0))),
        ("MJPEG avi", f"rendered + noise {tag}",
         lambda d: write_opencv(d / "noisy.avi", "MJPG", looped(RENDERED, n, SIZE, 2.0))),
    ]
    if REAL.is_file():
        cases += [
            ("mpeg4 avi (as is)", "real hand-held 640x480, 5 fps", lambda d: REAL),
            ("mp4v mp4 (OpenCV)", f"real hand-held scaled, {tag}",
             lambda d: write_opencv(d / "real.mp4", "mp4v", looped(REAL, n, SIZE))),
        ]
    rows = []
    for kind, content, make in cases:
        with tempfile.TemporaryDirectory(prefix="bench_video_") as d:
            d = Path(d)
            source = make(d)
            info = open_frames(source)
            frames, duration = len(info), len(info) / info.fps
            t0 = time.perf_counter()
            out = rv.playable_video(source, workdir=d / "work", crf=args.crf)
            dt = time.perf_counter() - t0
            kept = out == source
            rows.append([kind, content, frames, "kept" if kept else "H.264",
                         f"{dt:.1f}", f"{out.stat().st_size / 1e6:.2f}",
                         f"{out.stat().st_size / 1e6 * 30 / duration:.2f}",
                         "0" if kept else f"{mean_abs_diff(out, source):.2f}"])
            print(f"  done: {kind}, {content}", file=sys.stderr, flush=True)
    print(f"\nRecording video, x264 CRF {args.crf}, preset {h264.PRESET}, "
          f"key frame every {h264.KEYFRAME_INTERVAL_S:g} s\n")
    print(table(rows, ["input kind", "content", "frames", "video", "seconds", "MB",
                       "MB per 30 s", "mean abs diff"]))
    page.write()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
