"""One entry point for pose data from wherever robot users keep it.

:func:`read_pose_sources` takes the contract's tracks CSV, TUM trajectory files, ROS 1
bags and ROS 2 bags (sqlite3 or mcap), choosing the reader by extension and content, and
returns :class:`Tracks`. TUM files and bags can be given together: every body of every
input is matched by timestamp into one recording (:func:`match_bodies`), so their stamps
must share an epoch (as TUM files exported from the same bag do).
"""

from __future__ import annotations

import os
from pathlib import Path

from vision_artic.core.tracks import BodySeries, Tracks, match_bodies
from vision_artic.errors import VisionArticError
from vision_artic.io.rosbag import is_ros2_bag
from vision_artic.io.tum import looks_like_tum

#: Input kinds :func:`input_kind` tells apart.
KINDS = ("tracks", "tum", "ros1", "ros2")


def _looks_like_tracks_csv(path: Path) -> bool:
    try:
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                if line.strip() and not line.lstrip().startswith("#"):
                    header = [h.strip() for h in line.split(",")]
                    return header[:3] == ["frame", "time", "marker"]
    except (OSError, UnicodeDecodeError):
        return False
    return False


def input_kind(path: str | os.PathLike) -> str:
    """``"tracks"``, ``"tum"``, ``"ros1"`` or ``"ros2"`` for ``path``.

    A ``.bag`` file is a ROS 1 bag; a directory with ``metadata.yaml`` or a ``.db3`` /
    ``.mcap`` file a ROS 2 bag; a text file whose first line is the header
    ``frame,time,marker,...`` a tracks CSV, one whose first pose line is 8 numbers a TUM
    file; failing those, ``.csv`` means a tracks CSV and ``.txt`` / ``.tum`` a TUM file
    (whose reader then says what is wrong). Anything else is a :class:`VisionArticError`.
    """
    path = Path(path)
    if not path.exists():
        raise VisionArticError(f"{path}: input not found")
    if path.suffix == ".bag" and path.is_file():
        return "ros1"
    if is_ros2_bag(path):
        return "ros2"
    if path.is_dir():
        raise VisionArticError(f"{path}: a directory, but not a ROS 2 bag (no metadata.yaml)")
    if _looks_like_tracks_csv(path):
        return "tracks"
    if looks_like_tum(path):
        return "tum"
    if path.suffix.lower() == ".csv":
        return "tracks"
    if path.suffix.lower() in (".txt", ".tum"):
        return "tum"
    raise VisionArticError(
        f"{path}: unknown input format: not a tracks CSV (header frame,time,marker,...), a "
        "TUM trajectory (lines 'timestamp tx ty tz qx qy qz qw'), a ROS 1 .bag or a ROS 2 "
        "bag (directory with metadata.yaml, .db3, .mcap)")


def read_pose_sources(paths: list[str | os.PathLike], *, topics: list[str] | None = None,
                      strict: bool = False, tolerance_s: float | None = None,
                      position_only: bool = False) -> Tracks:
    """Tracks from a tracks CSV, or from TUM files and ROS bags (see :func:`input_kind`).

    Parameters
    ----------
    paths : list of path
        One tracks CSV, or any number of TUM files and bags (ROS 1 ``.bag`` files are read
        together, as one possibly split recording; each ROS 2 bag on its own).
    topics : list of str, optional
        Bag topics to read (default: every supported one); an error without a bag.
    strict : bool
        Refuse missing observations (empty or NaN poses, zero quaternions) and non-unit
        quaternions instead of skipping and normalising them with a warning.
    tolerance_s : float, optional
        Largest time difference (seconds) of observations put in one frame (default
        half the fastest body's median sampling interval); not used for a tracks CSV.
    position_only : bool
        Ignore orientations.

    Returns
    -------
    Tracks
        For TUM files and bags: one marker per body (ids 0, 1, ... in input order),
        ``names`` the bodies' names, ``time`` in seconds from the earliest stamp.
    """
    if not paths:
        raise VisionArticError("no input given")
    kinds = [input_kind(p) for p in paths]
    if "tracks" in kinds:
        if len(paths) > 1:
            raise VisionArticError(
                f"{paths[kinds.index('tracks')]}: a tracks CSV is a whole recording; give it "
                "alone, not with other inputs")
        if topics:
            raise VisionArticError(f"{paths[0]}: topics applies to ROS bags, not to a "
                                   "tracks CSV")
        from vision_artic.io.tracks import read_tracks

        return read_tracks(paths[0], position_only=position_only, strict=strict)
    if topics and not any(k in ("ros1", "ros2") for k in kinds):
        raise VisionArticError(f"{paths[0]}: topics applies to ROS bags; no bag given")
    from vision_artic.io.rosbag import read_rosbag_bodies
    from vision_artic.io.tum import read_tum_body

    bodies: list[BodySeries] = []
    ros1 = [p for p, k in zip(paths, kinds, strict=True) if k == "ros1"]
    for p, k in zip(paths, kinds, strict=True):
        if k == "tum":
            bodies.append(read_tum_body(p, strict=strict))
        elif k == "ros2":
            bodies += read_rosbag_bodies([p], topics=topics, strict=strict,
                                         tolerance_s=tolerance_s)
        elif p is ros1[0]:  # all ROS 1 bags at the place of the first
            bodies += read_rosbag_bodies(ros1, topics=topics, strict=strict,
                                         tolerance_s=tolerance_s)
    return match_bodies(bodies, tolerance_s=tolerance_s,
                        source=", ".join(str(p) for p in paths), position_only=position_only)
