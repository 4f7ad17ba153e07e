"""Shared runner of the per-video pipelines: process one shipped video end to end.

Each ``pipelines/<scene>.py`` calls :func:`main` with its scene name. The shipped video
lives in ``videos/<scene>/video.mp4`` with its ground truth beside it; the camera is
``calib/camera_720p.yaml``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # run from a checkout without installing, too


def _marker_sizes(gt: dict) -> tuple[float, dict[int, float]]:
    sizes = {int(m["id"]): float(m["size_m"]) for m in gt.get("markers", [])}
    default = float(next(iter(sizes.values()))) if sizes else 0.06
    return default, sizes


def main(scene: str, argv: list[str] | None = None, growth: bool = False) -> int:
    """Run the pipeline of one shipped scene; exit status 0 when it matches the truth."""
    from vision_artic.core.process_config import DEFAULT_GROWTH, ProcessConfig
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.errors import VisionArticError
    from vision_artic.io.calibration import read_calibration
    from vision_artic.pipeline import process_video
    from vision_artic.report import growth_text, link_motion_text
    from vision_artic.sim.truth import compare_with_truth

    p = argparse.ArgumentParser(description=f"Process the shipped {scene} video end to end.")
    p.add_argument("-o", "--outdir", default=str(ROOT / "out" / scene),
                   help=f"output folder (default out/{scene})")
    p.add_argument("--video", default=str(ROOT / "videos" / scene / "video.mp4"))
    p.add_argument("--calib", default=str(ROOT / "calib" / "camera_720p.yaml"))
    p.add_argument("--no-recording", action="store_true", help="skip the .rrd")
    args = p.parse_args(argv)
    gt_path = Path(args.video).with_name("ground_truth.json")
    try:
        gt = json.loads(gt_path.read_text()) if gt_path.is_file() else None
        default_size, sizes = _marker_sizes(gt or {})
        dictionary = (gt or {}).get("dictionary", TrackConfig.dictionary)
        intr = read_calibration(args.calib)
        config = ProcessConfig(
            track=TrackConfig(dictionary=dictionary, marker_size_m=default_size,
                              marker_sizes=sizes),
            growth=DEFAULT_GROWTH if growth else ())
        res = process_video(args.video, intr, args.outdir, config,
                            write_recording=not args.no_recording)
    except VisionArticError as exc:
        print(f"{scene}: error: {exc}", file=sys.stderr)
        return 2
    print(f"{scene}: {res.n_rows} marker observations, {len(res.parts.ids)} parts")
    for pid in res.parts.ids:
        print(f"  part {pid}: markers {res.parts.markers[pid]}")
    for lk in res.model.links:
        print(f"  link {lk.parent} -> {lk.child}: {lk.type} (dof {lk.dof}"
              f"{', closes a loop' if lk.loop else ''}) {link_motion_text(lk)}, "
              f"cost {lk.cost:.2f}")
    print(f"  mechanism DOF {res.model.dof}")
    for step, m in res.growth:
        print(f"  up to frame {step}: {growth_text([(step, m)])}")
    if res.growth:
        print(f"  growth: {growth_text(res.growth)}")
    print("  time per stage: " + ", ".join(f"{k} {v:.1f} s" for k, v in res.timings.items()))
    print(f"  wrote {res.outdir}/tracks.csv, model.json"
          + ("" if args.no_recording else ", recording.rrd"))
    if gt is not None:
        problems = compare_with_truth(res.model, gt)
        for msg in problems:
            print(f"  MISMATCH: {msg}")
        if not problems:
            print("  structure and joint types match the ground truth")
        return 1 if problems else 0
    return 0
