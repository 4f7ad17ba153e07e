"""Outcomes of the per-link model selection: each candidate's cost, the winner."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from vision_artic.core.link_model import LinkModel

#: A chosen type whose cost margin over the runner-up is below this many standard
#: errors is a close call.
CLOSE_CALL_SE = 2.0


def is_close_call(margin_se: float | None) -> bool:
    """A margin under :data:`CLOSE_CALL_SE` standard errors (False when unknown)."""
    return margin_se is not None and margin_se < CLOSE_CALL_SE


@dataclass
class CandidateResult:
    """Cross-validation outcome of one candidate on one link.

    Attributes
    ----------
    type, dof : str, int
        The family's ``type_name`` and the latent dimension d.
    cost : float
        Eq. 8, nats per held-out observation, mean over the folds: ``nll + penalty``.
    nll : float
        Its data term: minus the mean held-out log-likelihood, nats per observation.
    penalty : float
        Its complexity term C(M), nats per held-out observation.
    error_position : float
        Mean held-out position error at the projected latent value, metres.
    error_orientation : float
        Mean held-out orientation error (rotation angle) at the projected latent value,
        radians (0 with ``position_only``).
    n_params : float or None
        k_M of the penalty, mean over the folds (None when not scored).
    failed : str or None
        Why the candidate could not be scored (then the numbers are NaN).
    pruned : bool
        Not (fully) scored because its lower cost bound ``bound`` (nats per held-out
        observation) showed it could not beat the best one.
    bound : float
        That lower bound on ``cost`` (NaN unless ``pruned``).
    cost_se : float
        Standard error of ``cost`` over the folds, nats per held-out observation.
    fold_costs : list of float
        The cost of each fold, nats per held-out observation.
    held_out : ndarray of shape (n,) or None
        Log-likelihood of every observation of the pair (time order) in the first
        repeat of the folds, where it was held out once: the selection's likelihood of
        the pose, nats (None unless the candidate was scored on every fold).
    held_out_position : ndarray of shape (n,) or None
        The same for the observation's position alone.
    held_out_errors : tuple of two ndarrays of shape (n,) or None
        The position [m] and orientation [rad] errors behind ``held_out``.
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
    pruned: bool = False
    bound: float = math.nan
    cost_se: float = math.nan
    fold_costs: list[float] = field(default_factory=list, repr=False)
    held_out: np.ndarray | None = field(default=None, repr=False, compare=False)
    held_out_position: np.ndarray | None = field(default=None, repr=False, compare=False)
    held_out_errors: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False,
                                                                  compare=False)

    @property
    def ok(self) -> bool:
        return self.failed is None and not self.pruned and math.isfinite(self.cost)



@dataclass
class SelectionResult:
    """All candidates of one link and the winner refitted on all data."""

    candidates: list[CandidateResult]
    best: CandidateResult | None
    model: LinkModel | None
    n: int
    fit_poses: np.ndarray | None = field(default=None, repr=False)
