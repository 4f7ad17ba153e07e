"""Joint-constrained refinement of a learned model: each parametric link's joint
re-estimated from the markers' image corners over all frames (:func:`refine_model`).

Per-marker poses of far, near-frontal markers have a large depth and tilt error; a
pose-level fit weighs that error like any other, the image corners do not. Where the
learner's model explains the motion (the corners under the refined joint fit about as
well as each marker's own pose does), the link's model is replaced by the refined one.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.model import KinematicModel, Link
from vision_artic.core.part_tracks import CAMERA_PART, PartTracks
from vision_artic.core.tracks import CORNER_COLUMNS, Tracks
from vision_artic.geometry import marker_corners, transform_points
from vision_artic.refine.joints import joint_params
from vision_artic.refine.problem import LinkObservations, LinkRefinement, refine_link

__all__ = ["ModelRefinement", "link_observations", "refine_model"]

log = logging.getLogger(__name__)

#: At most this many frames (evenly spaced) per link enter the fit.
MAX_FRAMES = 150
#: The refined joint explains the motion when the median and the 90th percentile of the
#: observations' RMS corner errors under it are at most this many times the tracker's
#: (its per-marker poses' reprojection errors of the same observations)...
EXPLAINS_FACTOR = 3.0
#: ... or at most this many pixels (a per-marker PnP's residual understates the corner
#: noise: two degrees of freedom of its eight coordinates are left).
EXPLAINS_PX = 0.2


@dataclass
class ModelRefinement:
    """A model with its refined links, and what each link's refinement found.

    Attributes
    ----------
    model : KinematicModel
        The learner's model with each accepted link's model replaced.
    links : dict of str to LinkRefinement
        Each refined link's result, by link name (``parent-child``), accepted or not.
    accepted : list of str
        The names of the links whose model was replaced.
    """

    model: KinematicModel
    links: dict[str, LinkRefinement] = field(default_factory=dict)
    accepted: list[str] = field(default_factory=list)


def link_observations(tracks: Tracks, parts: PartTracks, part_T_marker: Mapping[int, np.ndarray],
                      marker_sizes: Mapping[int, float], parent: str, child: str,
                      max_frames: int = MAX_FRAMES) -> LinkObservations | None:
    """The corners of the parent's and the child's markers in the frames both are seen
    (at most ``max_frames``, evenly spaced); None without enough of them.

    ``tracks``: ``cam_T_marker`` with the corner columns (pixels); ``parts``: the fused
    ``cam_T_part``; ``part_T_marker``: each marker in its part frame (metres);
    ``marker_sizes``: sides (metres).
    """
    if not all(c in tracks.extra for c in CORNER_COLUMNS) or tracks.position_only:
        return None
    frames, _ = parts.pair(parent, child)
    if len(frames) < 3:
        return None
    if len(frames) > max_frames:
        frames = frames[np.unique(np.linspace(0, len(frames) - 1, max_frames).round()
                                  .astype(int))]
    pf, pc = parts.frames[parent], parts.frames[child]
    cam_T_parent = parts.poses[parent][np.searchsorted(pf, frames)]
    cam_T_child = parts.poses[child][np.searchsorted(pc, frames)]
    side = {m: False for m in parts.markers[parent]} | {m: True for m in parts.markers[child]}
    rows = np.flatnonzero(np.isin(tracks.marker, list(side)) & np.isin(tracks.frame, frames))
    uv = np.stack([tracks.extra[c][rows] for c in CORNER_COLUMNS], axis=1).astype(float)
    good = np.all(np.isfinite(uv), axis=1)
    rows, uv = rows[good], uv[good].reshape(-1, 4, 2)
    markers = tracks.marker[rows].astype(int)
    on_child = np.array([side[m] for m in markers], dtype=bool)
    if not on_child.any() or (parent != CAMERA_PART and on_child.all()):
        return None
    rep = tracks.extra.get("reproj_err")
    obj = {m: transform_points(np.asarray(part_T_marker[m]), marker_corners(marker_sizes[m]))
           for m in side}
    return LinkObservations(
        frames=frames, cam_T_parent=cam_T_parent, cam_T_child=cam_T_child,
        frame_index=np.searchsorted(frames, tracks.frame[rows]).astype(np.int64),
        on_child=on_child, object_points=np.stack([obj[m] for m in markers]),
        corners=uv, parent_fixed=parent == CAMERA_PART,
        reproj_err=None if rep is None else np.asarray(rep, dtype=float)[rows])


def _corner_noise(tracks: Tracks) -> float:
    """The tracker's median per-marker RMS reprojection error (pixels; 0.5 without it)."""
    rep = tracks.extra.get("reproj_err")
    if rep is None or not np.isfinite(rep).any():
        return 0.5
    return float(np.nanmedian(rep))


