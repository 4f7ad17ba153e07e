"""Model selection for one link: candidates, repeated cross-validation, the cost of Eq. 8.

Decisions (Sturm et al. 2009, III.B-C):

- Candidates: rigid (d = 0), prismatic and rotational (d = 1), LLE/GP with d = 1 and
  d = 2 (d = 3 optional, off by default), limited by ``max_dof``. Each is a fresh clone
  with the noise settings of :class:`SelectionConfig`.
- Cross-validation: repeated K-fold (default 2 folds x 3 repeats), shuffled, seeded
  (``sklearn.model_selection.RepeatedKFold``). Each candidate is fitted on the training
  folds and scored on the held-out fold. LLE/GP candidates are fitted on at most
  ``max_gp_samples`` training observations, evenly spaced in time (speed); the held-out
  fold is always scored in full.
- Likelihood: the model's ``log_likelihood(method="max")`` (Eq. 5, default) or
  ``method="mc"`` (Eq. 2, Monte Carlo over the latent range), selectable; both include
  the outlier term of :mod:`vision_artic.models.base`.
- Cost (Eq. 8, per held-out observation, averaged over the folds)::

      cost = -mean_test log p(z | M) + C(M)
      C(M) = (d / 2) log(n_test) + (k_M / 2) log(n_train) / n_test

  d = latent dimension, k_M the model's number of parameters: a BIC-like penalty
  counting d latent values per held-out observation plus the model's own parameters.
  k_M = ``model.n_params_`` for the parametric models; for the non-parametric LLE/GP
  it is at least the GP's effective degrees of freedom, m * tr(K_f (K_f + s^2 I)^-1)
  for m output dimensions (the trace of the GP smoother matrix, what the GP can bend to
  its training data): its own ``n_params_`` (a few kernel hyperparameters) under-counts
  a model that can follow any smooth curve, and let it beat the right parametric model
  on real doors (see :func:`effective_n_params`).
- A candidate that fails (too few samples, numerical failure, non-finite cost) is
  skipped with a logged reason and reported with ``failed``; it never crashes the run.
- The best candidate (lowest cost) is refitted on all data of the pair (LLE/GP on at
  most ``max_gp_samples``, the others on at most ``max_fit_samples`` observations evenly
  spaced) for the final model.
"""

from __future__ import annotations

import importlib
import logging
import math
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np
from sklearn.base import clone
from sklearn.exceptions import ConvergenceWarning
from sklearn.model_selection import RepeatedKFold

from vision_artic.geometry import check_transforms
from vision_artic.models.base import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
    LinkModel,
)

logger = logging.getLogger(__name__)

#: (type name, module, class) of every link-model family.
MODEL_CLASSES = {
    "rigid": ("vision_artic.models.rigid", "RigidLink"),
    "prismatic": ("vision_artic.models.prismatic", "PrismaticLink"),
    "rotational": ("vision_artic.models.rotational", "RotationalLink"),
    "lle_gp": ("vision_artic.models.lle_gp", "LleGpLink"),
}


@dataclass
class SelectionConfig:
    """Settings of the per-link model selection.

    Attributes
    ----------
    sigma_position, sigma_orientation : float
        Observation noise std. dev. of the likelihood, metres and radians.
    outlier_ratio : float
        Weight of the uniform outlier term of the likelihood.
    position_only : bool
        Score positions alone (observations carry no orientation).
    likelihood : {"max", "mc"}
        Eq. 5 (maximum approximation) or Eq. 2 (Monte Carlo over the latent range).
    n_mc : int
        Latent samples of the Monte Carlo integration.
    folds, repeats : int
        K of the K-fold cross-validation and how often it is repeated (reshuffled).
    seed : int
        Seed of the fold shuffling, the Monte Carlo samples and the LLE/GP models.
    max_dof : int
        Largest latent dimension of a candidate (0 = rigid only).
    lle_gp_dofs : tuple of int
        Latent dimensions of the LLE/GP candidates (those above ``max_dof`` dropped).
    candidates : tuple of str
        Model families to try, of ``rigid``, ``prismatic``, ``rotational``, ``lle_gp``.
    max_gp_samples : int
        Most observations an LLE/GP model is fitted on (evenly spaced subsample).
    max_fit_samples : int
        Most observations a parametric final model is fitted on.
    """

    sigma_position: float = DEFAULT_SIGMA_POSITION
    sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION
    outlier_ratio: float = DEFAULT_OUTLIER_RATIO
    position_only: bool = False
    likelihood: str = "max"
    n_mc: int = 256
    folds: int = 2
    repeats: int = 3
    seed: int = 0
    max_dof: int = 2
    lle_gp_dofs: tuple[int, ...] = (1, 2)
    candidates: tuple[str, ...] = ("rigid", "prismatic", "rotational", "lle_gp")
    max_gp_samples: int = 250
    max_fit_samples: int = 500

    def to_dict(self) -> dict:
        """JSON-ready settings."""
        d = asdict(self)
        d["lle_gp_dofs"] = list(self.lle_gp_dofs)
        d["candidates"] = list(self.candidates)
        return d


