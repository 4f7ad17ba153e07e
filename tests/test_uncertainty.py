"""Error bars of the link models and the structure margin (vision_artic.learning.uncertainty)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.stats import chi2

from tests.models.model_classes import MODEL_CLASSES, add_noise, make_hinge
from vision_artic.core.candidates import CandidateResult
from vision_artic.core.learn_config import UncertaintyConfig
from vision_artic.errors import VisionArticError
from vision_artic.learning.deviations import axis_deviation_deg, line_deviation_mm
from vision_artic.learning.uncertainty import (
    block_indices,
    block_length,
    link_uncertainty,
    region_radius,
    structure_margin,
)
from vision_artic.learning.uncertainty_text import format_uncertainty


def test_region_radius_of_many_gaussian_replicates_is_the_chi_square_radius():
    rng = np.random.default_rng(0)
    D = rng.normal(scale=2.0, size=(2000, 2))
    for level in (0.68, 0.95):
        want = 2.0 * math.sqrt(chi2.ppf(level, 2))
        assert region_radius(D, level) == pytest.approx(want, rel=0.06)


def test_region_radius_widens_for_few_replicates():
    rng = np.random.default_rng(1)
    D = rng.normal(size=(2000, 2))
    few = D[:6] / np.sqrt(np.mean(np.sum(D[:6] ** 2, axis=1)) / 2)  # same second moment
    many = D / np.sqrt(np.mean(np.sum(D ** 2, axis=1)) / 2)
    assert region_radius(few, 0.95) > 1.3 * region_radius(many, 0.95)


def test_axis_and_line_deviations_are_the_angle_and_the_offset():
    a = np.array([0.0, 0.0, 1.0])
    tilt = np.array([math.sin(math.radians(1.5)), 0.0, math.cos(math.radians(1.5))])
    assert np.linalg.norm(axis_deviation_deg(a, tilt)) == pytest.approx(1.5)
    assert np.linalg.norm(axis_deviation_deg(a, -tilt)) == pytest.approx(1.5)  # sign-free
    c = np.array([0.1, 0.2, 0.3])
    # the same direction, moved 4 mm sideways and 1 m along itself: 4 mm off
    off = line_deviation_mm(a, c, a, c + np.array([0.004, 0.0, 1.0]))
    assert np.linalg.norm(off) == pytest.approx(4.0)


def test_blocks_keep_runs_of_consecutive_frames():
    rng = np.random.default_rng(2)
    idx = block_indices(100, 10, rng)
    assert len(idx) == 50 and len(set(idx)) == 50 and idx.min() >= 0 and idx.max() < 100
    assert set(np.diff(idx.reshape(5, 10), axis=1).ravel()) == {1}  # whole blocks
    assert block_length(100, 0.5) == 1 and block_length(100, 4.2) == 9
    assert block_length(30, 50.0) == 6


@pytest.mark.parametrize("cls,kw", MODEL_CLASSES)
def test_every_family_reports_finite_error_bars(cls, kw):
    """Each family in LINK_MODELS: a dict of finite, positive radii (95% wider than 68%),
    and its own parameters deviate by nothing from themselves."""
    rng = np.random.default_rng(5)
    T = add_noise(make_hinge(rng, 120)["T"], 0.002, 0.01, rng)
    dof = cls.dofs[-1] if cls.dofs != (0,) else 0
    model = cls(sigma_position=0.004, sigma_orientation=0.02,
                **({"n_components": dof} if "n_components" in cls._get_param_names() else {}))
    model.fit(T)
    for v in model.uncertainty_deviations(model.params_dict()).values():
        assert np.allclose(v, 0.0, atol=1e-9)
    u = link_uncertainty(model, T, UncertaintyConfig(n_boot=4))
    assert u, f"{cls.type_name}: no uncertainty"
    radii = {k: v for k, v in u.items() if k.endswith("_95") and not isinstance(v, list)}
    assert radii
    for k, v in radii.items():
        if k == "pitch_95" and getattr(model, "pitch_", None) == 0.0:
            assert v == 0.0  # a hinge's pitch is set to 0 by every refit (not significant)
            continue
        assert v is not None and v > 0 and math.isfinite(v)
        assert u[k[:-3] + "_68"] < v
    json.dumps(u, allow_nan=False)


def test_hinge_error_bars_cover_the_truth_and_shrink_with_more_frames():
    rng = np.random.default_rng(7)
    from vision_artic.learning.models import RotationalLink

    def fit(n):
        h = make_hinge(rng, n, q_max=1.2)
        T = add_noise(h["T"], 0.003, 0.02, rng)
        m = RotationalLink(sigma_position=0.003, sigma_orientation=0.02).fit(T)
        return h, m, link_uncertainty(m, T, UncertaintyConfig(n_boot=8))

    h, m, small = fit(60)
    _, _, large = fit(480)
    err = float(np.linalg.norm(axis_deviation_deg(m.axis_, h["axis"])))
    assert err < 2.0 * small["axis_deg_95"]
    assert large["axis_deg_95"] < small["axis_deg_95"]
    assert large["center_mm_95"] < small["center_mm_95"]


def _cand(t, d, cost, se, held=None):
    c = CandidateResult(type=t, dof=d, cost=cost, cost_se=se)
    c.held_out = held
    return c


def test_margin_in_standard_errors_of_the_paired_difference():
    rng = np.random.default_rng(3)
    ll = rng.normal(size=400)
    best = _cand("rotational", 1, 1.0, 0.05, ll)
    other = _cand("prismatic", 1, 1.5, 0.05, ll - 0.5 + 0.1 * rng.normal(size=400))
    margin, runner = structure_margin([other, best], best)
    assert runner is other
    assert margin == pytest.approx(0.5 / (0.1 / math.sqrt(400)), rel=0.15)
    # without paired log-likelihoods: the fold errors combined
    margin, _ = structure_margin([_cand("rigid", 0, 1.2, 0.1), b := _cand("prismatic", 1, 1.0,
                                                                        0.1)], b)
    assert margin == pytest.approx(0.2 / math.sqrt(0.02))
    assert structure_margin([b], b) == (None, None)


def test_format_names_each_error_bar():
    class L:
        uncertainty = {"axis_deg_95": 0.42, "center_mm_95": 3.1}
        margin_se = 1.2
    text = format_uncertainty(L())
    assert "axis ±0.42°" in text and "hinge ±3.1 mm" in text and "close call" in text


def test_model_file_keeps_error_bars_and_rejects_bad_ones(tmp_path):
    from vision_artic.core.learn_config import LearnConfig
    from vision_artic.io.model_file import read_model, validate_model_dict, write_model
    from vision_artic.learning.learn import learn_tracks
    from vision_artic.sim import simulate

    sim = simulate("microwave", n_frames=120, seed=2, noise=(0.003, 0.02))
    cfg = LearnConfig(n_jobs=1)
    cfg.uncertainty.n_boot = 4
    model = learn_tracks(sim.tracks, cfg)
    lk = model.links[0]
    assert lk.uncertainty["axis_deg_95"] > 0 and lk.margin_se is not None
    path = tmp_path / "model.json"
    write_model(path, model)
    d = json.loads(path.read_text())
    assert d["links"][0]["uncertainty"]["n_boot"] == 4
    assert isinstance(d["links"][0]["close_call"], bool)
    back = read_model(path)
    assert back.links[0].uncertainty == lk.uncertainty
    assert back.links[0].margin_se == pytest.approx(lk.margin_se, abs=1e-3)
    d["links"][0]["uncertainty"] = {"axis_deg_95": "wide"}
    with pytest.raises(VisionArticError, match="uncertainty"):
        validate_model_dict(d)


def test_evaluate_tells_a_tilted_hinge_from_noise():
    from vision_artic.core.learn_config import LearnConfig
    from vision_artic.learning.evaluate import evaluate_tracks
    from vision_artic.learning.learn import learn_tracks
    from vision_artic.sim import make_object, simulate

    cfg = LearnConfig(n_jobs=1)
    cfg.uncertainty.n_boot = 6
    model = learn_tracks(simulate("microwave", n_frames=200, seed=2,
                                  noise=(0.003, 0.02)).tracks, cfg)
    (same,) = evaluate_tracks(model, simulate("microwave", n_frames=200, seed=6,
                                              noise=(0.003, 0.02)).tracks)
    assert same.within_error_bars is True
    obj = make_object("microwave")
    a = np.asarray(obj.joints[0].axis, dtype=float)
    tilt = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    obj.joints[0].axis = a * math.cos(math.radians(5)) + tilt / np.linalg.norm(tilt) * math.sin(
        math.radians(5))
    (tilted,) = evaluate_tracks(model, simulate(obj, n_frames=200, seed=6,
                                                noise=(0.003, 0.02)).tracks)
    assert tilted.within_error_bars is False
    assert tilted.error_bars["axis_deg"]["observed"] == pytest.approx(5.0, abs=1.0)
    assert tilted.error_bars["axis_deg"]["ratio"] > 2
    from vision_artic.learning.uncertainty_text import error_bar_lines

    assert "p0-p1: within the error bars (axis" in error_bar_lines([same])
    assert "p0-p1: OUTSIDE the error bars" in error_bar_lines([tilted])


def test_recording_draws_a_cone_of_the_axis_bar_and_a_hinge_region():
    from vision_artic.core.learn_config import LearnConfig
    from vision_artic.learning.learn import learn_tracks
    from vision_artic.recording.uncertainty import cone_strips, uncertainty_drawings
    from vision_artic.sim import simulate

    cfg = LearnConfig(n_jobs=1)
    cfg.uncertainty.n_boot = 4
    (lk,) = learn_tracks(simulate("microwave", n_frames=120, seed=2,
                                  noise=(0.003, 0.02)).tracks, cfg).links
    drawn = uncertainty_drawings(lk)
    assert {"axis_cone", "hinge_region", "bars"} <= set(drawn)
    apex, vec = np.zeros(3), np.array([0.0, 0.0, 0.5])
    strips = cone_strips(apex, vec, math.radians(2.0))
    rim = strips[0]
    assert np.allclose(np.linalg.norm(rim[:, :2], axis=1), 0.5 * math.tan(math.radians(2.0)))
    lk.uncertainty = None
    assert uncertainty_drawings(lk) == {}


def test_error_bars_in_workers_are_the_serial_ones():
    from vision_artic.core.learn_config import LearnConfig  #noqa: I001
    from vision_artic.core.learn_config import UncertaintyConfig as U
    from vision_artic.learning.learn import annotate_links, learn_tracks
    from vision_artic.sim import simulate

    cfg = LearnConfig(n_jobs=1)
    cfg.uncertainty.n_boot = 0
    links = learn_tracks(simulate("cabinet", n_frames=80, seed=1, noise=(0.003, 0.02)).tracks,
                         cfg).links
    assert len(links) >= 2
    annotate_links(links, U(n_boot=4), n_jobs=1)
    serial = [lk.uncertainty for lk in links]
    annotate_links(links, U(n_boot=4), n_jobs=2)
    assert [lk.uncertainty for lk in links] == serial and all(serial)
