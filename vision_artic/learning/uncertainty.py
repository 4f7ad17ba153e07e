"""Error bars of fitted link models, and how sure the selection was of a link's type.

Parameter uncertainty (the ``uncertainty`` of a MODEL.json link): a block half-sampling
bootstrap over time (the delete-half jackknife of blocks). The observations a link's
final model was fitted on (in time order; the evenly spaced ones its estimate rests on,
:meth:`LinkModel.fit_sample_size`) are cut into blocks of consecutive poses, each as long
as twice the autocorrelation time of the fit's residuals (successive poses share tracker
errors: resampling single poses would treat n correlated poses as n independent ones and
understate the spread); the model is fitted again (:meth:`LinkModel.for_bootstrap`'s
clone) on half of the blocks drawn at random, and a half-sample's deviation from the
whole fit, times sqrt(m / (n - m)), has the whole fit's variance. Half-samples rather
than resamples with replacement: the robust fits refitted on duplicated poses spread
wider than the errors across simulated seeds. Each family turns a refit's parameters
into deviations from the model's own (:meth:`LinkModel.uncertainty_deviations`: the axis
as a 2-vector of degrees, the hinge line's offset as a 2-vector of millimetres, ...);
:func:`region_radius` turns the deviations into the radius of the region holding the
true value with a given probability: a Gaussian fitted to them, its radius widened for
the few replicates it was estimated from (Hotelling's T², no tuned factor). A family
without parameters to bootstrap (LLE/GP) reports its own spread
(:meth:`LinkModel.uncertainty`). Where the parts' own poses are known (learned from
part tracks), the fit's bias by their frame-to-frame noise, which every half-sample
shares, is added (:mod:`vision_artic.learning.uncertainty_noise_bias`); for tracked video
also the tracker's errors that last the recording (:mod:`vision_artic.learning.bias_model`).

Keys, each a radius (half-width) in a person's units, with ``_95`` and ``_68`` versions:
``axis_deg`` (the true axis within this angle of ``axis``), ``center_mm`` (the hinge
line, at the data's mean height along the axis, or the ball's centre, within this
distance of ``center``), ``pitch`` (metres per radian), ``position_mm`` /
``orientation_deg`` (a rigid link's offset; LLE/GP: its mean curve), ``range`` (per
latent dimension, the width of the observed range, in its units); plus ``method``,
``n_boot`` and ``block`` (frames of the fit data per block).

Structure confidence (``margin_se``): the cost of the runner-up minus the chosen type's,
in standard errors of that difference (:func:`structure_margin`); negative where the
one-standard-error rule picked the simpler type at a higher cost. A close call
(:data:`~vision_artic.core.candidates.CLOSE_CALL_SE`) is flagged.
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import chi2
from scipy.stats import f as f_dist
from sklearn.base import clone

from vision_artic.core.learn_config import UncertaintyConfig
from vision_artic.core.link_model import LinkModel
from vision_artic.core.part_tracks import PartTracks
from vision_artic.learning.autocorrelation import (
    paired_standard_error,
    residual_autocorrelation_time,
)
from vision_artic.learning.bias_model import link_camera_poses, systematic_deviations
from vision_artic.learning.models.robust import evenly_spaced
from vision_artic.learning.uncertainty_noise_bias import (
    bias_second_moment,
    frame_noise,
    noise_bias_deviations,
)

if TYPE_CHECKING:
    from vision_artic.core.candidates import CandidateResult

logger = logging.getLogger(__name__)

#: Confidence levels reported, as key suffixes.
LEVELS = {"95": 0.95, "68": 0.68}
#: Largest margin stored (a difference with no measurable spread).
MAX_MARGIN_SE = 999.0
#: Monte Carlo draws of :func:`region_radius`.
_RADIUS_DRAWS = 4000


# ---- regions ----------------------------------------------------------------------------
def region_radius(deviations: np.ndarray, level: float, seed: int = 0,
                  systematic: np.ndarray | None = None, bias: np.ndarray | None = None
                  ) -> float:
    """Radius of the centred region holding the error with probability ``level``, from
    ``deviations`` (B, k) of B replicates (units of the deviations), plus the samples
    ``systematic`` (D, k) of an error the replicates do not vary by (zero mean), plus
    the squared bias ``bias`` (k, k) of the estimate (units squared).

    A zero-mean Gaussian with the replicates' covariance S (about their own mean: a
    half-sample's own bias, larger than the whole fit's, is not counted as spread) plus
    the systematic samples' second moment; the radius of its ``level`` region (Monte
    Carlo, exact for any shape), widened by sqrt(T² / chi²_k) with T² = k (B - 1) /
    (B - k) F(k, B - k), the quantile of Hotelling's statistic for a covariance
    estimated from B replicates (B: the effective count of both sets' together,
    Satterthwaite's, when there is a systematic part). The bias adds to the second
    moment (the estimate's mean squared error about the truth).
    """
    D = np.asarray(deviations, dtype=np.float64)
    D = D.reshape(len(D), -1)
    B, k = D.shape
    if B - k < 1 or k == 0:
        return math.nan
    S = np.atleast_2d(np.cov(D, rowvar=False))
    if systematic is not None and len(systematic):
        E = np.asarray(systematic, dtype=np.float64).reshape(len(systematic), -1)
        if E.shape[1] == k:
            S_sys = E.T @ E / len(E)
            tb, ts = float(np.trace(S)), float(np.trace(S_sys))
            if ts > 0:
                dof = (tb + ts) ** 2 / (tb ** 2 / (B - 1) + ts ** 2 / len(E))
                B = max(k + 1.0, dof + 1.0)
            S = S + S_sys
    if bias is not None and np.shape(bias) == (k, k):
        S = S + np.asarray(bias, dtype=np.float64)
    w, V = np.linalg.eigh(S)
    w = np.clip(w, 0.0, None)
    z = np.random.default_rng(seed).standard_normal((_RADIUS_DRAWS, k)) * np.sqrt(w)
    r = float(np.quantile(np.linalg.norm(z @ V.T, axis=1), level))
    t2 = k * (B - 1) / (B - k) * float(f_dist.ppf(level, k, B - k))
    return r * math.sqrt(t2 / float(chi2.ppf(level, k)))


def summarise(deviations: Mapping[str, np.ndarray], seed: int = 0,
              systematic: Mapping[str, np.ndarray] | None = None,
              bias: Mapping[str, np.ndarray] | None = None) -> dict:
    """``{key_95: r, key_68: r, ...}`` of deviations per key (B, k) (:func:`region_radius`,
    with the key's ``systematic`` samples (D, k) and the squared ``bias`` (k, k) where
    given); a key ``range`` (B, d) gets one radius per latent dimension (lists)."""
    systematic = systematic or {}
    bias = bias or {}
    out: dict = {}
    for key, D in deviations.items():
        D = np.asarray(D, dtype=np.float64)
        for suffix, level in LEVELS.items():
            if key == "range":
                out[f"range_{suffix}"] = [region_radius(D[:, j:j + 1], level, seed)
                                          for j in range(D.shape[1])]
            else:
                out[f"{key}_{suffix}"] = region_radius(D, level, seed, systematic.get(key),
                                                       bias.get(key))
    return out


# ---- the bootstrap ----------------------------------------------------------------------
def block_length(n: int, tau: float, max_blocks: int | None = None) -> int:
    """Frames per block: twice the autocorrelation time ``tau`` (at least n /
    ``max_blocks`` when given), at least 1, at most n / 5 (so a half-sample draws from at
    least five blocks)."""
    b = math.ceil(2.0 * tau)
    if max_blocks:
        b = max(b, math.ceil(n / max_blocks))
    return int(max(1, min(b, n // 5)))


def block_indices(n: int, block: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of a block half-sample of a series of n, sorted (time order): the series
    cut into consecutive blocks of ``block`` frames, half of the blocks (rounded down,
    at least one) drawn without replacement."""
    n_blocks = math.ceil(n / block)
    pick = rng.choice(n_blocks, size=max(1, n_blocks // 2), replace=False)
    idx = (np.sort(pick)[:, None] * block + np.arange(block)[None]).ravel()
    return idx[idx < n]


def bootstrap_uncertainty(model: LinkModel, parent_T_child: np.ndarray,
                          config: UncertaintyConfig, camera_poses: CameraPoses | None = None
                          ) -> dict | None:
    """The ``uncertainty`` dict of a fitted parametric ``model`` by the block
    half-sampling bootstrap of its fit data ``parent_T_child`` (n, 4, 4), time order (module doc);
    with ``config.tracker`` and the link's ``camera_poses`` (its parts' camera-frame poses
    in those frames), plus the systematic tracker errors of
    :mod:`vision_artic.learning.bias_model`. None when there is nothing to report (no
    deviations, fewer than half the refits succeeded, too few observations)."""
    T = np.asarray(parent_T_child, dtype=np.float64)
    n = len(T)
    if config.n_boot < 2 or n < 10:
        return None
    ref = model.params_dict()
    if not model.uncertainty_deviations(ref) and not model.n_dof:
        return None
    m = model.fit_sample_size(n)
    if m < n:  # the estimate rests on an evenly spaced subsample: resample that
        keep = evenly_spaced(n, m)
        T = T[keep]
        n = len(T)
        if camera_poses is not None:
            camera_poses = camera_poses.select(keep)
    T_all = np.asarray(parent_T_child, dtype=np.float64)
    with np.errstate(all="ignore"):
        tau = residual_autocorrelation_time(model, T)
    block = block_length(n, tau, config.max_blocks)
    rng = np.random.default_rng(config.seed)
    proto = model.for_bootstrap()
    width_ref = np.ptp(_inlier_latents(model, T_all), axis=0) if model.n_dof else None
    devs: dict[str, list[np.ndarray]] = {}
    for _ in range(config.n_boot):
        idx = block_indices(n, block, rng)
        # a half-sample's deviation from the whole fit has the whole fit's variance when
        # scaled by sqrt(m / (n - m)) (delete-d jackknife; 1 for an exact half)
        scale = math.sqrt(len(idx) / max(n - len(idx), 1))
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                rep = clone(proto).fit(T[idx])
                d = dict(model.uncertainty_deviations(rep.params_dict()))
                if model.n_dof:
                    d["range"] = np.ptp(_inlier_latents(rep, T_all, model), axis=0) - width_ref
        except Exception as exc:  # a refit that fails is left out
            logger.info("bootstrap refit of %s failed: %s", model.type_name, exc)
            continue
        for key, v in d.items():
            devs.setdefault(key, []).append(
                scale * np.atleast_1d(np.asarray(v, dtype=np.float64)))
    n_ok = min((len(v) for v in devs.values()), default=0)
    if n_ok < max(2, config.n_boot // 2):
        return None
    systematic, noise = {}, {}
    if config.tracker is not None and camera_poses is not None:
        systematic = systematic_deviations(
            model, camera_poses.parent_poses, camera_poses.child_poses, camera_poses.parent,
            camera_poses.child, config.tracker, config.seed, proto)
    if camera_poses is not None:
        noise = noise_bias_deviations(
            model, camera_poses.parent_poses, camera_poses.child_poses,
            camera_poses.parent_noise, camera_poses.child_noise, config.seed, proto)
    out = summarise({k: np.stack(v[:n_ok]) for k, v in devs.items()}, config.seed,
                    systematic, {k: bias_second_moment(v) for k, v in noise.items()})
    out.update(method="block_bootstrap" + ("+tracker_bias" if systematic else "")
               + ("+noise_bias" if noise else ""), n_boot=int(n_ok), block=int(block))
    if systematic:
        out["n_bias"] = int(min(len(v) for v in systematic.values()))
    if noise:
        out["n_noise_bias"] = int(min(len(v) for v in noise.values()))
    return out


def _inlier_latents(model: LinkModel, T: np.ndarray, ref: LinkModel | None = None
                    ) -> np.ndarray:
    """Latent values (m, d) by ``model`` of the observations ``T`` that ``ref`` (default
    ``model``) counts as inliers."""
    ref = model if ref is None else ref
    inl = getattr(ref, "inlier_mask_", None)
    if inl is not None and len(inl) == len(T) and inl.any():
        T = T[inl]
    return model.project(T)


def link_uncertainty(model: LinkModel, parent_T_child: np.ndarray,
                     config: UncertaintyConfig | None = None,
                     camera_poses: CameraPoses | None = None) -> dict | None:
    """The ``uncertainty`` dict of a fitted link model (:meth:`LinkModel.uncertainty`;
    ``camera_poses`` see :func:`bootstrap_uncertainty`), None when off (``n_boot`` 0) or
    not available; never raises for a numerical failure."""
    config = config or UncertaintyConfig()
    if config.n_boot <= 0:
        return None
    try:
        if type(model).uncertainty is LinkModel.uncertainty:
            out = bootstrap_uncertainty(model, parent_T_child, config, camera_poses)
        else:
            out = model.uncertainty(parent_T_child, config)
    except Exception as exc:  # an error bar that cannot be computed is left out
        logger.info("no uncertainty for %s: %s", model.type_name, exc)
        return None
    if not out:
        return None
    return {k: _clean(v) for k, v in out.items()}


def _clean(v):
    if isinstance(v, (list, tuple, np.ndarray)):
        return [_clean(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


# ---- structure ---------------------------------------------------------------------------
def structure_margin(candidates: Sequence[CandidateResult], chosen: CandidateResult | None
                     ) -> tuple[float | None, CandidateResult | None]:
    """How many standard errors the ``chosen`` candidate's cost beat the runner-up's by
    (negative: it costs more, chosen as the simpler within one standard error), and the
    runner-up (the lowest-cost other scored candidate; a pruned one by its lower bound
    when none was scored, the margin then a lower bound). The standard error is the
    paired one of the two candidates' held-out log-likelihoods, corrected for their
    correlation in time (the selection's), where both were recorded, else the two fold
    standard errors combined. (None, None) without a runner-up."""
    if chosen is None or not math.isfinite(chosen.cost):
        return None, None
    others = [c for c in candidates if c is not chosen and c.ok
              and (c.type, c.dof) != (chosen.type, chosen.dof)]
    if others:
        other = min(others, key=lambda c: c.cost)
        diff = other.cost - chosen.cost
    else:
        pruned = [c for c in candidates if c.pruned and math.isfinite(c.bound)]
        if not pruned:
            return None, None
        other = min(pruned, key=lambda c: c.bound)
        diff = other.bound - chosen.cost
    se = math.nan
    if chosen.held_out is not None and other.held_out is not None:
        se = paired_standard_error(other.held_out, chosen.held_out)
    if not (math.isfinite(se) and se > 0):
        ses = [x.cost_se for x in (chosen, other) if math.isfinite(x.cost_se)]
        se = math.sqrt(sum(s * s for s in ses)) if ses else math.nan
    if not (math.isfinite(se) and se > 0):
        return (MAX_MARGIN_SE if diff > 0 else -MAX_MARGIN_SE), other
    return float(np.clip(diff / se, -MAX_MARGIN_SE, MAX_MARGIN_SE)), other


def annotate_link(link: object, config: UncertaintyConfig | None = None,
                  parts: PartTracks | None = None) -> None:
    """Set a learned link's ``uncertainty`` (:func:`link_uncertainty` on its fit poses;
    where ``parts`` gives the parts' camera-frame poses, with the bias by their noise
    and, where ``config.tracker`` is set, the systematic tracker term) and ``margin_se``
    (:func:`structure_margin` of its candidates)."""
    chosen = next((c for c in link.candidates if (c.type, c.dof) == (link.type, link.dof)
                   and c.ok), None)
    link.margin_se = structure_margin(link.candidates, chosen)[0]
    link.uncertainty = link_uncertainty(link.model, link.fit_poses, config,
                                        camera_poses_of(link, config, parts))


def camera_poses_of(link: object, config: UncertaintyConfig | None,
                    parts: PartTracks | None) -> CameraPoses | None:
    """The :class:`CameraPoses` of a link's fit poses from ``parts``, with each part's
    frame-to-frame noise (:func:`frame_noise` of its whole series) (None without
    ``parts`` or where they do not match)."""
    if config is None or parts is None:
        return None
    if link.parent not in parts.poses or link.child not in parts.poses:
        return None
    got = link_camera_poses(parts, link.parent, link.child, link.fit_poses)
    if got is None:
        return None
    return CameraPoses(parent=link.parent, child=link.child, parent_poses=got[0],
                       child_poses=got[1],
                       parent_noise=frame_noise(parts.poses[link.parent],
                                                parts.frames[link.parent]),
                       child_noise=frame_noise(parts.poses[link.child],
                                               parts.frames[link.child]))


@dataclass
class CameraPoses:
    """Camera-frame poses (m, 4, 4) of a link's ``parent`` and ``child`` parts in the
    frames of its fit poses, metres; each part's frame-to-frame noise (6,) (metres,
    radians; :func:`frame_noise`) or None."""

    parent: str
    child: str
    parent_poses: np.ndarray
    child_poses: np.ndarray
    parent_noise: np.ndarray | None = None
    child_noise: np.ndarray | None = None

    def select(self, idx: np.ndarray) -> CameraPoses:
        """Only the rows ``idx``."""
        return CameraPoses(self.parent, self.child, self.parent_poses[idx],
                           self.child_poses[idx], self.parent_noise, self.child_noise)


def error_bar_check(link: object, parent_T_child: np.ndarray,
                    config: UncertaintyConfig | None = None) -> dict:
    """Does another recording of a link fall within the model's error bars?

    The link's family is fitted again on the recording's poses (n, 4, 4) (time order;
    at most 500, evenly spaced) with the model's settings, with error bars of its own;
    per key of the model's ``uncertainty``, the refit's deviation from the model over
    the two 95% regions combined (radius sqrt(r_model² + r_refit²)): ``ratio`` <= 1 is
    within the bars (noise), above is a change (a drifting or different mechanism).
    Returns ``{"error_bars": {key: {"observed", "predicted", "ratio"}}, "within_error_bars":
    bool}``, both None where the model has no bars or the refit failed.
    """
    out: dict = {"error_bars": None, "within_error_bars": None}
    unc = getattr(link, "uncertainty", None) or {}
    model = link.model
    T = np.asarray(parent_T_child, dtype=np.float64)
    if not unc or len(T) < 10:
        return out
    T = T[evenly_spaced(len(T), 500)]
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            refit = clone(model).fit(T)
            dev = model.uncertainty_deviations(refit.params_dict())
    except Exception as exc:  # a recording the family cannot be fitted on: no verdict
        logger.info("error-bar check of %s failed: %s", model.type_name, exc)
        return out
    own = link_uncertainty(refit, T, config) or {}
    bars = {}
    for key, v in dev.items():
        r_model = unc.get(f"{key}_95")
        if r_model is None:
            continue
        predicted = math.hypot(r_model, own.get(f"{key}_95") or 0.0)
        observed = float(np.linalg.norm(v))
        bars[key] = {"observed": observed, "predicted": predicted,
                     "ratio": observed / predicted if predicted > 0 else math.inf}
    if bars:
        out["error_bars"] = _clean_nested(bars)
        out["within_error_bars"] = all(b["ratio"] <= 1.0 for b in bars.values())
    return out


def _clean_nested(d: dict) -> dict:
    return {k: ({kk: _clean(vv) for kk, vv in v.items()} if isinstance(v, dict) else _clean(v))
            for k, v in d.items()}
