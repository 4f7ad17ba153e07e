"""The one-standard-error rule in model selection: the margin is the measured standard
error of the paired difference of held-out log-likelihoods."""

import numpy as np
import pytest

from vision_artic.core.candidates import CandidateResult
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.learning.autocorrelation import paired_standard_error
from vision_artic.learning.models.cross_validation import held_out_log_likelihood
from vision_artic.learning.models.one_se_rule import (
    ONE_SE_CAP,
    simplest_within_one_se,
    within_one_se,
)
from vision_artic.learning.models.selection import select_model


def _c(cost, kind="rotational"):
    return CandidateResult(type=kind, dof=1, cost=cost)


def test_rule():
    best = _c(-14.32)
    assert within_one_se(best, best, 0.0)
    assert within_one_se(_c(-14.31, kind="prismatic"), best, 0.05)      # within noise
    assert not within_one_se(_c(-14.25, kind="prismatic"), best, 0.05)  # beyond one SE
    assert not within_one_se(_c(-14.31, kind="prismatic"), best, 0.0)


def test_across_latent_dimensions_the_fold_rule_with_its_cap():
    """Rigid (d = 0) against a 1-DOF winner: the standard error of the winner's cost
    over the folds, at most ONE_SE_CAP (no paired fits: the poses are not needed)."""
    def pick(rigid_cost, best_se):
        res = [CandidateResult(type="rigid", dof=0, cost=rigid_cost),
               CandidateResult(type="rotational", dof=1, cost=-14.32, cost_se=best_se)]
        return res[simplest_within_one_se(None, SelectionConfig(), res, [0, 1], 1, [0, 1])]

    assert pick(-14.31, 0.05).type == "rigid"        # within noise
    assert pick(-14.25, 0.05).type == "rotational"   # beyond one SE
    assert pick(-14.32 + 2 * ONE_SE_CAP, 3.0).type == "rotational"  # the cap holds


@pytest.mark.real
def test_kitchen_drawer_with_a_huge_hinge_tie_is_prismatic(data_dir):
    # M2U00395 (a drawer): a 100 m-radius hinge fits 0.01 nats better than the slider
    from vision_artic.core.part_tracks import PartTracks
    from vision_artic.io.articulation_logs import read_articulation_log

    path = data_dir / "articulation" / "kitchen" / "M2U00395.log"
    parts = PartTracks.from_tracks(read_articulation_log(path))
    _, T = parts.pair("p0", "p1")
    r = select_model(T, SelectionConfig())
    assert r.best.type == "prismatic", [(c.type, c.cost) for c in r.candidates]
    costs = {c.type: c.cost for c in r.candidates if c.ok}
    assert costs["rotational"] <= costs["prismatic"]  # the tie the rule resolves
    plain = select_model(T, SelectionConfig(one_se_rule=False))
    assert plain.best.type == "rotational"
    # the margin is measured: the standard error of the paired held-out difference,
    # which covers the tie
    cfg = SelectionConfig()
    se = paired_standard_error(held_out_log_likelihood("rotational", 1, T, cfg)[0],
                               held_out_log_likelihood("prismatic", 1, T, cfg)[0])
    assert costs["prismatic"] - costs["rotational"] <= se < 0.1
    assert np.isfinite(se)
