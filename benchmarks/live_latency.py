"""Benchmark of `vision-artic live` on the shipped 720p 30 fps videos paced with
--realtime: frames dropped, latency from a frame's arrival to its poses logged (median,
p90), and the interval between new models, with the stream sent to a local rerun gRPC
server (``rerun --save``, as a viewer would receive it) and with no viewer, side by side.

The issue's targets: no frame dropped, median latency under 50 ms, a new model at least
every 2 * S seconds (S = --update-every).

    python benchmarks/live_latency.py [--scenes cabinet,microwave] [--update-every 2] [--fast]
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import REPO, parser, quiet, table
from measurements import Section

from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.process_config import LiveConfig, ProcessConfig
from vision_artic.core.track_config import TrackConfig
from vision_artic.io.calibration import read_calibration
from vision_artic.live import run_live
from vision_artic.sim.truth import compare_with_truth

RERUN = Path(sys.executable).with_name("rerun")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _server(port: int, save: Path) -> subprocess.Popen:
    """``rerun --port P --save FILE``: a gRPC server writing what it receives."""
    proc = subprocess.Popen([str(RERUN), "--port", str(port), "--save", str(save)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    for _ in range(200):
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return proc
        time.sleep(0.05)
    raise RuntimeError("the rerun gRPC server did not start")


def _run(scene: str, viewer: str, update_every: float, workdir: Path) -> list:
    d = REPO / "videos" / scene
    gt = json.loads((d / "ground_truth.json").read_text())
    sizes = {int(k): float(v) for k, v in gt["marker_sizes"].items()}
    server, url = None, None
    if viewer == "grpc":
        port = _free_port()
        server = _server(port, workdir / f"{scene}_received.rrd")
        url = f"rerun+http://127.0.0.1:{port}/proxy"
    process = ProcessConfig(track=TrackConfig(dictionary=gt["dictionary"], marker_sizes=sizes),
                            learn=LearnConfig(progress=False), progress=False)
    config = LiveConfig(process, update_every_s=update_every, realtime=True,
                        viewer="connect" if url else "none", connect_url=url)
    try:
        res = run_live(str(d / "video.mp4"), read_calibration(REPO / "calib" / "camera_720p.yaml"),
                       workdir / f"{scene}_{viewer}", config, announce=lambda line: None)
    finally:
        if server is not None:
            os.killpg(server.pid, signal.SIGINT)
            server.wait(timeout=30)
    st = res.stats
    lat = 1e3 * np.asarray(st.latency_s)
    arrivals = np.asarray([0.0] + st.model_wall_s)
    gaps = np.diff(arrivals) if len(arrivals) > 1 else np.array([np.nan])
    ok = res.model is not None and not compare_with_truth(res.model, gt)
    return [scene, viewer, st.frames_read, st.frames_dropped, st.images_skipped,
            f"{np.median(lat):.1f}", f"{np.percentile(lat, 90):.1f}", len(st.model_wall_s),
            f"{gaps[0]:.1f}", f"{np.nanmax(gaps):.1f}", st.learns_skipped,
            "yes" if ok else "NO"]


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--scenes", default="cabinet,microwave",
                   help="shipped videos (comma-separated; default cabinet,microwave)")
    p.add_argument("--update-every", type=float, default=2.0, metavar="S")
    args = p.parse_args()
    page = Section("live_latency", args)
    quiet()
    scenes = ["microwave"] if args.fast else args.scenes.split(",")
    rows = []
    with tempfile.TemporaryDirectory(prefix="live_latency_") as tmp:
        for scene in scenes:
            for viewer in ("grpc", "none"):
                rows.append(_run(scene, viewer, args.update_every, Path(tmp)))
    print(f"live --realtime on the shipped 720p 30 fps videos, --update-every "
          f"{args.update_every:g} s (target: 0 dropped, median < 50 ms, max model interval "
          f"<= {2 * args.update_every:g} s)")
    print(table(rows, ["scene", "viewer", "frames", "dropped", "img skipped", "lat med ms",
                       "lat p90 ms", "models", "1st model s", "max gap s", "learns skipped",
                       "types ok"]))
    print(f"load average (1, 5, 15 min): {', '.join(f'{x:.1f}' for x in os.getloadavg())} "
          f"on {os.cpu_count()} cores")
    page.write()


if __name__ == "__main__":
    main()
