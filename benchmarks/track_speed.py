"""Frames per second of `track` beside a baseline commit's tracker, plain OpenCV and
AprilTag 3, on the same videos in one run.

Videos: a 720p and a 1080p render of six 6 cm AprilTag 36h11 markers at 1-2.5 m (H.264,
``--frames`` frames, made here in a temporary folder) and the five shipped
``videos/<scene>/video.mp4`` (720p, two to four markers).

Methods, each in its own worker process (imports and set-up not timed), each reading the
same file through the working tree's frame reader (``vision_artic.io.video``, decoding
in a background thread), so every method pays the same decoding:

- ``decode``: the frames alone, the ceiling;
- ``opencv``: the default ``cv2.aruco.ArucoDetector`` + ``cv2.solvePnPGeneric``
  (``SOLVEPNP_IPPE_SQUARE``) per marker;
- ``at3-d2``, ``at3-d1``: AprilTag 3 (``pupil_apriltags``, ``quad_decimate`` 2 and 1,
  as many threads as OpenCV uses) on the grey image undistorted by ``cv2.remap``, with
  its own pose estimate (tag size 1, translation scaled by the marker's size);
- ``baseline``: ``track_video`` of commit ``--baseline-ref`` (default
  :data:`BASELINE_REF`), exported by ``git archive`` (``common.export_tree``);
- ``ours``: ``track_video`` of the working tree (its default refinement, ``auto``: the
  outline's edge-line fit, and the marker's whole pattern aligned to the image only for
  small markers near head-on);
- ``edge``: the same with ``--refinement edge`` (the outline's fit alone, the default
  before ``auto``);
- ``pattern``: the same with ``--refinement pattern`` (the quad from the marker's whole
  pattern for every marker, ``vision_artic.tracking.align``).

Each figure is the best of ``--repeat`` runs; the runs are interleaved (every method on
every video, then again), so that load from other processes hits all alike. The load
average is printed before, after and at each repeat. A second table gives what each
method found: marker poses (OpenCV, AprilTag 3) and observations (the trackers, after
their reprojection and grazing-view cuts).

    python benchmarks/track_speed.py [--frames 90] [--repeat 3] [--baseline-ref REF|none]
        [--only 720p,cabinet,...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import IMPORT_FROM_ARGV1, REPO, TRACK_ANY_LAYOUT, export_tree, table  # noqa: E402
from measurements import Section, add_write_flag  # noqa: E402

#: The tracker before the detection-recall work (windows 5 and 25 px, no crops).
BASELINE_REF = "0874a99"
METHODS = ("decode", "opencv", "at3-d2", "at3-d1", "baseline", "ours", "edge", "pattern")
SCENES = ("cabinet", "garage_door", "microwave", "table_on_floor", "yard_stick")

#: A worker: ``python -c RUNNER CODE METHOD``; reads one JSON job a line on stdin (video,
#: calib, dictionary, sizes), answers one JSON line (seconds, frames, found).
RUNNER = IMPORT_FROM_ARGV1 + TRACK_ANY_LAYOUT + r"""
import json, logging, os, time
logging.basicConfig(level=logging.ERROR)
import cv2
import numpy as np
import vision_artic
from vision_artic.io.calibration import read_calibration
method = sys.argv[2]
print(json.dumps({"package": vision_artic.__file__}), flush=True)


def frames(path):
    from vision_artic.io.video import open_frames
    for _, _, image in open_frames(path):
        yield image


def ippe(corners, side, K, D):
    h = side / 2
    obj = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
    return cv2.solvePnPGeneric(obj, corners.reshape(4, 1, 2), K, D,
                               flags=cv2.SOLVEPNP_IPPE_SQUARE)[0]


