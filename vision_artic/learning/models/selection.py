"""Model selection for one link: candidates, repeated cross-validation, the cost of Eq. 8.

Decisions (Sturm et al. 2009, III.B-C):

- Candidates: every family of :data:`vision_artic.learning.models.LINK_MODELS` named in
  ``candidates`` (by default all registered ones), with the latent dimensions its class
  offers under the config (:meth:`LinkModel.candidate_dofs`): rigid (d = 0), prismatic
  prismatic, rotational and helical (d = 1), spherical (d = 3, with orientations), LLE/GP
  with d = 1 and d = 2 (d = 3 optional, off by default: ``family_dofs``), limited by
  ``max_dof``. Each is built by its class from the config
  (:meth:`LinkModel.from_config`); no family is named in this module.
- Cross-validation: repeated K-fold (default 2 folds x 2 repeats), shuffled, seeded
  (``sklearn.model_selection.RepeatedKFold``). Each candidate is fitted on the training
  folds and scored on the held-out fold. In cross-validation non-parametric candidates
  (``nonparametric``: LLE/GP) are fitted on at most ``max_cv_gp_samples`` training
  observations, the parametric ones on at most ``max_cv_fit_samples``, evenly spaced in
  time (speed: a GP fit grows with the cube of its samples; 120 evenly spaced samples of
  a 1-2 DOF motion already pin it down); the held-out fold is always scored in full, and
  n_train of the penalty is the number actually fitted on. Data-dependent choices a
  candidate can share across folds are made once per pair, on the cross-validation
  sample size of all the pair's data (``reuse_embedding``;
  :meth:`LinkModel.for_subsets_of`): an LLE/GP candidate with ``method="auto"`` picks
  its embedding (LLE method, neighbourhood size, raw or denoised features) so, and the
  final model keeps it (the model delivered is the one cross-validated, and its fit
  embeds once instead of twelve times). A choice among alternatives that a candidate's
  fits made alike on every fold of the first repeat is kept by the other repeats
  (``reuse_fold_choices``; :meth:`LinkModel.for_other_folds`): a rotational candidate
  then refines only that start (joint or position-led). The first repeat, whose
  held-out log-likelihoods the paired comparisons read, always makes its own choices.
- Likelihood: the model's ``log_likelihood(method="max")`` (Eq. 5, default) or
  ``method="mc"`` (Eq. 2, Monte Carlo over the latent range), selectable; both include
  the outlier term of :mod:`vision_artic.core.link_model`.
- Cost (Eq. 8, per held-out observation, averaged over the folds)::

      cost = -mean_test log p(z | M) + C(M)
      C(M) = (d / 2) log(n_test) + (k_M / 2) log(n_train) / n_test

  d = latent dimension, k_M the model's number of parameters: a BIC-like penalty
  counting d latent values per held-out observation plus the model's own parameters.
  k_M = :meth:`LinkModel.effective_n_params`: ``n_params_`` for the parametric models;
  for the non-parametric LLE/GP at least the GP's effective degrees of freedom,
  m * tr(K_f (K_f + s^2 I)^-1) for m output dimensions (the trace of the GP smoother
  matrix, what the GP can bend to its training data): its own ``n_params_`` (a few
  kernel hyperparameters) under-counts a model that can follow any smooth curve, and
  let it beat the right parametric model on real doors.
- Exact pruning (``prune``, default on): no model scores an observation above the
  likelihood at zero residual, L0 = ``LinkModel.log_obs(0, 0)`` (also for the Monte
  Carlo likelihood, a mean of such terms), so a candidate's cost is at least
  ``-L0 + mean over folds of C(M)`` with its smallest possible k_M
  (:meth:`LinkModel.min_n_params`: LLE/GP's from its size; parametric models: 0).
  Candidates are scored simplest first (parametric by rising d, in the order of
  ``candidates``: rigid, prismatic, rotational; then the non-parametric ones by rising
  d: LLE/GP); a candidate whose
  bound is not below the best cost so far cannot win and is not fitted (so a rigid
  pair skips the 1-DOF models, and d = 2 is bounded against d = 1 the same way).
  While one is cross-validated, its folds so far plus that bound for the remaining
  folds give a running bound; it is stopped as soon as that reaches the best cost.
  Pruned candidates stay in the list (``pruned`` with their ``bound``, no cost). The
  selection is the same as without pruning.
- A candidate that fails (too few samples, numerical failure, non-finite cost) is
  skipped with a logged reason and reported with ``failed``; it never crashes the run.
  So is one whose family finds the pair's data cannot show it apart from a simpler one
  (:meth:`LinkModel.unsupported_by`, asked once per pair on its cross-validation
  sample: a screw that does not advance, a ball that turns about one axis).
- The winner (``one_se_rule``, default): the simplest candidate whose cost exceeds the
  lowest by at most one standard error (see :func:`_simplest_within_one_se`). Between
  candidates of the same latent dimension that error is measured on the pair: the two
  models' held-out log-likelihoods of each observation (first repeat of the folds,
  recorded while cross-validating: no model is fitted again for it), paired, their
  difference's standard deviation over sqrt(n / tau), tau its autocorrelation time
  (successive poses share tracker errors, so n poses are fewer independent
  observations); a non-parametric model must also not predict the
  positions worse than a parametric one (else the orientations disagree with the
  positions, and the positions decide). Across latent dimensions it is the standard
  error of the lowest cost over the folds, at most ``ONE_SE_CAP``.
- The winner is refitted on all data of the pair (non-parametric
  ones on at most ``max_gp_samples``, the others on at most ``max_fit_samples``
  observations evenly spaced) for the final model.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import warnings

import numpy as np
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import RepeatedKFold

from vision_artic.core.candidates import CandidateResult, SelectionResult
from vision_artic.core.families import LINK_MODELS
from vision_artic.core.link_model import (
    LinkModel,
)
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms
from vision_artic.learning.models.robust import evenly_spaced

logger = logging.getLogger(__name__)


def _family(type_name: str) -> type[LinkModel]:
    try:
        return LINK_MODELS[type_name]
    except KeyError:
        raise VisionArticError(f"unknown candidate model {type_name!r} (one of "
                               f"{', '.join(LINK_MODELS)})") from None


def make_model(type_name: str, dof: int, config: SelectionConfig, *, cv: bool = False
               ) -> LinkModel:
    """A new, unfitted model of the family ``type_name`` of :data:`LINK_MODELS` and
    latent dimension ``dof``, with the settings of ``config`` (``cv``: for a
    cross-validation fold); see :meth:`LinkModel.from_config`."""
    return _family(type_name).from_config(dof, config, cv=cv)


def candidate_specs(config: SelectionConfig) -> list[tuple[str, int]]:
    """(type, dof) of every candidate allowed by ``config``, in the order of
    ``config.candidates`` and of each family's :meth:`LinkModel.candidate_dofs`."""
    return [(t, d) for t in config.candidates for d in _family(t).candidate_dofs(config)]


