"""The lasting side offsets of an image whose edges lie on a grid (point-sampled)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from test_bias_model import INTR, K, hinge_case, project, tracks_of

from vision_artic.core.pose_errors import PoseErrorModel
from vision_artic.geometry import make_transforms, marker_corners
from vision_artic.learning.bias_model import pose_error_model, systematic_deviations
from vision_artic.learning.models import LINK_MODELS
from vision_artic.learning.uncertainty_edge_phase import (
    side_end_cov,
    side_phase_sigma,
    side_to_corners,
)


def square(side_px=32.0, roll_deg=0.0, centre=(640.3, 360.7)):
    a = np.radians(roll_deg)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    q = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * side_px / 2
    return q @ R.T + centre


def test_a_side_along_the_rows_keeps_the_whole_quantisation_a_tilted_one_averages_it():
    s = side_phase_sigma(np.stack([square(), square(roll_deg=20)]), 0.5)
    assert s[0] == pytest.approx(np.full(4, 0.5 / np.sqrt(12)), rel=0.01)
    assert np.all(s[1] < 0.02 * 0.5 / np.sqrt(12))
    assert np.all(side_phase_sigma(square()[None], 0.0) == 0)


@pytest.mark.parametrize("cross_px", [0.0, 0.1, 0.25, 0.6, 1.5])
def test_the_model_is_a_line_fitted_to_a_point_sampled_edge(cross_px):
    # an edge 30 px long crossing cross_px rows, sampled every 0.5 px and placed on the
    # 0.5 px grid; the line fitted to its error, at the two ends, over the edge's phase
    step, L = 0.5, 30.0
    x = np.arange(0, L, step) + step / 2
    F = np.column_stack([np.ones_like(x), x / L - 0.5])
    ends = []
    for y0 in np.linspace(0, step, 400, endpoint=False):
        y = y0 + x * cross_px / L
        a, b = np.linalg.lstsq(F, np.round(y / step) * step - y, rcond=None)[0]
        ends.append([a - b / 2, a + b / 2])
    q = np.array([[0, 0], [L, cross_px], [L, cross_px + L], [0, L]], dtype=float)
    model = side_end_cov(q[None], step)[0, 0]
    assert model == pytest.approx(np.cov(np.array(ends).T, bias=True), rel=0.1, abs=4e-4)


def test_side_offsets_move_the_corners_as_the_shifted_lines_meet():
    rng = np.random.default_rng(0)
    q = square(roll_deg=7) + rng.normal(scale=2.0, size=(4, 2))
    d = rng.normal(scale=0.3, size=(4, 2))                 # per side: at start, at end
    centre = q.mean(axis=0)
    lines = []
    for k in range(4):
        a, b = q[k], q[(k + 1) % 4]
        u = (b - a) / np.linalg.norm(b - a)
        n = np.array([u[1], -u[0]])
        n = n if n @ (0.5 * (a + b) - centre) > 0 else -n
        a2, b2 = a + d[k, 0] * n, b + d[k, 1] * n          # the moved side's ends
        t = (b2 - a2) / np.linalg.norm(b2 - a2)
        m = np.array([t[1], -t[0]])
        lines.append((m, m @ a2))
    moved = np.array([np.linalg.solve(np.stack([lines[j - 1][0], lines[j][0]]),
                                      [lines[j - 1][1], lines[j][1]]) for j in range(4)])
    A = side_to_corners(q[None])[0]
    assert np.allclose(q.reshape(-1) + A @ d.reshape(-1), moved.reshape(-1), atol=0.01)


def still_marker_tracks(roll_deg, n=40):
    """A still marker 2 m away, head-on, rolled by roll_deg in the image."""
    R = Rotation.from_rotvec([np.pi, 0, 0]) * Rotation.from_rotvec([0, 0, np.radians(roll_deg)])
    T = np.repeat(make_transforms(R, [0.0, 0.0, 2.0]), n, axis=0)
    c = np.stack([project(t, marker_corners(0.08)) for t in T])
    return T, tracks_of(T, c, 0)


def test_only_a_stated_step_adds_side_offsets_and_only_to_sides_along_the_rows():
    _, aligned = still_marker_tracks(0.0)
    _, rolled = still_marker_tracks(25.0)
    plain = pose_error_model(aligned, INTR, {"p": [0]}, lambda m: 0.08)
    assert plain.side_cov_px2 == {}
    stepped = pose_error_model(aligned, INTR, {"p": [0]}, lambda m: 0.08, edge_step_px=0.5)
    assert stepped.side_cov_px2["p"] == pytest.approx(np.full((1, 4, 2, 2), 0.25 / 12),
                                                      rel=0.03)
    tilted = pose_error_model(rolled, INTR, {"p": [0]}, lambda m: 0.08, edge_step_px=0.5)
    assert np.all(np.sqrt(np.diagonal(tilted.side_cov_px2["p"], axis1=-2, axis2=-1)) < 0.01)
    INTR.extra["edge_step_px"] = 0.5
    try:
        stated = pose_error_model(aligned, INTR, {"p": [0]}, lambda m: 0.08)
    finally:
        del INTR.extra["edge_step_px"]
    assert np.allclose(stated.side_cov_px2["p"], stepped.side_cov_px2["p"])


def test_side_offsets_widen_the_axis_of_a_head_on_part_and_leave_the_rest_unchanged():
    parent, child, rel = hinge_case()
    # the parent seen 8 degrees off head-on (exactly head-on, an aspect error is a tilt
    # only to second order: the least-squares pose change has none)
    parent = parent @ make_transforms(Rotation.from_rotvec([np.radians(8), 0, 0]),
                                      [0.0, 0.0, 0.0])[0]
    child = parent @ rel
    model = LINK_MODELS["rotational"](sigma_position=5e-4).fit(rel)
    X = marker_corners(0.05)

    def pem(side):
        return PoseErrorModel(camera_matrix=K, part_corners={"a": X, "b": X},
                              corner_sigma_px={"a": np.full(4, 0.02), "b": np.full(4, 0.02)},
                              side_cov_px2=side, n_draws=3)

    none = systematic_deviations(model, parent, child, "a", "b", pem({}))
    zero = systematic_deviations(model, parent, child, "a", "b",
                                 pem({"a": np.zeros((1, 4, 2, 2))}))
    sides = systematic_deviations(model, parent, child, "a", "b",
                                  pem({"a": np.full((1, 4, 2, 2), 0.15 ** 2)}))
    for k in none:  # a zero side term draws nothing: the corner draws are as before
        assert np.array_equal(none[k], zero[k])
    assert np.sqrt((sides["axis_deg"] ** 2).sum(1)).mean() > 3 * np.sqrt(
        (none["axis_deg"] ** 2).sum(1)).mean()
