"""Marker poses from image corners: both IPPE solutions, resolved over time.

A planar square seen by one camera has two poses that fit its corners almost equally
well (the second is mirrored about the line of sight). :func:`estimate_pose` keeps
both with their reprojection errors; :func:`resolve_ambiguity` picks one per
observation along a marker's track by dynamic programming (Viterbi over the two
choices): each choice costs its reprojection error, weighed by the corner noise of
the observation (:func:`corner_noise`: larger while the marker moves in the image,
as motion blur biases corners) and by how often the same view repeats
(:func:`repeated_views`: a still marker's corner errors are the same error in every
frame, one piece of evidence however many frames show it), each step between
consecutive observations costs the rotation change. Where the reprojection errors
clearly differ the unary term decides; where they are ambiguous the track's continuity
does.
The optional smoothing along a track is :mod:`vision_artic.tracking.smoothing`'s.

All poses are ``cam_T_marker``: the marker's pose in the camera frame (OpenCV's marker
frame: origin at the centre, x right, y up, z out of the face), metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.errors import VisionArticError
from vision_artic.geometry import marker_corners, rotation_angle, transform_points

#: Weight of ``sigma_px`` in :func:`corner_noise`, as a number of observations, when a
#: track's own corner noise is below it (the two are pooled): few enough that a long
#: track of sharp corners is weighed nearly by its own noise.
NOISE_PRIOR_OBS = 10.0
#: RMS corner distance (pixels) from which two views of a marker have independent corner
#: errors (:func:`repeated_views`): closer views' corner errors are strongly correlated,
#: beyond it only by a bias common to the whole track.
SAME_VIEW_PX = 0.5
#: :func:`repeated_views` counts within blocks of this many consecutive observations: a
#: still marker's views weigh as one per block (about a minute at 30 fps).
REPEAT_BLOCK = 2000


@dataclass
class PoseCandidates:
    """The two IPPE solutions for one marker observation.

    Attributes
    ----------
    cam_T_marker : ndarray of shape (2, 4, 4)
        Both poses, the lower reprojection error first, metres.
    reproj_err : ndarray of shape (2,)
        RMS reprojection error of each, pixels of the image as seen (inf when OpenCV
        gave one solution).
    """

    cam_T_marker: np.ndarray
    reproj_err: np.ndarray

    @property
    def ambiguity(self) -> float:
        """``reproj_err[0] / reproj_err[1]`` in [0, 1]; near 1 the two fit equally well."""
        e0, e1 = self.reproj_err
        if not np.isfinite(e1) or e1 <= 0:
            return 0.0 if e1 > 0 or not np.isfinite(e1) else 1.0
        return float(min(e0 / e1, 1.0))


def estimate_pose(corners: np.ndarray, marker_size_m: float,
                  intrinsics: CameraIntrinsics) -> PoseCandidates:
    """Both planar pose solutions of one marker.

    OpenCV's solvers only know the pinhole model: the corners go through
    :meth:`CameraIntrinsics.pnp_inputs` (a fisheye's are undistorted first). The
    reprojection errors are always measured in the image as seen (distorted pixels):
    OpenCV's own for a pinhole camera, the solutions projected through the fisheye
    model for a fisheye, with OpenCV's definition (the RMS over the 8 coordinates).

    Parameters
    ----------
    corners : ndarray of shape (4, 2)
        Image corners in pixels, OpenCV's detection order (the image as seen).
    marker_size_m : float
        Side of the black square, metres.
    intrinsics : CameraIntrinsics
        The camera (either lens model).

    Returns
    -------
    PoseCandidates
        ``cv2.solvePnPGeneric(..., SOLVEPNP_IPPE_SQUARE)``'s solutions, best first; both
        errors inf (no pose) when a fisheye corner is 90 degrees or more off the axis.
    """
    if not marker_size_m > 0:
        raise VisionArticError(f"marker size must be positive, got {marker_size_m}")
    uv = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    pts, K, D = intrinsics.pnp_inputs(uv)
    T = np.tile(np.eye(4), (2, 1, 1))
    err = np.full(2, np.inf)
    if not np.all(np.isfinite(pts)):
        return PoseCandidates(T, err)
    obj = marker_corners(marker_size_m).reshape(4, 1, 3)
    _, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, pts.reshape(4, 1, 2), K, D,
                                                flags=cv2.SOLVEPNP_IPPE_SQUARE)
    errs = np.asarray(errs, dtype=np.float64).reshape(-1) if errs is not None else []
    for k in range(min(2, len(rvecs))):
        T[k, :3, :3] = cv2.Rodrigues(np.asarray(rvecs[k], dtype=np.float64))[0]
        T[k, :3, 3] = np.asarray(tvecs[k], dtype=np.float64).reshape(3)
        err[k] = errs[k] if k < len(errs) else np.nan
        if intrinsics.is_fisheye:
            proj = intrinsics.project_points(transform_points(T[k], obj.reshape(4, 3)))
            err[k] = np.linalg.norm(proj - uv) / np.sqrt(proj.size)
    if len(rvecs) < 2:
        T[1] = T[0]
    order = np.argsort(err, kind="stable")
    return PoseCandidates(T[order], err[order])


def is_valid_pose(T: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """True for (..., 4, 4) ``cam_T_marker`` that are finite, with a proper rotation
    (det +1, orthonormal to 1e-4) and in front of the camera (z above ``tol`` metres)."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    finite = np.all(np.isfinite(T), axis=(-2, -1))
    Rs = np.where(finite[..., None, None], R, np.eye(3))
    det_ok = np.abs(np.linalg.det(Rs) - 1.0) < 1e-4
    orth = np.abs(np.einsum("...ji,...jk->...ik", Rs, Rs) - np.eye(3)).max(axis=(-2, -1)) < 1e-4
    return finite & det_ok & orth & (T[..., 2, 3] > tol)


def corner_noise(frames: np.ndarray, corners: np.ndarray, sigma_px: float = 0.1,
                 sigma_blur: float = 0.1, max_gap_frames: int = 30,
                 reproj_err: np.ndarray | None = None,
                 prior_obs: float = NOISE_PRIOR_OBS) -> np.ndarray:
    """The corner noise of each observation of one marker track, pixels.

    ``sqrt(s^2 + (sigma_blur * v)^2)``. ``s``, the still marker's noise, is the track's
    own when its reprojection errors are given: twice their median (the RMS residual of
    eight coordinates after fitting a pose of six parameters is about half the noise).
    A track noisier than ``sigma_px`` is weighed by its own noise; below ``sigma_px`` the
    two are pooled, ``sigma_px`` counting as ``prior_obs`` observations
    (``s^2 = (prior_obs sigma_px^2 + n own^2) / (prior_obs + n)`` over the track's ``n``
    finite errors): a short track keeps about ``sigma_px``, a long one of sharp corners
    is weighed nearly as its own (near head-on the two solutions fit within hundredths
    of a pixel of each other, so only the true noise lets those errors count). ``v`` is
    the marker's image speed at the observation (pixels per frame): the mean
    displacement of its corners to the previous or the next observation within
    ``max_gap_frames`` frames, per frame between them, whichever is faster (motion blur
    moves corners off the projection of any square).

    Parameters
    ----------
    frames : ndarray of shape (k,), int
        Frame indices, increasing.
    corners : ndarray of shape (k, 4, 2)
        Image corners of each observation, pixels.
    sigma_px : float
        Noise of a still marker's corners, pixels.
    sigma_blur : float
        Noise added per pixel per frame of image speed.
    max_gap_frames : int
        Observations further apart do not measure each other's speed.
    reproj_err : ndarray of shape (k,), optional
        RMS reprojection error of each observation's better solution, pixels.
    prior_obs : float
        Weight of ``sigma_px``, in observations, against a track's own lower noise;
        ``inf``: ``sigma_px`` is a hard floor.

    Returns
    -------
    ndarray of shape (k,)
    """
    if reproj_err is not None and np.isfinite(reproj_err).any():
        finite = np.asarray(reproj_err, dtype=np.float64)
        finite = finite[np.isfinite(finite)]
        own = 2.0 * float(np.median(finite))
        if own >= sigma_px:
            sigma_px = own
        elif np.isfinite(prior_obs):  # pooled: sigma_px counts as prior_obs observations
            n = len(finite)
            sigma_px = float(np.sqrt((prior_obs * sigma_px ** 2 + n * own ** 2) / (prior_obs + n)))
    frames = np.asarray(frames)
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 4, 2)
    speed = np.zeros(len(frames))
    if len(frames) > 1:
        gap = np.diff(frames)
        step = np.linalg.norm(np.diff(corners, axis=0), axis=2).mean(axis=1) / np.maximum(gap, 1)
        step = np.where((gap > 0) & (gap <= max_gap_frames), step, 0.0)
        speed = np.maximum(np.r_[0.0, step], np.r_[step, 0.0])
    return np.sqrt(sigma_px ** 2 + (sigma_blur * speed) ** 2)