def complexity_penalty(dof: int, n_params: float, n_train: int, n_test: int) -> float:
    """C(M) of Eq. 8 per held-out observation: (d/2) log n_test + (k/2) log n_train / n_test."""
    return 0.5 * dof * math.log(n_test) + 0.5 * n_params * math.log(n_train) / n_test


def _fit_subset(type_name: str, idx: np.ndarray, config: SelectionConfig,
                cv: bool = False) -> np.ndarray:
    """The evenly spaced part of ``idx`` a candidate is fitted on (see the module doc)."""
    nonparametric = _family(type_name).nonparametric
    if cv:
        cap = config.max_cv_gp_samples if nonparametric else config.max_cv_fit_samples
    else:
        cap = config.max_gp_samples if nonparametric else config.max_fit_samples
    return idx[evenly_spaced(len(idx), cap)]


def _score(model: LinkModel, T: np.ndarray, config: SelectionConfig) -> np.ndarray:
    if config.likelihood == "max":
        return model.log_likelihood(T, method="max")
    return model.log_likelihood(T, method="mc", n_mc=config.n_mc, random_state=config.seed)


def _shared_settings(model: LinkModel, parent_T_child: np.ndarray,
                     config: SelectionConfig) -> LinkModel:
    """``model`` with the data-dependent choices it shares across the folds and the
    final fit of one pair fixed (``reuse_embedding``; :meth:`LinkModel.for_subsets_of`
    on the cross-validation sample of all the pair's poses ``parent_T_child``), or
    ``model`` itself when that is off or fails (each fit then chooses its own)."""
    if not config.reuse_embedding:
        return model
    T = parent_T_child
    sub = _fit_subset(model.type_name, np.arange(len(T)), config, cv=True)
    try:
        with np.errstate(all="ignore"):
            return model.for_subsets_of(T[sub])
    except Exception as exc:  # each fit then chooses its own
        logger.info("candidate %s (d=%d): no shared settings (%s)", model.type_name,
                    model.n_dof, exc)
        return model


