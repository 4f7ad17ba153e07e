"""Model selection for one link: the right model wins on the simulated objects, also
with 5% flipped-pose outliers and with the Monte Carlo likelihood; the cost is Eq. 8."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vision_artic import sim
from vision_artic.core.part_tracks import PartTracks
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.io.model_file import candidate_to_dict
from vision_artic.learning.models.cross_validation import (
    candidate_specs,
    complexity_penalty,
    cross_validate,
)
from vision_artic.learning.models.robust import evenly_spaced
from vision_artic.learning.models.selection import select_model

OBJECTS = ["microwave", "cabinet", "garage_door", "yard_stick", "table_on_floor"]
#: 2 folds x 1 repeat keeps the tests fast; the default (3 repeats) is what the CLI uses.
FAST = dict(repeats=1)


def _first_link(name: str, n: int = 60, outliers: float = 0.0, seed: int = 1):
    """Relative poses parent_T_child of the object's first link and its truth."""
    s = sim.simulate(name, n_frames=n, seed=seed, noise=(0.002, 0.01), outliers=outliers)
    truth = s.ground_truth()["links"][0]
    pt = PartTracks.from_tracks(s.tracks)
    by_marker = {pt.markers[p][0]: p for p in pt.ids}
    _, T = pt.pair(by_marker[truth["parent_marker"]], by_marker[truth["child_marker"]])
    return T, truth


@pytest.mark.parametrize("name", OBJECTS)
def test_right_model_wins(name):
    T, truth = _first_link(name)
    r = select_model(T, SelectionConfig(**FAST))
    assert (r.best.type, r.best.dof) == (truth["type"], truth["dof"]), r.candidates
    assert r.model is not None and r.model.type_name == truth["type"]
    # the winner predicts held-out poses within a few noise sigmas (2-DOF: 30 training
    # samples over a 0.8 m x 0.6 m area)
    assert r.best.error_position < (0.01 if truth["dof"] < 2 else 0.025)
    # the range of the final model covers the true one (1-DOF parametric)
    if truth["type"] in ("rotational", "prismatic"):
        (lo, hi), (tlo, thi) = r.model.latent_range_[0], truth["range"][0]
        assert hi - lo == pytest.approx(thi - tlo, abs=0.05)


@pytest.mark.parametrize("name", OBJECTS)
def test_outliers_change_no_selection(name):
    T, truth = _first_link(name, outliers=0.05)
    r = select_model(T, SelectionConfig(**FAST))
    assert (r.best.type, r.best.dof) == (truth["type"], truth["dof"]), r.candidates


@pytest.mark.parametrize("name", ["microwave", "garage_door", "table_on_floor"])
def test_mc_selects_like_max(name):
    T, truth = _first_link(name)
    r = select_model(T, SelectionConfig(likelihood="mc", n_mc=256, **FAST))
    assert (r.best.type, r.best.dof) == (truth["type"], truth["dof"]), r.candidates


def test_cost_components():
    T, _ = _first_link("cabinet", n=40)
    cfg = SelectionConfig(folds=2, repeats=2, candidates=("rigid", "prismatic"))
    res = cross_validate("prismatic", 1, T, cfg)
    assert res.ok and res.cost == pytest.approx(res.nll + res.penalty)
    # n = 40, 2 folds: 20 train / 20 test in every split
    expect = 0.5 * 1 * math.log(20) + 0.5 * res.n_params * math.log(20) / 20
    assert res.penalty == pytest.approx(expect)
    assert complexity_penalty(0, 6, 100, 50) == pytest.approx(3 * math.log(100) / 50)
    assert complexity_penalty(2, 0, 10, 10) == pytest.approx(math.log(10))
    # the data term is minus the mean held-out log-likelihood of the max approximation
    rigid = cross_validate("rigid", 0, T, cfg)
    assert rigid.nll > res.nll  # a drawer is not rigid


