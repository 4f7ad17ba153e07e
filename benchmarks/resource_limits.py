"""Memory of long inputs: peak RSS of ``track`` on synthetic 1080p videos of growing length
(it should stay flat: frames are streamed), and of reading tracks files of growing row
counts, up to 10 million rows (refused beyond ``MAX_TRACKS_ROWS`` with one line, in
bounded memory, instead of an out-of-memory kill).

Each measurement runs in a child process; its peak RSS is the kernel's ``ru_maxrss``.

    python benchmarks/resource_limits.py [--fast]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from common import parser, table
from measurements import Section

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.io.calibration import write_calibration
from vision_artic.io.tracks import MAX_TRACKS_ROWS

W, H, FPS = 1920, 1080, 30.0
DICT = "DICT_4X4_50"


def synthetic_video(path: Path, n_frames: int) -> None:
    """A 1080p mp4v video of two ArUco markers drifting over a grey, noisy background."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    tags = [cv2.aruco.generateImageMarker(d, i, 200) for i in (0, 1)]
    rng = np.random.default_rng(0)
    noise = [rng.integers(0, 20, (H, W, 3), dtype=np.uint8) for _ in range(8)]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (W, H))
    for i in range(n_frames):
        img = np.full((H, W, 3), 160, np.uint8) + noise[i % len(noise)]
        for k, tag in enumerate(tags):
            x = int(500 + 800 * k + 100 * np.sin(i / 40 + k))
            y = int(400 + 80 * np.cos(i / 50 + k))
            img[y - 40:y + 240, x - 40:x + 240] = 255
            img[y:y + 200, x:x + 200] = tag[:, :, None]
        writer.write(img)
    writer.release()


def peak_rss(argv: list[str]) -> tuple[int, float, float, str]:
    """(exit status, peak RSS in MB, wall seconds, last stderr line) of a child."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = proc.stderr.read().decode(errors="replace")
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    last = err.strip().splitlines()[-1] if err.strip() else ""
    return proc.returncode, usage.ru_maxrss / 1024, time.perf_counter() - t0, last


def tracks_file(path: Path, n_rows: int) -> None:
    """``n_rows`` rows of 4 markers (the contract's 10 columns), written in blocks."""
    rng = np.random.default_rng(1)
    poses = [",".join(f"{v:.6f}" for v in (*rng.normal(0, 0.3, 3), 0, 0, 0, 1))
             for _ in range(4)]
    with open(path, "w") as fh:
        fh.write("frame,time,marker,tx,ty,tz,qx,qy,qz,qw\n")
        block = 400_000
        for start in range(0, n_rows, block):
            rows = range(start, min(start + block, n_rows))
            fh.write("".join(f"{r // 4},{r // 4 / FPS:.6f},{r % 4},{poses[r % 4]}\n"
                             for r in rows))


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    args = p.parse_args()
    page = Section("resource_limits", args)
    lengths = [150, 300, 600] if args.fast else [600, 1800, 3600]
    counts = [100_000, 1_000_000] if args.fast else [500_000, MAX_TRACKS_ROWS, 10_000_000]
    with tempfile.TemporaryDirectory(prefix="resource_limits_") as tmp:
        tmp = Path(tmp)
        K = np.array([[1400.0, 0, W / 2], [0, 1400.0, H / 2], [0, 0, 1]])
        write_calibration(tmp / "calib.yaml", CameraIntrinsics(K, np.zeros(5), W, H, None))
        rows = []
        for n in lengths:
            video = tmp / f"video_{n}.mp4"
            synthetic_video(video, n)
            for rrd in (False, True):
                argv = [sys.executable, "-m", "vision_artic", "track", str(video), "--calib",
                        str(tmp / "calib.yaml"), "--dict", DICT, "--marker-size", "0.05",
                        "-o", str(tmp / "t.csv"), "--no-progress"]
                if rrd:
                    argv += ["--rrd", str(tmp / "r.rrd")]
                code, mb, s, _ = peak_rss(argv)
                rows.append([f"track{' --rrd' if rrd else ''}", n, f"{n / FPS / 60:.1f}", code,
                             f"{mb:.0f}", f"{s:.0f}"])
            video.unlink()
        print(f"Peak RSS of track on synthetic {W}x{H} videos (frames streamed):\n")
        print(table(rows, ["command", "frames", "minutes", "exit", "peak RSS [MB]", "wall [s]"]))

        rows = []
        for n in counts:
            f = tmp / f"tracks_{n}.csv"
            tracks_file(f, n)
            size = f.stat().st_size / 1e6
            code, mb, s, last = peak_rss(
                [sys.executable, "-c", "import sys; from vision_artic.io.tracks import "
                 "read_tracks; read_tracks(sys.argv[1])", str(f)]
                if n <= MAX_TRACKS_ROWS else
                [sys.executable, "-m", "vision_artic", "learn", str(f), "-o",
                 str(tmp / "m.json"), "--no-progress"])
            what = "read_tracks" if n <= MAX_TRACKS_ROWS else "learn"
            rows.append([what, f"{n:,}", f"{size:.0f}", code, f"{mb:.0f}", f"{s:.0f}",
                         last[:90]])
            f.unlink()
        print(f"\nTracks files (limit {MAX_TRACKS_ROWS:,} rows):\n")
        print(table(rows, ["run", "rows", "MB", "exit", "peak RSS [MB]", "wall [s]",
                           "stderr (last line)"]))
    page.write()


if __name__ == "__main__":
    main()
