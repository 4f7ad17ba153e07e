"""Model selection for one link: every candidate cross-validated, simplest first with
exact pruning, the winner by the one-standard-error rule, refitted on all the pair's
data. The method is described in docs/selection.md."""

from __future__ import annotations

import logging
import math

import numpy as np

from vision_artic.core.candidates import CandidateResult, SelectionResult
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.geometry import check_transforms
from vision_artic.learning.models.cross_validation import (
    candidate_family,
    candidate_specs,
    cross_validate,
    fit_final,
)
from vision_artic.learning.models.one_se_rule import simplest_within_one_se

logger = logging.getLogger(__name__)


def _candidate_order(specs: list[tuple[str, int]]) -> list[int]:
    """Indices of ``specs`` in scoring order: parametric first, then the non-parametric
    ones, each by rising d, so each can be bounded by the best so far."""
    return sorted(range(len(specs)),
                  key=lambda i: (candidate_family(specs[i][0]).nonparametric, specs[i][1], i))


def _best_cost(results: list[CandidateResult | None], exclude: set[int] = frozenset()
               ) -> float:
    ok = [r.cost for i, r in enumerate(results) if r is not None and r.ok and i not in exclude]
    return min(ok, default=math.inf)


def _nests_scored(i: int, specs: list[tuple[str, int]],
                  results: list[CandidateResult | None]) -> bool:
    """Candidate ``i``'s family nests a scored candidate of its latent dimension."""
    inner = getattr(candidate_family(specs[i][0]), "nests", ())
    return any(r is not None and r.ok and r.type in inner and r.dof == specs[i][1]
               for r in results)


def _prunable(i: int, specs: list[tuple[str, int]], results: list[CandidateResult | None],
              config: SelectionConfig) -> bool:
    """Candidate ``i`` may be pruned at the configured noise: pruning is on and its
    family nests no scored candidate, which it is judged against at the data's noise
    (:mod:`~vision_artic.learning.models.nested`), where that bound says nothing."""
    return config.prune and not _nests_scored(i, specs, results)


def _nested_form(model, results: list[CandidateResult], ok: list[int]) -> int | None:
    """The index of the scored candidate (of ``ok``) whose family the fitted ``model``
    is (its ``nested_form``: a screw fitted with pitch 0 is a hinge), else None."""
    form = getattr(model, "nested_form", None)
    name = form() if form is not None else None
    return next((i for i in ok if results[i].type == name
                 and results[i].dof == model.n_dof), None)


def score_candidates(parent_T_child: np.ndarray, config: SelectionConfig,
                     nonparametric: bool,
                     results: list[CandidateResult | None] | None = None
                     ) -> list[CandidateResult | None]:
    """Cross-validate the parametric (or the non-parametric) candidates of
    :func:`candidate_specs` on one pair, in :func:`select_model`'s order, each bounded by
    the best cost so far (``prune``).

    ``results`` (one entry per spec, None where not scored yet) holds the candidates
    scored before, the parametric ones when scoring the non-parametric; a new list is
    returned. :func:`select_model` is ``finish_selection`` of both stages in turn; the
    learner runs the stages as separate tasks so its workers share the pairs' work
    evenly.
    """
    T = check_transforms(parent_T_child, "parent_T_child")
    specs = candidate_specs(config)
    results = [None] * len(specs) if results is None else list(results)
    for i in _candidate_order(specs):
        t, d = specs[i]
        if candidate_family(t).nonparametric == nonparametric:
            results[i] = cross_validate(t, d, T, config, stop_above=_best_cost(results)
                                        if _prunable(i, specs, results, config)
                                        else math.inf)
    return results


def finish_selection(parent_T_child: np.ndarray, config: SelectionConfig,
                     results: list[CandidateResult]) -> SelectionResult:
    """The winner among the scored candidates ``results`` of one pair (every spec of
    :func:`candidate_specs` scored by :func:`score_candidates`), refitted on all data;
    candidates pruned against a winner that does not stay are scored after all."""
    T = check_transforms(parent_T_child, "parent_T_child")
    specs = candidate_specs(config)
    order = _candidate_order(specs)
    results = list(results)
    dropped: set[int] = set()
    while True:
        ok = [i for i, r in enumerate(results) if r.ok and i not in dropped]
        if not ok:
            return SelectionResult(results, None, None, len(T), None)
        # a pruned candidate could only be skipped against a winner that stays: if one
        # was pruned against a cost that is no longer the best, score it after all
        floor = _best_cost(results, dropped)
        redo = [i for i, r in enumerate(results) if r.pruned and r.failed is None
                and (r.bound < floor or _nests_scored(i, specs, results))]
        if redo:
            for i in redo:
                results[i] = cross_validate(*specs[i], T, config, stop_above=floor
                                            if _prunable(i, specs, results, config)
                                            else math.inf)
            continue
        i_best = min(ok, key=lambda i: (results[i].cost, i))
        if config.one_se_rule:
            i_best = simplest_within_one_se(T, config, results, ok, i_best, order)
        best = results[i_best]
        try:  # the winner must also fit on all data; else the next one
            model, used = fit_final(best.type, best.dof, T, config)
        except Exception as exc:
            best.failed = f"final fit failed: {type(exc).__name__}: {exc}"
            logger.info("candidate %s (d=%d) dropped: %s", best.type, best.dof, best.failed)
            dropped.add(i_best)
            continue
        inner = _nested_form(model, results, ok)
        if inner is not None and inner != i_best:  # the nesting family's extra
            dropped.add(i_best)                     # parameters fitted to nothing
            logger.info("candidate %s (d=%d) dropped: its final fit is a %s", best.type,
                        best.dof, results[inner].type)
            continue
        return SelectionResult(results, best, model, len(T), used)


def select_model(parent_T_child: np.ndarray, config: SelectionConfig | None = None
                 ) -> SelectionResult:
    """Score every candidate on the relative poses of one pair, refit the best on all data.

    Parameters
    ----------
    parent_T_child : ndarray of shape (n, 4, 4)
        Relative poses Δ of the pair (child in the parent's frame), metres, in time order.
    config : SelectionConfig, optional

    Returns
    -------
    SelectionResult
        ``best`` is None (and ``model`` None) when every candidate failed.
    """
    config = config or SelectionConfig()
    T = check_transforms(parent_T_child, "parent_T_child")
    results = score_candidates(T, config, nonparametric=False)
    results = score_candidates(T, config, nonparametric=True, results=results)
    return finish_selection(T, config, results)
