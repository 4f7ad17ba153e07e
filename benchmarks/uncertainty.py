"""Are the error bars honest? Coverage of the reported 68% and 95% regions, and how they
shrink with more frames and a wider range.

Coverage: the fraction of true axes / hinge lines (ball centres, pitches) inside the
regions a learned model reports (MODEL.json's ``uncertainty``); target 60-76% for the
68% region and 90-98% for the 95% one. Sets:

- ``fixed``: a hinge or a slide of random geometry whose motion stays the same while
  the noise (independent per pose) is drawn again, fitted by its family directly: the
  case the resampling models exactly.
- ``sim``: simulated objects of :mod:`vision_artic.sim` with parametric links, seeded,
  at several noise levels (independent noise per frame: the bootstrap's easy case).
- ``videos``: the shipped videos (``videos/*/``) and the independent validation renders
  (``../shared/data/validation_renders/``), tracked and learned (``process``), against
  their truth JSON: one object each, so a handful of links. Tracker errors are
  correlated over frames and biased; ``process`` adds the systematic term of
  :mod:`vision_artic.learning.bias_model` for the part that lasts the recording.
- ``renders``: seeded renders of the project's renderer (:mod:`vision_artic.render`,
  RENDER_SCENES, ``--render-seeds`` each: trajectories, background, lighting and sensor
  noise drawn from the seed), tracked and learned the same way; rendered once into
  ``--cache``.
- ``stated``: the validation renders again with their edge-placement step stated
  (``edge_step_px`` 0.5: point-sampled at 2x, their README's recipe), which adds the
  lasting side offsets of :mod:`vision_artic.learning.uncertainty_edge_phase`; by
  default (``videos``) a calibration states none;
- ``conditions``: new seeded renders (``benchmarks/uncertainty_conditions.py``), each
  drawn point-sampled or antialiased and head-on (axis-aligned, far) or oblique, the
  step stated where point-sampled; grouped by condition. Neither these nor ``stated``
  are pooled into ``tracked all``;
- ``real``: the authors' labelled logs (no reference axes): a split-half check, each
  log's two halves fitted alone with the selected type; the two estimates must differ by
  no more than their combined regions (radius sqrt(r1² + r2²)) as often as the level says.

Each coverage figure comes with its number of links and Wilson's 95% interval: with a
handful of links a 68% target cannot be told from 50% or 90% ("unresolved").
Shrinkage: the mean 95% axis and hinge bars of the simulated microwave door over the
number of frames and over the door's opening range. ``--plot PNG`` draws them (pillow).
No factor is tuned on any of this: the regions are the bootstrap's (plus, for tracked
video, the systematic term) as learned.

    python benchmarks/uncertainty.py [--fast] [--seeds N] [--render-seeds N]
        [--sets fixed,sim,videos,stated,renders,conditions,real,shrink]
        [--plot docs/uncertainty.png]
        [--cache DIR] [--boot B]
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import parser, quiet, subsample_frames, table  # noqa: E402
from measurements import Section  # noqa: E402

from vision_artic.core.learn_config import LearnConfig, UncertaintyConfig
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.learning.learn import learn_tracks  #noqa: E402
from vision_artic.learning.models.cross_validation import fit_final  # noqa: E402
from vision_artic.learning.uncertainty import link_uncertainty

ROOT = Path(__file__).resolve().parents[1]
RENDERS = ROOT.parent / "shared" / "data" / "validation_renders"
#: Simulated objects with parametric links (closed chains left out: their loop links'
#: truth is of the mechanism, not of a pair).
SIM_OBJECTS = ("microwave", "cabinet", "yard_stick", "jar_lid", "valve", "lamp_head")
#: (position std m, orientation std rad) of the simulated noise levels.
NOISE = ((0.001, math.radians(0.5)), (0.003, math.radians(1.5)), (0.006, math.radians(3.0)))
#: Table groups of the tracked videos by the first word of a job's name.
GROUPS = {"shipped": "shipped", "render": "validation", "seeded": "seeded renders",
          "stated": "validation, edge step stated", "cond": "conditions"}
#: Groups not pooled into "tracked all" (the same videos again, or a set of its own).
OWN_GROUPS = ("stated", "cond")
#: The validation renderer's edge-placement step, pixels: its markers are warped onto
#: an image at 2x resolution (its README), point-sampled, so edges lie on a half-pixel
#: grid (benchmarks/corner_bias.py reproduces its drawing).
VALIDATION_EDGE_STEP_PX = 0.5
#: Scenes of the seeded renders (the ``renders`` set).
RENDER_SCENES = ("microwave", "cabinet", "yard_stick", "lamp_head", "valve")
#: The keys whose coverage is counted, and the truth's parameters each needs.
KEYS = ("axis_deg", "center_mm", "pitch")
#: --max-blocks (UncertaintyConfig.max_blocks) of this run.
MAX_BLOCKS: int | None = None


def learn_config(boot: int, seed: int = 0) -> LearnConfig:
    cfg = LearnConfig(selection=SelectionConfig(seed=seed), n_jobs=1, progress=False)
    cfg.uncertainty = UncertaintyConfig(n_boot=boot, seed=seed, max_blocks=MAX_BLOCKS)
    return cfg


def link_errors(link, truth: dict) -> dict[str, float]:
    """Norm of the deviation of the truth from the link's fit, per key of KEYS."""
    params = {k: truth[k] for k in ("axis", "center", "pitch") if truth.get(k) is not None}
    try:
        dev = link.model.uncertainty_deviations(params)
    except (KeyError, TypeError):
        return {}
    return {k: float(np.linalg.norm(v)) for k, v in dev.items() if k in KEYS}