def repeated_views(corners: np.ndarray, radius_px: float = SAME_VIEW_PX,
                   block: int = REPEAT_BLOCK) -> np.ndarray:
    """How many times each observation of one marker track saw the same corner errors.

    A marker seen again on (nearly) the same pixels has (nearly) the same corner errors
    (pixel sampling, blur, the codec's blocks: on a still marker they repeat exactly),
    so its views are not independent evidence. For each observation, the sum over the
    track's observations (itself included) of ``max(0, 1 - d / radius_px)``, ``d`` the
    RMS distance between their corners: 1 for a view seen once, ``n`` for ``n`` views
    on the same pixels. (The triangle is taken as the mean of four hard counts, at
    radii of 1/8, 3/8, 5/8 and 7/8 of ``radius_px``.)

    Parameters
    ----------
    corners : ndarray of shape (k, 4, 2)
        Image corners of each observation, pixels.
    radius_px : float
        RMS corner distance from which views count as independent, pixels.
    block : int
        Views are counted among the track's consecutive blocks of this many
        observations (a still marker's cost grows as the square of its views counted
        together).

    Returns
    -------
    ndarray of shape (k,), float
        At least 1 each.
    """
    from scipy.spatial import cKDTree

    flat = np.asarray(corners, dtype=np.float64).reshape(-1, 8)
    out = np.ones(len(flat))
    for start in range(0, len(flat), block):
        part = flat[start:start + block]
        ok = np.all(np.isfinite(part), axis=1)
        if ok.sum() < 2:
            continue
        tree = cKDTree(part[ok])
        # RMS over the four corners below r <=> 8-d distance below 2 r
        counts = [tree.query_ball_point(part[ok], 2.0 * radius_px * t, return_length=True)
                  for t in (0.125, 0.375, 0.625, 0.875)]
        view = out[start:start + block]
        view[ok] = np.maximum(np.mean(counts, axis=0), 1.0)
    return out


