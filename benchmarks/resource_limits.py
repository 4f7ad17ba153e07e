"""Memory of long inputs: peak RSS of ``track``, ``track --rrd`` and ``process`` (with its
recording) on synthetic 1080p videos of growing length (it should stay flat: frames are
streamed, into the recording too; rows go to disk; ``process`` learns on a bounded sample
of the frames, so it is flat beyond that sample's size), this tree against a baseline
commit's code, and of
reading tracks files of growing row counts, up to 10 million rows (refused beyond
``MAX_TRACKS_ROWS`` with one line, in bounded memory, instead of an out-of-memory kill).

Each measurement runs in a child process; its peak RSS is the kernel's ``ru_maxrss``.
The videos are H.264 without B-frames (streamed into the recording as they are) or, with
``--codec mp4v``, OpenCV's default codec (re-encoded to H.264 for the recording first).
An H.264 video longer than :data:`SEGMENT_FRAMES` is that many frames encoded once and
repeated (its packets copied, timestamps shifted): encoding 1080p is slower than tracking
it. The slope of peak RSS over the longest lengths is extrapolated to 2 hours.

    python benchmarks/resource_limits.py [--fast] [--lengths N,N,...] [--codec h264|mp4v]
        [--baseline REF|none] [--commands track,track-rrd,process] [--no-tracks-files]
        [--max-frames COMMAND=N,...]

``--max-frames track-rrd=18000``: that command only on the lengths up to N frames (a long
length for the others only, where time is short).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import av
import cv2
import numpy as np
from common import IMPORT_FROM_ARGV1, export_tree, parser, table
from measurements import Section

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.io.calibration import write_calibration
from vision_artic.io.tracks import MAX_TRACKS_ROWS

W, H, FPS = 1920, 1080, 30.0
DICT = "DICT_4X4_50"
#: Bits per second of the synthetic H.264 videos: a camera's 1080p at 30 fps.
H264_BIT_RATE = 12_000_000
#: Frames encoded for the H.264 videos; longer ones repeat them (:func:`long_video`).
SEGMENT_FRAMES = 1800
#: The code before the tracks went to disk for the recording and ``process`` learned on
#: a bounded sample (the recording and the learner held every row).
BASELINE_REF = "cc3ef1e"

#: ``python -c CLI CODE ARGS...``: the command line of the package at CODE.
CLI = IMPORT_FROM_ARGV1 + r"""
from vision_artic.cli.main import main
sys.exit(main(sys.argv[2:]))
"""


def synthetic_frames(n_frames: int):
    """1080p BGR frames of two ArUco markers drifting over a grey, noisy background."""
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    tags = [cv2.aruco.generateImageMarker(d, i, 200) for i in (0, 1)]
    rng = np.random.default_rng(0)
    noise = [rng.integers(0, 20, (H, W, 3), dtype=np.uint8) for _ in range(8)]
    for i in range(n_frames):
        img = np.full((H, W, 3), 160, np.uint8) + noise[i % len(noise)]
        for k, tag in enumerate(tags):
            x = int(500 + 800 * k + 100 * np.sin(i / 40 + k))
            y = int(400 + 80 * np.cos(i / 50 + k))
            img[y - 40:y + 240, x - 40:x + 240] = 255
            img[y:y + 200, x:x + 200] = tag[:, :, None]
        yield img


def synthetic_video(path: Path, n_frames: int, codec: str = "h264") -> None:
    """:func:`synthetic_frames` as an MP4: H.264 without B-frames at :data:`H264_BIT_RATE`
    (PyAV), or OpenCV's mp4v."""
    if codec == "mp4v":
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (W, H))
        for img in synthetic_frames(n_frames):
            writer.write(img)
        writer.release()
        return
    with av.open(str(path), "w", format="mp4") as c:
        s = c.add_stream("libx264", rate=int(FPS))
        s.width, s.height, s.pix_fmt = W, H, "yuv420p"
        s.bit_rate = H264_BIT_RATE
        s.options = {"preset": "veryfast", "bf": "0"}
        for img in synthetic_frames(n_frames):
            c.mux(s.encode(av.VideoFrame.from_ndarray(img, format="bgr24")))
        c.mux(s.encode())


