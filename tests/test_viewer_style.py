"""The viewer stays readable (vision_artic.recording.style, .blueprint): short part
labels, ghost poses scaled to the link, a 3-D eye that frames the object, the cost plot
only with a timeline, detection colours that stand out on a grey floor."""

from __future__ import annotations

import numpy as np
import rerun.blueprint as rrb

from vision_artic.recording.blueprint import EYE_DISTANCE_PER_SIZE, blueprint, scene_eye
from vision_artic.recording.style import (
    GHOST_AXIS_M,
    MAX_GHOST_AXIS_M,
    PALETTE,
    ghost_axis_length,
    part_label,
)


def test_part_labels_stay_short():
    assert part_label("p0", [1, 2], {}) == "p0 [1, 2]"
    assert part_label("p0", list(range(0, 72, 4)), {}) == "p0 (18 markers)"
    assert part_label("p0", list(range(18)), {"p0": "door"}) == "p0 door (18 markers)"
    assert part_label("camera", [], {}) == "camera"


def test_ghost_axes_scale_with_the_link():
    drawer = np.c_[np.linspace(0, 0.05, 10), np.zeros(10), np.zeros(10)] + [0, 0, 0.1]
    door = np.c_[0.8 * np.cos(np.linspace(0, 1.2, 25)), 0.8 * np.sin(np.linspace(0, 1.2, 25)),
                 np.zeros(25)]
    small, large = ghost_axis_length(drawer), ghost_axis_length(door)
    assert small == GHOST_AXIS_M and GHOST_AXIS_M * 2 < large <= MAX_GHOST_AXIS_M
    assert ghost_axis_length(np.zeros((0, 3))) == GHOST_AXIS_M


def _eye(points):
    eye = scene_eye(points)
    return np.asarray(eye.position.as_arrow_array().to_pylist()[0]), np.asarray(
        eye.look_target.as_arrow_array().to_pylist()[0])


def test_the_3d_eye_frames_the_object():
    """A 1 m object 3 m away and a 20 cm one 0.5 m away are seen from a distance set by
    their size (not by their distance from the camera), looking at their middle."""
    rng = np.random.default_rng(0)
    for size, depth in ((1.0, 3.0), (0.2, 0.5)):
        pts = rng.uniform(-size / 2, size / 2, (500, 3)) + [0, 0, depth]
        eye, target = _eye(pts)
        assert np.linalg.norm(target - [0, 0, depth]) < 0.05 * size
        d = np.linalg.norm(eye - target)
        assert 0.9 * EYE_DISTANCE_PER_SIZE * size < d < 1.8 * EYE_DISTANCE_PER_SIZE * size
        assert eye[2] < target[2] and eye[1] < target[1]   # from the camera's side, above
    assert scene_eye(np.array([[0, 0, -1.0]])) is None       # behind the camera


def _view_kinds(bp: rrb.Blueprint) -> list[str]:
    found = []

    def walk(c):
        if isinstance(c, rrb.View):
            found.append(type(c).__name__)
        for child in getattr(c, "contents", []) or []:
            walk(child)
    walk(bp.root_container)
    return found


def test_cost_plot_only_with_a_timeline():
    assert "TimeSeriesView" in _view_kinds(blueprint(cost_timeline=True))
    kinds = _view_kinds(blueprint(cost_timeline=False))
    assert "TimeSeriesView" not in kinds
    assert {"GraphView", "TextDocumentView", "Spatial3DView"} <= set(kinds)


def _luminance(rgb) -> float:
    c = np.asarray(rgb, float) / 255
    c = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return float(c @ [0.2126, 0.7152, 0.0722])


def test_detection_colours_stand_out_on_a_grey_floor():
    """WCAG contrast ratio of each colour against a mid-grey floor (the table demo's,
    RGB 100) and the 3-D view's near-black background: at least 1.8 and 4.5 (tab10,
    the palette before, had 1.0-1.2 for its brown, red and dark blue on the floor)."""
    floor, dark = _luminance([100] * 3), _luminance([20] * 3)
    for rgb in PALETTE:
        lum = _luminance(rgb)
        assert (max(lum, floor) + 0.05) / (min(lum, floor) + 0.05) >= 1.8, rgb
        assert (lum + 0.05) / (dark + 0.05) >= 4.5, rgb
