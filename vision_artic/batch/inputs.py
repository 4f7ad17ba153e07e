"""The videos of a batch: INPUTS (videos, globs, folders, list files) to :class:`BatchJob`.

Each INPUT is one of:

- a video file (anything but a list file, below), taken as it is;
- a folder: the video files in it (name order, not recursive); a folder that holds no
  video but images is one image sequence (as ``process`` reads it);
- a glob pattern (quoted so that the shell leaves it): every match, each a video file or
  a folder of images;
- a list file (``.txt``, ``.lst`` or ``.list``): one video per line, see
  :func:`read_list_file`.

Every video gets a unique output name, its stem (:func:`unique_names`).
"""

from __future__ import annotations

import glob
import math
import os
import shlex
from dataclasses import dataclass
from pathlib import Path

from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import read_text
from vision_artic.io.video import IMAGE_EXTENSIONS

#: Suffixes of a list file.
LIST_SUFFIXES = (".txt", ".lst", ".list")
#: Suffixes of the video files a folder is searched for.
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv",
                    ".flv", ".ts", ".mts", ".ogv")
#: The keys a list-file line may set after its video (each replaces that option).
LINE_KEYS = ("calib", "marker-size", "marker-sizes", "dict")


@dataclass(frozen=True)
class BatchJob:
    """One video of a batch and the settings of its own line (None: the command's).

    Attributes
    ----------
    video : str
        The video file, image folder or glob, absolute.
    name : str
        The output folder's name under OUTDIR (unique in the batch).
    calib : str or None
        Calibration file, absolute.
    marker_size_m : float or None
        Marker side, metres.
    marker_sizes : dict of int to float or None
        Per-marker sides, metres.
    dictionary : str or None
        OpenCV dictionary name.
    """

    video: str
    name: str = ""
    calib: str | None = None
    marker_size_m: float | None = None
    marker_sizes: dict[int, float] | None = None
    dictionary: str | None = None


def collect_jobs(inputs: list[str]) -> list[BatchJob]:
    """The videos of ``inputs`` in order, duplicates dropped, each with a unique name.

    VisionArticError (one line naming the input) for a glob or folder without videos and
    for a malformed list file; a missing video file is left to its own row (``process``
    reports it).
    """
    jobs: list[BatchJob] = []
    for item in inputs:
        jobs.extend(_expand(item))
    if not jobs:
        raise VisionArticError("no videos in the inputs")
    seen: set[str] = set()
    unique = [j for j in jobs if not (j.video in seen or seen.add(j.video))]
    names = unique_names([j.video for j in unique])
    return [BatchJob(j.video, n, j.calib, j.marker_size_m, j.marker_sizes, j.dictionary)
            for j, n in zip(unique, names, strict=True)]


def _expand(item: str) -> list[BatchJob]:
    p = Path(item)
    if p.suffix.lower() in LIST_SUFFIXES:
        return read_list_file(p)
    if p.is_dir():
        return [BatchJob(v) for v in _folder_videos(p)]
    if glob.has_magic(item) and not p.exists():
        matches = sorted(glob.glob(item))
        if not matches:
            raise VisionArticError(f"{item}: the pattern matches no file")
        images = [m for m in matches if Path(m).suffix.lower() in IMAGE_EXTENSIONS]
        if images:
            raise VisionArticError(f"{item}: the pattern matches images ({images[0]}); give "
                                   "their folder, which is one image sequence")
        return [BatchJob(_absolute(m)) for m in matches]
    return [BatchJob(_absolute(item))]


def _folder_videos(folder: Path) -> list[str]:
    files = sorted(q for q in folder.iterdir() if q.is_file())
    videos = [q for q in files if q.suffix.lower() in VIDEO_EXTENSIONS]
    if videos:
        return [_absolute(q) for q in videos]
    if any(q.suffix.lower() in IMAGE_EXTENSIONS for q in files):
        return [_absolute(folder)]
    raise VisionArticError(f"{folder}: folder holds no video ({', '.join(VIDEO_EXTENSIONS)}) "
                           "and no images")


