"""Refits of a link model on drawn poses of its parts, as deviations from a reference."""

from __future__ import annotations

import logging
from collections.abc import Iterable

import numpy as np
from sklearn.base import clone

from vision_artic.core.link_model import LinkModel
from vision_artic.geometry import relative

logger = logging.getLogger(__name__)


def refit_deviations(proto: LinkModel, ref: LinkModel,
                     draws: Iterable[tuple[np.ndarray, np.ndarray]], n_min: int,
                     what: str) -> dict[str, np.ndarray]:
    """Samples (D, k) per key of ``ref.uncertainty_deviations``: ``proto`` refitted on the
    relative poses of each drawn pair of the parts' camera-frame poses ``(cam_T_parent,
    cam_T_child)`` (m, 4, 4) metres; a refit that fails is left out (logged as ``what``),
    and fewer than ``n_min`` good refits give none (empty)."""
    out: dict[str, list[np.ndarray]] = {}
    for P, C in draws:
        try:
            rep = clone(proto).fit(relative(P, C))
            d = ref.uncertainty_deviations(rep.params_dict())
        except Exception as exc:  # a refit that fails is left out
            logger.info("%s refit of %s failed: %s", what, ref.type_name, exc)
            continue
        for key, v in d.items():
            out.setdefault(key, []).append(np.atleast_1d(np.asarray(v, dtype=np.float64)))
    n_ok = min((len(v) for v in out.values()), default=0)
    if n_ok < n_min:
        return {}
    return {k: np.stack(v[:n_ok]) for k, v in out.items()}
