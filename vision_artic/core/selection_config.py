"""Settings of the per-link model selection (docs/selection.md) and the observation
model's default noise."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from numbers import Integral, Real
from typing import ClassVar

from vision_artic.core.families import families
from vision_artic.core.params import (
    BOOL,
    INT,
    NON_NEGATIVE_INT,
    POSITIVE,
    POSITIVE_INT,
    InstanceOf,
    Interval,
    Options,
    Satisfies,
    Validated,
)

#: Default standard deviation of position noise, metres.
DEFAULT_SIGMA_POSITION = 0.01
#: Default standard deviation of orientation noise, radians (about 2.9 degrees).
DEFAULT_SIGMA_ORIENTATION = 0.05
#: Default fraction of observations expected to be outliers.
DEFAULT_OUTLIER_RATIO = 0.05


@dataclass
class SelectionConfig(Validated):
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
        Seed of the fold shuffling, the Monte Carlo samples and the LLE/GP models (the
        parametric models' RANSAC keeps its own ``ransac_seed``).
    max_dof : int
        Largest latent dimension of a candidate (0 = rigid only), the same as the CLI's
        ``--max-dof``.
    family_dofs : dict of str to tuple of int
        Latent dimensions of a family's candidates by ``type_name`` (those above
        ``max_dof`` dropped), instead of the family's ``default_dofs`` (LLE/GP: 1 and 2;
        ``{"lle_gp": (1, 2, 3)}`` adds the 3-D one).
    candidates : tuple of str
        Model families to try, ``type_name`` s of :data:`LINK_MODELS`; by default every
        family registered when the config is made (``rigid``, ``prismatic``,
        ``rotational``, ``lle_gp`` and any added with ``register_link_model``).
    max_gp_samples : int
        Most observations a non-parametric (LLE/GP) model is fitted on (evenly spaced
        subsample).
    max_fit_samples : int
        Most observations a parametric final model is fitted on.
    max_cv_gp_samples, max_cv_fit_samples : int
        Most training observations of a non-parametric (LLE/GP) and of a parametric
        candidate in each cross-validation fold (evenly spaced subsample).
    reuse_embedding : bool
        Choose an LLE/GP candidate's embedding once per pair, reused by every fold and
        by the final model.
    reuse_fold_choices : bool
        Let the repeats of the cross-validation after the first keep the choices all
        folds of the first made alike (:meth:`LinkModel.for_other_folds`: a rotational
        candidate's start).
    cv_gp_restarts : int or None
        GP optimiser restarts of the LLE/GP candidates in cross-validation (None: the
        model's default, 1); the final model keeps the default.
    one_se_rule : bool
        Select the simplest candidate (rigid, prismatic, rotational, LLE/GP by rising d)
        whose cost is within one standard error of the lowest, rather than the lowest
        (docs/selection.md).
    prune : bool
        Skip candidates whose lower cost bound shows they cannot win (exact).
    """

    sigma_position: float = DEFAULT_SIGMA_POSITION
    sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION
    outlier_ratio: float = DEFAULT_OUTLIER_RATIO
    position_only: bool = False
    likelihood: str = "max"
    n_mc: int = 256
    folds: int = 2
    repeats: int = 2
    seed: int = 0
    max_dof: int = 3
    family_dofs: dict[str, tuple[int, ...]] = field(default_factory=dict)
    candidates: tuple[str, ...] = field(default_factory=lambda: tuple(families()))
    max_gp_samples: int = 250
    max_fit_samples: int = 500
    max_cv_gp_samples: int = 120
    max_cv_fit_samples: int = 250
    reuse_embedding: bool = True
    reuse_fold_choices: bool = True
    cv_gp_restarts: int | None = 0
    prune: bool = True
    one_se_rule: bool = True

    _parameter_constraints: ClassVar = {
        "sigma_position": [POSITIVE], "sigma_orientation": [POSITIVE],
        "outlier_ratio": [Interval(Real, 0, 1, "left")],
        "position_only": [BOOL], "likelihood": [Options(("max", "mc"))],
        "n_mc": [POSITIVE_INT], "folds": [Interval(Integral, 2, None)],
        "repeats": [POSITIVE_INT], "seed": [INT], "max_dof": [NON_NEGATIVE_INT],
        "family_dofs": [InstanceOf(dict, "a dict of family names to latent dimensions")],
        "candidates": [Satisfies(lambda c: len(c) > 0 and all(isinstance(t, str) for t in c),
                                 "a non-empty list of model family names")],
        "max_gp_samples": [POSITIVE_INT], "max_fit_samples": [POSITIVE_INT],
        "max_cv_gp_samples": [POSITIVE_INT], "max_cv_fit_samples": [POSITIVE_INT],
        "reuse_embedding": [BOOL], "reuse_fold_choices": [BOOL],
        "cv_gp_restarts": [None, NON_NEGATIVE_INT], "prune": [BOOL], "one_se_rule": [BOOL],
    }

    def _check_together(self) -> None:
        known = families()
        for t in self.candidates:
            if t not in known:
                raise self.fail("candidates", f"names an unknown model {t!r} (one of "
                                f"{', '.join(known)})")
        for t, dofs in self.family_dofs.items():
            if t not in known:
                raise self.fail("family_dofs", f"names an unknown model {t!r} (one of "
                                f"{', '.join(known)})")
            allowed = known[t].dofs
            if not all(d in allowed for d in dofs):
                raise self.fail("family_dofs", f"of {t} must be of {allowed}, got "
                                f"{tuple(dofs)!r}")

    def to_dict(self) -> dict:
        """JSON-ready settings."""
        d = asdict(self)
        d["family_dofs"] = {t: list(v) for t, v in self.family_dofs.items()}
        d["candidates"] = list(self.candidates)
        return d
