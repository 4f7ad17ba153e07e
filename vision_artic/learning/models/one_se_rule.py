"""The one-standard-error rule: the simplest candidate the lowest-cost one does not
beat by more than one standard error (see docs/selection.md)."""

from __future__ import annotations

import logging
import math

import numpy as np

from vision_artic.core.candidates import CandidateResult
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.learning.autocorrelation import paired_standard_error
from vision_artic.learning.models.cross_validation import candidate_family
from vision_artic.learning.models.nested import nested_wins, nesting_winner, nests

logger = logging.getLogger(__name__)


#: Largest tolerance of the one-standard-error rule between candidates of different
#: latent dimensions, nats per held-out observation: two candidates closer than this
#: are practically equivalent (a likelihood ratio of 1.1 per observation).
ONE_SE_CAP = 0.1


def fold_se(cand: CandidateResult) -> float:
    """Standard error of ``cand``'s cost over the folds (0 if unknown)."""
    return cand.cost_se if math.isfinite(cand.cost_se) else 0.0


def within_one_se(cand: CandidateResult, best: CandidateResult, se: float) -> bool:
    """The one-standard-error rule: ``cand`` is as good as ``best`` when its cost
    exceeds the lowest by no more than ``se``, the standard error of the difference
    (nats per held-out observation; :func:`paired_standard_error`)."""
    return cand is best or cand.cost - best.cost <= se


def simplest_within_one_se(T: np.ndarray, config: SelectionConfig,
                            results: list[CandidateResult], ok: list[int],
                            i_best: int, order: list[int]) -> int:
    """The winner: the simplest candidate (first in ``order``) of ``ok`` that the
    lowest-cost one ``i_best`` does not beat by more than one standard error.

    - Of the same latent dimension, a more complex model (rotational over prismatic,
      LLE/GP over both) must beat a simpler one by more than the measured uncertainty
      of the difference of their held-out log-likelihoods, paired over the
      observations and corrected for their correlation in time
      (:func:`paired_standard_error`): tracker errors that persist over successive
      poses are what a more flexible curve can follow.
    - Across latent dimensions (does the part move at all, along one or two latent
      values) the complexity penalty prices the latent values, and the rule is the
      classic one: within the standard error of the lowest cost over the folds, at
      most :data:`ONE_SE_CAP`. (A door that rests most of a recording and moves in a
      few long episodes would otherwise look rigid: those episodes are correlated
      over time, but they are motion, not noise.)
    - Between a non-parametric model and a parametric one of its latent dimension, with
      orientations, the held-out positions decide first where they are decisive (one
      such standard error of their position log-likelihoods): a non-parametric winner
      that predicts the positions worse follows orientations that disagree with them
      (an object tracker's orientation lagging the motion or drifting by a few degrees
      over it) and is dropped, the winner then chosen among the others; one that
      predicts them better has earned its complexity (a table's path bending once
      shows in one long stretch of poses, as a drift would); else the rule above.
      (Between parametric models positions are no fair referee: a hinge near its axis
      shows its turn in the orientations alone.)
    - A family that is another plus parameters (a helical link: a rotational one with
      a pitch) and that other are judged at the noise the data show
      (:func:`~vision_artic.learning.models.nested.nested_wins`), not at the configured
      one: the winner is replaced by a candidate nesting it that beats it so, and a
      nesting winner by the candidate it nests unless it beats that one so.
    """
    def held_out(i: int) -> tuple[np.ndarray, np.ndarray]:
        r = results[i]
        if r.held_out is None or r.held_out_position is None:
            raise ValueError("no held-out log-likelihoods recorded")
        return r.held_out, r.held_out_position

    ok = list(ok)
    winner = _simplest(T, config, results, ok, i_best, order, held_out)
    return nesting_winner(results, ok, winner, config)


def _simplest(T, config, results, ok, i_best, order, held_out) -> int:
    """The one-standard-error rule of :func:`simplest_within_one_se` before a nesting
    candidate may replace its winner."""
    while True:
        best = results[i_best]
        overturned = False
        for i in sorted(ok, key=order.index):
            if i == i_best:
                continue
            cand = results[i]
            simpler = order.index(i) < order.index(i_best)
            if simpler and cand.dof != best.dof:
                if within_one_se(cand, best, min(fold_se(best), ONE_SE_CAP)):
                    return i
                continue
            referee = (not config.position_only and candidate_family(best.type).nonparametric
                       and not candidate_family(cand.type).nonparametric and cand.dof == best.dof)
            if not (simpler or referee):
                continue
            if simpler and nests(best, cand):
                if not nested_wins(best, cand, config):
                    return i
                continue
            try:
                (ll_b, pos_b), (ll_c, pos_c) = held_out(i_best), held_out(i)
            except Exception as exc:  # no measured uncertainty: the lowest cost stands
                logger.info("candidate %s (d=%d): no paired comparison (%s)", cand.type,
                            cand.dof, exc)
                continue
            if referee:  # positions decide where they are decisive, either way
                gain = float(np.mean(pos_c) - np.mean(pos_b))
                se = paired_standard_error(pos_c, pos_b)
                if gain > se:
                    logger.info("candidate %s (d=%d) dropped: %s (d=%d) predicts the "
                                "positions better", best.type, best.dof, cand.type, cand.dof)
                    overturned = True
                    break
                if -gain > se:  # the non-parametric model earned it on the positions
                    continue
            if simpler and within_one_se(cand, best, paired_standard_error(ll_b, ll_c)):
                return i
        if not overturned:
            return i_best
        ok.remove(i_best)  # the winner among the others
        i_best = min(ok, key=lambda j: (results[j].cost, j))