def run(job):
    cam = read_calibration(job["calib"])
    K, D = cam.camera_matrix, cam.dist_coeffs
    sizes = {int(k): float(v) for k, v in job["sizes"].items()}
    found = 0
    if method in ("baseline", "ours", "edge", "pattern"):
        config = TrackConfig(dictionary=job["dictionary"], marker_sizes=sizes)
        if method in ("edge", "pattern"):
            config.detector = DetectorConfig(refinement=method)
        t = time.perf_counter()
        found = len(track_file(job["video"], cam, config))
        return time.perf_counter() - t, found
    if method == "opencv":
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, job["dictionary"]))
        det = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters())
        t = time.perf_counter()
        for image in frames(job["video"]):
            corners, ids, _ = det.detectMarkers(image)
            for c, m in zip(corners, np.asarray(ids).reshape(-1)):
                if int(m) in sizes:
                    found += bool(ippe(np.asarray(c, np.float64), sizes[int(m)], K, D))
        return time.perf_counter() - t, found
    if method.startswith("at3"):
        from pupil_apriltags import Detector
        mx, my = cv2.initUndistortRectifyMap(K, D, None, K, (cam.width, cam.height),
                                             cv2.CV_16SC2)
        det = Detector(families="tag36h11", nthreads=cv2.getNumThreads(),
                       quad_decimate=float(method[-1]))
        params = (K[0, 0], K[1, 1], K[0, 2], K[1, 2])
        t = time.perf_counter()
        for image in frames(job["video"]):
            gray = cv2.remap(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), mx, my,
                             cv2.INTER_LINEAR)
            for tag in det.detect(gray, estimate_tag_pose=True, camera_params=params,
                                  tag_size=1.0):
                if int(tag.tag_id) in sizes:
                    found += bool(np.all(np.isfinite(tag.pose_t * sizes[int(tag.tag_id)])))
        return time.perf_counter() - t, found
    t = time.perf_counter()
    for _ in frames(job["video"]):
        found += 1
    return time.perf_counter() - t, found


for line in sys.stdin:
    c0 = os.times()
    seconds, found = run(json.loads(line))
    c1 = os.times()
    print(json.dumps({"seconds": seconds, "cpu": c1.user + c1.system - c0.user - c0.system,
                      "found": found}), flush=True)
"""


class Worker:
    """One method's worker process, restarted when it dies (AprilTag 3's pose estimate
    now and then corrupts its heap and aborts the process)."""

    def __init__(self, method: str, code: Path, log: Path) -> None:
        self.method, self.code = method, code
        self.crashes = 0
        self.log = open(log, "a")  # the worker's stderr (AprilTag 3 writes its warnings)
        self._start()

    def _start(self) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-c", RUNNER, str(self.code), self.method],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log, text=True,
            env=dict(os.environ, PYTHONPATH=str(self.code)))
        first = self.proc.stdout.readline()
        if not first:
            self.log.flush()
            raise RuntimeError(f"{self.method}: the worker failed to start:\n"
                               f"{Path(self.log.name).read_text()}")
        package = Path(json.loads(first)["package"]).parent
        if package.resolve() != (self.code / "vision_artic").resolve():
            raise RuntimeError(f"{self.method}: imported {package} instead of {self.code}")

    def run(self, job: dict) -> dict | None:
        """The worker's answer to ``job``; None when the worker died on it."""
        self.proc.stdin.write(json.dumps(job) + "\n")
        self.proc.stdin.flush()
        line = self.proc.stdout.readline()
        if not line:
            self.proc.wait()
            self.crashes += 1
            self._start()
            return None
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait()
        self.log.close()


