"""Marker scenes for measuring the tracker against ground truth, frame by frame.

Each scene gives, for frame ``i`` of ``n_frames``, the markers as
``(marker id, side of the black square in metres, cam_T_marker)``: the marker's pose in
the camera frame (OpenCV's marker frame: x right, y up, z out of the face; metres), the
input :func:`vision_artic.render.render_markers_image` takes. ``bodies`` lists the
marker ids that move rigidly together (one part each), so part fusion can be measured
against the same truth.

- ``spread_<d>``: six markers spread over the view at ``d`` metres, swinging slowly
  (15 degrees) about tilted rest poses (up to 35 degrees off the optical axis, up to
  80 degrees off their line of sight).
- ``frontal``: one marker at 1.8 m, within 7 degrees of head-on (of its line of sight),
  wobbling as if hand-held.
- ``cabinet``: a body carrying two markers 0.36 m apart, nearly head-on at 1.8 m, with a
  drawer marker sliding out below them.
- ``window``: one marker on a sash sliding 0.8 m across the view, seen 60 degrees off
  frontal at 1.5 m.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.errors import VisionArticError

#: Side of every marker of these scenes, metres.
SIZE = 0.06
#: Rotation of a marker facing the camera head-on (its z axis towards the camera).
_FACING = Rotation.from_euler("x", 180, degrees=True)

Markers = list[tuple[int, float, np.ndarray]]


def _pose(R: Rotation, t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R.as_matrix()
    T[:3, 3] = t
    return T


@dataclass(frozen=True)
class TrackingScene:
    """A scene: ``markers(i, n_frames)``, the rigid bodies (tuples of marker ids) and the
    side of its markers (metres)."""

    name: str
    bodies: tuple[tuple[int, ...], ...]
    poses: Callable[[int, int], Markers]
    size: float = SIZE

    def markers(self, i: int, n_frames: int) -> Markers:
        """The markers of frame ``i`` of ``n_frames``: (id, side m, cam_T_marker (4, 4))."""
        return self.poses(i, n_frames)


def _spread(distance: float, size: float = SIZE) -> Callable[[int, int], Markers]:
    def poses(i: int, n: int) -> Markers:
        rng = np.random.default_rng(int(distance * 10))
        out = []
        for k in range(6):
            base = rng.uniform(-35, 35, 2)
            a = 15 * np.sin(2 * np.pi * i / n + k)
            R = _FACING * Rotation.from_euler("xyz", [base[0] + a, base[1] - a, 30 * k + i],
                                              degrees=True)
            t = [((k % 3) - 1) * 0.4 * distance, ((k // 3) - 0.5) * 0.3 * distance, distance]
            out.append((k + 1, size, _pose(R, np.array(t))))
        return out
    return poses


def _frontal(i: int, n: int) -> Markers:
    u = 2 * np.pi * i / n
    R = _FACING * Rotation.from_euler(
        "xyz", [3 * np.sin(u), 2.5 * np.cos(1.3 * u), 10 + 20 * i / n], degrees=True)
    t = np.array([0.1 + 0.05 * np.sin(0.7 * u), -0.05 + 0.02 * np.cos(u),
                  1.8 + 0.03 * np.sin(1.1 * u)])
    return [(1, SIZE, _pose(R, t))]


def _cabinet(i: int, n: int) -> Markers:
    u = 2 * np.pi * i / n
    # the body, nearly head-on, swaying a little as a hand-held camera does
    R = _FACING * Rotation.from_euler("xyz", [2 * np.sin(u), 4 + 2 * np.cos(0.8 * u), 0],
                                      degrees=True)
    cam_T_body = _pose(R, np.array([0.02 * np.sin(0.6 * u), 0.05, 1.8 + 0.02 * np.cos(u)]))
    drawer_out = 0.25 * (0.5 - 0.5 * np.cos(u))
    body_T = {1: _pose(Rotation.identity(), np.array([-0.18, 0.2, 0.0])),
              2: _pose(Rotation.identity(), np.array([0.18, 0.2, 0.0])),
              3: _pose(Rotation.identity(), np.array([0.0, -0.15, drawer_out]))}
    return [(m, SIZE, cam_T_body @ T) for m, T in body_T.items()]


def _window(i: int, n: int) -> Markers:
    R = _FACING * Rotation.from_euler("y", 60, degrees=True)
    x = -0.4 + 0.8 * i / max(n - 1, 1)
    return [(1, SIZE, _pose(R, np.array([x, 0.1, 1.5 + 0.4 * x])))]


SCENES: dict[str, TrackingScene] = {
    **{f"spread_{d:g}": TrackingScene(f"spread_{d:g}", (), _spread(d))
       for d in (0.5, 1.0, 2.0, 3.0)},
    # the same spread at 2 m with larger markers: the size a given accuracy needs
    **{f"spread_2_{round(s * 100)}cm": TrackingScene(f"spread_2_{round(s * 100)}cm", (),
                                                     _spread(2.0, s), s)
       for s in (0.08, 0.10, 0.12)},
    "frontal": TrackingScene("frontal", (), _frontal),
    "cabinet": TrackingScene("cabinet", ((1, 2),), _cabinet),
    "window": TrackingScene("window", (), _window),
}


def tracking_scene(name: str) -> TrackingScene:
    """The scene called ``name`` (one of :data:`SCENES`)."""
    if name not in SCENES:
        raise VisionArticError(f"unknown tracking scene {name!r}; one of {sorted(SCENES)}")
    return SCENES[name]