def _fits_px(obs: LinkObservations, noise: float) -> np.ndarray:
    """Per observation (r,), the RMS corner error (pixels) within which it fits a joint:
    ``EXPLAINS_FACTOR`` times the tracker's own, at least ``EXPLAINS_PX``."""
    rep = np.full(len(obs.frame_index), noise) if obs.reproj_err is None else \
        np.where(np.isfinite(obs.reproj_err), obs.reproj_err, noise)
    return np.maximum(EXPLAINS_FACTOR * rep, EXPLAINS_PX)


def _explains(res: LinkRefinement, obs: LinkObservations, noise: float) -> bool:
    """The refined joint fits the corners about as well as the tracker's own poses:
    median and 90th percentile (see :data:`EXPLAINS_FACTOR`, :data:`EXPLAINS_PX`)."""
    rep = obs.reproj_err
    if rep is None or not np.isfinite(rep).any():
        med = p90 = noise
    else:
        med, p90 = float(np.nanmedian(rep)), float(np.nanpercentile(rep, 90))
    return bool(res.rms_after <= max(EXPLAINS_FACTOR * med, EXPLAINS_PX)
                and res.rms_after_p90 <= max(EXPLAINS_FACTOR * p90, EXPLAINS_PX))


def refine_model(model: KinematicModel, tracks: Tracks, parts: PartTracks,
                 part_T_marker: Mapping[int, np.ndarray], marker_sizes: Mapping[int, float],
                 intrinsics: CameraIntrinsics) -> ModelRefinement:
    """Re-estimate each rotational and prismatic link of ``model`` from the corners.

    Parameters
    ----------
    model : KinematicModel
        The learner's model of ``parts``.
    tracks : Tracks
        The raw marker tracks with their corners (pixels) and ``reproj_err``.
    parts : PartTracks
        The fused part poses ``cam_T_part`` the model was learned on, metres.
    part_T_marker : mapping of int to ndarray of shape (4, 4)
        Each marker's pose in its part frame (``RigidPartGrouping.part_T_marker_``).
    marker_sizes : mapping of int to float
        Each marker's side, metres.
    intrinsics : CameraIntrinsics
        The camera of the corners.

    Returns
    -------
    ModelRefinement
        The model (a copy; ``model`` is not changed) with every link whose refined joint
        explains the corners (median and 90th percentile of the RMS corner errors at
        most ``EXPLAINS_FACTOR`` times the tracker's, or ``EXPLAINS_PX``) replaced, and
        each link's result.
    """
    noise = _corner_noise(tracks)
    out = ModelRefinement(model=model)
    links: list[Link] = []
    for link in model.links:
        joint = None if link.loop else joint_params(link.model)
        obs = None if joint is None else link_observations(
            tracks, parts, part_T_marker, marker_sizes, link.parent, link.child)
        if obs is None:
            links.append(link)
            continue
        try:
            res = refine_link(obs, joint, intrinsics, sigma_px=max(noise, 0.1),
                              inlier_px=_fits_px(obs, noise))
        except (ValueError, np.linalg.LinAlgError) as exc:  # a degenerate problem
            log.info("%s: link %s not refined: %s", model.source, link.name, exc)
            links.append(link)
            continue
        out.links[link.name] = res
        explains = _explains(res, obs, noise)
        log.info("%s: link %s refined on %d frames: median corner error %.2f -> %.2f px, "
                 "90th percentile %.2f px (tracker %.2f px)%s", model.source, link.name,
                 len(obs.frames), res.rms_before, res.rms_after, res.rms_after_p90, noise,
                 "" if explains else "; not kept")
        if explains:
            links.append(dataclasses.replace(link, model=res.model))
            out.accepted.append(link.name)
        else:
            links.append(link)
    out.model = dataclasses.replace(model, links=links)
    return out