def long_video(path: Path, n_frames: int, segment: Path) -> None:
    """An MP4 of ``n_frames`` frames: the H.264 MP4 ``segment`` repeated (packets copied,
    timestamps shifted by the segment's length each time, no re-encoding)."""
    with av.open(str(path), "w", format="mp4") as out:
        s_out = None
        written, k = 0, 0
        while written < n_frames:
            with av.open(str(segment)) as inp:
                s_in = inp.streams.video[0]
                if s_out is None:
                    s_out = out.add_stream_from_template(s_in)
                step = int(round(1 / (FPS * s_in.time_base)))  # one frame, time-base units
                shift = k * SEGMENT_FRAMES * step
                for p in inp.demux(s_in):
                    if not p.size or written >= n_frames:
                        continue
                    p.pts, p.dts = p.pts + shift, p.dts + shift
                    p.stream = s_out
                    out.mux(p)
                    written += 1
            k += 1


def peak_rss(argv: list[str], timeout_s: float = 3600.0) -> tuple[int, float, float, str]:
    """(exit status, peak RSS in MB, wall seconds, last stderr line) of a child, killed
    after ``timeout_s`` seconds."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    timer = threading.Timer(timeout_s, proc.kill)
    timer.start()
    err = proc.stderr.read().decode(errors="replace")
    timer.cancel()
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


#: ``--commands`` names -> the command measured.
COMMANDS = {"track": "track", "track-rrd": "track --rrd", "process": "process"}


def video_rows(tmp: Path, lengths: list[int], codec: str, base: Path | None,
               commands: list[str], max_frames: dict[str, int] | None = None) -> list[list]:
    """Peak RSS of track, track --rrd and process per video length (this tree, then the
    baseline's code for the commands that write a recording); ``max_frames``: command
    name -> the longest length it is run on."""
    max_frames = max_frames or {}
    calib = str(tmp / "calib.yaml")
    common = ["--calib", calib, "--dict", DICT, "--marker-size", "0.05", "--no-progress"]
    rows = []
    # encoded once per machine (synthetic_frames is deterministic): reused between runs
    segment = Path(tempfile.gettempdir()) / f"vision_artic_resource_segment_{W}x{H}_" \
        f"{SEGMENT_FRAMES}.mp4"
    for n in lengths:
        wanted = {COMMANDS[c] for c in commands if n <= max_frames.get(c, n)}
        if not wanted:
            continue
        video = tmp / f"video_{n}.mp4"
        if codec == "h264" and n >= SEGMENT_FRAMES:
            if not segment.exists():
                synthetic_video(tmp / "segment.mp4", SEGMENT_FRAMES, codec)
                shutil.move(tmp / "segment.mp4", segment)
            long_video(video, n, segment)
        else:
            synthetic_video(video, n, codec)
        mb_video = video.stat().st_size / 1e6
        runs = [("track", ["track", str(video), "-o", str(tmp / "t.csv")], False),
                ("track --rrd", ["track", str(video), "-o", str(tmp / "t.csv"),
                                 "--rrd", str(tmp / "r.rrd")], True),
                ("process", ["process", str(video), "-o", str(tmp / "out")], True)]
        runs = [r for r in runs if r[0] in wanted]
        for what, args, records in runs:
            for code in [None] + ([base] if base is not None and records else []):
                argv = ([sys.executable, "-m", "vision_artic"] if code is None
                        else [sys.executable, "-c", CLI, str(code)]) + args + common
                status, mb, s, last = peak_rss(argv)
                rrd = tmp / ("out/recording.rrd" if what == "process" else "r.rrd")
                mb_rrd = rrd.stat().st_size / 1e6 if records and rrd.exists() else 0
                rows.append([what, "this tree" if code is None else "baseline", n,
                             f"{n / FPS / 60:.1f}", f"{mb_video:.0f}", status, f"{mb:.0f}",
                             f"{mb_rrd:.0f}" if records else "", f"{s:.0f}",
                             last[:60] if status else ""])
                print("measured:", *rows[-1], file=sys.stderr, flush=True)  # as it goes
                rrd.unlink(missing_ok=True)
                shutil.rmtree(tmp / "out", ignore_errors=True)
        video.unlink()
    return rows


def slopes(rows: list[list]) -> list[str]:
    """Per command of this tree: peak RSS's growth per 10 minutes of video between the two
    longest lengths, and the peak it extrapolates to at 2 hours."""
    out = []
    for what in dict.fromkeys(r[0] for r in rows):
        pts = sorted((float(r[3]), float(r[6])) for r in rows
                     if r[0] == what and r[1] == "this tree" and r[5] == 0)
        if len(pts) < 2 or pts[-1][0] <= pts[-2][0]:
            continue
        (m0, mb0), (m1, mb1) = pts[-2], pts[-1]
        per10 = (mb1 - mb0) / (m1 - m0) * 10
        at2h = mb1 + (mb1 - mb0) / (m1 - m0) * (120 - m1)
        out.append(f"{what}: {per10:+.1f} MB per 10 min of video between {m0:.0f} and "
                   f"{m1:.0f} min; 2 h {'measured' if m1 >= 120 else 'extrapolated'}: "
                   f"{at2h:.0f} MB")
    return out


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--lengths", default=None,
                   help="video lengths in frames, comma-separated (default 300,1800,7200; "
                        "--fast 150,600,1800)")
    p.add_argument("--codec", choices=("h264", "mp4v"), default="h264",
                   help="codec of the synthetic videos (default h264, no B-frames)")
    p.add_argument("--baseline", default=BASELINE_REF,
                   help=f"commit whose code is measured too (default {BASELINE_REF}; none: "
                        "skip)")
    p.add_argument("--commands", default=",".join(COMMANDS),
                   help="commands measured, comma-separated (default track,track-rrd,process)")
    p.add_argument("--no-tracks-files", action="store_true",
                   help="skip the tracks-file rows")
    p.add_argument("--max-frames", default="", metavar="COMMAND=N,...",
                   help="run these commands only on the lengths up to N frames")
    args = p.parse_args()
    page = Section("resource_limits", args)
    lengths = ([int(v) for v in args.lengths.split(",")] if args.lengths
               else [150, 600, 1800] if args.fast else [300, 1800, 7200])
    counts = [100_000, 1_000_000] if args.fast else [500_000, MAX_TRACKS_ROWS, 10_000_000]
    base = None if args.baseline == "none" else export_tree(args.baseline)
    with tempfile.TemporaryDirectory(prefix="resource_limits_") as tmp:
        tmp = Path(tmp)
        K = np.array([[1400.0, 0, W / 2], [0, 1400.0, H / 2], [0, 0, 1]])
        write_calibration(tmp / "calib.yaml", CameraIntrinsics(K, np.zeros(5), W, H, None))
        commands = [c.strip() for c in args.commands.split(",") if c.strip()]
        unknown = sorted(set(commands) - set(COMMANDS))
        if unknown:
            p.error(f"--commands: unknown {', '.join(unknown)} (known: {', '.join(COMMANDS)})")
        try:
            max_frames = {k.strip(): int(v) for k, v in
                          (item.split("=") for item in args.max_frames.split(",") if item)}
        except ValueError:
            p.error(f"--max-frames: cannot read {args.max_frames!r}; e.g. track-rrd=18000")
        rows = video_rows(tmp, lengths, args.codec, base, commands, max_frames)
        print(f"Peak RSS on synthetic {W}x{H} {args.codec} videos at {FPS:.0f} fps "
              f"(baseline: {args.baseline}; two markers in every frame):\n")
        print(table(rows, ["command", "code", "frames", "minutes", "video [MB]", "exit",
                           "peak RSS [MB]", ".rrd [MB]", "wall [s]", "stderr"]))
        print()
        for line in slopes(rows):
            print(line)
        if args.no_tracks_files:
            page.write()
            return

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
