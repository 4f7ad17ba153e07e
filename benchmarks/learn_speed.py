"""Time to learn a model of 2, 4, 8 and 16 parts from 300 and 1000 frames, maximum
approximation (Eq. 5) against Monte Carlo (Eq. 2), and whether both select the same.

Synthetic tracks: part p0 fixed; part k > 0 moves relative to p0 (cycling through
rigid, prismatic and rotational links), every part seen in every frame, noise 2 mm /
0.6 deg. ``--fast``: 2 and 4 parts, 300 frames. Target: 4 parts x 1000 frames under 5 s,
cost growing no faster than the number of pairs.

    python benchmarks/learn_speed.py [--fast] [--jobs N]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import parser, quiet, table  # noqa: E402

from vision_artic.geometry import make_transforms, to_pq  # noqa: E402
from vision_artic.io.tracks import Tracks  # noqa: E402
from vision_artic.learn import LearnConfig, learn_tracks  # noqa: E402


def synthetic_tracks(n_parts: int, n_frames: int, seed: int) -> Tracks:
    """Tracks of ``n_parts`` markers; marker k's motion relative to marker 0 is rigid,
    prismatic or rotational (k mod 3)."""
    rng = np.random.default_rng(seed)
    u = 0.5 - 0.5 * np.cos(np.linspace(0, 4 * np.pi, n_frames))
    cam_T_0 = make_transforms(Rotation.from_euler("xyz", [0.2, -0.1, 0.3]), [[0, 0, 1.5]])[0]
    rows = [np.broadcast_to(cam_T_0, (n_frames, 4, 4))]
    for k in range(1, n_parts):
        off = rng.uniform(-0.4, 0.4, 3)
        kind = k % 3
        if kind == 0:
            T = make_transforms(None, np.tile(off, (n_frames, 1)))
        elif kind == 1:
            ax = rng.normal(size=3)
            T = make_transforms(None, off + 0.3 * u[:, None] * ax / np.linalg.norm(ax))
        else:
            ax = rng.normal(size=3)
            R = Rotation.from_rotvec(1.2 * u[:, None] * ax / np.linalg.norm(ax))
            T = make_transforms(R, off) @ make_transforms(None, [[0.2, 0, 0]])
        rows.append(cam_T_0 @ T)
    frame = np.tile(np.arange(n_frames), n_parts)
    marker = np.repeat(np.arange(n_parts), n_frames)
    p, q = to_pq(np.concatenate(rows))
    p = p + rng.normal(0, 0.002, p.shape)
    q = (Rotation.from_quat(q) * Rotation.from_rotvec(rng.normal(0, 0.01, p.shape))).as_quat()
    return Tracks(frame, frame / 30.0, marker, p, q, source="synthetic")


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--jobs", type=int, default=1)
    args = p.parse_args()
    quiet()
    sizes = [(2, 300), (4, 300)] if args.fast else [(n, f) for f in (300, 1000)
                                                      for n in (2, 4, 8, 16)]
    rows = []
    for n_parts, n_frames in sizes:
        t = synthetic_tracks(n_parts, n_frames, args.seed)
        res = {}
        for lik in ("max", "mc"):
            t0 = time.perf_counter()
            m = learn_tracks(t, LearnConfig(likelihood=lik, n_jobs=args.jobs, progress=False))
            res[lik] = (time.perf_counter() - t0,
                        sorted((lk.parent, lk.child, lk.type, lk.dof) for lk in m.links))
        n_pairs = n_parts * (n_parts - 1) // 2
        rows.append([f"{n_parts} x {n_frames}", n_pairs, f"{res['max'][0]:.1f}",
                     f"{res['max'][0] / n_pairs:.2f}", f"{res['mc'][0]:.1f}",
                     f"{res['mc'][0] / max(res['max'][0], 1e-9):.1f}",
                     "yes" if res["max"][1] == res["mc"][1] else "NO"])
        print(f"{n_parts} parts x {n_frames} frames done", file=sys.stderr, flush=True)
    print(table(rows, ["parts x frames", "pairs", "max [s]", "s/pair", "mc [s]", "mc/max",
                       "same selection"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