def test_candidates_and_failures():
    specs = candidate_specs(SelectionConfig(candidates=("rigid", "prismatic", "rotational",
                                                        "lle_gp")))
    assert specs == [("rigid", 0), ("prismatic", 1), ("rotational", 1), ("lle_gp", 1),
                     ("lle_gp", 2)]
    assert candidate_specs(SelectionConfig(max_dof=0)) == [("rigid", 0)]
    assert ("lle_gp", 3) in candidate_specs(SelectionConfig(family_dofs={"lle_gp": (1, 2, 3)}))
    assert ("lle_gp", 3) not in candidate_specs(SelectionConfig(
        max_dof=2, family_dofs={"lle_gp": (1, 2, 3)}))
    # 6 observations: LLE/GP cannot be fitted on 3 training samples: skipped, not fatal
    T, _ = _first_link("cabinet", n=6)
    r = select_model(T, SelectionConfig(**FAST))
    failed = {(c.type, c.dof) for c in r.candidates if not c.ok}
    assert ("lle_gp", 2) in failed and all(c.failed or c.pruned for c in r.candidates
                                           if not c.ok)
    assert r.best is not None and r.best.type in ("rigid", "prismatic", "rotational")
    assert list(evenly_spaced(10, 4)) == [0, 3, 6, 9]
    assert np.array_equal(evenly_spaced(3, 5), np.arange(3))


def test_pruning_is_exact_and_recorded():
    """Pruned candidates could not have won: the selection and every scored cost are
    those of the unpruned run; pruned ones are listed with a bound above the best."""
    T, truth = _first_link("microwave")
    on = select_model(T, SelectionConfig(**FAST))
    off = select_model(T, SelectionConfig(prune=False, **FAST))
    assert (on.best.type, on.best.dof) == (off.best.type, off.best.dof) == ("rotational", 1)
    pruned = [c for c in on.candidates if c.pruned]
    assert {(c.type, c.dof) for c in pruned} >= {("lle_gp", 2)}
    full = {(c.type, c.dof): c for c in off.candidates}
    for c in on.candidates:
        ref = full[(c.type, c.dof)]
        if c.pruned:
            # a true lower bound (unpruned, a family the data cannot show fails instead)
            assert c.bound >= on.best.cost and (ref.failed or ref.cost >= c.bound)
            d = candidate_to_dict(c)
            assert d["pruned"] is True and d["cost"] is None and d["bound"] == c.bound
        elif c.failed:  # a family the data cannot show (a screw that does not advance)
            assert ref.failed == c.failed
        else:
            assert c.cost == pytest.approx(ref.cost, abs=1e-12)
    # a rigid pair: the 1-DOF models are bounded away by the rigid cost
    rng = np.random.default_rng(0)
    R = np.tile(np.eye(4), (40, 1, 1))
    R[:, :3, 3] = [0.3, 0.1, 0.0] + rng.normal(0, 0.002, (40, 3))
    r = select_model(R, SelectionConfig(**FAST))
    assert r.best.type == "rigid"
    assert all(c.pruned for c in r.candidates if c.dof > 0)


@pytest.mark.parametrize("kw, match", [
    (dict(sigma_position=0.0), "sigma_position must be"),
    (dict(sigma_orientation=-1.0), "sigma_orientation must be"),
    (dict(sigma_position=math.nan), "sigma_position must be"),
    (dict(outlier_ratio=1.0), r"SelectionConfig.outlier_ratio must be a number in \[0, 1\)"),
    (dict(outlier_ratio=-0.1), "outlier_ratio must be"),
    (dict(folds=1), "folds must be an integer >= 2"),
    (dict(repeats=0), "repeats must be an integer >= 1"),
    (dict(likelihood="mean"), "likelihood must be one of 'max', 'mc'"),
    (dict(n_mc=0), "n_mc must be"),
    (dict(max_dof=-1), "max_dof must be"),
    (dict(max_gp_samples=0), "max_gp_samples must be"),
    (dict(cv_gp_restarts=-1), "cv_gp_restarts must be"),
    (dict(candidates=("rigid", "screw")), "candidates names an unknown model 'screw'"),
    (dict(candidates=()), "candidates must be a non-empty list"),
    (dict(family_dofs={"lle_gp": (1, 4)}), "family_dofs of lle_gp must be of"),
    (dict(family_dofs={"screw": (1,)}), "family_dofs names an unknown model 'screw'"),
])
def test_config_validate_names_the_bad_value(kw, match):
    from vision_artic.errors import VisionArticError

    SelectionConfig().validate()
    SelectionConfig(likelihood="mc", cv_gp_restarts=None, max_dof=3,
                    family_dofs={"lle_gp": (1, 2, 3)}).validate()
    with pytest.raises(VisionArticError, match=match):
        SelectionConfig(**kw).validate()