def _scene(i: int) -> list:
    """Frame ``i`` of the render: six (id, side m, cam_T_marker) at 1.0-2.5 m."""
    from scipy.spatial.transform import Rotation
    out = []
    for k in range(6):
        T = np.eye(4)
        T[:3, :3] = (Rotation.from_euler("x", 180, degrees=True) * Rotation.from_euler(
            "xyz", [20 * np.sin(i / 10 + k), 15, 3 * i], degrees=True)).as_matrix()
        T[:3, 3] = [((k % 3) - 1) * 0.35, ((k // 3) - 0.5) * 0.3, 1.0 + 0.3 * k]
        out.append((k + 1, 0.06, T))
    return out


def rendered_jobs(tmp: Path, n_frames: int) -> list[tuple[str, dict]]:
    """The 720p and 1080p renders (video and calibration written into ``tmp``)."""
    from vision_artic.io.calibration import write_calibration
    from vision_artic.io.mp4 import VideoWriter
    from vision_artic.render import Rasterizer, default_camera, render_markers_image
    jobs = []
    for w, h in ((1280, 720), (1920, 1080)):
        cam = default_camera().scaled(w, h)
        rast = Rasterizer(cam, 1)
        video, calib = tmp / f"render_{h}p.mp4", tmp / f"render_{h}p.yaml"
        with VideoWriter(video, w, h, 30) as vw:
            for i in range(n_frames):
                vw.write(render_markers_image(cam, _scene(i), supersample=1, noise=1.0,
                                              seed=i, rasterizer=rast))
        write_calibration(calib, cam.intrinsics)
        jobs.append((f"{h}p", {"video": str(video), "calib": str(calib),
                               "dictionary": "DICT_APRILTAG_36h11",
                               "sizes": {k: 0.06 for k in range(1, 7)}}))
    return jobs


def shipped_jobs() -> list[tuple[str, dict]]:
    """The shipped videos with their calibrations and marker sizes."""
    jobs = []
    for scene in SCENES:
        d = REPO / "videos" / scene
        if (d / "video.mp4").is_file():
            info = json.loads((d / "ground_truth.json").read_text())
            jobs.append((scene, {"video": str(d / "video.mp4"), "calib": str(d / "calib.yaml"),
                                 "dictionary": info["dictionary"],
                                 "sizes": info["marker_sizes"]}))
    return jobs


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=90, help="frames of each render")
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure (the best counts)")
    ap.add_argument("--baseline-ref", default=BASELINE_REF,
                    help=f"commit of the baseline tracker (default {BASELINE_REF}); none: skip")
    ap.add_argument("--only", default=None, help="comma-separated video names (720p, cabinet..)")
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("track_speed", args)
    methods = [m for m in METHODS if m != "baseline" or args.baseline_ref != "none"]
    code = {m: REPO for m in methods}
    if "baseline" in code:
        code["baseline"] = export_tree(args.baseline_ref)
    import cv2
    print(f"OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads, {os.cpu_count()} cpus; "
          f"load average before: {_load()}")
    with tempfile.TemporaryDirectory() as tmp:
        jobs = rendered_jobs(Path(tmp), args.frames) + shipped_jobs()
        if args.only:
            keep = args.only.split(",")
            jobs = [(n, j) for n, j in jobs if n in keep]
        if any(j["dictionary"] != "DICT_APRILTAG_36h11" for _, j in jobs):
            raise SystemExit("AprilTag 3 reads tag36h11 only: every video must use it")
        workers = {m: Worker(m, code[m], Path(tmp) / f"{m}.log") for m in methods}
        best: dict = {(n, m): 0.0 for n, _ in jobs for m in methods}
        cpu: dict = {(n, m): np.inf for n, _ in jobs for m in methods}
        found: dict = {}
        n_frames: dict = {}
        try:
            for rep in range(args.repeat):
                print(f"repeat {rep + 1}/{args.repeat}: load average {_load()}",
                      file=sys.stderr, flush=True)
                for name, job in jobs:
                    for m in methods:
                        res = workers[m].run(job)
                        if res is None:
                            continue
                        if m == "decode":
                            n_frames[name] = res["found"]
                        found[name, m] = res["found"]
                        best[name, m] = max(best[name, m], 1.0 / res["seconds"])
                        cpu[name, m] = min(cpu[name, m], res["cpu"])
        finally:
            for w in workers.values():
                w.close()
    rows, rows_cpu, rows_found = [], [], []
    for name, _ in jobs:
        n = n_frames[name]
        fps = {m: best[name, m] * n for m in methods}
        at3 = max(fps["at3-d2"], fps["at3-d1"])
        row = [name, n] + [f"{fps[m]:.1f}" if fps[m] else "crash" for m in methods]
        if "baseline" in fps:
            row.append(f"{fps['ours'] / fps['baseline']:.2f}")
        row.append(f"{fps['ours'] / at3:.2f}" if at3 else "-")
        rows.append(row)
        rows_cpu.append([name, n] + [f"{1000 * cpu[name, m] / n:.1f}" for m in methods])
        rows_found.append([name, n] + [found.get((name, m), "-") for m in methods[1:]])
    head = ["video", "frames", *methods]
    if "baseline" in methods:
        head.append("ours/baseline")
    print(f"frames per second, best of {args.repeat} interleaved runs "
          f"(baseline: {args.baseline_ref})")
    print(table(rows, head + ["ours/best at3"]))
    print("\nCPU milliseconds per frame, all threads, lowest of the runs (less sensitive to "
          "load than the frame rate)")
    print(table(rows_cpu, ["video", "frames", *methods]))
    print("\nfound: marker poses (opencv, at3) and tracked observations (baseline, ours, "
          "edge, pattern)")
    print(table(rows_found, ["video", "frames", *methods[1:]]))
    crashes = {m: w.crashes for m, w in workers.items() if w.crashes}
    if crashes:
        print(f"worker crashes (runs lost): {crashes}")
    print(f"load average after: {_load()}")
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
