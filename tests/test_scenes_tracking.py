"""The tracking benchmark's scenes (vision_artic.sim.scenes_tracking): what they claim."""

from __future__ import annotations

import numpy as np
import pytest

from vision_artic.errors import VisionArticError
from vision_artic.geometry import invert, marker_corners, transform_points, view_angles
from vision_artic.render import default_camera
from vision_artic.sim.scenes_tracking import SCENES, tracking_scene

N = 60


def _series(name: str) -> dict[int, np.ndarray]:
    out: dict[int, list] = {}
    for i in range(N):
        for m, size, T in tracking_scene(name).markers(i, N):
            assert size == tracking_scene(name).size
            out.setdefault(m, []).append(T)
    return {m: np.array(v) for m, v in out.items()}


@pytest.mark.parametrize("name", sorted(SCENES))
def test_every_marker_in_view_and_facing_the_camera(name):
    cam = default_camera()
    for T in _series(name).values():
        assert np.all(view_angles(T) < np.deg2rad(80 if name.startswith("spread") else 75))
        for Ti in T:
            uv = cam.project(transform_points(Ti, marker_corners(tracking_scene(name).size)))
            assert np.all((uv >= 0) & (uv < [cam.width, cam.height]))


def test_frontal_window_and_cabinet_are_what_they_say():
    ang = np.degrees(view_angles(_series("frontal")[1]))
    assert ang.max() < 7.0 and np.all(np.abs(_series("frontal")[1][:, 2, 3] - 1.8) < 0.05)
    win = _series("window")[1]
    assert np.allclose(np.degrees(view_angles(win)).mean(), 60, atol=8)
    assert np.ptp(win[:, 0, 3]) > 0.7  # slides across the view
    cab = _series("cabinet")
    rel = invert(cab[1]) @ cab[2]  # the two body markers move rigidly together
    assert np.allclose(rel, rel[0], atol=1e-9)
    assert np.linalg.norm(rel[0, :3, 3]) == pytest.approx(0.36)
    assert np.degrees(view_angles(cab[1])).max() < 8.0
    assert np.ptp((invert(cab[1]) @ cab[3])[:, 2, 3]) > 0.2  # the drawer slides out
    assert tracking_scene("cabinet").bodies == ((1, 2),)


def test_unknown_scene_is_a_clear_error():
    with pytest.raises(VisionArticError, match="unknown tracking scene 'oven'"):
        tracking_scene("oven")