def resolve_ambiguity(frames: np.ndarray, candidates: np.ndarray, reproj_err: np.ndarray,
                      sigma_px: float | np.ndarray = 0.1, sigma_rot_rad: float = 0.1,
                      max_gap_frames: int = 30) -> np.ndarray:
    """Choose one of the two IPPE solutions per observation of one marker track.

    Parameters
    ----------
    frames : ndarray of shape (k,), int
        Frame indices of the observations, increasing.
    candidates : ndarray of shape (k, 2, 4, 4)
        Both ``cam_T_marker`` solutions per observation.
    reproj_err : ndarray of shape (k, 2)
        Their RMS reprojection errors, pixels.
    sigma_px : float or ndarray of shape (k,)
        Corner noise, pixels, of every observation or of each (:func:`corner_noise`):
        weighs the reprojection errors. The tracker passes ``corner_noise * sqrt(n)``,
        ``n`` from :func:`repeated_views`, so that a view seen ``n`` times weighs as one.
    sigma_rot_rad : float
        Expected rotation change per frame, radians: weighs continuity.
    max_gap_frames : int
        Observations further apart than this are not linked.

    Returns
    -------
    ndarray of shape (k,), int
        0 or 1 per observation: the index of the chosen candidate.

    Notes
    -----
    Minimises ``sum_k u_k(s_k) + sum_k p_k(s_{k-1}, s_k)`` exactly (Viterbi), with
    ``u = 4 e^2 / sigma_px^2`` (the eight coordinates' squared residuals over twice the
    variance) and
    ``p = angle^2 / (sigma_rot^2 gap)`` (a random walk of the rotation). Where a tilt
    passes through head-on the true and the mirrored solution swap, and a bounce onto
    the mirror costs the random walk little; near head-on each solution's tilt is also
    a few degrees off and biased away from head-on, so the measured true branch jumps
    across it; what decides there is the reprojection errors weighed by the true corner
    noise (:func:`corner_noise`).
    """
    viterbi = OnlineViterbi(sigma_rot_rad, max_gap_frames)
    viterbi.push(frames, candidates, reproj_err, sigma_px)
    return viterbi.flush()


