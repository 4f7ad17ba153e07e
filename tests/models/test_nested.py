"""A family nesting another (helical: rotational plus a pitch) is judged against it at
the position noise of the data: an advance far under the configured noise counts when
the data show it, noise and orientations do not."""

from __future__ import annotations

import numpy as np
import pytest

from vision_artic.core.candidates import CandidateResult
from vision_artic.core.selection_config import SelectionConfig
from vision_artic.learning.models.nested import data_noise, nested_gain, nested_wins, nests

PENALTY = 2.0  # nats per held-out observation, the hinge's; the screw pays 0.02 more


def _cand(kind: str, e_p: np.ndarray, e_r: np.ndarray, extra: float = 0.0
          ) -> CandidateResult:
    return CandidateResult(type=kind, dof=1, cost=0.0, penalty=PENALTY + extra,
                           held_out_errors=(e_p, e_r))


def _norms(rng: np.random.Generator, n: int, sigma: float, shift: np.ndarray | None = None
           ) -> np.ndarray:
    """Norms (n,) of 3-D errors of ``sigma`` [m] per axis, plus ``shift`` (n, 3)."""
    e = rng.normal(scale=sigma, size=(n, 3))
    return np.linalg.norm(e if shift is None else e + shift, axis=1)


def test_an_advance_under_the_configured_noise_counts_where_the_data_show_it():
    rng = np.random.default_rng(0)
    n, cfg = 300, SelectionConfig()  # sigma_position 10 mm
    advance = np.zeros((n, 3))
    advance[:, 2] = np.linspace(-0.0023, 0.0023, n)  # 4.6 mm the hinge cannot follow
    e_r = np.full(n, 0.01)
    hinge = _cand("rotational", _norms(rng, n, 0.001, advance), e_r)
    screw = _cand("helical", _norms(rng, n, 0.001), e_r, extra=0.02)
    assert nests(screw, hinge) and not nests(hinge, screw)
    assert data_noise(hinge, cfg) == pytest.approx(0.0015, rel=0.3)  # not 10 mm
    gain, se = nested_gain(screw, hinge, cfg)
    assert gain > 2 * se > 0
    assert nested_wins(screw, hinge, cfg)


def test_noise_and_orientations_do_not_pass_for_an_advance():
    rng = np.random.default_rng(1)
    n, cfg = 300, SelectionConfig()
    e_p = _norms(rng, n, 0.001)
    hinge = _cand("rotational", e_p, np.full(n, 0.02))
    # the same positions up to noise of the noise, orientations far better: no advance
    screw = _cand("helical", e_p * rng.uniform(0.98, 1.02, n), np.full(n, 0.001),
                  extra=0.02)
    gain, se = nested_gain(screw, hinge, cfg)
    assert gain < se
    assert not nested_wins(screw, hinge, cfg)
    # no held-out errors recorded: no comparison, the nested model stays
    assert not nested_wins(CandidateResult(type="helical", dof=1), hinge, cfg)
