"""The tracker's online resolution (blocks of ``online.BLOCK`` observations per marker)
against the former whole-sequence one, on tracks several blocks long.

Seeded views of three markers (projected corners with Gaussian noise through
``estimate_pose``: no rendering), each track several blocks long: one tilting through
head-on and back (the two solutions swap and nearly tie there), one at a grazing 50
degrees, one still for long stretches (its views repeat) between moves; gaps. Both
resolutions get the same observations; the table gives, per sequence and smoothing, the
observations whose chosen solution differs, the largest and the median difference of
the poses (mm, degrees), and each one's median error against the truth (the tracker's
noise, for scale). The only differences by design: the noise level and the smoothing
window chosen per block instead of per track.

    python benchmarks/online_blocks.py [--fast] [--seed N] [--no-write]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from common import parser, table
from measurements import Section

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_detect import camera_720p, marker_corners_3d, pose, project  # noqa: E402
from whole_sequence import Recorder, online_tracks, whole_sequence_tracks  # noqa: E402

from vision_artic.core.track_config import TrackConfig  # noqa: E402
from vision_artic.geometry import pose_errors  # noqa: E402
from vision_artic.tracking.online import BLOCK  # noqa: E402
from vision_artic.tracking.poses import estimate_pose  # noqa: E402

SIZE = 0.06


def true_pose(m: int, i: int) -> np.ndarray | None:
    """``cam_T_marker`` of marker ``m`` in frame ``i`` (None: not in view)."""
    if m == 0:
        if 3000 <= i < 3060:
            return None
        tilt = 25.0 * np.sin(2 * np.pi * i / 300)
        return pose((0.1 * np.sin(i / 90), 0.02, 1.6), (tilt, 4.0, 3.0))
    if m == 1:
        return pose((-0.25, 0.1 * np.cos(i / 70), 2.0), (50.0, 10.0 + 10 * np.sin(i / 500), 0.0))
    phase = (i // 600) % 2  # still for 600 frames, then moving for 600
    s = i % 600 if phase else 0
    return pose((0.2 + 0.0002 * s, -0.1, 1.2), (15.0 + 0.02 * s, -10.0, 5.0))


def observations(n: int, seed: int) -> tuple[list[tuple], dict[tuple[int, int], np.ndarray]]:
    rng = np.random.default_rng(seed)
    cam = camera_720p()
    rec, truth = Recorder(), {}
    still = {}
    for i in range(n):
        for m in (0, 1, 2):
            T = true_pose(m, i)
            if T is None:
                continue
            uv = project(cam, T, marker_corners_3d(SIZE))
            if m == 2 and (i // 600) % 2 == 0:  # a still marker: the same pixels again
                key = i // 600
                if key not in still:
                    still[key] = rng.normal(0, 0.15, (4, 2))
                uv = uv + still[key] + rng.normal(0, 0.002, (4, 2))
            else:
                uv = uv + rng.normal(0, 0.15, (4, 2))
            rec.add(i, i / 30, m, estimate_pose(uv, SIZE, cam), uv)
            truth[i, m] = T
    return rec.rows, truth


def errors(tracks, truth) -> tuple[np.ndarray, np.ndarray]:
    T = tracks.matrices()
    gt = np.stack([truth[int(f), int(m)] for f, m in zip(tracks.frame, tracks.marker,
                                                         strict=True)])
    pos, rot = pose_errors(T, gt)
    return pos * 1000, np.degrees(rot)


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    args = p.parse_args()
    page = Section("online_blocks", args)
    n = 2 * BLOCK + 500 if args.fast else 4 * BLOCK + 500
    seeds = [args.seed] if args.fast else [args.seed, args.seed + 1]
    out = []
    for seed in seeds:
        rows, truth = observations(n, seed)
        for smoothing in ("none", "cv"):
            config = TrackConfig(marker_size_m=SIZE, smoothing=smoothing)
            a = online_tracks(rows, config)
            b = whole_sequence_tracks(rows, config, "seq")
            same = np.array_equal(a.frame, b.frame) and np.array_equal(a.marker, b.marker)
            if not same:
                out.append([seed, smoothing, len(a), "rows differ", "", "", "", "", "", ""])
                continue
            dpos, drot = pose_errors(a.matrices(), b.matrices())
            dpos, drot = dpos * 1000, np.degrees(drot)
            flipped = int(np.sum(drot > 10.0))
            ea, eb = errors(a, truth), errors(b, truth)
            out.append([seed, smoothing, len(a), flipped, f"{np.sum(dpos > 0):d}",
                        f"{dpos.max():.3f}", f"{np.median(dpos):.4f}",
                        f"{drot.max():.3f}", f"{np.median(ea[0]):.3f} / {np.median(eb[0]):.3f}",
                        f"{np.median(ea[1]):.3f} / {np.median(eb[1]):.3f}"])
    print(f"Online (blocks of {BLOCK} observations) against whole-sequence resolution, "
          f"{n} frames, three markers:\n")
    print(table(out, ["seed", "smoothing", "rows", "flips apart", "rows apart",
                      "max d pos mm", "median d pos mm", "max d rot deg",
                      "median pos err mm online / whole", "median rot err deg online / whole"]))
    print("\n(flips apart: rows whose two poses differ by more than 10 deg; rows apart: "
          "rows whose positions differ at all)")
    page.write()


if __name__ == "__main__":
    main()