class OnlineViterbi:
    """:func:`resolve_ambiguity`'s Viterbi run forward over a track given in pieces, its
    choices committed as soon as they are final.

    :meth:`push` feeds observations (the same arithmetic as one whole run, so the costs
    and choices are bitwise those of :func:`resolve_ambiguity` on the concatenation).
    :meth:`commit` returns the choices of the observations where the two survivor paths
    (the best path ending in either candidate) have merged: no later observation can
    change them, so they are the whole-sequence choices. Where the paths have not merged
    for more than ``max_lag`` observations (a long stretch where both branches stay
    equally plausible and never cross), :meth:`commit` commits the older half of them
    along the best path so far and restarts the later ones from its state: only there
    can the result differ from the whole-sequence Viterbi. :meth:`flush` ends the track.

    Parameters
    ----------
    sigma_rot_rad, max_gap_frames : float, int
        As :func:`resolve_ambiguity`'s.
    max_lag : int or None
        Most observations left uncommitted; None: no limit (the exact whole-sequence
        Viterbi, memory growing with the track).
    """

    def __init__(self, sigma_rot_rad: float = 0.1, max_gap_frames: int = 30,
                 max_lag: int | None = None) -> None:
        self.sigma_rot_rad = sigma_rot_rad
        self.max_gap_frames = max_gap_frames
        self.max_lag = max_lag
        self.cost: np.ndarray | None = None  # (2,) best cost ending in either candidate
        # per uncommitted observation: frame, back pointer (2,), unary (2,), R (2, 3, 3)
        self._frame: list[int] = []
        self._back: list[np.ndarray] = []
        self._unary: list[np.ndarray] = []
        self._R: list[np.ndarray] = []
        self._last_R: np.ndarray | None = None  # (2, 3, 3) of the last observation
        self._last_frame = 0
        #: Observations whose choice is committed.
        self.n_committed = 0
        #: Times :meth:`commit` fell back to the best path so far (``max_lag``).
        self.forced = 0

    @property
    def pending(self) -> int:
        """Observations fed but not committed."""
        return len(self._frame)

    def push(self, frames: np.ndarray, candidates: np.ndarray, reproj_err: np.ndarray,
             sigma_px: float | np.ndarray) -> None:
        """Feed the next observations: frames (k,), both candidates (k, 2, 4, 4), their
        errors (k, 2) pixels, the corner noise (k,) or scalar, pixels."""
        frames = np.asarray(frames)
        k = len(frames)
        if k == 0:
            return
        e = np.asarray(reproj_err, dtype=np.float64)
        e = np.where(np.isfinite(e), e, 1e3)
        valid = is_valid_pose(candidates)  # (k, 2)
        sigma = np.broadcast_to(np.asarray(sigma_px, dtype=np.float64), (k,))
        unary = 4.0 * e ** 2 / sigma[:, None] ** 2
        unary = np.where(valid, unary, 1e12)
        R = np.where(valid[..., None, None], candidates[:, :, :3, :3], np.eye(3))
        for i in range(k):
            self._step(int(frames[i]), unary[i], R[i])

    def _step(self, frame: int, unary: np.ndarray, R: np.ndarray) -> None:
        back = np.zeros(2, dtype=np.int64)
        if self.cost is None:
            self.cost = unary.copy()
        else:
            gap = frame - self._last_frame
            if gap > self.max_gap_frames or gap <= 0:
                pair = np.zeros((2, 2))
            else:
                ang = rotation_angle(self._last_R[:, None], R[None, :])  # (prev, cur)
                pair = np.nan_to_num(ang ** 2 / (self.sigma_rot_rad ** 2 * gap), nan=1e6)
            tot = self.cost[:, None] + pair  # (prev, cur)
            back = np.argmin(tot, axis=0)
            self.cost = tot[back, [0, 1]] + unary
        self._frame.append(frame)
        self._back.append(back)
        self._unary.append(unary)
        self._R.append(R)
        self._last_R, self._last_frame = R, frame

    def _trace(self, end: int, state: int) -> np.ndarray:
        """Choices of the uncommitted observations ``[0, end]`` on the path through
        ``state`` at ``end``."""
        out = np.empty(end + 1, dtype=np.int64)
        out[end] = state
        for i in range(end, 0, -1):
            out[i - 1] = self._back[i][out[i]]
        return out

    def _drop(self, n: int) -> None:
        del self._frame[:n], self._back[:n], self._unary[:n], self._R[:n]
        self.n_committed += n

    def commit(self) -> np.ndarray:
        """Choices (0 or 1) of the next observations that are final (possibly none)."""
        n = self.pending
        s = np.array([0, 1])
        merged = -1
        for i in range(n - 1, 0, -1):
            s = self._back[i][s]
            if s[0] == s[1]:
                merged = i - 1
                break
        if merged >= 0:
            out = self._trace(merged, int(s[0]))
            self._drop(merged + 1)
            return out
        if self.max_lag is None or n <= self.max_lag:
            return np.zeros(0, dtype=np.int64)
        # fallback: the older half along the best path so far, the rest re-run from it
        self.forced += 1
        keep = n - self.max_lag // 2
        path = self._trace(n - 1, int(np.argmin(self.cost)))
        state = int(path[keep - 1])
        last_R, last_frame = self._R[keep - 1], self._frame[keep - 1]
        rest = list(zip(self._frame[keep:], self._unary[keep:], self._R[keep:], strict=True))
        self._drop(keep)
        self._frame, self._back, self._unary, self._R = [], [], [], []
        self.cost = np.where(np.arange(2) == state, 0.0, np.inf)
        self._last_R, self._last_frame = last_R, last_frame
        for frame, unary, R in rest:
            self._step(frame, unary, R)
        return path[:keep]

    def flush(self) -> np.ndarray:
        """Choices of all uncommitted observations, as if the track ended here (exact
        when the next observation, if any, is more than ``max_gap_frames`` later: it is
        not linked). The costs are kept, so a later observation goes on as in one run."""
        n = self.pending
        if n == 0:
            return np.zeros(0, dtype=np.int64)
        out = self._trace(n - 1, int(np.argmin(self.cost)))
        self._drop(n)
        return out
