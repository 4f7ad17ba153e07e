"""Every labelled real log of the articulation data set learned; selection vs label.

Each log (see tests/data/articulation/README.md) becomes two parts: the fixed
frame (identity pose) and the logged part. Prints a confusion table (label x selected
model), the accuracy on the 6-DOF kitchen logs and on all labelled logs, and per group
the mean held-out prediction error of the selected model beside the README's plain
least-squares figures. ``--fast`` uses at most 80 observations per log and 1 CV repeat.

    python benchmarks/real_logs.py [--fast] [--root DIR]
"""

from __future__ import annotations

import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from articulation_labels import labelled_logs  # noqa: E402
from common import parser, quiet, subsample_frames, table  # noqa: E402
from measurements import Section  # noqa: E402

from vision_artic.core.learn_config import LearnConfig
from vision_artic.core.selection_config import SelectionConfig  #noqa: E402
from vision_artic.io.articulation_logs import read_articulation_log  # noqa: E402
from vision_artic.learning.learn import learn_tracks  #noqa: E402

#: The README's least-squares mean errors (positions only, Sturm's BIC), millimetres.
README_LS_MM = {"kitchen": "~1", "mechanisms_iros_2010/dishwasher": "~1",
                "second_set/dishwasher": "~1", "mechanisms_iros_2010/drawer": "2-4",
                "mechanisms_iros_2010/left_door": "2-4", "mechanisms_iros_2010/right_door": "2-4",
                "second_set/sliding_cabinet": "2-4", "drawer_one": "2-4",
                "cabinet_one": "4-6", "microwave": "4-6"}
DEFAULT_ROOT = Path(__file__).resolve().parents[1] / "tests" / "data" / "articulation"


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--root", type=Path, default=DEFAULT_ROOT)
    p.add_argument("--max-obs", type=int, default=None,
                   help="at most this many observations per log (default: all; --fast 80)")
    p.add_argument("--only", default="", help="substring filter on the log path")
    args = p.parse_args()
    page = Section("real_logs", args)
    quiet()
    if not args.root.is_dir():
        print(f"data not found at {args.root}")
        return 0
    max_obs = args.max_obs or (80 if args.fast else None)
    selection = SelectionConfig(repeats=1 if args.fast else SelectionConfig.repeats,
                                seed=args.seed)
    config = LearnConfig(selection=selection, progress=False)
    logs = [lg for lg in labelled_logs(args.root) if args.only in str(lg.path)]
    conf: Counter = Counter()
    errs: dict[str, list[float]] = defaultdict(list)
    right: dict[str, list[bool]] = defaultdict(list)
    wrong = []
    t_all = time.perf_counter()
    for lg in logs:
        tracks = subsample_frames(read_articulation_log(lg.path), max_obs)
        t0 = time.perf_counter()
        model = learn_tracks(tracks, config)
        lk = model.links[0]
        sel = lk.type if lk.type != "lle_gp" else f"lle_gp{lk.dof}"
        conf[(lg.label, sel)] += 1
        ok = sel == lg.label
        right[lg.group].append(ok)
        errs[lg.group].append(lk.error["position"])
        if not ok:
            costs = " ".join(f"{c.type}{c.dof}={c.cost:.2f}" for c in lk.candidates)
            wrong.append(f"  {lg.path.relative_to(args.root)}: {lg.label} -> {sel}  ({costs})")
        print(f"{str(lg.path.relative_to(args.root)):45s} {lg.label:10s} {sel:10s} "
              f"{'ok' if ok else 'WRONG':5s} err {lk.error['position'] * 1e3:6.2f} mm  "
              f"{time.perf_counter() - t0:5.1f} s", flush=True)
    cols = ["rigid", "prismatic", "rotational", "lle_gp1", "lle_gp2", "lle_gp3"]
    print("\nConfusion (rows: label, columns: selected)")
    print(table([[lab] + [conf[(lab, c)] for c in cols] for lab in ("prismatic", "rotational")],
                ["label"] + cols))
    kit = [ok for g, v in right.items() if g == "kitchen" for ok in v]
    allv = [ok for v in right.values() for ok in v]
    print(f"\naccuracy kitchen (6-DOF): {np.mean(kit):.1%} of {len(kit)} (target: all)"
          if kit else "")
    print(f"accuracy all labelled:    {np.mean(allv):.1%} of {len(allv)} (target >= 97%)")
    print("\nMean held-out prediction error of the selected model, per group")
    print(table([[g, len(v), f"{np.mean(right[g]):.0%}", f"{np.mean(v) * 1e3:.2f}",
                  README_LS_MM.get(g, "")] for g, v in errs.items()],
                ["group", "logs", "right", "ours [mm]", "README LS [mm]"]))
    if wrong:
        print("\nWrong selections:")
        print("\n".join(wrong))
    print(f"\n{len(logs)} logs in {time.perf_counter() - t_all:.0f} s "
          f"({'fast' if args.fast else 'full'}, max_obs={max_obs})")
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
