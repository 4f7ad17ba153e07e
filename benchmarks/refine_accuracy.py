"""Does the joint-constrained refinement (``vision_artic.refine``) help? The learned
links against their truth, without and with it.

Each input is tracked and learned as ``process`` does (``track_video``, the video
grouping and fusion, ``learn``), then refined (``refine_model``); both models' links are
matched to the truth by their parts' markers and scored: type, axis error (degrees) and,
for hinges, the distance of the hinge line (mm, in the plane normal to the learned axis
at its centre). Sets:

- ``shipped``: the shipped videos (``videos/*/``, truth ``ground_truth.json``);
- ``validation``: the independent renderer's four videos
  (``../shared/data/validation_renders``);
- ``seeded``: far near-frontal doors of synthetic corners (``tests/test_refine.py``'s
  scene: Gaussian corner noise, no image), one per seed.

    python benchmarks/refine_accuracy.py [--sets shipped,validation,seeded] [--seeds 8]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time

import numpy as np
from common import REPO, table
from measurements import Section, add_write_flag

from vision_artic.core.grouping_config import video_grouping_config
from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.track_config import TrackConfig
from vision_artic.errors import VisionArticError
from vision_artic.io.calibration import read_calibration
from vision_artic.learning.learn import learn
from vision_artic.pipeline import build_learnable_parts
from vision_artic.refine import refine_model

VALIDATION = REPO.parent / "shared" / "data" / "validation_renders"


def shipped_jobs() -> list[dict]:
    jobs = []
    for d in sorted((REPO / "videos").iterdir()):
        gt_path = d / "ground_truth.json"
        if not ((d / "video.mp4").is_file() and gt_path.is_file()):
            continue
        gt = json.loads(gt_path.read_text())
        sizes = {int(m["id"]): float(m["size_m"]) for m in gt.get("markers", [])}
        markers = {p["name"]: p["markers"] for p in gt["parts"]}
        links = [{**t, "parent_markers": markers[t["parent"]],
                  "child_markers": markers[t["child"]]}
                 for t in gt["links"] if not t.get("loop")]
        calib = d / "calib.yaml"
        if not calib.is_file():
            calib = REPO / "calib" / "camera_720p.yaml"
        jobs.append(dict(name=f"shipped {d.name}", video=d / "video.mp4", calib=calib,
                         dictionary=gt.get("dictionary", TrackConfig.dictionary), sizes=sizes,
                         links=links))
    return jobs


def validation_jobs() -> list[dict]:
    jobs = []
    for f in sorted(VALIDATION.glob("*.truth.json")):
        gt = json.loads(f.read_text())
        name = f.name.split(".")[0]
        size = float(gt["marker_size"])
        sizes = {m: size for ms in gt["parts"].values() for m in ms}
        jobs.append(dict(name=f"validation {name}", video=VALIDATION / f"{name}.mp4",
                         calib=VALIDATION / "camera.yaml", dictionary=gt["dictionary"],
                         sizes=sizes, links=gt["links"]))
    return jobs


def learned(job: dict):
    """(tracks, camera, grouping, parts, model, sizes) of one video, as ``process``."""
    from vision_artic.io.video import open_frames
    from vision_artic.tracking.track import track_video

    cam = read_calibration(job["calib"])
    sizes = job["sizes"]
    cfg = TrackConfig(dictionary=job["dictionary"], marker_sizes=sizes,
                      marker_size_m=next(iter(sizes.values())), smoothing="none")
    raw = track_video(open_frames(job["video"]), cam, cfg, progress=False)
    grouping, parts = build_learnable_parts(raw, cam, cfg, video_grouping_config(),
                                            smooth=True)
    model = learn(parts, LearnConfig(progress=False))
    return raw, cam, grouping, parts, model, {m: cfg.size_of(m) for m in raw.markers}


def link_scores(model, truth_links: list[dict]) -> list[tuple[str, str, float, float]]:
    """(truth type, learned type or '-', axis deg, hinge line mm or NaN) per truth link."""
    out = []
    for t in truth_links:
        tp, tc = set(t["parent_markers"]), set(t["child_markers"])
        lk = next((lk for lk in model.links if set(model.markers[lk.parent]) == tp
                   and set(model.markers[lk.child]) == tc), None)
        if lk is None or lk.type != t["type"] or t.get("axis") is None:
            out.append((t["type"], "-" if lk is None else lk.type, np.nan, np.nan))
            continue
        params = {k: t[k] for k in ("axis", "center", "pitch") if t.get(k) is not None}
        dev = lk.model.uncertainty_deviations(params)
        line = float(np.linalg.norm(dev["center_mm"])) if "center_mm" in dev else np.nan
        out.append((t["type"], lk.type, float(np.linalg.norm(dev["axis_deg"])), line))
    return out


def seeded(seed: int):
    sys.path.insert(0, str(REPO / "tests"))
    from test_refine import AXIS, CENTRE, SIDE, _door_scene

    tracks, cam = _door_scene(seed)
    cfg = TrackConfig(marker_size_m=SIDE)
    grouping, parts = build_learnable_parts(tracks, cam, cfg, video_grouping_config())
    model = learn(parts, LearnConfig(progress=False))
    truth = [{"type": "rotational", "axis": AXIS.tolist(), "center": CENTRE.tolist(),
              "parent_markers": [71], "child_markers": [72]}]
    return tracks, cam, grouping, parts, model, {71: SIDE, 72: SIDE}, truth


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sets", default="shipped,validation,seeded")
    ap.add_argument("--seeds", type=int, default=8)
    add_write_flag(ap)
    args = ap.parse_args()
    page = Section("refine_accuracy", args)
    logging.disable(logging.WARNING)
    sets = set(args.sets.split(","))
    rows, sums = [], {"before": [], "after": []}

    def score(name, model, refined, truth, seconds):
        for (tt, t0, a0, l0), (_, t1, a1, l1) in zip(link_scores(model, truth),
                                                     link_scores(refined.model, truth),
                                                     strict=True):
            rows.append([name, tt, t0, f"{a0:.2f}", f"{l0:.1f}", t1, f"{a1:.2f}", f"{l1:.1f}",
                         ",".join(refined.accepted) or "-", f"{seconds:.1f}"])
            sums["before"].append((a0, l0))
            sums["after"].append((a1, l1))

    jobs = (shipped_jobs() if "shipped" in sets else []) + \
        (validation_jobs() if "validation" in sets else [])
    for job in jobs:
        try:
            tracks, cam, grouping, parts, model, sizes = learned(job)
        except VisionArticError as exc:
            print(f"{job['name']}: {exc}")  # in the table's section: an input left out
            continue
        t0 = time.perf_counter()
        refined = refine_model(model, tracks, parts, grouping.part_T_marker_, sizes, cam)
        score(job["name"], model, refined, job["links"], time.perf_counter() - t0)
        print(job["name"], "done", file=sys.stderr, flush=True)
    if "seeded" in sets:
        for seed in range(args.seeds):
            tracks, cam, grouping, parts, model, sizes, truth = seeded(seed)
            t0 = time.perf_counter()
            refined = refine_model(model, tracks, parts, grouping.part_T_marker_, sizes, cam)
            score(f"seeded door {seed}", model, refined, truth, time.perf_counter() - t0)
    header = ["input", "truth", "learned", "axis deg", "line mm", "refined", "axis deg",
              "line mm", "kept", "refine s"]
    print(table(rows, header))
    for k, v in sums.items():
        a = np.array(v, dtype=float).reshape(-1, 2)
        print(f"{k}: median axis {np.nanmedian(a[:, 0]):.2f} deg, median hinge line "
              f"{np.nanmedian(a[:, 1]):.1f} mm over {len(a)} links")
    print("(axis deg: the learned axis against the truth; line mm: the hinge line's distance "
          "from the true one; kept: the links whose refined joint explains the corners)")
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
