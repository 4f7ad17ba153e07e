"""Model selection on simulated logs with the character of real robot recordings.

Real 6-DOF tracks of a drawer, stapler hinges and a microwave door (an object tracker
at 30 Hz, 0.5-2 mm position noise) selected LLE/GP where the joint is prismatic or
rotational: the tracker's orientation is not always consistent with the positions.
These logs are rebuilt here: the true joint moved back and forth twice with rests at
the ends, positions with per-pose noise of 0.5 to 2 mm, orientations lagging the
motion by 0.2 s (hinges) and drifting by a few degrees over it (an Ornstein-Uhlenbeck
rotation of 3-4 degrees per axis with a correlation time of 1.5 s), plus 0.3 degrees
of white noise.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from vision_artic.core.selection_config import SelectionConfig
from vision_artic.geometry import make_transforms
from vision_artic.learning.autocorrelation import autocorrelation_time, paired_standard_error
from vision_artic.learning.models.selection import select_model
from vision_artic.learning.threads import single_blas_thread

RATE_HZ = 30.0


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _opening(n: int, cycles: int = 2) -> np.ndarray:
    """Opening in [0, 1] over n frames: ``cycles`` open-close strokes, resting between."""
    phase = np.mod(np.linspace(0.0, cycles, n), 1.0)
    return _smoothstep((phase - 0.05) / 0.4) - _smoothstep((phase - 0.55) / 0.4)


def _drift(n: int, rng: np.random.Generator, sigma: float, tau_s: float) -> np.ndarray:
    """Rotation vectors (n, 3) [rad]: an Ornstein-Uhlenbeck process of stationary std
    ``sigma`` per axis and correlation time ``tau_s`` seconds."""
    a = np.exp(-1.0 / (RATE_HZ * tau_s))
    x = np.empty((n, 3))
    x[0] = rng.normal(size=3) * sigma
    step = rng.normal(size=(n, 3)) * sigma * np.sqrt(1.0 - a * a)
    for i in range(1, n):
        x[i] = a * x[i - 1] + step[i]
    return x


def _object_tracker(T: np.ndarray, rng: np.random.Generator, drift_deg: float,
                    lag_s: float) -> np.ndarray:
    """What an object tracker reports of true poses ``T`` (n, 4, 4): positions with
    0.5-2 mm noise per pose, the orientation ``lag_s`` late, drifting by ``drift_deg``
    per axis, with 0.3 degrees of white noise."""
    n = len(T)
    out = T.copy()
    late = np.maximum(np.arange(n) - int(round(lag_s * RATE_HZ)), 0)
    out[:, :3, 3] += rng.normal(size=(n, 3)) * rng.uniform(0.0005, 0.002, n)[:, None]
    drift = Rotation.from_rotvec(_drift(n, rng, np.deg2rad(drift_deg), 1.5)).as_matrix()
    white = Rotation.from_rotvec(rng.normal(size=(n, 3)) * np.deg2rad(0.3)).as_matrix()
    out[:, :3, :3] = T[late, :3, :3] @ drift @ white
    return out


def drawer_log(seed: int, n: int = 440, stroke_m: float = 0.084, drift_deg: float = 4.0
               ) -> np.ndarray:
    """A drawer's poses (n, 4, 4) in the cabinet frame as the object tracker sees them."""
    rng = np.random.default_rng(seed)
    R0 = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    e = rng.normal(size=3)
    e /= np.linalg.norm(e)
    p = rng.uniform(-0.3, 0.3, 3) + [0.0, 0.0, 0.8] + stroke_m * _opening(n)[:, None] * e
    return _object_tracker(make_transforms(np.repeat(R0[None], n, 0), p), rng, drift_deg,
                           lag_s=0.0)


def hinge_log(seed: int, n: int, angle_deg: float, radius_m: float, drift_deg: float,
              lag_s: float = 0.2) -> np.ndarray:
    """A hinged part's poses (n, 4, 4): the child origin ``radius_m`` from the axis,
    opened by ``angle_deg``, as the object tracker sees them."""
    rng = np.random.default_rng(seed)
    frame = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    q = np.deg2rad(angle_deg) * _opening(n)
    turn = Rotation.from_rotvec(q[:, None] * frame[:, 2]).as_matrix()
    center = rng.uniform(-0.3, 0.3, 3) + [0.0, 0.0, 0.8]
    offset = frame @ np.array([radius_m, 0.0, 0.05])
    R0 = Rotation.from_rotvec(rng.normal(size=3)).as_matrix()
    T = make_transforms(turn @ R0, center + turn @ offset)
    return _object_tracker(T, rng, drift_deg, lag_s)


#: name -> (poses, the true joint). Before the paired, time-corrected margin, the
#: position referee and the position-led hinge fit, LLE/GP (d = 1) won all four.
CASES = {
    # 440 poses, 84 mm stroke: LLE/GP follows the drift, worse in positions
    "drawer": (lambda: drawer_log(1), "prismatic"),
    # staplers: 30 degrees, the child 6 cm from the axis
    "stapler_a": (lambda: hinge_log(201, 400, 30.0, 0.06, 4.0), "rotational"),
    "stapler_b": (lambda: hinge_log(202, 400, 30.0, 0.06, 4.0), "rotational"),
    # 849 poses, 45 degrees, a circle of radius 0.10 m
    "microwave": (lambda: hinge_log(100, 849, 45.0, 0.10, 4.0), "rotational"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_object_tracker_logs_select_the_joint(name):
    make, joint = CASES[name]
    with single_blas_thread():
        r = select_model(make(), SelectionConfig())
    costs = [(c.type, c.dof, round(c.cost, 2)) for c in r.candidates if c.ok]
    assert (r.best.type, r.best.dof) == (joint, 1), costs


def test_autocorrelation_time():
    rng = np.random.default_rng(0)
    assert autocorrelation_time(rng.normal(size=4000)) == pytest.approx(1.0, abs=0.15)
    a, x = 0.9, np.zeros(20000)
    noise = rng.normal(size=len(x))
    for i in range(1, len(x)):
        x[i] = a * x[i - 1] + noise[i]
    assert autocorrelation_time(x) == pytest.approx((1 + a) / (1 - a), rel=0.15)
    assert autocorrelation_time(np.ones(10)) == 1.0


def test_paired_standard_error_counts_correlated_observations_once():
    """Differences that drift over time carry fewer independent observations: their
    standard error is larger than the i.i.d. one, by about sqrt(tau)."""
    rng = np.random.default_rng(1)
    n = 3000
    iid = rng.normal(size=n)
    assert paired_standard_error(iid, np.zeros(n)) == pytest.approx(1 / np.sqrt(n), rel=0.2)
    slow = np.repeat(rng.normal(size=n // 30), 30)  # blocks of 30 equal values
    se = paired_standard_error(slow, np.zeros(n))
    assert se > 4 * np.std(slow) / np.sqrt(n)
