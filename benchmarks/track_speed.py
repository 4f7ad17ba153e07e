"""Frames per second of `track` on 720p and 1080p videos, beside decoding alone and
decoding + default detection, in one run.

Renders a short H.264 video per resolution (six markers) into a temporary folder.

    python benchmarks/track_speed.py [--frames 90]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from vision_artic.render import Rasterizer, default_camera, render_markers_image
from vision_artic.render.video import VideoWriter
from vision_artic.track import TrackConfig, track_video


def _scene(i: int) -> list:
    from scipy.spatial.transform import Rotation
    out = []
    for k in range(6):
        T = np.eye(4)
        T[:3, :3] = (Rotation.from_euler("x", 180, degrees=True) * Rotation.from_euler(
            "xyz", [20 * np.sin(i / 10 + k), 15, 3 * i], degrees=True)).as_matrix()
        T[:3, 3] = [((k % 3) - 1) * 0.35, ((k // 3) - 0.5) * 0.3, 1.0 + 0.3 * k]
        out.append((k + 1, 0.06, T))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=90)
    args = ap.parse_args()
    print(f"cv2 threads: {cv2.getNumThreads()}")
    print(f"{'video':>6} {'decode':>8} {'dec+detect':>11} {'track':>8}  (frames per second)")
    with tempfile.TemporaryDirectory() as tmp:
        for w, h in ((1280, 720), (1920, 1080)):
            cam = default_camera().scaled(w, h)
            rast = Rasterizer(cam, 1)
            path = Path(tmp) / f"v{h}.mp4"
            with VideoWriter(path, w, h, 30) as vw:
                for i in range(args.frames):
                    vw.write(render_markers_image(cam, _scene(i), supersample=1, noise=1.0,
                                                  seed=i, rasterizer=rast))
            t = time.perf_counter()
            cap = cv2.VideoCapture(str(path))
            n = 0
            while cap.read()[0]:
                n += 1
            fps_dec = n / (time.perf_counter() - t)
            det = cv2.aruco.ArucoDetector(
                cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
            t = time.perf_counter()
            cap = cv2.VideoCapture(str(path))
            while True:
                ok, f = cap.read()
                if not ok:
                    break
                det.detectMarkers(f)
            fps_det = n / (time.perf_counter() - t)
            t = time.perf_counter()
            tracks = track_video(path, cam.intrinsics, TrackConfig(marker_size_m=0.06),
                                 progress=False)
            fps_track = n / (time.perf_counter() - t)
            print(f"{h:>5}p {fps_dec:8.1f} {fps_det:11.1f} {fps_track:8.1f}   "
                  f"({len(tracks)} observations, {n} frames)")


if __name__ == "__main__":
    main()
