"""Cross-validation of one candidate link model on one pair: its cost (Eq. 8), its
fits and the final fit (see docs/selection.md)."""

from __future__ import annotations

import dataclasses
import functools
import logging
import math
import warnings

import numpy as np
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import RepeatedKFold

from vision_artic.core.candidates import CandidateResult
from vision_artic.core.families import LINK_MODELS
from vision_artic.core.link_model import LinkModel
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.errors import VisionArticError
from vision_artic.geometry import check_transforms
from vision_artic.learning.models.robust import evenly_spaced

logger = logging.getLogger(__name__)


def candidate_family(type_name: str) -> type[LinkModel]:
    """The family of :data:`LINK_MODELS` named ``type_name`` (VisionArticError if none)."""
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
    return candidate_family(type_name).from_config(dof, config, cv=cv)


def candidate_specs(config: SelectionConfig) -> list[tuple[str, int]]:
    """(type, dof) of every candidate allowed by ``config``, in the order of
    ``config.candidates`` and of each family's :meth:`LinkModel.candidate_dofs`."""
    return [(t, d) for t in config.candidates for d in candidate_family(t).candidate_dofs(config)]


def complexity_penalty(dof: int, n_params: float, n_train: int, n_test: int) -> float:
    """C(M) of Eq. 8 per held-out observation: (d/2) log n_test + (k/2) log n_train / n_test."""
    return 0.5 * dof * math.log(n_test) + 0.5 * n_params * math.log(n_train) / n_test


def fit_subset(type_name: str, idx: np.ndarray, config: SelectionConfig,
                cv: bool = False) -> np.ndarray:
    """The evenly spaced part of ``idx`` a candidate is fitted on: at most
    ``max_cv_gp_samples`` / ``max_cv_fit_samples`` (``cv``) or ``max_gp_samples`` /
    ``max_fit_samples`` indices for a non-parametric / parametric family."""
    nonparametric = candidate_family(type_name).nonparametric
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
    sub = fit_subset(model.type_name, np.arange(len(T)), config, cv=True)
    try:
        with np.errstate(all="ignore"):
            return model.for_subsets_of(T[sub])
    except Exception as exc:  # each fit then chooses its own
        logger.info("candidate %s (d=%d): no shared settings (%s)", model.type_name,
                    model.n_dof, exc)
        return model


def cv_splits(n: int, config: SelectionConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """(train, test) index arrays of the repeated K-fold of ``config`` on ``n``
    observations, train sorted (read-only: made once per ``n`` and setting, as every
    candidate of a pair is cross-validated on the same folds)."""
    return list(_splits(n, config.folds, config.repeats, config.seed))


@functools.lru_cache(maxsize=64)
def _splits(n: int, folds: int, repeats: int, seed: int | None
            ) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    cv = RepeatedKFold(n_splits=folds, n_repeats=repeats, random_state=seed)
    out = tuple((np.sort(tr), te) for tr, te in cv.split(np.arange(n)))
    for tr, te in out:
        tr.flags.writeable = te.flags.writeable = False
    return out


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
    k = candidate_family(type_name).min_n_params(dof, config.position_only)
    splits = cv_splits(n, config) if splits is None else splits
    n_fit = [len(fit_subset(type_name, tr, config, cv=True)) for tr, _ in splits]
    return np.array([-l0 + complexity_penalty(dof, k, m, len(te))
                     for m, (_, te) in zip(n_fit, splits, strict=True)])


def cross_validate(type_name: str, dof: int, parent_T_child: np.ndarray,
                   config: SelectionConfig, stop_above: float = math.inf) -> CandidateResult:
    """Cost of one candidate by repeated K-fold cross-validation (docs/selection.md).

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
            len(fit_subset(type_name, tr, config, cv=True)) >= proto.min_samples()
            for tr, _ in splits):
        res.pruned, res.bound = True, float(np.mean(bounds))
        logger.info("candidate %s (d=%d) pruned: bound %.3f >= best %.3f", type_name, dof,
                    res.bound, stop_above)
        return res
    sub = fit_subset(type_name, np.arange(n), config, cv=True)
    with np.errstate(all="ignore"):
        reason = proto.unsupported_by(T[sub])
    if reason is not None:
        res.failed = reason
        logger.info("candidate %s (d=%d) skipped: %s", type_name, dof, reason)
        return res
    proto = _shared_settings(proto, T, config)
    positions = make_model(type_name, dof, dataclasses.replace(config, position_only=True))
    held, held_pos = np.full(n, np.nan), np.full(n, np.nan)
    held_ep, held_er = np.full(n, np.nan), np.full(n, np.nan)
    nll, pen, ep, er, k = [], [], [], [], []
    first_repeat = []
    for f, (train, test) in enumerate(splits):
        train = fit_subset(type_name, train, config, cv=True)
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
            held_ep[test], held_er[test] = e_p, e_r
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
    res.held_out_errors = (held_ep, held_er)
    return res


def fit_final(type_name: str, dof: int, parent_T_child: np.ndarray,
              config: SelectionConfig) -> tuple[LinkModel, np.ndarray]:
    """Fit one candidate on all observations (subsampled as stated), with the settings
    its cross-validation folds shared (:func:`_shared_settings`); returns the model and
    the poses (m, 4, 4) it was fitted on."""
    T = check_transforms(parent_T_child, "parent_T_child")
    idx = fit_subset(type_name, np.arange(len(T)), config)
    model = _shared_settings(make_model(type_name, dof, config), T, config)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(T[idx])
    return model, T[idx]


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
