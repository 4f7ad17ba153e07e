"""What the errors of tracked marker poses that last a whole recording depend on.

The input of the systematic term of the error bars
(:mod:`vision_artic.learning.bias_model`): the camera, each marker's size, corner noise
and pose in its part's frame, and how well the calibration knows the focal length.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class PoseErrorModel:
    """The tracker's setting of one recording, for its systematic pose errors.

    Attributes
    ----------
    camera_matrix : ndarray of shape (3, 3)
        K in pixels (fx, fy, cx, cy).
    part_corners : dict of str to ndarray of shape (k, 3)
        Per part id, the image corners of its markers in the part's frame, metres (4 per
        marker, the marker's own corner order).
    corner_sigma_px : dict of str to ndarray of shape (k,)
        Per part id, the corner noise of each of those corners, pixels (its marker's).
    side_cov_px2 : dict of str to ndarray of shape (k // 4, 4, 2, 2)
        Per part id, the covariance (px²) of the lasting normal offsets of each side of
        its markers at its start and end corner (side ``j`` from corner ``j`` to
        ``j + 1``; an image's edge placement on a grid,
        :mod:`vision_artic.learning.uncertainty_edge_phase`); absent: none.
    focal_rel_std : float
        Standard deviation of the calibration's focal length, as a fraction of it (0:
        taken as exact).
    n_draws : int
        Draws of the systematic error per link (0: no systematic term).
    """

    camera_matrix: np.ndarray
    part_corners: dict[str, np.ndarray] = field(default_factory=dict)
    corner_sigma_px: dict[str, np.ndarray] = field(default_factory=dict)
    side_cov_px2: dict[str, np.ndarray] = field(default_factory=dict)
    focal_rel_std: float = 0.0
    n_draws: int = 8

    def validate(self) -> None:
        """Shapes agree (ValueError naming the part otherwise)."""
        if np.asarray(self.camera_matrix).shape != (3, 3):
            raise ValueError("PoseErrorModel.camera_matrix must be 3x3")
        for p, X in self.part_corners.items():
            s = self.corner_sigma_px.get(p)
            if s is None or len(s) != len(X):
                raise ValueError(f"PoseErrorModel: part {p} has {len(X)} corners and "
                                 f"{0 if s is None else len(s)} corner noises")
            d = self.side_cov_px2.get(p)
            if d is not None and np.shape(d) != (len(X) // 4, 4, 2, 2):
                raise ValueError(f"PoseErrorModel: part {p} has {len(X)} corners and side "
                                 f"offsets of shape {np.shape(d)}")