def test_held_out_log_likelihoods_are_those_of_the_first_repeat():
    """cross_validate records each observation's log-likelihood where the first repeat
    of the folds held it out (the winner's paired comparison reads them, fitting
    nothing again): the same as fitting those folds by hand."""
    from sklearn.base import clone

    from vision_artic.learning.models.cross_validation import cv_splits, fit_subset, make_model

    T, _ = _first_link("microwave", n=80)
    cfg = SelectionConfig()
    res = cross_validate("rotational", 1, T, cfg)
    ll, ll_pos = np.full(len(T), np.nan), np.full(len(T), np.nan)
    positions = make_model("rotational", 1, SelectionConfig(position_only=True))
    for train, test in cv_splits(len(T), cfg)[:cfg.folds]:
        model = clone(make_model("rotational", 1, cfg, cv=True))
        model.fit(T[fit_subset("rotational", train, cfg, cv=True)])
        e_p, e_r = model.residuals(T[test])
        ll[test], ll_pos[test] = model.log_obs(e_p, e_r), positions.log_obs(e_p, e_r)
    np.testing.assert_allclose(res.held_out, ll, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.held_out_position, ll_pos, rtol=0, atol=1e-12)
    pruned = cross_validate("lle_gp", 1, T, cfg, stop_above=-1e9)
    assert pruned.pruned and pruned.held_out is None


def test_final_lle_gp_model_keeps_the_embedding_its_folds_shared():
    from vision_artic.learning.models.cross_validation import (
        fit_final,
        fit_subset,
        make_model,
    )

    T, _ = _first_link("garage_door", n=80)
    cfg = SelectionConfig()
    model, used = fit_final("lle_gp", 1, T, cfg)
    folds = make_model("lle_gp", 1, cfg, cv=True).for_subsets_of(
        T[fit_subset("lle_gp", np.arange(len(T)), cfg, cv=True)])
    assert model.method == folds.method != "auto"
    assert model.method_ == folds.method
    assert (model.neighbor_scales, model.denoise) == (folds.neighbor_scales, folds.denoise)
    assert len(used) == len(T)
    own = fit_final("lle_gp", 1, T, SelectionConfig(reuse_embedding=False))[0]
    assert own.method == "auto"


def test_later_repeats_keep_the_start_the_first_repeat_agreed_on(monkeypatch):
    """Where both folds of the first repeat kept the same hinge start, the second repeat
    refines only that one; the first repeat's held-out log-likelihoods are those of
    fitting every start, and so here is the cost (the second repeat's folds keep it too)."""
    import dataclasses

    from vision_artic.learning.models.rotational import RotationalLink

    T, _ = _first_link("microwave", n=80)
    cfg = SelectionConfig()
    calls = []
    led = RotationalLink._position_led

    def counted(self, *args):
        calls.append(1)
        return led(self, *args)

    monkeypatch.setattr(RotationalLink, "_position_led", counted)
    off = cross_validate("rotational", 1, T, dataclasses.replace(cfg, reuse_fold_choices=False))
    assert len(calls) == cfg.folds * cfg.repeats
    calls.clear()
    on = cross_validate("rotational", 1, T, cfg)
    assert len(calls) == cfg.folds
    np.testing.assert_array_equal(on.held_out, off.held_out)
    assert on.cost == off.cost
