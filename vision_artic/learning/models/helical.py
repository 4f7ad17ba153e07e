"""Helical (screw) link: the child turns about a fixed axis and advances along it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import ClassVar

import numpy as np

from vision_artic.core.json_values import check_pose, check_unit_axis, is_number, is_vector
from vision_artic.core.link_model import LinkModel
from vision_artic.core.selection_config import (
    DEFAULT_OUTLIER_RATIO,
    DEFAULT_SIGMA_ORIENTATION,
    DEFAULT_SIGMA_POSITION,
)
from vision_artic.core.urdf_types import UrdfJoint
from vision_artic.errors import VisionArticError
from vision_artic.geometry import (
    canonical_sign,
    check_transforms,
    make_transforms,
    pose_from_json,
    pose_to_json,
    rot_about,
)
from vision_artic.learning.deviations import axis_deviation_deg, line_deviation_mm
from vision_artic.learning.models.hinge import (
    TWO_PI,
    angles_from,
    hinge_frame,
    hinge_terms,
    noise_weights,
    orientation_error,
    pair_hinges,
    squared_distance,
    windowed,
)
from vision_artic.learning.models.robust import (
    N_SIGMA,
    RANSAC_SEED,
    evenly_spaced,
    inlier_mask,
)
from vision_artic.learning.models.rotational import RotationalLink
from vision_artic.learning.models.screw import (
    GAPS_TRIED,
    refine_screw,
    screw_cut,
    screw_errors,
    screw_latents,
    screw_pitch,
    screw_poses,
    screw_test,
)
from vision_artic.learning.threads import single_blas_thread

#: A pitch counts (is not set to 0 after the fit, and the selection cross-validates the
#: family on a pair) when it is this many standard errors away from 0.
PITCH_SIGNIFICANCE = 4.0
#: ``refine_ftol`` and ``refine_samples`` of the models fitted in cross-validation folds
#: (a fold's model is scored, not delivered; the final model refines to 1e-6 on 150).
CV_REFINE_FTOL = 1e-4
CV_REFINE_SAMPLES = 100


class HelicalLink(LinkModel):
    """The child screws about an axis ``n`` through a point ``c`` of the parent: turning
    by q [rad] advances it by ``pitch * q`` metres along ``n``.

    ``parent_T_child(q) = S(q) @ T0`` with ``S(q) = [R_n(q), c - R_n(q) c + pitch q n]``
    and T0 = ``parent_T_zero_`` the pose at q = 0. A hinge is the screw of pitch 0; a
    slide the limit of an infinite pitch. ``pitch`` [m/rad] is signed: positive for a
    right-handed screw (advancing along ``n`` when turning positively about it).

    Fit (robust, deterministic for a fixed ``ransac_seed``; as the rotational fit):

    - Hypotheses (with orientations): of ``ransac_trials`` random pairs of observations,
      the ``ransac_hypotheses`` with the largest relative rotations; axis = the direction
      of the rotation vector of ``R_b R_a^T``, angle θ its norm, a point of the axis the
      least-squares solution of ``(I - R_ab) c = t_b - R_ab t_a``, pitch the advance
      ``n . (t_b - R_ab t_a) / θ``, T0 = observation a. Position-only (not a candidate of
      the selection: the angle and the advance are not told apart from positions of part
      of a turn, see ``needs_orientation``): the hinge of a position-only
      :class:`RotationalLink`, pitch 0. Each is scored on up to ``ransac_score_samples``
      observations with a truncated quadratic cost (thresholds ``n_sigma`` noise); the
      best one's pitch is then the least-squares slope of the advance on the angle over
      all observations (:func:`~vision_artic.learning.models.screw.screw_pitch`: one
      pair's advance over its angle is too noisy to cut the latent window by).
    - Refinement: ``scipy.optimize.least_squares`` (``soft_l1`` loss) over the axis
      direction (2), its point in the plane orthogonal to it (2), the pitch (1) and T0
      (6), each observation at its most likely angle, on up to ``refine_samples``
      inliers, residuals scaled by the noise measured at the start; inliers re-selected
      (``n_sigma`` robust standard deviations) and refined again if they changed.
    - Latent value of an observation: the angle minimising
      ``|p_hat - p|^2 / sigma_position^2 + ||R_hat - R||_F^2 / (2 sigma_orientation^2)``:
      the closed-form angle of the turn alone (the advance left out), then
      :data:`~vision_artic.learning.models.screw.NEWTON_STEPS` Newton steps with it, in
      the 2 pi window
      ``[latent_cut, latent_cut + 2 pi)`` cut in the largest gap of the training angles
      (a motion of less than a turn: the angle of a pose says which turn it is only
      through an advance noise may hide).
    - A pitch within :data:`PITCH_SIGNIFICANCE` standard errors of 0 (of the
      refinement's Gauss-Newton covariance, with the axis and the rest free) is set to
      0: a hinge stays a hinge.
      The selection cross-validates the family on a pair only when a quick test shows
      an advance (:meth:`unsupported_by`).
    - q = 0 at the first inlier; the axis sign makes the mean latent value of the
      inliers >= 0 (the pitch keeps its sign: flipping both the axis and the angle
      leaves the screw); the centre is the point of the axis nearest the mean inlier
      position; the radius of the circle is capped at
      :data:`~vision_artic.learning.models.hinge.MAX_RADIUS_M`.

    ``n_params_ = 11``: the rotational link's 10 and the pitch, so that a hinge (pitch
    about 0) or a slide (a tiny turn with a huge pitch) pays for the parameter it does
    not need and stays rotational or prismatic.

    Parameters
    ----------
    sigma_position, sigma_orientation, outlier_ratio, position_only
        As in :class:`~vision_artic.core.link_model.LinkModel`.
    n_sigma : float, default=N_SIGMA
        Inlier threshold, in (robust) standard deviations.
    ransac_trials : int, default=384
        Random pairs of observations drawn for screw hypotheses.
    ransac_hypotheses : int, default=64
        Of these, the pairs with the largest relative rotation kept.
    ransac_score_samples : int, default=150
        Observations (evenly spaced) each hypothesis is scored on.
    refine_samples : int, default=150
        Inliers (evenly spaced) the least-squares refinement runs on.
    ransac_seed : int or None, default=RANSAC_SEED
        Seed of the RANSAC sampler.
    refine_ftol : float, default=1e-6
        ``least_squares``' ``ftol`` of the refinement (:data:`CV_REFINE_FTOL` and
        :data:`CV_REFINE_SAMPLES` samples inside cross-validation folds).

    Attributes
    ----------
    axis_ : ndarray of shape (3,)
        Unit screw axis, parent frame.
    center_ : ndarray of shape (3,)
        The point of the axis nearest to the mean inlier position, parent frame, metres.
    pitch_ : float
        Advance along ``axis_`` per radian turned, metres per radian.
    parent_T_zero_ : ndarray of shape (4, 4)
        Child pose at q = 0 (T0), parent frame.
    cut_ : float
        Lower end [rad] of the 2 pi window of latent values.
    inlier_mask_ : ndarray of shape (n_train,), bool
        Observations the final fit used.
    """

    type_name = "helical"
    n_dof = 1
    dofs = (1,)
    rank = 30
    needs_orientation = True
    latent_units = ("rad",)
    colour = (227, 119, 194, 255)
    #: Number of free parameters of a fitted model (k_M of Eq. 8).
    N_PARAMS: ClassVar[int] = 11
    #: The family a helical link is at pitch 0: the selection judges the two at the
    #: noise the data show (:mod:`~vision_artic.learning.models.nested`).
    nests: ClassVar[tuple[str, ...]] = ("rotational",)

    def __init__(self, *, sigma_position: float = DEFAULT_SIGMA_POSITION,
                 sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION,
                 outlier_ratio: float = DEFAULT_OUTLIER_RATIO,
                 position_only: bool = False, n_sigma: float = N_SIGMA,
                 ransac_trials: int = 384, ransac_hypotheses: int = 64,
                 ransac_score_samples: int = 150, refine_samples: int = 150,
                 ransac_seed: int | None = RANSAC_SEED, refine_ftol: float = 1e-6) -> None:
        super().__init__(sigma_position=sigma_position, sigma_orientation=sigma_orientation,
                         outlier_ratio=outlier_ratio, position_only=position_only)
        self.n_sigma = n_sigma
        self.ransac_trials = ransac_trials
        self.ransac_hypotheses = ransac_hypotheses
        self.ransac_score_samples = ransac_score_samples
        self.refine_samples = refine_samples
        self.ransac_seed = ransac_seed
        self.refine_ftol = refine_ftol

    # ---- class facts ------------------------------------------------------------------
    @classmethod
    def validate_params(cls, params: Mapping) -> None:
        """``axis`` a unit 3-vector, ``center`` a 3-vector [m], ``pitch`` a number
        [m/rad], ``zero_pose`` a pose and ``latent_cut`` a number (VisionArticError
        naming the first bad key)."""
        super().validate_params(params)
        check_unit_axis(params)
        if not is_vector(params.get("center"), 3):
            raise VisionArticError("params.center must be a 3-vector")
        if not is_number(params.get("pitch")):
            raise VisionArticError("params.pitch must be a number (metres per radian)")
        check_pose(params.get("zero_pose"), "params.zero_pose")
        if not is_number(params.get("latent_cut")):
            raise VisionArticError("params.latent_cut must be a number")

    @classmethod
    def from_params(cls, params: Mapping, latent_range: np.ndarray, n_train: int, *,
                    init: Mapping) -> HelicalLink:
        """The model of ``params`` (see :meth:`params_dict`), restored without fitting."""
        model = cls(**init)
        model.axis_ = np.asarray(params["axis"], dtype=np.float64)
        model.center_ = np.asarray(params["center"], dtype=np.float64)
        model.pitch_ = float(params["pitch"])
        model.parent_T_zero_ = pose_from_json(params["zero_pose"])
        model.cut_ = float(params["latent_cut"])
        return model._restored(latent_range, n_train, cls.N_PARAMS)

    @classmethod
    def min_n_params(cls, dof: int, position_only: bool) -> float:
        """k_M is known before fitting: :data:`N_PARAMS`."""
        return float(cls.N_PARAMS)

    @classmethod
    def from_config(cls, dof: int, config, *, cv: bool = False) -> HelicalLink:
        """The base class's model; for a cross-validation fold (``cv``) refined to
        :data:`CV_REFINE_FTOL` on :data:`CV_REFINE_SAMPLES` inliers."""
        model = super().from_config(dof, config, cv=cv)
        if cv:
            model.set_params(refine_ftol=CV_REFINE_FTOL, refine_samples=CV_REFINE_SAMPLES)
        return model

    @classmethod
    def sim_motion(cls, q: np.ndarray, axis: np.ndarray | None, center: np.ndarray | None,
                   params: Mapping) -> np.ndarray:
        """Screw motions (n, 4, 4): turn by q (n, 1) [rad] about the line (``center``,
        ``axis``) and advance ``params["pitch"] * q`` metres along ``axis``."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
        c = np.asarray(center, dtype=np.float64).reshape(3)
        R = rot_about(a, q)
        return make_transforms(R, c[None] - R @ c + float(params["pitch"]) * q[:, None] * a)

    @classmethod
    def sim_truth(cls, axis, center, params) -> dict:
        """The ``pitch`` [m/rad] (the same in every frame)."""
        return {"pitch": float(params["pitch"])}

    def nested_form(self) -> str | None:
        """``"rotational"`` when the fitted pitch is 0 (not significant): the hinge this
        screw then is; else None."""
        self._check_fitted()
        return "rotational" if self.pitch_ == 0.0 else None

    def min_samples(self) -> int:
        """Three poses fix a screw and its noise."""
        return 3

    def unsupported_by(self, parent_T_child: np.ndarray) -> str | None:
        """A reason when :func:`screw_test` finds no turn (angles spread less than
        ``sigma_orientation``) or no advance (a pitch within
        :data:`PITCH_SIGNIFICANCE` standard errors of 0); position-only: always."""
        if self.position_only:
            return "a screw needs orientations"
        T = check_transforms(parent_T_child, "parent_T_child")
        if len(T) < 8:
            return None
        h, se, spread = screw_test(T)
        if spread < self.sigma_orientation:
            return f"no turn to screw (angles spread {math.degrees(spread):.2g} deg)"
        if not abs(h) >= PITCH_SIGNIFICANCE * se:
            return (f"no advance along the turning axis (pitch {h:.2g} m/rad, "
                    f"{abs(h) / se if se > 0 else 0:.2g} standard errors)")
        return None

    # ---- latent values ----------------------------------------------------------------
    def _weights(self, sp: float, sr: float) -> tuple[float, float]:
        return noise_weights(sp, sr, self.position_only)

    def _errors(self, n, c, h, p0, R0, p, R, cut):
        """:func:`~vision_artic.learning.models.screw.screw_errors` at this model's noise."""
        return screw_errors(n, c, h, p0, R0, p, R, cut,
                            *self._weights(self.sigma_position, self.sigma_orientation))

    # ---- fit --------------------------------------------------------------------------
    @single_blas_thread()
    def _fit(self, parent_T_child: np.ndarray) -> None:
        T = parent_T_child
        p = T[:, :3, 3]
        R = None if self.position_only else T[:, :3, :3]
        start = self._ransac(p, R)
        if start is None:  # no turn to learn from: a screw standing still at q = 0
            n, c, h = np.array([0.0, 0.0, 1.0]), p.mean(axis=0), 0.0
            p0, R0 = p[0], (np.eye(3) if R is None else R[0])
            mask = np.ones(len(T), dtype=bool)
            cut, se = 0.0, math.inf
        else:
            n, c, h, p0, R0, mask = start
            cut = self._cut(n, c, h, p0, R0, p, R, -math.pi)
            for _ in range(2):
                n, c, h, p0, R0, se = refine_screw(
                    n, c, h, p0, R0, p[mask], None if R is None else R[mask], cut,
                    sigma_position=self.sigma_position,
                    sigma_orientation=self.sigma_orientation,
                    position_only=self.position_only, samples=self.refine_samples,
                    ftol=self.refine_ftol)
                cut = self._cut(n, c, h, p0, R0, p, R, cut)
                e_p, e_r, _ = self._errors(n, c, h, p0, R0, p, R, cut)
                new = inlier_mask(e_p, 3, self.n_sigma)
                if R is not None:
                    new &= inlier_mask(e_r, 3, self.n_sigma)
                if new.sum() < self.min_samples() or np.array_equal(new, mask):
                    break
                mask = new
        if not abs(h) >= PITCH_SIGNIFICANCE * se:
            h = 0.0
        self._finalise(n, c, h, p0, R0, p, R, mask, cut)
        self.n_params_ = self.N_PARAMS

    def _cut(self, n, c, h, p0, R0, p, R, cut):
        """:func:`~vision_artic.learning.models.screw.screw_cut` at this model's noise
        (threshold ``n_sigma`` position noise)."""
        return screw_cut(n, c, h, p0, R0, p, R, cut,
                         *self._weights(self.sigma_position, self.sigma_orientation),
                         self.n_sigma * self.sigma_position)

    def _ransac(self, p: np.ndarray, R: np.ndarray | None):
        """The best scored screw hypothesis ``(n, c, h, p0, R0, inlier mask)``, or None
        without a turn."""
        n_obs = len(p)
        if R is None:
            hinge = RotationalLink(sigma_position=self.sigma_position, position_only=True,
                                   n_sigma=self.n_sigma, ransac_seed=self.ransac_seed)
            with np.errstate(all="ignore"):
                hinge.fit(make_transforms(None, p))
            if hinge.radius_ <= 1e-9:
                return None
            T0 = hinge.parent_T_zero_
            return (hinge.axis_, hinge.center_, 0.0, T0[:3, 3], np.eye(3),
                    hinge.inlier_mask_.copy())
        rng = np.random.default_rng(self.ransac_seed)
        pairs = pair_hinges(p, R, rng, self.ransac_trials, self.ransac_hypotheses)
        if pairs is None:
            return None
        a, ax, ang, rhs, c = pairs
        h = np.sum(rhs * ax, axis=1) / ang
        idx = evenly_spaced(n_obs, self.ransac_score_samples)
        ps, Rs = p[idx], R[idx]
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        terms = hinge_terms(ax, c, p[a], R[a], ps, Rs)
        th = angles_from(terms, wp, wr)
        co, s = np.cos(th), np.sin(th)
        d2 = squared_distance(terms, co, s)
        e_r = orientation_error(terms, co, s)
        cost_r = np.minimum(e_r / (self.n_sigma * self.sigma_orientation), 1.0) ** 2
        # the advance: |p_hinge + h t n - p|^2 = d2 + 2 h t n.(p_hinge - p) + h^2 t^2, t
        # the angle unwrapped in a window cut in one of the largest gaps (the best one)
        nv = np.sum(ax * (p[a] - c), axis=1)[:, None]
        nw = (ps @ ax.T - np.sum(ax * c, axis=1)).T
        cost = None
        for rank in range(GAPS_TRIED):
            ht = h[:, None] * windowed(th, rank)
            e_p = np.sqrt(np.maximum(d2 + 2.0 * ht * (nv - nw) + ht * ht, 0.0))
            c_k = (np.minimum(e_p / (self.n_sigma * self.sigma_position), 1.0) ** 2
                   + cost_r).sum(axis=1)
            cost = c_k if cost is None else np.minimum(cost, c_k)
        best = int(np.argmin(cost))
        n, cb, p0, R0 = ax[best], c[best], p[a[best]], R[a[best]]
        hb, p0 = screw_pitch(n, cb, p0, R0, p, R, wp, wr, self.n_sigma * self.sigma_position)
        cut = self._cut(n, cb, hb, p0, R0, p, R, -math.pi)
        e_p, e_r, _ = self._errors(n, cb, hb, p0, R0, p, R, cut)
        mask = ((e_p <= self.n_sigma * self.sigma_position)
                & (e_r <= self.n_sigma * self.sigma_orientation))
        if mask.sum() < self.min_samples():
            mask = np.ones(n_obs, dtype=bool)
        return n, cb, hb, p0, R0, mask

    def _finalise(self, n, c, h, p0, R0, p, R, mask, cut) -> None:
        """T0 at the first inlier, the axis sign, the centre and the window."""
        n = n / np.linalg.norm(n)
        if np.dot(canonical_sign(n), n) < 0:  # the angles change sign: mirror the window
            n, cut = -n, -cut - TWO_PI
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        first = int(np.flatnonzero(mask)[0])
        Rf = None if R is None else R[first:first + 1]
        t0 = screw_latents(n, c, h, p0, R0, p[first:first + 1], Rf, wp, wr, cut)
        pos, rot = screw_poses(n, c, h, p0, R0, t0)
        p0, R0 = pos[0], rot[0]
        c = c + np.dot(p[mask].mean(axis=0) - c, n) * n
        Rm = None if R is None else R[mask]
        self.axis_, self.center_, self.pitch_ = n, c, float(h)
        self.parent_T_zero_ = make_transforms(R0, p0)[0]
        cut = self._cut(n, c, h, p0, R0, p, R, cut)
        t = screw_latents(n, c, h, p0, R0, p[mask], Rm, wp, wr, cut)
        if np.mean(t) < 0:
            self.axis_ = -n
            cut = self._cut(-n, c, h, p0, R0, p, R, cut)
        self.cut_ = float(cut)
        self.inlier_mask_ = mask

    # ---- interface --------------------------------------------------------------------
    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Latent angle q (n, 1) [rad] of each observation (see the class doc)."""
        self._check_fitted()
        T = check_transforms(parent_T_child, "parent_T_child")
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        T0 = self.parent_T_zero_
        t = screw_latents(self.axis_, self.center_, self.pitch_, T0[:3, 3], T0[:3, :3],
                          T[:, :3, 3], None if self.position_only else T[:, :3, :3], wp, wr,
                          self.cut_)
        return t[:, None]

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Poses (n, 4, 4) ``S(q) @ parent_T_zero_`` for q (n, 1) [rad]."""
        self._check_fitted()
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        T0 = self.parent_T_zero_
        pos, rot = screw_poses(self.axis_, self.center_, self.pitch_, T0[:3, 3], T0[:3, :3],
                                 q)
        return make_transforms(rot, pos)

    def params_dict(self) -> dict:
        """``axis`` [3] unit and ``center`` [3] m (parent frame), ``pitch`` (m/rad: the
        advance along ``axis`` per radian turned about it), ``zero_pose``
        (``translation`` m, ``quat_xyzw``: the child pose T0 at q = 0, parent frame) and
        ``latent_cut`` (rad, lower end of the 2 pi window of latent values)."""
        self._check_fitted()
        return {"axis": self.axis_.tolist(), "center": self.center_.tolist(),
                "pitch": self.pitch_, "zero_pose": pose_to_json(self.parent_T_zero_),
                "latent_cut": self.cut_}

    def uncertainty_deviations(self, params: Mapping) -> dict[str, np.ndarray]:
        """``axis_deg`` (2,), ``center_mm`` (2,) (the screw's line, see
        :func:`~vision_artic.learning.deviations.line_deviation_mm`) and ``pitch`` (1,)
        m/rad (sign-free in the axis: flipping it flips the turn and the advance)."""
        return {"axis_deg": axis_deviation_deg(self.axis_, params["axis"]),
                "center_mm": line_deviation_mm(self.axis_, self.center_, params["axis"],
                                               params["center"]),
                "pitch": np.array([float(params["pitch"]) - self.pitch_])}

    def fit_sample_size(self, n: int) -> int:
        """The refinement's ``refine_samples`` (of n)."""
        return min(n, int(self.refine_samples))

    # ---- export and drawing -----------------------------------------------------------
    def urdf_joints(self, name: str, parent: str, child: str) -> list[UrdfJoint]:
        """A ``revolute`` joint about the axis into the frame link ``<child>_screw_turn``
        (z = the axis, through the child origin at q = 0 as a hinge's frame), a
        ``prismatic`` joint along that z into ``<child>_screw``, coupled by ``<mimic>``
        (multiplier = the pitch, metres per radian), and a ``fixed`` joint carrying the
        part."""
        self._check_fitted()
        lo, hi = self.latent_range_[0]
        T0 = self.parent_T_zero_
        _, hinge = hinge_frame(self.axis_, self.center_, T0[:3, 3])
        turn, screw = f"{child}_screw_turn", f"{child}_screw"
        z = np.array([0.0, 0.0, 1.0])
        adv = sorted((self.pitch_ * float(lo), self.pitch_ * float(hi)))
        return [UrdfJoint(name, "revolute", parent, turn, hinge, axis=z,
                          limits=(float(lo), float(hi)), source=self),
                UrdfJoint(f"{turn}__{screw}", "prismatic", turn, screw, np.eye(4), axis=z,
                          limits=(adv[0], adv[1]), mimic=(name, self.pitch_, 0.0)),
                UrdfJoint(f"{screw}__{child}", "fixed", screw, child,
                          np.linalg.inv(hinge) @ T0)]

    def drawing(self, ref: np.ndarray | None) -> dict[str, np.ndarray]:
        """The axis as an arrow through the centre along the helix drawn (its path)."""
        if ref is None or not len(ref):
            return {}
        n, c = self.axis_, self.center_
        s = (ref - c) @ n
        radial = (ref - c) - np.outer(s, n)
        half = 0.7 * max(float(np.mean(np.linalg.norm(radial, axis=1))), 0.05,
                         0.5 * float(np.ptp(s)))
        mid = c + float(np.mean(s)) * n
        return {"axis": np.stack([mid - half * n, 2.0 * half * n]), "anchor": mid}

