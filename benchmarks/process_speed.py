"""Benchmark of `process` on the shipped videos: time per stage, frames per second, peak memory.

Each video runs in its own child process so that its peak resident memory is its own.

    python benchmarks/process_speed.py [--scenes table_on_floor,cabinet] [--growth]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from measurements import Section, add_write_flag

ROOT = Path(__file__).resolve().parents[1]
SCENES = ["table_on_floor", "cabinet", "microwave", "garage_door", "yard_stick"]

CHILD = r"""
import json, resource, sys, time
from pathlib import Path
import cv2
from vision_artic.io.calibration import read_calibration
from vision_artic.pipeline import DEFAULT_GROWTH, ProcessConfig, process_video
from vision_artic.core.track_config import TrackConfig
from vision_artic.sim.truth import compare_with_truth
video, calib, out, growth = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4] == "1"
gt = json.loads(Path(video).with_name("ground_truth.json").read_text())
sizes = {int(k): float(v) for k, v in gt["marker_sizes"].items()}
cap = cv2.VideoCapture(video); n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)); cap.release()
t0 = time.perf_counter()
config = ProcessConfig(track=TrackConfig(dictionary=gt["dictionary"], marker_sizes=sizes),
                       growth=DEFAULT_GROWTH if growth else (), progress=False)
res = process_video(video, read_calibration(calib), out, config)
total = time.perf_counter() - t0
print(json.dumps({"frames": n, "timings": res.timings, "total": total,
                  "ok": not compare_with_truth(res.model, gt),
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", default=",".join(SCENES))
    p.add_argument("--growth", action="store_true", help="also learn the growing models")
    add_write_flag(p)
    args = p.parse_args()
    page = Section("process_speed", args)
    print(f"load average {os.getloadavg()[0]:.1f}, {os.cpu_count()} cores")
    head = (f"{'video':<16}{'frames':>7}{'track s':>9}{'track fps':>10}{'group s':>9}"
            f"{'learn s':>9}{'growth s':>9}{'record s':>9}{'total s':>9}{'peak MB':>9}"
            f"{'truth':>7}")
    print(head)
    print("-" * len(head))
    for scene in args.scenes.split(","):
        video = ROOT / "videos" / scene / "video.mp4"
        with tempfile.TemporaryDirectory() as out:
            r = subprocess.run([sys.executable, "-c", CHILD, str(video),
                                str(ROOT / "calib" / "camera_720p.yaml"), out,
                                "1" if args.growth else "0"],
                               capture_output=True, text=True, check=False)
        if r.returncode != 0:
            print(f"{scene:<16} failed: {r.stderr.strip().splitlines()[-1:]}")
            continue
        d = json.loads(r.stdout.strip().splitlines()[-1])
        t = d["timings"]
        print(f"{scene:<16}{d['frames']:>7}{t['track']:>9.1f}{d['frames'] / t['track']:>10.1f}"
              f"{t['group']:>9.2f}{t['learn']:>9.1f}{t.get('growth', 0.0):>9.1f}"
              f"{t.get('record', 0.0):>9.2f}{d['total']:>9.1f}{d['peak_rss_mb']:>9.0f}"
              f"{'ok' if d['ok'] else 'WRONG':>7}")
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
