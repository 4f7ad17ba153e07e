"""Seeded renders under the conditions that make the validation slider's error: the
``conditions`` set of ``benchmarks/uncertainty.py``.

Per render, drawn from its seed, two conditions of the project's renderer
(:mod:`vision_artic.render`), applied here without changing it (every other seeded
render is untouched):

- ``point``: markers point-sampled on the supersampled canvas (the colour warp by
  nearest texel instead of bilinear from the magnified texture), as the validation
  renderer draws them; its edges then lie on a grid of ``1 / supersample`` pixels, which
  the job states to the error bars as the calibration's ``edge_step_px``; otherwise
  antialiased, step 0;
- ``head-on``: the camera on the normal of the root part's frame marker, its rows along
  the marker's sides (within a few degrees), far enough that the marker spans 24-40 px;
  otherwise the scene's own oblique view.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

#: Scenes of the set (those of the seeded renders).
SCENES = ("microwave", "cabinet", "yard_stick", "lamp_head", "valve")
#: Seeds of this set start here (the plain seeded renders use 1000 + seed).
SEED_BASE = 5000


class _NearestWarp:
    """``cv2`` for :mod:`vision_artic.render.raster`, its warps by nearest texel."""

    def __init__(self, cv2) -> None:
        self._cv2 = cv2

    def __getattr__(self, name):
        return getattr(self._cv2, name)

    def warpPerspective(self, src, M, dsize, flags=None, **kw):  # noqa: N802 (cv2's name)
        flags = self._cv2.INTER_LINEAR if flags is None else flags
        return self._cv2.warpPerspective(src, M, dsize, flags=flags & ~7, **kw)


@contextlib.contextmanager
def point_sampled():
    """Within it, the renderer draws markers point-sampled on its canvas."""
    import vision_artic.render.raster as raster
    plain = raster.cv2
    raster.cv2 = _NearestWarp(plain)
    try:
        yield
    finally:
        raster.cv2 = plain


def head_on_view(obj, rng: np.random.Generator, f_px: float = 900.0) -> np.ndarray:
    """``cam_T_world`` (4, 4) facing the root part's first marker of ``obj`` along its
    normal, rows along its sides within 1.5 degrees, tilted within 4 degrees, at the
    distance where the marker spans 24-40 px for focal length ``f_px``."""
    from scipy.spatial.transform import Rotation
    root = obj.parts[0]
    m = next(mk for mk in obj.markers if mk.part == root)
    W = obj.world_T_parts(obj.q_mid())[root][0] @ m.part_T_marker
    mx, my, mz = W[:3, 0], W[:3, 1], W[:3, 2]
    R = np.stack([mx, -my, -mz])                   # camera rows: x, y, z in the world
    tilt = Rotation.from_rotvec(np.r_[rng.uniform(-4, 4, 2), rng.uniform(-1.5, 1.5)]
                                * np.pi / 180).as_matrix()
    R = tilt @ R
    z = f_px * m.size_m / rng.uniform(24.0, 40.0)
    eye = W[:3, 3] - z * R[2]
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ eye
    return T


@contextlib.contextmanager
def conditions(point: bool, head_on: bool, seed: int):
    """The renderer under the conditions (module doc) while inside."""
    import vision_artic.sim.catalog as catalog
    plain = catalog.make_object

    def make(name):
        obj = plain(name)
        if head_on:
            T = head_on_view(obj, np.random.default_rng(seed))
            obj.cam_T_world = lambda: T
        return obj

    catalog.make_object = make
    try:
        with point_sampled() if point else contextlib.nullcontext():
            yield
    finally:
        catalog.make_object = plain


def condition_jobs(cache: Path, seeds: range, seconds: float, shipped_job) -> list[tuple]:
    """Jobs of ``benchmarks/uncertainty.run_jobs`` (``shipped_job`` makes one from a
    folder): each scene of SCENES per seed, its conditions drawn from the seed, rendered
    once into ``cache``; a job's last element is the calibration's extras it states."""
    from vision_artic.cli.render import render_to_folder
    from vision_artic.render.settings import RenderSettings
    jobs = []
    for i, scene in enumerate(SCENES):
        for seed in seeds:
            rng = np.random.default_rng([SEED_BASE, i, seed])
            point, head_on = bool(rng.random() < 0.5), bool(rng.random() < 0.5)
            tag = ("point" if point else "aa") + ("-headon" if head_on else "")
            d = cache / f"cond_{scene}_{seed}_{tag}"
            st = RenderSettings(seed=SEED_BASE + seed, seconds=seconds)
            if not (d / "ground_truth.json").is_file():
                with conditions(point, head_on, SEED_BASE + 97 * i + seed):
                    render_to_folder(scene, d, st, progress=False)
            job = shipped_job(f"cond {scene}-{seed}-{tag}", d, d / "calib.yaml")
            if job:
                jobs.append((*job, {"edge_step_px": 1.0 / st.supersample if point else 0.0}))
    return jobs