def record(rows: dict, group: str, link, truth: dict) -> None:
    """Append (error, r68, r95) per key of one link to ``rows[(group, key)]``."""
    unc = link.uncertainty or {}
    for key, err in link_errors(link, truth).items():
        r68, r95 = unc.get(f"{key}_68"), unc.get(f"{key}_95")
        if r68 is None or r95 is None:
            continue
        rows[(group, key)].append((err, r68, r95))


def match_links(model, truth_links: list[dict], part_markers: dict[str, list[int]]):
    """(learned link, truth link) pairs whose parts carry the same markers, parent to
    parent, and whose types agree; plus the number of truth links not matched so."""
    mk = {p: frozenset(model.markers[p]) for p in model.parts}
    out, missed = [], 0
    for t in truth_links:
        tp, tc = frozenset(part_markers[t["parent"]]), frozenset(part_markers[t["child"]])
        lk = next((lk for lk in model.links if mk[lk.parent] == tp and mk[lk.child] == tc),
                  None)
        if lk is None or lk.type != t["type"] or t.get("axis") is None and t.get(
                "center") is None:
            missed += 1
            continue
        out.append((lk, t))
    return out, missed


# ---- sets -------------------------------------------------------------------------------
def run_sim(rows: dict, seeds: range, n_frames: int, boot: int) -> dict[str, int]:
    from vision_artic.learning.learn import learn
    from vision_artic.parts import build_parts
    from vision_artic.sim import OBJECT_NAMES, simulate
    missed: dict[str, int] = defaultdict(int)
    for name in SIM_OBJECTS:
        if name not in OBJECT_NAMES:
            continue
        for sp, sr in NOISE:
            for seed in seeds:
                sim = simulate(name, n_frames=n_frames, seed=seed, noise=(sp, sr))
                gt = sim.ground_truth()
                # markers moving together grouped into parts, as learn does
                model = learn(build_parts(sim.tracks)[1], learn_config(boot, seed))
                markers = {p["name"]: p["markers"] for p in gt["parts"]}
                pairs, m = match_links(model, [t for t in gt["links"] if not t["loop"]],
                                       markers)
                if m:
                    missed[name] += m
                for lk, t in pairs:
                    record(rows, f"sim {sp * 1e3:.0f} mm", lk, t)
                    record(rows, "sim all", lk, t)
    return dict(missed)


def shipped_job(name: str, d: Path, calib: Path) -> tuple | None:
    """A video folder of the project's renderer (``video.mp4``, ``ground_truth.json``) as
    a job of :func:`run_jobs`."""
    from vision_artic.core.track_config import TrackConfig
    gt_path = d / "ground_truth.json"
    if not ((d / "video.mp4").is_file() and gt_path.is_file()):
        return None
    gt = json.loads(gt_path.read_text())
    sizes = {int(m["id"]): float(m["size_m"]) for m in gt.get("markers", [])}
    markers = {p["name"]: p["markers"] for p in gt["parts"]}
    links = [t for t in gt["links"] if not t.get("loop")]
    return (name, d / "video.mp4", calib, gt.get("dictionary", TrackConfig.dictionary), sizes,
            markers, links)


