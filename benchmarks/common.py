"""Shared helpers of the benchmarks: seeded data, fast/full sizes, tables, a baseline
commit's code exported beside the working tree."""

from __future__ import annotations

import argparse
import logging
import subprocess
import tempfile
import warnings
from pathlib import Path

import numpy as np
from measurements import add_write_flag

from vision_artic.core.tracks import Tracks

#: The repository (the working tree whose ``vision_artic`` is installed editable).
REPO = Path(__file__).resolve().parents[1]

#: Prepended to a runner script: drops an editable install's import hook (it would win
#: over ``PYTHONPATH``) and imports ``vision_artic`` from the folder in ``sys.argv[1]``.
IMPORT_FROM_ARGV1 = r"""
import sys
sys.meta_path[:] = [f for f in sys.meta_path
                    if not str(getattr(f, "__module__", "")).startswith("__editable__")]
sys.path.insert(0, sys.argv[1])
"""

#: Follows :data:`IMPORT_FROM_ARGV1` in a runner that tracks with the package at any
#: commit: ``TrackConfig``, ``DetectorConfig`` and ``track_file(source, camera, config)``
#: whichever the layout (the settings in tracking/config.py or core/track_config.py;
#: ``track_video`` taking a path, or a frame source the caller opens).
TRACK_ANY_LAYOUT = r"""
try:
    from vision_artic.core.track_config import DetectorConfig, TrackConfig
except ImportError:
    try:
        from vision_artic.tracking.config import DetectorConfig, TrackConfig
    except ImportError:  # the layout before tracking/
        from vision_artic.track import TrackConfig
        DetectorConfig = None
try:
    from vision_artic.tracking.track import track_video
except ImportError:  # the layout before tracking/
    from vision_artic.track import track_video


def track_file(source, camera, config):
    import inspect
    if next(iter(inspect.signature(track_video).parameters)) == "frames":
        from vision_artic.io.video import open_frames
        return track_video(open_frames(source, fps=config.fps), camera, config,
                           progress=False)
    return track_video(source, camera, config, progress=False)
"""


def parser(description: str) -> argparse.ArgumentParser:
    """An argument parser with the common ``--fast``, ``--seed`` and ``--no-write``
    options."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--fast", action="store_true", help="a quick, smaller run")
    p.add_argument("--seed", type=int, default=0, help="base seed (default 0)")
    return add_write_flag(p)


def quiet() -> None:
    """Silence library warnings (GP convergence) and info logs in benchmark output."""
    warnings.filterwarnings("ignore")
    logging.basicConfig(level=logging.ERROR)


def subsample_frames(tracks: Tracks, max_frames: int | None) -> Tracks:
    """Keep at most ``max_frames`` frames, evenly spaced (all markers of those frames)."""
    frames = np.unique(tracks.frame)
    if max_frames is None or len(frames) <= max_frames:
        return tracks
    keep = frames[np.unique(np.round(np.linspace(0, len(frames) - 1, max_frames)).astype(int))]
    return tracks.select(np.isin(tracks.frame, keep))


def table(rows: list[list], header: list[str], left: tuple[int, ...] = (0,)) -> str:
    """A plain text table, columns right-aligned except those numbered in ``left``."""
    cells = [[str(h) for h in header]] + [[str(c) for c in r] for r in rows]
    w = [max(len(r[i]) for r in cells) for i in range(len(header))]
    out = []
    for k, r in enumerate(cells):
        out.append("  ".join(c.ljust(w[i]) if i in left else c.rjust(w[i])
                             for i, c in enumerate(r)))
        if k == 0:
            out.append("  ".join("-" * x for x in w))
    return "\n".join(out)


def export_tree(ref: str) -> Path:
    """The package ``vision_artic`` at commit ``ref``, exported once into the temporary
    directory (``git archive``; the working tree and its git state are not touched).

    Returns the folder holding ``vision_artic/``: put it first on ``PYTHONPATH`` (and
    start the runner with :data:`IMPORT_FROM_ARGV1`) to run that commit's code.
    """
    sha = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--verify", f"{ref}^{{commit}}"],
                         check=True, capture_output=True, text=True).stdout.strip()
    out = Path(tempfile.gettempdir()) / f"vision_artic_baseline_{sha[:12]}"
    if not (out / "vision_artic" / "__init__.py").exists():
        out.mkdir(parents=True, exist_ok=True)
        archive = subprocess.run(["git", "-C", str(REPO), "archive", sha, "vision_artic"],
                                 check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out
