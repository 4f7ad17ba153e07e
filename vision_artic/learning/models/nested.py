"""Nested candidates judged at the noise the data show: a family that is another one
plus a parameter (a helical link is a rotational one with a pitch) against that one
(see docs/selection.md)."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from vision_artic.core.candidates import CandidateResult
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.learning.autocorrelation import paired_standard_error
from vision_artic.learning.models.cross_validation import candidate_family, make_model
from vision_artic.learning.models.robust import robust_scale

logger = logging.getLogger(__name__)

#: Smallest noise scale of the nested comparison, as a fraction of the configured one
#: (as the refinements' floor): below it residuals are round-off, not noise.
NOISE_FLOOR = 1e-3


def nests(outer: CandidateResult, inner: CandidateResult) -> bool:
    """``outer``'s family is ``inner``'s plus parameters (its ``nests`` names
    ``inner.type``), of the same latent dimension."""
    return (outer.dof == inner.dof
            and inner.type in getattr(candidate_family(outer.type), "nests", ()))


def data_noise(inner: CandidateResult, config: SelectionConfig) -> float:
    """Position noise [m] per axis measured on ``inner``'s held-out position errors
    (robust scale), at most the configured ``sigma_position`` and at least
    :data:`NOISE_FLOOR` of it."""
    e_p = inner.held_out_errors[0]
    e_p = e_p[np.isfinite(e_p)]
    sigma = config.sigma_position
    return float(np.clip(robust_scale(e_p, 3), NOISE_FLOOR * sigma, sigma))


def nested_gain(outer: CandidateResult, inner: CandidateResult, config: SelectionConfig
                ) -> tuple[float, float]:
    """How much better ``outer`` (nesting ``inner``) explains the held-out observations:
    (gain, its standard error), nats per held-out observation.

    Both candidates' held-out position errors (first repeat, each observation held
    out once) are scored by the observation model at the position noise
    :func:`data_noise` measures on ``inner``'s, not the configured one: a fixed noise
    larger than the data's hides an advance of a few millimetres that the data show
    many times over. Positions alone: the parameters ``outer`` adds move the positions
    (a pitch advances the part), the two turn it alike, and orientations judged at a
    noise measured this way would weigh a tracker's orientation quirks above the
    motion. The gain is the mean paired difference of these log-likelihoods less the
    extra complexity penalty of ``outer``'s parameters (their cross-validation
    penalties' difference); its standard error that of the paired difference,
    corrected for correlation in time (:func:`paired_standard_error`)."""
    if outer.held_out_errors is None or inner.held_out_errors is None:
        raise ValueError("no held-out errors recorded")
    scorer = make_model(outer.type, outer.dof,
                        dataclasses.replace(config, sigma_position=data_noise(inner, config),
                                            position_only=True))
    ll_o, ll_i = (scorer.log_obs(*c.held_out_errors) for c in (outer, inner))
    keep = np.isfinite(ll_o) & np.isfinite(ll_i)
    if keep.sum() < 2:
        raise ValueError("too few held-out observations")
    gain = float(np.mean(ll_o[keep] - ll_i[keep])) - (outer.penalty - inner.penalty)
    return gain, paired_standard_error(ll_o[keep], ll_i[keep])


def nested_wins(outer: CandidateResult, inner: CandidateResult,
                config: SelectionConfig) -> bool:
    """``outer`` beats the ``inner`` it nests: its :func:`nested_gain` is more than one
    standard error (False when it cannot be measured)."""
    try:
        gain, se = nested_gain(outer, inner, config)
    except ValueError as exc:
        logger.info("candidate %s (d=%d) against %s: no nested comparison (%s)",
                    outer.type, outer.dof, inner.type, exc)
        return False
    wins = gain > se
    logger.info("candidate %s (d=%d) against the %s it nests, at the data's noise: gain "
                "%.4f, standard error %.4f nats per observation", outer.type, outer.dof,
                inner.type, gain, se)
    return wins


def nesting_winner(results: list[CandidateResult], ok: list[int], i: int,
                   config: SelectionConfig) -> int:
    """``i``, or the index of a candidate of ``ok`` nesting it that beats it
    (:func:`nested_wins`; the first such in ``ok``)."""
    for j in ok:
        if j != i and nests(results[j], results[i]) and nested_wins(results[j], results[i],
                                                                    config):
            return j
    return i
