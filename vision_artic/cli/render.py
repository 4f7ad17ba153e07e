"""`vision-artic render SCENE -o DIR`: a simulated object to a marker video + ground truth."""

from __future__ import annotations

import argparse
import logging
import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from vision_artic.render.settings import RenderSettings

log = logging.getLogger(__name__)


def add_parser(sub: argparse._SubParsersAction) -> None:
    from vision_artic.render.settings import RenderSettings

    d = RenderSettings()
    p = sub.add_parser(
        "render", help="render a simulated articulated object to a marker video",
        description="Render one of the simulator's scenes (microwave, cabinet, garage_door, "
                    "yard_stick, table_on_floor) to DIR/video.mp4 (H.264), "
                    "DIR/tracks_gt.csv (camera <- marker for every frame, with corners and "
                    "a 'visible' column), DIR/ground_truth.json and DIR/calib.yaml.")
    p.add_argument("scene", metavar="SCENE", help="scene name (the simulator's objects)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output folder")
    p.add_argument("--width", type=int, default=d.width,
                   help=f"image width, pixels ({d.width})")
    p.add_argument("--height", type=int, default=d.height,
                   help=f"image height, pixels ({d.height})")
    p.add_argument("--fps", type=float, default=d.fps, help=f"frame rate ({d.fps:g})")
    p.add_argument("--seconds", type=float, default=d.seconds, metavar="S",
                   help=f"video length, seconds ({d.seconds:g})")
    p.add_argument("--noise", type=float, default=d.noise, metavar="LEVEL",
                   help=f"sensor noise, std in 8-bit gray levels ({d.noise:g})")
    p.add_argument("--seed", type=int, default=d.seed,
                   help=f"seeds motion, scene and noise ({d.seed})")
    p.add_argument("--dict", dest="dictionary", default=d.dictionary, metavar="NAME",
                   help=f"cv2.aruco dictionary of the markers ({d.dictionary})")
    p.add_argument("--no-blur", action="store_false", dest="blur", default=d.blur,
                   help="no defocus nor motion blur")
    p.add_argument("--supersample", type=int, default=d.supersample, metavar="N",
                   help=f"samples per pixel along each axis ({d.supersample})")
    p.add_argument("--crf", type=int, default=d.crf,
                   help=f"x264 quality, lower is better ({d.crf})")
    p.add_argument("--fisheye", action="store_const", const="fisheye", dest="lens",
                   default=d.lens,
                   help="render through a wide fisheye (equidistant, about 120 degrees "
                        "across); DIR/calib.yaml is then an equidistant calibration")


def render_to_folder(scene: str, outdir: str | os.PathLike,
                     settings: RenderSettings | None = None,
                     progress: bool | None = None) -> dict[str, Path]:
    """Render a simulated scene to ``outdir`` (created): ``video.mp4`` (H.264),
    ``tracks_gt.csv``, ``ground_truth.json`` and ``calib.yaml``
    (:mod:`vision_artic.render.scene`). Nothing is written when a check fails.

    Returns the paths by kind: ``video``, ``tracks``, ``ground_truth``, ``calib``.
    """
    from vision_artic.io.calibration import write_calibration
    from vision_artic.io.mp4 import VideoWriter
    from vision_artic.io.tracks import write_tracks
    from vision_artic.io.truth import write_ground_truth
    from vision_artic.render.scene import scene_renderer
    from vision_artic.render.settings import RenderSettings

    st = settings or RenderSettings()
    renderer = scene_renderer(scene, st)
    outdir = Path(outdir)
    paths = {"video": outdir / "video.mp4", "tracks": outdir / "tracks_gt.csv",
             "ground_truth": outdir / "ground_truth.json", "calib": outdir / "calib.yaml"}
    with VideoWriter(paths["video"], st.width, st.height, st.fps, crf=st.crf) as writer:
        rendered = renderer.render(writer.write, progress)
    write_tracks(paths["tracks"], rendered.tracks)
    write_ground_truth(paths["ground_truth"], rendered.ground_truth)
    write_calibration(paths["calib"], rendered.intrinsics)
    log.info("rendered %s: %d frames to %s", scene, renderer.sim.n_frames, outdir)
    return paths


def run(args: argparse.Namespace) -> int:
    from vision_artic.render.settings import RenderSettings

    st = RenderSettings(width=args.width, height=args.height, fps=args.fps,
                        seconds=args.seconds, noise=args.noise, seed=args.seed,
                        dictionary=args.dictionary, blur=args.blur,
                        supersample=args.supersample, crf=args.crf, lens=args.lens)
    paths = render_to_folder(args.scene, args.output, st)
    for k, v in paths.items():
        print(f"{k}: {v}")
    return 0