def cv_splits(n: int, config: SelectionConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train, test) index arrays of the repeated K-fold of ``config``, train sorted."""
    cv = RepeatedKFold(n_splits=config.folds, n_repeats=config.repeats,
                       random_state=config.seed)
    return [(np.sort(tr), te) for tr, te in cv.split(np.arange(n))]


def cost_lower_bound(type_name: str, dof: int, n: int, config: SelectionConfig,
                     splits: list[tuple[np.ndarray, np.ndarray]] | None = None
                     ) -> np.ndarray:
    """Per-fold lower bounds (n_splits,) of a candidate's Eq. 8 cost on ``n`` observations.

    ``-L0 + C(M)`` with L0 the log-likelihood at zero residual (no observation scores
    higher, with either likelihood) and C(M) at the smallest k_M the candidate can have
    (:meth:`LinkModel.min_n_params`), n_train as fitted (subsampled).
    """
    proto = make_model(type_name, dof, config)
    l0 = float(proto.log_obs(np.zeros(1), np.zeros(1))[0])
    k = _family(type_name).min_n_params(dof, config.position_only)
    splits = cv_splits(n, config) if splits is None else splits
    n_fit = [len(_fit_subset(type_name, tr, config, cv=True)) for tr, _ in splits]
    return np.array([-l0 + complexity_penalty(dof, k, m, len(te))
                     for m, (_, te) in zip(n_fit, splits, strict=True)])


def cross_validate(type_name: str, dof: int, parent_T_child: np.ndarray,
                   config: SelectionConfig, stop_above: float = math.inf) -> CandidateResult:
    """Cost of one candidate by repeated K-fold cross-validation (see the module doc).

    ``stop_above``: the best cost so far; the candidate is not fitted (``pruned``) when
    :func:`cost_lower_bound` shows that its cost cannot be below it, and stopped as
    soon as its folds so far plus that bound for the others show it.
    """
    T = check_transforms(parent_T_child, "parent_T_child")
    res = CandidateResult(type=type_name, dof=dof)
    proto = make_model(type_name, dof, config, cv=True)
    n = len(T)
    if n < 2 * config.folds or n < config.folds * 1:
        res.failed = f"only {n} observations for {config.folds}-fold cross-validation"
        return res
    splits = cv_splits(n, config)
    prune = config.prune and math.isfinite(stop_above)
    bounds = cost_lower_bound(type_name, dof, n, config, splits) if prune else None
    if prune and float(np.mean(bounds)) >= stop_above and all(
            len(_fit_subset(type_name, tr, config, cv=True)) >= proto.min_samples()
            for tr, _ in splits):
        res.pruned, res.bound = True, float(np.mean(bounds))
        logger.info("candidate %s (d=%d) pruned: bound %.3f >= best %.3f", type_name, dof,
                    res.bound, stop_above)
        return res
    sub = _fit_subset(type_name, np.arange(n), config, cv=True)
    with np.errstate(all="ignore"):
        reason = proto.unsupported_by(T[sub])
    if reason is not None:
        res.failed = reason
        logger.info("candidate %s (d=%d) skipped: %s", type_name, dof, reason)
        return res
    proto = _shared_settings(proto, T, config)
    positions = make_model(type_name, dof, dataclasses.replace(config, position_only=True))
    held, held_pos = np.full(n, np.nan), np.full(n, np.nan)
    nll, pen, ep, er, k = [], [], [], [], []
    first_repeat = []
    for f, (train, test) in enumerate(splits):
        train = _fit_subset(type_name, train, config, cv=True)
        model = clone(proto)
        try:
            if len(train) < model.min_samples():
                raise ValueError(f"needs at least {model.min_samples()} training "
                                 f"observations, got {len(train)}")
            if prune:
                bound = (sum(nll) + sum(pen) + float(np.sum(bounds[f:]))) / len(splits)
                if bound >= stop_above:
                    res.pruned, res.bound = True, bound
                    logger.info("candidate %s (d=%d) pruned after %d folds: bound %.3f "
                                ">= best %.3f", type_name, dof, f, bound, stop_above)
                    return res
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                model.fit(T[train])
                e_p, e_r = model.residuals(T[test])
                # Eq. 5 is the likelihood at these residuals: project the fold once
                ll = (model.log_obs(e_p, e_r) if config.likelihood == "max"
                      else _score(model, T[test], config))
        except Exception as exc:  # a failing candidate is skipped, never fatal
            res.failed = f"{type(exc).__name__}: {exc}"
            logger.info("candidate %s (d=%d) skipped: %s", type_name, dof, res.failed)
            return res
        if not np.all(np.isfinite(ll)):
            res.failed = "non-finite log-likelihood"
            logger.info("candidate %s (d=%d) skipped: %s", type_name, dof, res.failed)
            return res
        if f < config.folds and config.reuse_fold_choices:
            first_repeat.append(model)
            if f == config.folds - 1:
                proto = proto.for_other_folds(first_repeat)
        if f < config.folds:  # the first repeat holds every observation out once
            held[test], held_pos[test] = ll, positions.log_obs(e_p, e_r)
        n_params = model.effective_n_params()
        nll.append(-float(np.mean(ll)))
        pen.append(complexity_penalty(dof, n_params, len(train), len(test)))
        ep.append(float(np.mean(e_p)))
        er.append(float(np.mean(e_r)))
        k.append(n_params)
    res.nll, res.penalty = float(np.mean(nll)), float(np.mean(pen))
    res.cost = res.nll + res.penalty
    fold_costs = np.add(nll, pen)
    res.fold_costs = [float(c) for c in fold_costs]
    res.cost_se = (float(np.std(fold_costs, ddof=1) / np.sqrt(len(fold_costs)))
                   if len(fold_costs) > 1 else 0.0)
    res.error_position, res.error_orientation = float(np.mean(ep)), float(np.mean(er))
    res.n_params = float(np.mean(k))
    res.held_out, res.held_out_position = held, held_pos
    return res


def fit_final(type_name: str, dof: int, parent_T_child: np.ndarray,
              config: SelectionConfig) -> tuple[LinkModel, np.ndarray]:
    """Fit one candidate on all observations (subsampled as stated), with the settings
    its cross-validation folds shared (:func:`_shared_settings`); returns the model and
    the poses (m, 4, 4) it was fitted on."""
    T = check_transforms(parent_T_child, "parent_T_child")
    idx = _fit_subset(type_name, np.arange(len(T)), config)
    model = _shared_settings(make_model(type_name, dof, config), T, config)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(T[idx])
    return model, T[idx]


def autocorrelation_time(x: np.ndarray) -> float:
    """Integrated autocorrelation time of a series ``x`` (n,), in samples (1 to n).

    ``tau = 1 + 2 sum_k rho_k``, summed by Geyer's initial positive sequence (1992):
    over pairs ``rho_2m + rho_2m+1`` of the lags while such pair sums stay positive
    (beyond, the estimated autocorrelations are noise). The variance of the mean of
    ``x`` is ``var(x) tau / n``: the series holds ``n / tau`` independent observations.
    """
    x = np.asarray(x, dtype=np.float64) - np.mean(x)
    n = len(x)
    var = float(np.dot(x, x))
    if n < 3 or var <= 0:
        return 1.0
    f = np.fft.rfft(x, 2 * n)
    rho = np.fft.irfft(f * np.conj(f))[:n] / var  # rho[0] = 1
    m = len(rho) // 2
    pairs = rho[0:2 * m:2] + rho[1:2 * m:2]  # Gamma_m = rho_2m + rho_2m+1
    stop = np.flatnonzero(pairs <= 0)
    k = int(stop[0]) if len(stop) else m
    return float(min(max(-1.0 + 2.0 * np.sum(pairs[:k]), 1.0), n))


def paired_standard_error(ll_a: np.ndarray, ll_b: np.ndarray) -> float:
    """Standard error, nats per observation, of the mean difference of two models'
    held-out log-likelihoods of the same observations (n,), in time order.

    Consecutive poses of a track share their errors (a tracker's bias that drifts
    over the motion, a bend the camera puts in a straight path), so the differences
    are correlated over time; their mean holds ``n / tau`` independent observations
    (:func:`autocorrelation_time`), not n.
    """
    d = np.asarray(ll_a, dtype=np.float64) - np.asarray(ll_b, dtype=np.float64)
    if len(d) < 2:
        return 0.0
    return float(np.std(d) * math.sqrt(autocorrelation_time(d) / len(d)))


def held_out_log_likelihood(type_name: str, dof: int, parent_T_child: np.ndarray,
                            config: SelectionConfig) -> tuple[np.ndarray, np.ndarray]:
    """Held-out log-likelihoods (n,) of every observation, of the pose and of its
    position alone: the candidate fitted as in :func:`cross_validate` on the other
    folds of the first repeat of :func:`cv_splits` (each observation held out once),
    each observation at its most likely latent value. With ``position_only`` the two
    are the same. (:func:`cross_validate` records them as ``held_out`` and
    ``held_out_position``; this scores the first repeat alone.)

    Raises ValueError when the candidate cannot be scored on these folds.
    """
    res = cross_validate(type_name, dof, parent_T_child,
                         dataclasses.replace(config, repeats=1))
    if not res.ok:
        raise ValueError(f"candidate {type_name} (d={dof}) not scored: {res.failed}")
    return res.held_out, res.held_out_position


#: Largest tolerance of the one-standard-error rule between candidates of different
#: latent dimensions, nats per held-out observation: two candidates closer than this
#: are practically equivalent (a likelihood ratio of 1.1 per observation).
ONE_SE_CAP = 0.1


def _fold_se(cand: CandidateResult) -> float:
    """Standard error of ``cand``'s cost over the folds (0 if unknown)."""
    return cand.cost_se if math.isfinite(cand.cost_se) else 0.0