def video_jobs() -> list[tuple]:
    """The shipped videos and the validation renders."""
    jobs = [shipped_job(f"shipped {d.name}", d, ROOT / "calib" / "camera_720p.yaml")
            for d in sorted((ROOT / "videos").iterdir())]
    jobs = [j for j in jobs if j]
    if RENDERS.is_dir():
        for f in sorted(RENDERS.glob("*.truth.json")):
            gt = json.loads(f.read_text())
            name = f.name.split(".")[0]
            markers = dict(gt["parts"])
            links = []
            for t in gt["links"]:
                pn = next(p for p, m in markers.items() if sorted(m) == sorted(t["parent_markers"]))
                cn = next(p for p, m in markers.items() if sorted(m) == sorted(t["child_markers"]))
                links.append({**t, "parent": pn, "child": cn})
            size = float(gt["marker_size"])
            jobs.append((f"render {name}", RENDERS / f"{name}.mp4", RENDERS / "camera.yaml",
                         gt["dictionary"], {m: size for ms in markers.values() for m in ms},
                         markers, links))
    return jobs


def stated_jobs() -> list[tuple]:
    """The validation renders again, with their edge-placement step stated
    (:data:`VALIDATION_EDGE_STEP_PX`, the calibration's ``edge_step_px``)."""
    return [(name.replace("render", "stated", 1), *rest,
             {"edge_step_px": VALIDATION_EDGE_STEP_PX})
            for name, *rest in video_jobs() if name.startswith("render")]


def render_jobs(cache: Path, seeds: range, seconds: float) -> list[tuple]:
    """Seeded renders of the project's renderer (:mod:`vision_artic.render`): each scene of
    RENDER_SCENES per seed (its trajectories, background, lighting and sensor noise
    drawn from the seed), rendered once into ``cache``."""
    sys.path.insert(0, str(ROOT))
    from vision_artic.cli.render import render_to_folder
    from vision_artic.render.settings import RenderSettings
    jobs = []
    for scene in RENDER_SCENES:
        for seed in seeds:
            d = cache / f"seeded_{scene}_{seed}"
            if not (d / "ground_truth.json").is_file():
                render_to_folder(scene, d, RenderSettings(seed=1000 + seed, seconds=seconds),
                                 progress=False)
            job = shipped_job(f"seeded {scene}-{seed}", d, d / "calib.yaml")
            if job:
                jobs.append(job)
    return jobs


