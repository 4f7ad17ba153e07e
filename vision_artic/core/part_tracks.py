"""Pose tracks of rigid parts: what the learner consumes.

A part is one rigid body, a single marker or a super-marker (markers found to move
rigidly together, see ``vision_artic.parts``). Its frame is the frame of its lowest-id
marker. Part ids are ``p0, p1, ...`` in the order of their lowest marker id.

A static camera (:meth:`PartTracks.with_static_camera`) is a part too: the part
``camera`` without markers, whose frame is the tracks' fixed frame (the camera's for
tracked video), so its pose is the identity in every frame in which any part is seen.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import relative

#: Id of the part that is the tracks' fixed frame (a camera on a tripod), see
#: :meth:`PartTracks.with_static_camera`.
CAMERA_PART = "camera"


def part_name(markers: list[int], marker_names: Mapping[int, str]) -> str | None:
    """A part's name from its markers' names: the named markers' names joined by ``+``
    in marker order (a single marker's name alone); None when none is named."""
    names = [marker_names[m] for m in sorted(markers) if m in marker_names]
    return "+".join(names) if names else None


@dataclass
class PartTracks:
    """Per-part pose series in one fixed frame.

    Attributes
    ----------
    ids : list of str
        Part ids, ``p0, p1, ...`` (and ``camera`` first for a static camera).
    markers : dict of str to list of int
        Marker ids of each part, ascending; the first one defines the part frame. The
        ``camera`` part has none: its frame is the fixed frame.
    frames : dict of str to ndarray of shape (k,), int64
        Frames in which the part was observed, ascending.
    poses : dict of str to ndarray of shape (k, 4, 4)
        ``fixed_T_part`` in those frames: the part's pose in the tracks' fixed frame (the
        camera's for tracked video), metres.
    position_only : bool
        The poses carry no orientation (identity rotations, ignored by the likelihood).
    source : str
        Where the tracks came from, for error messages.
    names : dict of str to str
        Names of the parts that have one (see :func:`part_name`), by part id.
    """

    ids: list[str]
    markers: dict[str, list[int]]
    frames: dict[str, np.ndarray]
    poses: dict[str, np.ndarray]
    position_only: bool = False
    source: str = "<tracks>"
    names: dict[str, str] = field(default_factory=dict)

    @classmethod
    def from_tracks(cls, tracks: Tracks, groups: list[list[int]] | None = None) -> PartTracks:
        """One part per marker (``groups=None``), or per group of markers whose poses
        are already expressed in one frame. For fused super-markers use
        ``vision_artic.parts`` instead, which builds a PartTracks itself."""
        if groups is None:
            groups = [[m] for m in tracks.markers]
        groups = sorted((sorted(g) for g in groups), key=lambda g: g[0])
        ids = [f"p{i}" for i in range(len(groups))]
        out = cls(ids=ids, markers={}, frames={}, poses={},
                  position_only=tracks.position_only, source=tracks.source)
        for pid, g in zip(ids, groups, strict=True):
            f, T = tracks.marker_poses(g[0])
            out.markers[pid], out.frames[pid], out.poses[pid] = list(g), f, T
        return out.with_names(tracks.names)

    def with_names(self, marker_names: Mapping[int, str]) -> PartTracks:
        """A copy whose parts are named after their markers (:func:`part_name`)."""
        names = {pid: n for pid in self.ids
                 if (n := part_name(self.markers[pid], marker_names)) is not None}
        return dataclasses.replace(self, names=names)

    @property
    def has_static_camera(self) -> bool:
        """The tracks' fixed frame is a part (``camera``)."""
        return CAMERA_PART in self.ids

    def with_static_camera(self) -> PartTracks:
        """A copy with the fixed frame as a part: ``camera``, first, without markers,
        with the identity pose in every frame in which any part is seen (itself when it
        has one already).

        For a camera that stands still in the world while it films (a tripod), or any
        tracks whose fixed frame is a body of the object (a robot's base)."""
        if self.has_static_camera:
            return self
        seen = [f for f in self.frames.values() if len(f)]
        frames = np.unique(np.concatenate(seen)) if seen else np.zeros(0, dtype=np.int64)
        return dataclasses.replace(
            self, ids=[CAMERA_PART, *self.ids], markers={CAMERA_PART: [], **self.markers},
            frames={CAMERA_PART: frames.astype(np.int64), **self.frames},
            poses={CAMERA_PART: np.broadcast_to(np.eye(4), (len(frames), 4, 4)).copy(),
                   **self.poses},
            names=dict(self.names))

    def pair(self, parent: str, child: str) -> tuple[np.ndarray, np.ndarray]:
        """Common frames (m,) and relative poses ``parent_T_child`` (m, 4, 4), metres.

        ``parent_T_child = inv(fixed_T_parent) @ fixed_T_child``: the Δ of the paper.
        """
        fa, fb = self.frames[parent], self.frames[child]
        common, ia, ib = np.intersect1d(fa, fb, assume_unique=True, return_indices=True)
        if len(common) == 0:
            return common, np.zeros((0, 4, 4))
        return common, relative(self.poses[parent][ia], self.poses[child][ib])

    def truncated(self, last_frame: int) -> PartTracks:
        """Only the frames <= ``last_frame`` (to learn on a growing prefix)."""
        out = PartTracks(ids=[], markers={}, frames={}, poses={},
                         position_only=self.position_only, source=self.source)
        for pid in self.ids:
            keep = self.frames[pid] <= last_frame
            if keep.any():
                out.ids.append(pid)
                out.markers[pid] = self.markers[pid]
                out.frames[pid] = self.frames[pid][keep]
                out.poses[pid] = self.poses[pid][keep]
        out.names = {pid: n for pid, n in self.names.items() if pid in out.markers}
        return out

    def check_learnable(self) -> None:
        """Raise VisionArticError if fewer than two parts were observed (the message
        names ``static_camera``, which makes the fixed frame the second part)."""
        if len(self.ids) < 2:
            seen = self.markers.get(self.ids[0]) if self.ids else []
            raise VisionArticError(
                f"{self.source}: only one part (markers {seen}) was observed; a kinematic "
                "model needs at least two parts (if the camera stood still, "
                "static_camera makes it one)")
