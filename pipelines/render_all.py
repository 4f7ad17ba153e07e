"""Regenerate every shipped rendered file: ``python pipelines/render_all.py``.

Writes ``videos/<scene>/`` (video.mp4, tracks_gt.csv, ground_truth.json, calib.yaml) for
the shipped scenes (``SCENES``), ``calib/camera_720p.yaml``, ``calib/charuco_720p/view_XX.jpg`` and
``docs/table_on_floor_frame.png``. Everything is seeded; x264 runs with one thread, so
the same PyAV/x264 build gives byte-identical files (each file's SHA-256 is printed).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import time
from pathlib import Path

import cv2

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from vision_artic.cli.render import render_to_folder  # noqa: E402
from vision_artic.io.calibration import write_calibration  # noqa: E402
from vision_artic.io.images import write_images  # noqa: E402
from vision_artic.io.mp4 import read_video_frames  # noqa: E402
from vision_artic.render.camera import default_camera  # noqa: E402
from vision_artic.render.charuco import CharucoSpec, render_charuco_views  # noqa: E402
from vision_artic.render.settings import RenderSettings  # noqa: E402

#: (scene, seconds) of the shipped videos; 720p, 30 fps, seed 0.
SCENES = [("table_on_floor", 18.0), ("cabinet", 12.0), ("microwave", 12.0),
          ("garage_door", 12.0), ("yard_stick", 12.0), ("four_bar", 12.0),
          ("valve", 12.0), ("lamp_head", 12.0)]
#: Frame of the table demo shown in the README.
README_FRAME = 300


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", default=None,
                    help="scenes to render (default: all), plus 'calib' and 'docs'")
    ap.add_argument("--root", type=Path, default=ROOT, help="repository root")
    args = ap.parse_args(argv)
    want = set(args.only) if args.only else {s for s, _ in SCENES} | {"calib", "docs"}
    written: list[Path] = []
    for scene, seconds in SCENES:
        if scene not in want:
            continue
        t0 = time.time()
        st = RenderSettings(width=1280, height=720, fps=30.0, seconds=seconds, seed=0)
        paths = render_to_folder(scene, args.root / "videos" / scene, st)
        written += paths.values()
        print(f"{scene}: {st.n_frames} frames in {time.time() - t0:.0f} s, "
              f"{paths['video'].stat().st_size / 1e6:.2f} MB", flush=True)
    if "calib" in want:
        cam = default_camera(1280, 720, 30.0)
        write_calibration(args.root / "calib" / "camera_720p.yaml", cam.intrinsics)
        written.append(args.root / "calib" / "camera_720p.yaml")
        views, _ = render_charuco_views(cam, CharucoSpec(), n_views=18, seed=0)
        written += write_images(args.root / "calib" / "charuco_720p", views)
    if "docs" in want:
        frames = read_video_frames(args.root / "videos" / "table_on_floor" / "video.mp4")
        img = cv2.resize(frames[README_FRAME], (640, 360), interpolation=cv2.INTER_AREA)
        out = args.root / "docs" / "table_on_floor_frame.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(out), img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
        written.append(out)
    for p in written:
        print(hashlib.sha256(Path(p).read_bytes()).hexdigest()[:16], p.relative_to(args.root))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
