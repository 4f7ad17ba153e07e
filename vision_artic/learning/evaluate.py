"""How well a kinematic model explains a recording: per-link prediction errors.

For every link, the relative poses ``parent_T_child`` of the recording (frames where
both parts are seen) are projected to their most likely latent value and mapped back by
the link model; the errors are the position distance (metres) and rotation angle
(radians) between prediction and observation, averaged over the frames (docs/formats.md,
``vision-artic evaluate``). Each part of the model is located in the recording by its
frame marker (its lowest-id marker, by name when the model and the tracks name it); a
part without markers (``camera``, a static camera) is the recording's fixed frame, the
identity in every frame. With position-only tracks, or a model learned from them, the
orientation error is 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vision_artic.core.model import KinematicModel
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import pose_errors
from vision_artic.learning.uncertainty import error_bar_check


def _frame_markers(model: KinematicModel, tracks: Tracks) -> dict[str, int]:
    """The tracks' marker id of each part's frame marker: found by name when the model
    and the tracks both name it (TUM files and bags number their bodies in input order,
    so names are what identifies them), else by the model's marker id."""
    id_of = {name: m for m, name in tracks.names.items()}
    out = {}
    for p in model.parts:
        if not model.markers[p]:
            continue
        names = model.names.get(p, "").split("+")
        own = names[0] if len(names) == len(model.markers[p]) else None
        out[p] = id_of.get(own, model.markers[p][0])
    return out


def model_part_tracks(model: KinematicModel, tracks: Tracks) -> PartTracks:
    """The recording's poses of the model's parts (each by its frame marker; a part
    without markers is the fixed frame: the identity in every frame of the tracks).

    Raises VisionArticError when a part's frame marker is not in the tracks.
    """
    frame_marker = _frame_markers(model, tracks)
    present = set(tracks.markers)
    missing = {p: m for p, m in frame_marker.items() if m not in present}
    if missing:
        desc = ", ".join(f"{p} (marker {m})" for p, m in missing.items())
        raise VisionArticError(
            f"{tracks.source}: markers of the model's parts are not in these tracks: {desc}; "
            f"the tracks hold markers {sorted(present)}")
    out = PartTracks(ids=list(model.parts), markers=dict(model.markers), frames={}, poses={},
                     position_only=tracks.position_only, source=tracks.source,
                     names=dict(model.names))
    all_frames = np.unique(tracks.frame)
    for p in model.parts:
        if p in frame_marker:
            out.frames[p], out.poses[p] = tracks.marker_poses(frame_marker[p])
        else:
            out.frames[p] = all_frames
            out.poses[p] = np.broadcast_to(np.eye(4), (len(all_frames), 4, 4)).copy()
    return out


def _joint_configurations(model: KinematicModel, part_tracks: PartTracks
                          ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A closed chain's configurations where every part is seen: the frames (k,) and each
    link's latent values there (keys as :meth:`KinematicModel.project_part_poses`), found
    jointly with the loops closed. No frames for a tree (each link is projected alone)."""
    if not model.loop_links:
        return np.zeros(0, np.int64), {}
    frames = part_tracks.frames[model.parts[0]]
    for p in model.parts[1:]:
        frames = np.intersect1d(frames, part_tracks.frames[p], assume_unique=True)
    if len(frames) == 0:
        return frames, {}
    poses = {p: part_tracks.poses[p][np.searchsorted(part_tracks.frames[p], frames)]
             for p in model.parts}
    return frames, model.project_part_poses(poses)


@dataclass
class LinkEvaluation:
    """How well one link of a model explains a recording.

    Attributes
    ----------
    parent, child, type : str
        The link (part ids, the family's ``type_name``).
    loop : bool
        The link closes a loop.
    n : int
        Frames of the recording in which both parts are seen.
    position_error, orientation_error : float or None
        Mean error of each observation at its most likely latent value, metres and
        radians (None when n = 0).
    position_error_max, orientation_error_max : float or None
        Their largest values, metres and radians.
    latent_range : ndarray of shape (dof, 2) or None
        The smallest and largest latent value the recording's observations were taken
        at (the model's latent units), None when n = 0.
    latents : ndarray of shape (n, dof) or None
        Those latent values, one per observation.
    error_bars : dict or None
        Per key of the model's ``uncertainty``, the link refitted on this recording
        against the model's 95% bars: ``{"observed", "predicted", "ratio"}``
        (:func:`~vision_artic.learning.uncertainty.error_bar_check`); None without bars.
    within_error_bars : bool or None
        Every ratio is at most 1 (noise, not a changed mechanism); None without bars.
    """

    parent: str
    child: str
    type: str
    loop: bool
    n: int
    position_error: float | None = None
    orientation_error: float | None = None
    position_error_max: float | None = None
    orientation_error_max: float | None = None
    latent_range: np.ndarray | None = None
    latents: np.ndarray | None = None
    error_bars: dict | None = None
    within_error_bars: bool | None = None

    def to_dict(self) -> dict:
        """The row of ``evaluate --json`` (docs/formats.md): metres and radians."""
        return {"parent": self.parent, "child": self.child, "type": self.type,
                "loop": self.loop, "n": self.n, "position_error": self.position_error,
                "orientation_error": self.orientation_error,
                "position_error_max": self.position_error_max,
                "orientation_error_max": self.orientation_error_max,
                "error_bars": self.error_bars, "within_error_bars": self.within_error_bars}


def evaluate(model: KinematicModel, part_tracks: PartTracks) -> list[LinkEvaluation]:
    """Per-link errors of ``model`` on ``part_tracks``, one :class:`LinkEvaluation` per
    link of ``model.links``.

    Each observation is taken at its most likely latent value: for a tree, each link's
    own projection; for a closed chain, in frames where every part is seen, the
    mechanism's configuration fitted jointly with the loops closed (so a loop link is
    judged at the configuration the rest of the mechanism implies), elsewhere each link's
    own projection.
    """
    joint_frames, joint_q = _joint_configurations(model, part_tracks)
    out = []
    for lk in model.links:
        frames, T = part_tracks.pair(lk.parent, lk.child)
        row = LinkEvaluation(lk.parent, lk.child, lk.type, lk.loop, int(len(T)))
        if len(T):
            q = lk.model.project(T) if lk.dof else np.zeros((len(T), 0))
            if lk.dof and len(joint_frames):
                key = lk.name if lk.loop else lk.child
                _, at, jt = np.intersect1d(frames, joint_frames, assume_unique=True,
                                           return_indices=True)
                q[at] = joint_q[key][jt]
            e_p, e_r = pose_errors(lk.model.forward(q), T)
            if part_tracks.position_only or lk.model.position_only:
                e_r = np.zeros_like(e_r)
            row.position_error, row.orientation_error = float(np.mean(e_p)), float(
                np.mean(e_r))
            row.position_error_max, row.orientation_error_max = float(np.max(e_p)), float(
                np.max(e_r))
            row.latents = q
            row.latent_range = np.stack([q.min(axis=0), q.max(axis=0)], axis=1)
            check = error_bar_check(lk, T)
            row.error_bars = check["error_bars"]
            row.within_error_bars = check["within_error_bars"]
        out.append(row)
    return out


def evaluate_tracks(model: KinematicModel, tracks: Tracks) -> list[LinkEvaluation]:
    """:func:`evaluate` on a Tracks recording (parts found by their frame markers)."""
    return evaluate(model, model_part_tracks(model, tracks))
