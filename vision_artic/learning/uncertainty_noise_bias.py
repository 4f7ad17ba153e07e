"""The bias of a link's fit by the frame-to-frame noise of its parts' poses.

A link is fitted on relative poses ``parent_T_child = cam_T_parent^-1 cam_T_child``: a
turn of the parent's pose by its noise moves the child's relative position by the lever
arm between them, the same error then in position and orientation. The fit, which takes
the two as independent, is biased by it (an errors-in-variables bias, of the order of
the noise squared over the radius, not shrinking with more frames), and resampling the
recording cannot see a bias: every half-sample shares it.

Measured by a parametric bootstrap: the fitted model's own poses at the observations'
latent values (noise-free), carried by the parent's observed camera poses, get noise of
the size measured in the parts' poses (:func:`frame_noise`) and are fitted again; the
refits' mean deviation from the model is its bias (at the model instead of the unknown
truth: the same to the order of the noise cubed). Its square, less the spread of the
mean of D draws, enters the error bars
(:func:`vision_artic.learning.uncertainty.region_radius`); no factor is tuned.
"""

from __future__ import annotations

import logging
import math
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.link_model import LinkModel
from vision_artic.geometry import relative
from vision_artic.learning.refits import refit_deviations

logger = logging.getLogger(__name__)

#: Noisy refits per link.
BIAS_DRAWS = 8
#: Consecutive-frame triples needed for a noise estimate.
MIN_TRIPLES = 10
#: MAD to standard deviation of a normal distribution.
_MAD_SD = 1.4826


def frame_noise(poses: np.ndarray, frames: np.ndarray) -> np.ndarray | None:
    """Standard deviations (6,) of the frame-to-frame noise of a pose series ``poses``
    (k, 4, 4) in ``frames`` (k,) ascending: position along the fixed frame's x, y, z
    (metres), then rotation about the pose's own x, y, z (radians, applied on the
    right). From the second differences over consecutive frames (white noise: variance
    6 sigma²; a smooth motion adds its acceleration only), by the median absolute
    deviation (robust to the odd outlier); None with fewer than :data:`MIN_TRIPLES`."""
    T = np.asarray(poses, dtype=np.float64)
    f = np.asarray(frames)
    if len(T) < 3:
        return None
    ok = (f[2:] - f[1:-1] == 1) & (f[1:-1] - f[:-2] == 1)
    if ok.sum() < MIN_TRIPLES:
        return None
    p = T[:, :3, 3]
    d2p = (p[2:] - 2.0 * p[1:-1] + p[:-2])[ok]
    R = T[:, :3, :3]
    w = Rotation.from_matrix(np.swapaxes(R[:-1], 1, 2) @ R[1:]).as_rotvec()
    d2r = (w[1:] - w[:-1])[ok]
    d = np.concatenate([d2p, d2r], axis=1)
    mad = np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    return _MAD_SD * mad / math.sqrt(6.0)


def noisy_poses(T: np.ndarray, sigma: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """``T`` (m, 4, 4) with fresh noise of standard deviations ``sigma`` (6,) (see
    :func:`frame_noise`): positions shifted in the fixed frame, rotations turned on the
    right."""
    out = np.array(T, dtype=np.float64)
    m = len(out)
    out[:, :3, 3] += rng.standard_normal((m, 3)) * sigma[:3]
    if np.any(sigma[3:] > 0):
        out[:, :3, :3] = out[:, :3, :3] @ Rotation.from_rotvec(
            rng.standard_normal((m, 3)) * sigma[3:]).as_matrix()
    return out


def noise_bias_deviations(model: LinkModel, cam_T_parent: np.ndarray,
                          cam_T_child: np.ndarray, parent_noise: np.ndarray | None,
                          child_noise: np.ndarray | None, seed: int = 0,
                          proto: LinkModel | None = None, n_draws: int = BIAS_DRAWS
                          ) -> dict[str, np.ndarray]:
    """Samples (D, k) per key of :meth:`LinkModel.uncertainty_deviations`: the deviation
    from ``model`` of its refits on its own poses at the latent values of the link's
    observations (the parts' camera-frame poses (m, 4, 4)), both parts' poses with
    noise (``parent_noise``, ``child_noise``: (6,) of :func:`frame_noise`, None: none)
    (module doc: their mean is the fit's bias); empty when there is no noise to draw or
    the refits fail."""
    sp = np.zeros(6) if parent_noise is None else np.asarray(parent_noise, dtype=np.float64)
    sc = np.zeros(6) if child_noise is None else np.asarray(child_noise, dtype=np.float64)
    if n_draws < 2 or not (np.any(sp > 0) or np.any(sc > 0)):
        return {}
    proto = model.for_bootstrap() if proto is None else proto
    rng = np.random.default_rng([seed, 24])
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            own = cam_T_parent @ model.forward(model.project(relative(cam_T_parent,
                                                                      cam_T_child)))
        except Exception as exc:  # no poses of the model: no bias term
            logger.info("noise-bias poses of %s failed: %s", model.type_name, exc)
            return {}
        draws = ((noisy_poses(cam_T_parent, sp, rng), noisy_poses(own, sc, rng))
                 for _ in range(n_draws))
        return refit_deviations(proto, model, draws, max(2, n_draws // 2), "noise-bias")


def bias_second_moment(samples: np.ndarray) -> np.ndarray:
    """The squared bias (k, k) of the mean of ``samples`` (D, k): ``b b^T`` less the
    spread of that mean (``S / D``, so its expectation is the true bias's square),
    negative directions clipped to 0."""
    E = np.asarray(samples, dtype=np.float64).reshape(len(samples), -1)
    D = len(E)
    b = E.mean(axis=0)
    M = np.outer(b, b)
    if D > 1:
        M = M - np.atleast_2d(np.cov(E, rowvar=False)) / D
    w, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.clip(w, 0.0, None)) @ V.T
