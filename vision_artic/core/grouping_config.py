"""Settings of the rigidity test that groups markers into parts (:mod:`vision_artic.parts`)."""

from __future__ import annotations

from dataclasses import dataclass
from numbers import Integral, Real
from typing import ClassVar

import numpy as np

from vision_artic.core.params import (
    NON_NEGATIVE,
    NON_NEGATIVE_INT,
    POSITIVE_INT,
    Interval,
    Validated,
)


@dataclass
class GroupingConfig(Validated):
    """Settings of the rigidity test (the method: ``vision_artic.parts.rigidity``).

    Parameters
    ----------
    min_common_frames : int, default=10
        Pairs seen together in fewer frames are "unknown" (not merged on their own).
    level : float, default=0.999
        Confidence level of the spread tests: a truly rigid pair fails each of them with
        probability about ``1 - level``.
    outlier_level : float, default=0.999
        Chi-square level beyond which a single frame's relative pose is an outlier.
    max_outlier_fraction : float, default=0.2
        Largest fraction of outlier frames (flips, mis-detections) a rigid pair may have;
        about the sum of the two markers' own outlier rates.
    max_outlier_run : int, default=5
        Longest run of consecutive (common) outlier frames a rigid pair may have: flips
        come in isolated frames or short bursts, a real relative motion in long runs.
    n_blocks : int, default=12
        Number of blocks of consecutive inlier frames averaged in the slow-motion test;
        0 disables that test.
    max_gap_frames : int, default=3
        Largest frame gap between the samples of a second difference (noise estimate).
    resolution_m : float, default=2e-4
        Relative translation (metres, std) below which no motion is claimed; added as
        variance to the measured noise.
    resolution_rad : float, default=1e-3
        The same for the relative rotation (radians, about 0.06 degrees).
    """

    min_common_frames: int = 10
    level: float = 0.999
    outlier_level: float = 0.999
    max_outlier_fraction: float = 0.2
    max_outlier_run: int = 5
    n_blocks: int = 12
    max_gap_frames: int = 3
    resolution_m: float = 2e-4
    resolution_rad: float = 1e-3

    _parameter_constraints: ClassVar = {
        "min_common_frames": [Interval(Integral, 3, None)],
        "level": [Interval(Real, 0.5, 1, "neither")],
        "outlier_level": [Interval(Real, 0.5, 1, "neither")],
        "max_outlier_fraction": [Interval(Real, 0, 0.5, "left")],
        "max_outlier_run": [NON_NEGATIVE_INT], "n_blocks": [NON_NEGATIVE_INT],
        "max_gap_frames": [POSITIVE_INT],
        "resolution_m": [NON_NEGATIVE], "resolution_rad": [NON_NEGATIVE],
    }


#: Rigidity resolution for marker poses tracked from video: a tracker's poses carry
#: view-dependent biases of about a millimetre and a few tenths of a degree between two
#: markers of one body (measured on the rendered cabinet video: 1.1 mm / 0.3 deg), which
#: frame-to-frame noise does not show; motions of a few millimetres or degrees stay apart.
VIDEO_RESOLUTION_M = 2e-3
VIDEO_RESOLUTION_RAD = float(np.deg2rad(0.5))


def video_grouping_config() -> GroupingConfig:
    """The rigidity test for tracked video: :class:`GroupingConfig` at the video
    resolution (``VIDEO_RESOLUTION_M``, ``VIDEO_RESOLUTION_RAD``)."""
    return GroupingConfig(resolution_m=VIDEO_RESOLUTION_M, resolution_rad=VIDEO_RESOLUTION_RAD)