def _within_one_se(cand: CandidateResult, best: CandidateResult, se: float) -> bool:
    """The one-standard-error rule: ``cand`` is as good as ``best`` when its cost
    exceeds the lowest by no more than ``se``, the standard error of the difference
    (nats per held-out observation; :func:`paired_standard_error`)."""
    return cand is best or cand.cost - best.cost <= se


def _simplest_within_one_se(T: np.ndarray, config: SelectionConfig,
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
    """
    def held_out(i: int) -> tuple[np.ndarray, np.ndarray]:
        r = results[i]
        if r.held_out is None or r.held_out_position is None:
            raise ValueError("no held-out log-likelihoods recorded")
        return r.held_out, r.held_out_position

    ok = list(ok)
    while True:
        best = results[i_best]
        overturned = False
        for i in sorted(ok, key=order.index):
            if i == i_best:
                continue
            cand = results[i]
            simpler = order.index(i) < order.index(i_best)
            if simpler and cand.dof != best.dof:
                if _within_one_se(cand, best, min(_fold_se(best), ONE_SE_CAP)):
                    return i
                continue
            referee = (not config.position_only and _family(best.type).nonparametric
                       and not _family(cand.type).nonparametric and cand.dof == best.dof)
            if not (simpler or referee):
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
            if simpler and _within_one_se(cand, best, paired_standard_error(ll_b, ll_c)):
                return i
        if not overturned:
            return i_best
        ok.remove(i_best)  # the winner among the others
        i_best = min(ok, key=lambda j: (results[j].cost, j))


def _candidate_order(specs: list[tuple[str, int]]) -> list[int]:
    """Indices of ``specs`` in scoring order: parametric first, then the non-parametric
    ones, each by rising d, so each can be bounded by the best so far."""
    return sorted(range(len(specs)),
                  key=lambda i: (_family(specs[i][0]).nonparametric, specs[i][1], i))


def _best_cost(results: list[CandidateResult | None], exclude: set[int] = frozenset()
               ) -> float:
    ok = [r.cost for i, r in enumerate(results) if r is not None and r.ok and i not in exclude]
    return min(ok, default=math.inf)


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
        if _family(t).nonparametric == nonparametric:
            results[i] = cross_validate(t, d, T, config, stop_above=_best_cost(results)
                                        if config.prune else math.inf)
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
        redo = [i for i, r in enumerate(results)
                if r.pruned and r.bound < floor and r.failed is None]
        if redo:
            for i in redo:
                results[i] = cross_validate(*specs[i], T, config, stop_above=floor)
            continue
        i_best = min(ok, key=lambda i: (results[i].cost, i))
        if config.one_se_rule:
            i_best = _simplest_within_one_se(T, config, results, ok, i_best, order)
        best = results[i_best]
        try:  # the winner must also fit on all data; else the next one
            model, used = fit_final(best.type, best.dof, T, config)
        except Exception as exc:
            best.failed = f"final fit failed: {type(exc).__name__}: {exc}"
            logger.info("candidate %s (d=%d) dropped: %s", best.type, best.dof, best.failed)
            dropped.add(i_best)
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
