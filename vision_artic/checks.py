"""Plausibility checks of what a user gave: the mistakes that otherwise pass silently.

Each check returns one line in the project's words (or None when all is plausible); the
caller logs it as a warning or, where nothing sensible can come out, raises it as a
:class:`VisionArticError` (exit 2):

- :func:`marker_size_problem`: a marker side outside 5 mm .. 1 m (millimetres given as
  metres, e.g. ``marker_size_m=141`` for 14.1 cm);
- :func:`distance_problem`: markers estimated beyond 20 m from the camera or behind it
  (what a marker size in the wrong unit gives);
- :func:`millimetre_problem`: a tracks file whose positions look like millimetres
  (markers hundreds of "metres" apart or moving as far);
- :func:`moving_camera_problem`: ``static_camera`` when every part moves freely
  relative to the camera (turns about changing axes with no point fixed), which is what a
  hand-held camera, or an object carried about, looks like.

The calibration's image size is checked against the video's by the tracker
(:func:`vision_artic.tracking.track.track_video`, exit 2).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.part_tracks import CAMERA_PART, PartTracks
from vision_artic.core.tracks import Tracks

#: Plausible marker sides, metres (a 5 mm tag to a 1 m board).
MIN_MARKER_SIZE_M = 0.005
MAX_MARKER_SIZE_M = 1.0
#: Markers estimated farther from the camera than this (median), metres, are implausible.
MAX_DISTANCE_M = 20.0
#: Tracks whose markers lie this far apart or move this far (median / extent), in the
#: file's unit, are taken for millimetres: an articulated object spans metres at most.
MAX_OBJECT_SCALE_M = 20.0
#: Rotations between a frame and the reference frame smaller than this carry too little
#: of an axis to compare, degrees.
MIN_TURN_DEG = 10.0
#: Rotation axes (relative to the camera) spread more than this: the part does not turn
#: about one axis fixed in the camera's frame, degrees.
AXIS_SPREAD_DEG = 6.0
#: No point of the part stays within this of a point fixed in the camera's frame (RMS,
#: metres): it is not jointed to anything standing still with the camera.
FIXED_POINT_RMS_M = 0.03


def marker_size_problem(sizes: Mapping[int, float] | Iterable[float] | float | None,
                        option: str = "marker_size_m") -> str | None:
    """One line when a marker side (metres) is outside ``MIN_MARKER_SIZE_M ..
    MAX_MARKER_SIZE_M``: above it says what the value would be as millimetres."""
    if sizes is None:
        return None
    if isinstance(sizes, Mapping):
        values = list(sizes.values())
    elif isinstance(sizes, (int, float)):
        values = [sizes]
    else:
        values = list(sizes)
    bad = [float(s) for s in values if not MIN_MARKER_SIZE_M <= float(s) <= MAX_MARKER_SIZE_M]
    if not bad:
        return None
    s = bad[0]
    if s > MAX_MARKER_SIZE_M:
        return (f"{option} {s:g}: a marker {s:g} m wide? sizes are in metres; did you give "
                f"millimetres? ({s:g} mm is {option} {s / 1000:g})")
    return (f"{option} {s:g}: a marker {s * 1000:g} mm wide? sizes are in metres "
            f"(a side between {MIN_MARKER_SIZE_M * 1000:g} mm and {MAX_MARKER_SIZE_M:g} m "
            "is expected; 5 cm is 0.05)")


def distance_problem(tracks: Tracks) -> str | None:
    """One line when markers of camera-frame tracks lie beyond ``MAX_DISTANCE_M`` (their
    median distance) or behind the camera (z < 0 in some frame), naming them."""
    medians, behind = {}, []
    for m in tracks.markers:
        p = tracks.position[tracks.marker == m]
        medians[int(m)] = float(np.median(np.linalg.norm(p, axis=1)))
        if np.any(p[:, 2] < 0):
            behind.append(int(m))
    return distance_message(medians, behind)


def distance_message(median_distance: dict[int, float], behind: list[int]) -> str | None:
    """:func:`distance_problem`'s line from each marker's median distance from the camera
    (metres, in marker order) and the markers seen behind it; None when all is well."""
    far = [f"{m} ({d:.0f} m)" for m, d in median_distance.items() if d > MAX_DISTANCE_M]
    out = []
    if far:
        out.append(f"markers {', '.join(far[:4])}{' ...' if len(far) > 4 else ''} are "
                   f"estimated beyond {MAX_DISTANCE_M:g} m from the camera (is "
                   "marker_size_m in metres?)")
    if behind:
        out.append(f"markers {', '.join(map(str, behind[:6]))} are estimated behind the "
                   "camera in some frames (flipped poses or a wrong calibration)")
    return "; ".join(out) if out else None


def object_scale(tracks: Tracks) -> float:
    """The tracks' typical length in the file's unit: the median distance between two
    markers seen in one frame, or with one marker the extent of its positions (p5..p95
    box diagonal)."""
    if len(tracks) == 0:
        return 0.0
    markers = tracks.markers
    if len(markers) > 1:
        first = tracks.of_marker(markers[0])
        dists = []
        for m in markers[1:]:
            other = tracks.of_marker(m)
            _, a, b = np.intersect1d(first.frame, other.frame, return_indices=True)
            if len(a):
                dists.append(np.linalg.norm(first.position[a] - other.position[b], axis=1))
        if dists:
            return float(np.median(np.concatenate(dists)))
    p = tracks.position
    return float(np.linalg.norm(np.percentile(p, 95, axis=0) - np.percentile(p, 5, axis=0)))


def millimetre_problem(tracks: Tracks) -> str | None:
    """One line when the tracks' positions look like millimetres: markers
    ``MAX_OBJECT_SCALE_M`` or more apart (or a lone marker moving as far)."""
    scale = object_scale(tracks)
    if scale <= MAX_OBJECT_SCALE_M:
        return None
    what = "apart" if len(tracks.markers) > 1 else "of motion"
    return (f"{tracks.source}: the positions look like millimetres (markers {scale:.0f} "
            f"{what} at the median, metres expected); write the tracks in metres "
            "(divide tx, ty, tz by 1000)")


def _axis_spread_deg(R: Rotation) -> float | None:
    """Spread of the rotation axes of ``R`` (rotations from a reference, turned at least
    ``MIN_TURN_DEG``) about their principal direction, median angle, degrees; None
    with fewer than 3 such rotations."""
    rv = R.as_rotvec()
    ang = np.linalg.norm(rv, axis=1)
    keep = ang > np.deg2rad(MIN_TURN_DEG)
    if keep.sum() < 3:
        return None
    axes = rv[keep] / ang[keep, None]
    principal = np.linalg.svd(axes, full_matrices=False)[2][0]
    cos = np.clip(np.abs(axes @ principal), 0.0, 1.0)
    return float(np.degrees(np.median(np.arccos(cos))))


def _fixed_point_rms(T: np.ndarray) -> float:
    """RMS residual (metres) of the best point c of the part whose camera-frame position
    ``R_i c + t_i`` stays at one point c' in every frame (least squares in (c, c'))."""
    n = len(T)
    A = np.zeros((3 * n, 6))
    A[:, :3] = T[:, :3, :3].reshape(3 * n, 3)
    A[:, 3:] = -np.tile(np.eye(3), (n, 1))
    b = -T[:, :3, 3].reshape(3 * n)
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    return float(np.sqrt(np.mean((A @ x - b) ** 2) * 3))


def free_motion(T: np.ndarray) -> tuple[float, float] | None:
    """How freely poses ``camera_T_part`` (k, 4, 4) move: (axis spread in degrees, RMS
    of the best fixed point in metres), or None when the part barely turns (too few
    rotations of ``MIN_TURN_DEG`` from its median orientation to tell)."""
    R = Rotation.from_matrix(T[:, :3, :3])
    ref = R.mean()
    spread = _axis_spread_deg(R * ref.inv())
    if spread is None:
        return None
    return spread, _fixed_point_rms(T)


def moving_camera_problem(parts: PartTracks) -> str | None:
    """One line when, with a static camera (the part ``camera``), every other part moves
    freely relative to the camera: turns about axes more than ``AXIS_SPREAD_DEG`` apart
    with no point of it within ``FIXED_POINT_RMS_M`` of a fixed one. A hinge, a ball
    joint or a part standing still with the camera passes; a drawer, which barely
    turns, passes too (too little rotation to tell)."""
    if not parts.has_static_camera:
        return None
    found = []
    for p in parts.ids:
        if p == CAMERA_PART:
            continue
        m = free_motion(parts.poses[p])
        if m is None or m[0] <= AXIS_SPREAD_DEG or m[1] <= FIXED_POINT_RMS_M:
            return None
        found.append(f"{p}: axes {m[0]:.0f} deg apart, no fixed point within "
                     f"{m[1] * 100:.0f} cm")
    if not found:
        return None
    return ("static_camera: every part moves freely relative to the camera ("
            + "; ".join(found[:3]) + "): the camera, or the whole object, moved; the model "
            "would describe that motion. Drop static_camera, or film with the camera on "
            "a stand")
