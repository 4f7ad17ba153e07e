"""Rotational link: the child turns about a fixed axis of its parent (Eq. 12-13)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial.transform import Rotation
from sklearn.base import clone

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
    cut_in_largest_gap,
    hinge_angles,
    hinge_errors,
    hinge_frame,
    hinge_poses,
    latent_window,
    noise_weights,
)
from vision_artic.learning.models.hinge_problem import refine_hinge
from vision_artic.learning.models.hinge_start import (
    best_hypothesis,
    hinge_hypotheses,
    kasa_start,
)
from vision_artic.learning.models.robust import (
    N_SIGMA,
    RANSAC_SEED,
    inlier_mask,
    robust_mean_rotation,
)
from vision_artic.learning.threads import single_blas_thread

if TYPE_CHECKING:
    from vision_artic.core.selection_config import SelectionConfig

#: ``refine_ftol`` of the models fitted in cross-validation folds: the relative decrease
#: of the refinement's robust cost below which ``least_squares`` stops (final models
#: keep scipy's 1e-8: a model file reproduces them by refitting).
CV_REFINE_FTOL = 1e-5


class RotationalLink(LinkModel):
    """The child rotates about an axis ``n`` through a centre ``c`` of the parent.

    ``parent_T_child(q) = parent_T_hinge_ @ rot_z(q) @ hinge_T_child_`` (Eq. 13): the
    hinge frame ``[R_c(n), c]`` at ``c`` whose z is ``n``, turned by q [rad] about that
    z, then the rigid offset ``r = hinge_T_child_``. Equivalently
    ``parent_T_child(q) = A(q) @ T0`` with A(q) the rotation by q about the line (c, n)
    and T0 = ``parent_T_zero_`` the pose at q = 0.

    Fit (robust, deterministic for a fixed ``ransac_seed``):

    - Hypotheses (drawn with ``ransac_seed``): with orientations, the
      ``ransac_hypotheses`` of ``ransac_trials`` random pairs of observations with the
      largest relative rotations (axis = direction of the rotation vector of
      ``R_b R_a^T``, centre = the least-squares solution of
      ``(I - R_ab) c = t_b - R_ab t_a``), plus circles through ``ransac_triples``
      random triples of positions (both axis signs);
      ``position_only``: circles through ``6 ransac_triples`` triples; always also the
      circle of radius ``MAX_RADIUS_M`` tangent to the principal line of the positions
      (a straight motion).
      Each is scored on up to ``ransac_score_samples`` observations with a truncated
      quadratic cost (thresholds ``n_sigma sigma_position`` and
      ``n_sigma sigma_orientation``).
    - Refinement: ``scipy.optimize.least_squares`` (``soft_l1`` loss, analytic
      Jacobian) over the axis direction, the centre in the plane and T0, each
      observation at its closed-form most likely angle, on up to ``refine_samples``
      inliers, position and orientation residuals each scaled by its measured noise (a
      robust scale of the errors at the start); then the inliers are re-selected
      (``n_sigma`` robust standard deviations) and, if they changed, it is run again.
      ``position_only`` is initialised by an algebraic (Kasa) circle fit in the PCA plane.
    - Two starts with orientations: the best RANSAC hypothesis, refined as above, and the
      position-led hinge: RANSAC, Kasa and the refinement on the positions alone, T0's
      orientation the robust mean of the orientations turned back by their angles (for
      an object tracker whose orientation disagrees with the positions: lagging the
      motion, drifting over it, turning about another axis). The one whose training
      observations are more likely (the selection's likelihood, at the observations'
      most likely angles) is kept (``starts`` limits them to one: the repeats of a
      cross-validation after the first refine only the start all folds of the first
      kept, if they agree, :meth:`for_other_folds`).
    - Latent value of an observation: the angle minimising
      ``|p_hat - p|^2 / sigma_position^2 + ||R_hat - R||_F^2 / (2 sigma_orientation^2)``,
      closed form (``atan2``); positions alone with ``position_only``.
    - q = 0 at the first inlier observation; the angles are unwrapped in a window of
      width 2 pi cut in the middle of the largest angular gap of the training data; the
      axis sign is chosen so that the mean latent value of the inliers is >= 0.
    - The radius is capped at :data:`~vision_artic.learning.models.hinge.MAX_RADIUS_M`
      (a straight motion fits a huge circle).

    ``n_params_ = 10``: the axis (2), the centre in the plane orthogonal to it (2) and
    the offset ``r`` (6).

    Parameters
    ----------
    sigma_position, sigma_orientation, outlier_ratio, position_only
        As in :class:`~vision_artic.core.link_model.LinkModel`.
    n_sigma : float, default=N_SIGMA
        Inlier threshold, in (robust) standard deviations.
    ransac_trials : int, default=512
        Random pairs of observations drawn for hinge hypotheses (with orientations).
    ransac_hypotheses : int, default=96
        Of these, the pairs with the largest relative rotation kept as hypotheses.
    ransac_triples : int, default=32
        Random triples of positions drawn for circle hypotheses (6 times as many with
        ``position_only``).
    ransac_score_samples : int, default=150
        Observations (evenly spaced) each hypothesis is scored on.
    refine_samples : int, default=200
        Inliers (evenly spaced) the least-squares refinement runs on.
    ransac_seed : int or None, default=RANSAC_SEED
        Seed of the RANSAC sampler.
    refine_ftol : float, default=1e-8
        ``least_squares``' ``ftol`` of the refinement (relative decrease of its cost at
        which it stops).
    starts : tuple of str, default=("joint", "positions")
        The starts refined with orientations: ``"joint"`` (the best RANSAC hypothesis)
        and ``"positions"`` (the position-led hinge); ignored with ``position_only``.

    Attributes
    ----------
    axis_ : ndarray of shape (3,)
        Unit rotation axis, parent frame.
    center_ : ndarray of shape (3,)
        The point of the axis closest to the mean inlier position, parent frame, metres.
    radius_ : float
        Distance of the child origin from the axis, metres.
    parent_T_zero_ : ndarray of shape (4, 4)
        Child pose at q = 0 (T0), parent frame.
    parent_T_hinge_ : ndarray of shape (4, 4)
        The hinge frame in the parent frame: origin ``center_``, z = ``axis_``, x towards
        the child origin at q = 0 (``[R_c(n), c]``).
    hinge_T_child_ : ndarray of shape (4, 4)
        The rigid offset ``r``: the child pose in the hinge frame turned by q (at q = 0,
        in ``parent_T_hinge_``); its translation is ``(radius_, 0, h)`` metres.
    cut_ : float
        Lower end [rad] of the 2 pi window latent values are reported in.
    inlier_mask_ : ndarray of shape (n_train,), bool
        Observations the final fit used.
    start_ : str
        The start the fit kept (``"joint"`` or ``"positions"``; ``"joint"`` with
        ``position_only`` or without motion).
    """

    type_name = "rotational"
    n_dof = 1
    dofs = (1,)
    rank = 20
    latent_units = ("rad",)
    urdf_approximation = "revolute"
    colour = (44, 160, 44, 255)

    def __init__(self, *, sigma_position: float = DEFAULT_SIGMA_POSITION,
                 sigma_orientation: float = DEFAULT_SIGMA_ORIENTATION,
                 outlier_ratio: float = DEFAULT_OUTLIER_RATIO,
                 position_only: bool = False, n_sigma: float = N_SIGMA,
                 ransac_trials: int = 512, ransac_hypotheses: int = 96,
                 ransac_triples: int = 32, ransac_score_samples: int = 150,
                 refine_samples: int = 200, ransac_seed: int | None = RANSAC_SEED,
                 refine_ftol: float = 1e-8,
                 starts: tuple[str, ...] = ("joint", "positions")) -> None:
        super().__init__(sigma_position=sigma_position, sigma_orientation=sigma_orientation,
                         outlier_ratio=outlier_ratio, position_only=position_only)
        self.n_sigma = n_sigma
        self.ransac_trials = ransac_trials
        self.ransac_hypotheses = ransac_hypotheses
        self.ransac_triples = ransac_triples
        self.ransac_score_samples = ransac_score_samples
        self.refine_samples = refine_samples
        self.ransac_seed = ransac_seed
        self.refine_ftol = refine_ftol
        self.starts = starts

    @classmethod
    def from_config(cls, dof: int, config: SelectionConfig, *, cv: bool = False
                    ) -> RotationalLink:
        """The base class's model; for a cross-validation fold (``cv``) refined to
        :data:`CV_REFINE_FTOL`."""
        model = super().from_config(dof, config, cv=cv)
        if cv:
            model.set_params(refine_ftol=CV_REFINE_FTOL)
        return model

    def for_other_folds(self, fitted: list[RotationalLink]) -> RotationalLink:
        """An unfitted clone refining only the start that every fit of ``fitted`` (the
        folds of the first repeat) kept; a plain clone if they kept different ones.
        A repeat splits the same motion again, so its folds would keep that start too."""
        starts = {m.start_ for m in fitted}
        model = clone(self)
        return model.set_params(starts=(starts.pop(),)) if len(starts) == 1 else model

    @classmethod
    def validate_params(cls, params: Mapping) -> None:
        """``params.axis`` must be a unit 3-vector, ``params.center`` a 3-vector [m],
        ``zero_pose`` and ``offset`` poses and ``latent_cut`` a number (what
        :meth:`from_params` reads; VisionArticError otherwise)."""
        super().validate_params(params)
        check_unit_axis(params)
        if not is_vector(params.get("center"), 3):
            raise VisionArticError("params.center must be a 3-vector")
        check_pose(params.get("zero_pose"), "params.zero_pose")
        check_pose(params.get("offset"), "params.offset")
        if not is_number(params.get("latent_cut")):
            raise VisionArticError("params.latent_cut must be a number")

    def min_samples(self) -> int:
        """Two poses define a hinge; three positions define a circle (position_only)."""
        return 3 if self.position_only else 2

    # ---- fit --------------------------------------------------------------------------
    def _weights(self, sp: float, sr: float) -> tuple[float, float]:
        return noise_weights(sp, sr, self.position_only)

    @single_blas_thread()
    def _fit(self, parent_T_child: np.ndarray) -> None:
        T = parent_T_child
        p = T[:, :3, 3]
        R = None if self.position_only else T[:, :3, :3]
        if not self.starts or not set(self.starts) <= {"joint", "positions"}:
            raise VisionArticError("RotationalLink: starts must name 'joint' and/or "
                                   f"'positions', got {self.starts!r}")
        hyp = hinge_hypotheses(p, R, seed=self.ransac_seed, trials=self.ransac_trials,
                               hypotheses=self.ransac_hypotheses,
                               triples=self.ransac_triples,
                               score_samples=self.ransac_score_samples)
        if hyp is None:  # no motion to learn from: a degenerate hinge, q = 0 everywhere
            axis, center = np.array([0.0, 0.0, 1.0]), p.mean(axis=0)
            p0, R0 = p[0], (np.eye(3) if R is None else R[0])
            mask = np.ones(len(T), dtype=bool)
            self.start_ = "joint"
        else:
            wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
            best, best_ll = None, -np.inf
            for start, fit in self._candidates(hyp, p, R):
                ll = float(np.mean(self.log_obs(*hinge_errors(*fit[:4], p, R, wp, wr))))
                if ll > best_ll:  # the fit the likelihood of the selection prefers
                    best, best_ll, self.start_ = fit, ll, start
            axis, center, p0, R0, mask = best
        self._finalise(axis, center, p0, R0, p, R, mask)
        self.n_params_ = 10

    def _candidates(self, hyp, p, R):
        """The refined fits ``(start, (axis, centre, p0, R0, inlier mask))`` to choose
        from (of ``starts`` with orientations).

        The refinement of the best RANSAC hypothesis; with orientations also the
        position-led hinge (:meth:`_position_led`), whose geometry the positions alone
        determine: the fallback for orientations that disagree with the positions (an
        object tracker's orientation lagging the motion, or biased by a few degrees
        varying over it), where a joint fit trades centimetres of position error for
        degrees of orientation error.
        """
        if R is not None and "joint" not in self.starts:
            yield "positions", self._position_led(hyp, p, R)
            return
        axis, center, p0, R0, mask = self._ransac(hyp, p, R)
        if R is None:
            axis, center, p0 = self._kasa(p[mask], axis, center, p0, R0)
        yield "joint", self._refine_loop(axis, center, p0, R0, p, R, mask)
        if R is not None and "positions" in self.starts:
            yield "positions", self._position_led(hyp, p, R)

    def _position_led(self, hyp, p, R):
        """The hinge fitted to the positions alone (RANSAC over the circles, the Kasa
        circle, least squares), with the orientation at angle 0 the robust mean of the
        observed orientations turned back by their position angles. (Near the axis the
        positions do not pin the angles down; the likelihood then prefers the other
        start.)"""
        axis, center, p0, R0, mask = self._ransac(hyp, p, None)
        axis, center, p0 = self._kasa(p[mask], axis, center, p0, R0)
        axis, center, p0, _, mask = self._refine_loop(axis, center, p0, R0, p, None, mask)
        wp, _ = self._weights(self.sigma_position, self.sigma_orientation)
        th = hinge_angles(axis[None], center[None], p0[None], R0[None], p, None, wp, 0.0)[0]
        Rb = np.swapaxes(rot_about(axis, th), 1, 2) @ R
        R0, rot_ok = robust_mean_rotation(Rb[mask], n_sigma=self.n_sigma)
        mask = mask.copy()
        mask[mask] = rot_ok
        return axis, center, p0, R0, mask

    def _ransac(self, hyp, p, R):
        """:func:`~vision_artic.learning.models.hinge_start.best_hypothesis` at this
        model's noise and thresholds (``n_sigma`` noise)."""
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        return best_hypothesis(
            hyp, p, R, wp=wp, wr=wr, position_threshold=self.n_sigma * self.sigma_position,
            orientation_threshold=self.n_sigma * self.sigma_orientation,
            score_samples=self.ransac_score_samples, min_samples=self.min_samples())

    def _kasa(self, p, axis, center, p0, R0):
        """:func:`~vision_artic.learning.models.hinge_start.kasa_start` at this model's
        noise."""
        wp, _ = self._weights(self.sigma_position, self.sigma_orientation)
        return kasa_start(p, axis, center, p0, R0, wp=wp,
                          threshold=self.n_sigma * self.sigma_position)

    def _refine_loop(self, axis, center, p0, R0, p, R, mask):
        """:func:`~vision_artic.learning.models.hinge_problem.refine_hinge` on the
        inliers, re-selecting them (``n_sigma`` robust standard
        deviations) and refining again if they changed; returns the hinge and mask."""
        for _ in range(2):
            axis, center, p0, R0, sp, sr = refine_hinge(
                axis, center, p0, R0, p[mask], None if R is None else R[mask],
                sigma_position=self.sigma_position, sigma_orientation=self.sigma_orientation,
                position_only=self.position_only, samples=self.refine_samples,
                ftol=self.refine_ftol)
            e_p, e_r = hinge_errors(axis, center, p0, R0, p, R, *self._weights(sp, sr))
            new = inlier_mask(e_p, 2 if R is None else 3, self.n_sigma)
            if R is not None:
                new &= inlier_mask(e_r, 3, self.n_sigma)
            if new.sum() < self.min_samples() or np.array_equal(new, mask):
                break
            mask = new
        return axis, center, p0, R0, mask

    def _finalise(self, axis, center, p0, R0, p, R, mask) -> None:
        """Canonical centre, T0 at the first inlier, the latent window and the axis sign."""
        axis = canonical_sign(axis / np.linalg.norm(axis))
        first = int(np.flatnonzero(mask)[0])
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        Rf = None if R is None else R[first:first + 1]
        th = hinge_angles(axis[None], center[None], p0[None], R0[None], p[first:first + 1],
                          Rf, wp, wr)
        pos, rot = hinge_poses(axis[None], center[None], p0[None], R0[None], th)
        p0, R0 = pos[0, 0], rot[0, 0]
        mean_p = p[mask].mean(axis=0)
        center = center + np.dot(mean_p - center, axis) * axis
        self.axis_, self.center_, self.parent_T_zero_ = axis, center, make_transforms(R0, p0)[0]
        self.cut_ = 0.0
        phi = self._phi(p[mask], None if R is None else R[mask])
        cut = cut_in_largest_gap(phi)
        if np.mean(latent_window(phi, cut)) < 0:
            self.axis_ = -axis
            phi = -phi
            cut = cut_in_largest_gap(phi)
        self.cut_ = cut
        self.inlier_mask_ = mask
        self.radius_, self.parent_T_hinge_ = hinge_frame(self.axis_, center, p0)
        self.hinge_T_child_ = np.linalg.inv(self.parent_T_hinge_) @ self.parent_T_zero_

    # ---- interface --------------------------------------------------------------------
    def _phi(self, p: np.ndarray, R: np.ndarray | None) -> np.ndarray:
        wp, wr = self._weights(self.sigma_position, self.sigma_orientation)
        T0 = self.parent_T_zero_
        return hinge_angles(self.axis_[None], self.center_[None], T0[None, :3, 3],
                            T0[None, :3, :3], p, R, wp, wr)[0]

    def project(self, parent_T_child: np.ndarray) -> np.ndarray:
        """Latent angle q (n, 1) [rad] of each observation (closed-form most likely value)."""
        self._check_fitted()
        T = check_transforms(parent_T_child, "parent_T_child")
        phi = self._phi(T[:, :3, 3], None if self.position_only else T[:, :3, :3])
        return latent_window(phi, self.cut_)[:, None]

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Poses (n, 4, 4) ``parent_T_hinge_ @ rot_z(q) @ hinge_T_child_`` for q (n, 1)
        [rad]."""
        self._check_fitted()
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        Rz = make_transforms(Rotation.from_rotvec(q[:, None] * np.array([0.0, 0.0, 1.0])),
                             np.zeros((len(q), 3)))
        return self.parent_T_hinge_ @ Rz @ self.hinge_T_child_

    def params_dict(self) -> dict:
        """``axis`` [3] unit and ``center`` [3] m (parent frame), ``radius`` m, ``offset``
        (``translation`` m, ``quat_xyzw``: the rigid r after the rotation,
        ``hinge_T_child_``) and ``zero_pose`` (``translation`` m, ``quat_xyzw``: the child
        pose T0 at q = 0 in the parent frame; ``forward(q)`` is T0 turned by q about the
        line (center, axis)) and
        ``latent_cut`` (rad, lower end of the 2 pi window latent values are reported in).

        The hinge frame ``[R_c(n), c]`` has z = axis and x towards the child origin at
        q = 0, so ``offset`` has translation ``(radius, 0, h)``."""
        self._check_fitted()
        return {"axis": self.axis_.tolist(), "center": self.center_.tolist(),
                "radius": self.radius_, "offset": pose_to_json(self.hinge_T_child_),
                "zero_pose": pose_to_json(self.parent_T_zero_), "latent_cut": self.cut_}

    def uncertainty_deviations(self, params: Mapping) -> dict[str, np.ndarray]:
        """``axis_deg`` (2,) and ``center_mm`` (2,): the hinge line of ``params`` against
        this one (its offset where it crosses the plane through ``center_`` normal to
        the axis, see :func:`~vision_artic.learning.deviations.line_deviation_mm`)."""
        return {"axis_deg": axis_deviation_deg(self.axis_, params["axis"]),
                "center_mm": line_deviation_mm(self.axis_, self.center_, params["axis"],
                                               params["center"])}

    def for_bootstrap(self) -> RotationalLink:
        """An unfitted clone refined to the cross-validation's tolerance
        (:data:`CV_REFINE_FTOL`), both starts kept (a refit from one start alone
        understates the spread)."""
        return clone(self).set_params(refine_ftol=CV_REFINE_FTOL)

    def fit_sample_size(self, n: int) -> int:
        """The refinement's ``refine_samples`` (of n)."""
        return min(n, int(self.refine_samples))

    @classmethod
    def from_params(cls, params: Mapping, latent_range: np.ndarray, n_train: int, *,
                    init: Mapping) -> RotationalLink:
        """The model of ``params`` (see :meth:`params_dict`), restored without fitting."""
        model = cls(**init)
        model.axis_ = np.asarray(params["axis"], dtype=np.float64)
        model.center_ = np.asarray(params["center"], dtype=np.float64)
        model.parent_T_zero_ = pose_from_json(params["zero_pose"])
        model.hinge_T_child_ = pose_from_json(params["offset"])
        model.radius_, model.parent_T_hinge_ = hinge_frame(
            model.axis_, model.center_, model.parent_T_zero_[:3, 3])
        model.cut_ = float(params["latent_cut"])
        model.start_ = "joint"
        return model._restored(latent_range, n_train, 10)

    @classmethod
    def sim_motion(cls, q: np.ndarray, axis: np.ndarray | None, center: np.ndarray | None,
                   params: Mapping) -> np.ndarray:
        """Rotations (n, 4, 4) by q (n, 1) [rad] about the line through ``center`` along
        ``axis`` (points on it stay fixed)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        a = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
        c = np.asarray(center, dtype=np.float64).reshape(3)
        R = rot_about(a, q)
        return make_transforms(R, c[None] - R @ c)

    def urdf_joints(self, name: str, parent: str, child: str) -> list[UrdfJoint]:
        """A ``revolute`` joint turning the frame link ``<child>_hinge`` (z = the axis)
        and a ``fixed`` one carrying the part."""
        self._check_fitted()
        lo, hi = self.latent_range_[0]
        hinge = f"{child}_hinge"
        return [UrdfJoint(name, "revolute", parent, hinge, self.parent_T_hinge_,
                          axis=np.array([0.0, 0.0, 1.0]), limits=(float(lo), float(hi)),
                          source=self),
                UrdfJoint(f"{hinge}__{child}", "fixed", hinge, child, self.hinge_T_child_)]