def _expanduser(path: str | os.PathLike) -> Path:
    """``path`` with a leading ``~`` or ``~user`` expanded; as written when there is no
    such user (``~ideos/v.mp4`` is then a file name like any other)."""
    try:
        return Path(path).expanduser()
    except RuntimeError:
        return Path(path)


def _absolute(path: str | os.PathLike) -> str:
    return str(_expanduser(path).absolute())


def read_list_file(path: str | os.PathLike) -> list[BatchJob]:
    """The videos of a list file.

    One video per line, then optional ``KEY=VALUE`` settings of that video, separated
    by spaces (shell quoting for paths with spaces); blank lines and ``#`` comments are
    skipped. Relative paths are relative to the list file's folder. Keys (each replaces
    the command's option of that name): ``calib=CALIB.yaml``, ``marker-size=METRES``,
    ``marker-sizes=ID=M,ID=M``, ``dict=NAME``::

        # videos of the lab's doors
        door1.mp4
        drawers/cab.mp4  calib=calib/gopro.yaml  marker-size=0.05
        "my videos/garage.mp4"  marker-sizes=0=0.08,1=0.08  dict=DICT_4X4_50

    A line's video is anything ``process`` takes (a folder or a glob of images is one
    image sequence), not another list.
    """
    from vision_artic.io.marker_text import parse_marker_sizes

    path = Path(path)
    base = path.parent
    jobs = []
    for i, line in enumerate(read_text(path, "video list").splitlines(), start=1):
        where = f"{path}:{i}"
        try:
            tokens = shlex.split(line, comments=True)
        except ValueError as exc:
            raise VisionArticError(f"{where}: cannot read the line ({exc})") from None
        if not tokens:
            continue
        video, settings = tokens[0], {}
        for tok in tokens[1:]:
            key, eq, value = tok.partition("=")
            if not eq or key not in LINE_KEYS:
                raise VisionArticError(f"{where}: {tok!r} is not KEY=VALUE with KEY one of "
                                       f"{', '.join(LINE_KEYS)}")
            if key in settings:
                raise VisionArticError(f"{where}: {key} given twice")
            settings[key] = value
        size = None
        if "marker-size" in settings:
            try:
                size = float(settings["marker-size"])
            except ValueError:
                size = float("nan")
            if not (math.isfinite(size) and size > 0):
                raise VisionArticError(f"{where}: marker-size must be a positive number of "
                                       f"metres, got {settings['marker-size']!r}")
        sizes = None
        if "marker-sizes" in settings:
            try:
                sizes = parse_marker_sizes(settings["marker-sizes"], "marker-sizes")
            except VisionArticError as exc:
                raise VisionArticError(f"{where}: {exc}") from None
        calib = settings.get("calib")
        jobs.append(BatchJob(_absolute(base / _expanduser(video)),
                             calib=_absolute(base / _expanduser(calib)) if calib else None,
                             marker_size_m=size, marker_sizes=sizes,
                             dictionary=settings.get("dict")))
    if not jobs:
        raise VisionArticError(f"{path}: the video list names no video")
    return jobs


def unique_names(videos: list[str]) -> list[str]:
    """Output folder names for ``videos``: each one's stem (a folder's name), prefixed by
    as many parent folder names as it takes to tell apart the videos whose stems are
    equal (``cabinet_video``, ``microwave_video``), with ``-2``, ``-3``... as the last
    resort."""
    paths = [Path(v) for v in videos]

    def name(p: Path, depth: int) -> str:
        parts = [*p.parent.parts[len(p.parent.parts) - depth:], p.stem] if depth else [p.stem]
        return "_".join(s for s in parts if s not in ("", os.sep)) or "video"

    out = [name(p, 0) for p in paths]
    for depth in range(1, max((len(p.parts) for p in paths), default=1)):
        clash = {n for n in out if out.count(n) > 1}
        if not clash:
            break
        out = [name(p, depth) if n in clash else n for p, n in zip(paths, out, strict=True)]
    counts: dict[str, int] = {}
    final = []
    for n in out:
        counts[n] = counts.get(n, 0) + 1
        final.append(n if counts[n] == 1 else f"{n}-{counts[n]}")
    return final