@dataclass
class CandidateResult:
    """Cross-validation outcome of one candidate on one link.

    ``cost`` is Eq. 8 (per held-out observation, mean over folds); ``nll`` its data term,
    ``penalty`` its complexity term C(M); ``error_position`` [m] and
    ``error_orientation`` [rad] the mean held-out prediction errors at the projected
    latent value. ``failed`` holds the reason when the candidate could not be scored
    (then the numbers are NaN).
    """

    type: str
    dof: int
    cost: float = math.nan
    nll: float = math.nan
    penalty: float = math.nan
    error_position: float = math.nan
    error_orientation: float = math.nan
    n_params: float | None = None
    failed: str | None = None

    @property
    def ok(self) -> bool:
        return self.failed is None and math.isfinite(self.cost)

    def to_dict(self) -> dict:
        """The MODEL.json ``candidates`` entry (NaNs become null)."""
        def f(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        d = {"type": self.type, "dof": self.dof, "cost": f(self.cost), "nll": f(self.nll),
             "penalty": f(self.penalty),
             "error": {"position": f(self.error_position),
                       "orientation": f(self.error_orientation)}}
        if self.n_params is not None:
            d["n_params"] = round(float(self.n_params), 3)
        if self.failed is not None:
            d["failed"] = self.failed
        return d


@dataclass
class SelectionResult:
    """All candidates of one link and the winner refitted on all data."""

    candidates: list[CandidateResult]
    best: CandidateResult | None
    model: LinkModel | None
    n: int
    fit_poses: np.ndarray | None = field(default=None, repr=False)


def model_class(type_name: str) -> type[LinkModel]:
    """The LinkModel class of a family name; ImportError/AttributeError if absent."""
    module, cls = MODEL_CLASSES[type_name]
    return getattr(importlib.import_module(module), cls)


def make_model(type_name: str, dof: int, config: SelectionConfig) -> LinkModel:
    """A new, unfitted model of the family with the noise settings of ``config``."""
    cls = model_class(type_name)
    kw = dict(sigma_position=config.sigma_position,
              sigma_orientation=config.sigma_orientation,
              outlier_ratio=config.outlier_ratio, position_only=config.position_only)
    if type_name == "lle_gp":
        return cls(n_components=dof, random_state=config.seed, **kw)
    return cls(**kw)


def candidate_specs(config: SelectionConfig) -> list[tuple[str, int]]:
    """(type, dof) of every candidate allowed by ``config``, simplest first."""
    specs: list[tuple[str, int]] = []
    for t in config.candidates:
        if t == "rigid":
            specs.append(("rigid", 0))
        elif t in ("prismatic", "rotational"):
            if config.max_dof >= 1:
                specs.append((t, 1))
        elif t == "lle_gp":
            specs += [("lle_gp", d) for d in config.lle_gp_dofs if d <= config.max_dof]
        else:
            raise ValueError(f"unknown candidate model {t!r}")
    return specs


def complexity_penalty(dof: int, n_params: float, n_train: int, n_test: int) -> float:
    """C(M) of Eq. 8 per held-out observation: (d/2) log n_test + (k/2) log n_train / n_test."""
    return 0.5 * dof * math.log(n_test) + 0.5 * n_params * math.log(n_train) / n_test


def evenly_spaced(n: int, k: int) -> np.ndarray:
    """Indices of at most ``k`` of ``n`` items, evenly spaced, first and last included."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, k)).astype(np.int64))


def effective_n_params(model: LinkModel) -> float:
    """k_M of Eq. 8's penalty: ``n_params_``, or for a model holding a fitted
    scikit-learn GP ``gp_`` with kernel ``k1 + WhiteKernel`` the larger of that and
    m * tr(K_f (K_f + (s^2 + alpha) I)^-1), m = number of GP outputs."""
    k = float(getattr(model, "n_params_", 0))
    gp = getattr(model, "gp_", None)
    try:
        kern = gp.kernel_
        X = gp.X_train_
        noise = float(kern.k2.noise_level) + float(np.mean(np.atleast_1d(gp.alpha)))
        lam = np.clip(np.linalg.eigvalsh(kern.k1(X)), 0.0, None)
        m = gp.y_train_.shape[1] if gp.y_train_.ndim == 2 else 1
        return max(k, float(m * np.sum(lam / (lam + noise))))
    except (AttributeError, TypeError, ValueError, np.linalg.LinAlgError):
        return k


def _fit_subset(type_name: str, idx: np.ndarray, config: SelectionConfig) -> np.ndarray:
    cap = config.max_gp_samples if type_name == "lle_gp" else config.max_fit_samples
    return idx[evenly_spaced(len(idx), cap)]


def _score(model: LinkModel, T: np.ndarray, config: SelectionConfig) -> np.ndarray:
    if config.likelihood == "max":
        return model.log_likelihood(T, method="max")
    return model.log_likelihood(T, method="mc", n_mc=config.n_mc, random_state=config.seed)


def cross_validate(type_name: str, dof: int, parent_T_child: np.ndarray,
                   config: SelectionConfig) -> CandidateResult:
    """Cost of one candidate by repeated K-fold cross-validation (see the module doc)."""
    T = check_transforms(parent_T_child, "parent_T_child")
    res = CandidateResult(type=type_name, dof=dof)
    try:
        proto = make_model(type_name, dof, config)
    except (ImportError, AttributeError) as exc:
        res.failed = f"model not available ({exc})"
        return res
    n = len(T)
    if n < 2 * config.folds or n < config.folds * 1:
        res.failed = f"only {n} observations for {config.folds}-fold cross-validation"
        return res
    cv = RepeatedKFold(n_splits=config.folds, n_repeats=config.repeats,
                       random_state=config.seed)
    nll, pen, ep, er, k = [], [], [], [], []
    for train, test in cv.split(np.arange(n)):
        train = _fit_subset(type_name, np.sort(train), config)
        model = clone(proto)
        try:
            if len(train) < model.min_samples():
                raise ValueError(f"needs at least {model.min_samples()} training "
                                 f"observations, got {len(train)}")
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                model.fit(T[train])
                ll = _score(model, T[test], config)
                e_p, e_r = model.residuals(T[test])
        except Exception as exc:  # a failing candidate is skipped, never fatal
            res.failed = f"{type(exc).__name__}: {exc}"
            logger.info("candidate %s (d=%d) skipped: %s", type_name, dof, res.failed)
            return res
        if not np.all(np.isfinite(ll)):
            res.failed = "non-finite log-likelihood"
            logger.info("candidate %s (d=%d) skipped: %s", type_name, dof, res.failed)
            return res
        n_params = effective_n_params(model)
        nll.append(-float(np.mean(ll)))
        pen.append(complexity_penalty(dof, n_params, len(train), len(test)))
        ep.append(float(np.mean(e_p)))
        er.append(float(np.mean(e_r)))
        k.append(n_params)
    res.nll, res.penalty = float(np.mean(nll)), float(np.mean(pen))
    res.cost = res.nll + res.penalty
    res.error_position, res.error_orientation = float(np.mean(ep)), float(np.mean(er))
    res.n_params = float(np.mean(k))
    return res


def fit_final(type_name: str, dof: int, parent_T_child: np.ndarray,
              config: SelectionConfig) -> tuple[LinkModel, np.ndarray]:
    """Fit one candidate on all observations (subsampled as stated); returns the model
    and the poses (m, 4, 4) it was fitted on."""
    T = check_transforms(parent_T_child, "parent_T_child")
    idx = _fit_subset(type_name, np.arange(len(T)), config)
    model = make_model(type_name, dof, config)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        model.fit(T[idx])
    return model, T[idx]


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
    results = [cross_validate(t, d, T, config) for t, d in candidate_specs(config)]
    ranked = sorted((r for r in results if r.ok), key=lambda r: r.cost)
    for best in ranked:  # the winner must also fit on all data; else the next one
        try:
            model, used = fit_final(best.type, best.dof, T, config)
        except Exception as exc:
            best.failed = f"final fit failed: {type(exc).__name__}: {exc}"
            logger.info("candidate %s (d=%d) dropped: %s", best.type, best.dof, best.failed)
            continue
        return SelectionResult(results, best, model, len(T), used)
    return SelectionResult(results, None, None, len(T), None)