def run_jobs(rows: dict, cache: Path, boot: int, jobs: list[tuple]) -> int:
    """Track and learn each job's video (``process``), record its links' coverage."""
    from vision_artic.core.process_config import ProcessConfig
    from vision_artic.core.track_config import TrackConfig
    from vision_artic.io.calibration import read_calibration
    from vision_artic.pipeline import process_video
    missed = 0
    for name, video, calib, dictionary, sizes, markers, links, *extra in jobs:
        out = cache / name.replace(" ", "_")
        intr = read_calibration(calib)
        for k, v in (extra[0] if extra else {}).items():  # what the calibration states
            intr.extra[k] = float(v)
        t0 = time.perf_counter()
        cfg = ProcessConfig(track=TrackConfig(dictionary=dictionary,
                                              marker_size_m=next(iter(sizes.values())),
                                              marker_sizes=sizes),
                            learn=learn_config(boot))
        model = process_video(video, intr, out, cfg, write_recording=False).model
        pairs, m = match_links(model, links, markers)
        missed += m
        kind = name.split()[0]
        for lk, t in pairs:
            record(rows, "tracked " + GROUPS[kind], lk, t)
            if kind not in OWN_GROUPS:
                record(rows, "tracked all", lk, t)
            if kind == "cond":  # by condition: point-sampled or not, head-on or not
                tags = name.split("-")[-2:]
                record(rows, "conditions " + ("point" if "point" in tags else "antialiased")
                        + (" head-on" if "headon" in tags else ""), lk, t)
            errs = link_errors(lk, t)
            unc = lk.uncertainty or {}
            print(f"  {name:18s} {lk.name:7s} {lk.type:10s} "
                  + "  ".join(f"{k} {errs[k]:.2f} / ±{unc.get(k + '_95', float('nan')):.2f}"
                              for k in errs) + f"  ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    return missed


def run_real(rows: dict, boot: int, max_obs: int | None) -> None:
    from articulation_labels import labelled_logs

    from vision_artic.io.articulation_logs import read_articulation_log
    root = ROOT / "tests" / "data" / "articulation"
    if not root.is_dir():
        print(f"real logs not found at {root}")
        return
    for lg in labelled_logs(root):
        tracks = subsample_frames(read_articulation_log(lg.path), max_obs)
        model = learn_tracks(tracks, learn_config(0))
        lk = model.links[0]
        if lk.type not in ("rotational", "prismatic"):
            continue
        _, T = model_pair(model, lk)
        half = len(T) // 2
        cfg = SelectionConfig(position_only=lk.model.position_only)
        fits = []
        for part in (T[:half], T[half:]):
            m, used = fit_final(lk.type, lk.dof, part, cfg)
            ucfg = UncertaintyConfig(n_boot=boot, max_blocks=MAX_BLOCKS)
            fits.append((m, link_uncertainty(m, used, ucfg)))
        (m1, u1), (m2, u2) = fits
        if not u1 or not u2:
            continue
        dev = m1.uncertainty_deviations(m2.params_dict())
        for key, v in dev.items():
            if key not in KEYS or u1.get(f"{key}_95") is None or u2.get(f"{key}_95") is None:
                continue
            r68 = math.hypot(u1[f"{key}_68"], u2[f"{key}_68"])
            r95 = math.hypot(u1[f"{key}_95"], u2[f"{key}_95"])
            rows[("real split-half", key)].append((float(np.linalg.norm(v)), r68, r95))


def model_pair(model, lk):
    """The link's own observations, from its fit poses (time order)."""
    return None, lk.fit_poses


def fixed_motion(rng: np.random.Generator, kind: str, n: int) -> dict:
    """Poses (n, 4, 4) of a child turning about (``rotational``) or sliding along
    (``prismatic``) a random axis through a random point, 0 -> 1.5 rad (0.4 m) -> 0, with
    a random rigid offset: ``T``, ``axis``, ``center``."""
    from vision_artic.geometry import make_transforms, perpendicular_basis
    from vision_artic.sim.joints import prismatic_motion, rotational_motion
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    center = rng.normal(size=3) * 0.3
    u, _ = perpendicular_basis(axis)
    from scipy.spatial.transform import Rotation
    offset = make_transforms(Rotation.from_rotvec(rng.normal(size=3)), center + 0.4 * u)[0]
    q = np.sin(np.linspace(0, np.pi, n))[:, None] ** 2
    motion = (rotational_motion(1.5 * q, axis, center) if kind == "rotational"
              else prismatic_motion(0.4 * q, axis))
    return {"T": motion @ offset, "axis": axis, "center": center}


def run_fixed(rows: dict, n_geometries: int, n_draws: int, boot: int) -> None:
    """Coverage where only the noise is redrawn: one motion per geometry and noise level
    (NOISE, independent per pose), fitted by its family directly (300 poses)."""
    from scipy.spatial.transform import Rotation

    from vision_artic.learning.models import LINK_MODELS
    from vision_artic.learning.threads import single_blas_thread
    rng = np.random.default_rng(12345)
    for sp, sr in NOISE:
        for kind in ("rotational", "prismatic"):
            for _ in range(n_geometries):
                m = fixed_motion(rng, kind, 300)
                for _ in range(n_draws):
                    T = m["T"].copy()
                    T[:, :3, 3] += rng.normal(scale=sp, size=(len(T), 3))
                    T[:, :3, :3] = T[:, :3, :3] @ Rotation.from_rotvec(
                        rng.normal(scale=sr, size=(len(T), 3))).as_matrix()
                    with single_blas_thread():
                        model = LINK_MODELS[kind](sigma_position=sp,
                                                  sigma_orientation=sr).fit(T)
                        unc = link_uncertainty(model, T, UncertaintyConfig(
                            n_boot=boot, max_blocks=MAX_BLOCKS))

                    class _L:  # what record() reads of a link
                        pass
                    lk = _L()
                    lk.model, lk.uncertainty = model, unc
                    truth = {"axis": m["axis"].tolist(), "center": m["center"].tolist()}
                    record(rows, f"fixed motion {sp * 1e3:.0f} mm", lk, truth)
                    record(rows, "fixed motion", lk, truth)


# ---- shrinkage ----------------------------------------------------------------------------
def shrinkage(seeds: range, boot: int, frames: tuple[int, ...], ranges: tuple[float, ...]
              ) -> tuple[list, list]:
    from vision_artic.sim import make_object, simulate

    def bars(n, limit):
        out = []
        for seed in seeds:
            obj = make_object("microwave")
            if limit is not None:
                obj.joints[0].limits = np.array([[0.0, limit]])
            sim = simulate(obj, n_frames=n, seed=seed, noise=NOISE[1])
            model = learn_tracks(sim.tracks, learn_config(boot, seed))
            lk = model.links[0]
            if lk.type == "rotational" and lk.uncertainty:
                out.append((lk.uncertainty["axis_deg_95"], lk.uncertainty["center_mm_95"]))
        return np.mean(out, axis=0) if out else (math.nan, math.nan)

    by_frames = [(n, *bars(n, None)) for n in frames]
    by_range = [(math.degrees(r), *bars(300, r)) for r in ranges]
    return by_frames, by_range


def plot(path: Path, by_frames: list, by_range: list) -> None:
    """Two small line charts (pillow): 95% axis bar over frames and over range."""
    from PIL import Image, ImageDraw
    W, H, pad = 900, 360, 60
    img = Image.new("RGB", (W, H), "white")
    d = ImageDraw.Draw(img)
    panels = [(by_frames, "frames", True, 0), (by_range, "opening range [deg]", False, W // 2)]
    for data, xlabel, logx, x0 in panels:
        xs = np.array([r[0] for r in data], dtype=float)
        ys = np.array([r[1] for r in data], dtype=float)
        ok = np.isfinite(ys)
        if not ok.any():
            continue
        fx = np.log10(xs) if logx else xs
        lo_x, hi_x = fx.min(), fx.max()
        hi_y = float(np.nanmax(ys)) * 1.1
        left, right, top, bottom = x0 + pad, x0 + W // 2 - 60, 30, H - pad

        def px(x, y, lo_x=lo_x, hi_x=hi_x, hi_y=hi_y, left=left, right=right, top=top,
               bottom=bottom):
            return (left + (x - lo_x) / max(hi_x - lo_x, 1e-9) * (right - left),
                    bottom - y / hi_y * (bottom - top))

        d.line([(left, top), (left, bottom), (right, bottom)], fill="black")
        pts = [px(x, y) for x, y in zip(fx[ok], ys[ok], strict=True)]
        d.line(pts, fill=(31, 119, 180), width=3)
        for (x, y), xv, yv in zip(pts, xs[ok], ys[ok], strict=True):
            d.ellipse([x - 4, y - 4, x + 4, y + 4], fill=(31, 119, 180))
            d.text((x - 10, bottom + 6), f"{xv:.0f}", fill="black")
            d.text((x + 6, y - 14), f"{yv:.2f}", fill="black")
        d.text(((left + right) / 2 - 40, H - 25), xlabel, fill="black")
        d.text((left + 5, 8), "95% axis error bar [deg], simulated microwave door",
               fill="black")
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path)


# ---- report ---------------------------------------------------------------------------------
def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson's 95% interval of a binomial proportion k / n."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return c - h, c + h


def verdict(k68: int, k95: int, n: int) -> str:
    """In band, too wide or too narrow, by the binomial intervals of the two coverages:
    'ok' when both target bands overlap their intervals, 'unresolved' when an interval
    is wider than its whole target band allows telling apart (too few links)."""
    lo68, hi68 = wilson(k68, n)
    lo95, hi95 = wilson(k95, n)
    if hi95 < 0.90 or hi68 < 0.60:
        return "too narrow"
    if lo95 > 0.98 or lo68 > 0.76:
        return "too wide"
    if hi68 - lo68 > 0.5:
        return "unresolved (few links)"
    return "ok"


def coverage_rows(rows: dict) -> list[list]:
    out = []
    for (group, key), v in sorted(rows.items()):
        a = np.array(v, dtype=float)
        n = len(a)
        k68, k95 = int(np.sum(a[:, 0] <= a[:, 1])), int(np.sum(a[:, 0] <= a[:, 2]))
        (l68, h68), (l95, h95) = wilson(k68, n), wilson(k95, n)
        out.append([group, key, n, f"{k68 / n:.0%} ({l68:.0%}-{h68:.0%})",
                    f"{k95 / n:.0%} ({l95:.0%}-{h95:.0%})",
                    f"{np.median(a[:, 0]):.3g}", f"{np.median(a[:, 2]):.3g}",
                    verdict(k68, k95, n)])
    return out


def main() -> int:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=None, help="seeds per object and noise level "
                   "(default 8, --fast 2)")
    p.add_argument("--frames", type=int, default=300, help="frames per simulated recording")
    p.add_argument("--boot", type=int, default=None, help="bootstrap refits (default: the "
                   "learner's)")
    p.add_argument("--sets", default="fixed,sim,videos,stated,renders,conditions,real,shrink")
    p.add_argument("--render-seeds", type=int, default=None,
                   help="seeded renders per scene (default 3, --fast 1)")
    p.add_argument("--seconds", type=float, default=8.0, help="length of a seeded render")
    p.add_argument("--cache", type=Path, default=ROOT / "out" / "uncertainty",
                   help="tracks of the videos, kept between runs")
    p.add_argument("--plot", type=Path, default=None, help="write the shrinkage plot here")
    p.add_argument("--max-obs", type=int, default=300, help="observations per real log")
    p.add_argument("--unstated", action="store_true",
                   help="conditions: state no edge step for the point-sampled renders")
    p.add_argument("--max-blocks", type=int, default=None,
                   help="UncertaintyConfig.max_blocks (default: the learner's)")
    args = p.parse_args()
    page = Section("uncertainty", args)
    quiet()
    global MAX_BLOCKS
    MAX_BLOCKS = args.max_blocks if args.max_blocks is not None else UncertaintyConfig().max_blocks
    boot = args.boot or UncertaintyConfig().n_boot
    n_seeds = args.seeds or (2 if args.fast else 8)
    sets = set(args.sets.split(","))
    rows: dict = defaultdict(list)
    t0 = time.perf_counter()
    missed = {}
    if "fixed" in sets:
        run_fixed(rows, 2 if args.fast else 4, 4 if args.fast else 8, boot)
        print(f"fixed motions done ({time.perf_counter() - t0:.0f} s)", flush=True)
    if "sim" in sets:
        missed["sim"] = run_sim(rows, range(n_seeds), args.frames, boot)
        print(f"sim done ({time.perf_counter() - t0:.0f} s)", flush=True)
    if "videos" in sets:
        missed["videos"] = run_jobs(rows, args.cache, boot, video_jobs())
        print(f"videos done ({time.perf_counter() - t0:.0f} s)", flush=True)
    if "renders" in sets:
        missed["renders"] = run_jobs(rows, args.cache, boot, render_jobs(
            args.cache, range(args.render_seeds or (1 if args.fast else 3)), args.seconds))
        print(f"seeded renders done ({time.perf_counter() - t0:.0f} s)", flush=True)
    if "stated" in sets:
        missed["stated"] = run_jobs(rows, args.cache, boot, stated_jobs())
        print(f"validation, edge step stated, done ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    if "conditions" in sets:
        from uncertainty_conditions import condition_jobs
        jobs = condition_jobs(args.cache, range(args.render_seeds or (1 if args.fast else 3)),
                              args.seconds, shipped_job)
        if args.unstated:  # the same renders, no step stated: the term left out
            jobs = [(*j[:7], {}) for j in jobs]
        missed["conditions"] = run_jobs(rows, args.cache, boot, jobs)
        print(f"conditions done ({time.perf_counter() - t0:.0f} s)", flush=True)
    if "real" in sets:
        run_real(rows, boot, args.max_obs)
        print(f"real logs done ({time.perf_counter() - t0:.0f} s)", flush=True)
    for key in KEYS:  # every set at once: the fixed motions, the simulated and tracked
        every = [r for g in ("fixed motion", "sim all", "tracked all")
                 for r in rows.get((g, key), [])]
        if every:
            rows[("everything", key)] = every
    print(f"\nCoverage of the reported regions (target 60-76% / 90-98%; bootstrap "
          f"refits {boot}; links of the wrong type or not found: {missed})")
    print(table(coverage_rows(rows), ["set", "key", "links", "in 68% (95% CI)",
                                      "in 95% (95% CI)", "median error", "median 95% bar",
                                      "verdict"]))
    if "shrink" in sets:
        seeds = range(2 if args.fast else 4)
        by_frames, by_range = shrinkage(seeds, boot, (100, 300, 1000),
                                        (math.radians(20), math.radians(50), math.radians(100)))
        print("\nThe simulated microwave door (3 mm, 1.5° noise): mean 95% bars")
        print(table([[f"{n} frames", f"{a:.2f}", f"{c:.1f}"] for n, a, c in by_frames]
                    + [[f"{r:.0f}° opened (300 frames)", f"{a:.2f}", f"{c:.1f}"]
                       for r, a, c in by_range], ["recording", "axis ±deg", "hinge ±mm"]))
        if args.plot:
            plot(args.plot, by_frames, by_range)
            print(f"wrote {args.plot}")
    print(f"\n{time.perf_counter() - t0:.0f} s")
    page.write()
    return 0


if __name__ == "__main__":
    sys.exit(main())
