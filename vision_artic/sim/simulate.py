"""Joint trajectories, observation noise, missing frames and outliers: tracks from objects.

:func:`simulate` moves an :class:`ArticulatedObject` along smooth seeded trajectories,
observes every marker from the object's default camera (``cam_T_marker``) and adds the
requested noise, dropped observations and flipped-pose outliers. The randomness of the
trajectory, the noise, the dropping and the outliers come from independent streams of
one seed, so changing the noise level keeps the same motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import invert, view_angles
from vision_artic.learning.models import LINK_MODELS
from vision_artic.sim.catalog import make_object
from vision_artic.sim.objects import ArticulatedObject, learner_type

#: A marker is "visible" when its z axis and the unit direction to the camera have a dot
#: product above this.
FACING_THRESHOLD = 0.05
#: Smallest rotation of a flipped-pose outlier, radians (about 30 degrees).
MIN_FLIP_ANGLE = 0.5
#: Range of the position displacement of a flipped-pose outlier, metres.
FLIP_SHIFT_M = (0.02, 0.05)


# ---------------------------------------------------------------------------------------
# Trajectories


def smoothstep(u: np.ndarray) -> np.ndarray:
    """3u^2 - 2u^3 on [0, 1] (clipped): 0 -> 1 with zero velocity at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def cycle_profile(tau: np.ndarray, cycles: float, rng: np.random.Generator) -> np.ndarray:
    """A smooth back-and-forth profile in [0, 1] starting at 0, with ``cycles`` full
    open-close cycles over tau in [0, 1] at a randomly varying speed.

    Returns
    -------
    ndarray of shape (n,)
        ``0.5 - 0.5 cos(phi(tau))`` with ``phi`` increasing monotonically.
    """
    m = int(rng.integers(2, 5))
    a = 0.35 * cycles  # speed modulation stays below the mean speed: phi is monotonic
    b = rng.uniform(0.0, 2.0 * np.pi)
    phi = 2.0 * np.pi * cycles * tau + (a / m) * (np.sin(2.0 * np.pi * m * tau + b) - np.sin(b))
    return 0.5 - 0.5 * np.cos(phi)


def table_trajectory(n: int, limits: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Planar table positions (n, 2) [m] in four phases, for the paper's Fig. 9.

    First 10% at rest; 25% a straight push along +x of 0.4 m; 20% a quarter-circle arc
    (0.4 m radius, turning towards +y); 45% free Lissajous wandering over the whole
    ``limits`` area (about 0.8 x 0.6 m). Learning on growing prefixes then selects
    rigid, prismatic, a 1-DOF curve and a 2-DOF model.
    """
    (x_lo, x_hi), (y_lo, y_hi) = limits
    cx, cy = 0.5 * (x_lo + x_hi), 0.5 * (y_lo + y_hi)
    ax, ay = 0.5 * (x_hi - x_lo), 0.5 * (y_hi - y_lo)
    radius = 0.4
    start = np.array([x_lo, y_lo])
    push_end = start + np.array([x_hi - x_lo - radius, 0.0])
    centre = push_end + np.array([0.0, radius])
    frac = np.array([0.10, 0.25, 0.20, 0.45])
    edges = np.round(np.cumsum(frac) * n).astype(int)
    i = np.arange(n)
    out = np.empty((n, 2))
    rest = i < edges[0]
    push = (i >= edges[0]) & (i < edges[1])
    arc = (i >= edges[1]) & (i < edges[2])
    wander = i >= edges[2]
    out[rest] = start
    u = smoothstep((i[push] - edges[0]) / max(edges[1] - edges[0] - 1, 1))
    out[push] = start + u[:, None] * (push_end - start)
    u = smoothstep((i[arc] - edges[1]) / max(edges[2] - edges[1] - 1, 1))
    ang = -0.5 * np.pi + 0.5 * np.pi * u
    out[arc] = centre + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    arc_end = centre + np.array([radius, 0.0])
    # Lissajous through the arc's end: x = cx + ax cos(2 pi f1 v + px), y likewise
    f1 = rng.uniform(1.2, 1.7)
    f2 = f1 * rng.uniform(1.35, 1.65)
    px = np.arccos(np.clip((arc_end[0] - cx) / ax, -1.0, 1.0))
    py = np.arcsin(np.clip((arc_end[1] - cy) / ay, -1.0, 1.0))
    v = (i[wander] - edges[2]) / max(n - edges[2], 1)
    out[wander, 0] = cx + ax * np.cos(2.0 * np.pi * f1 * v + px)
    out[wander, 1] = cy + ay * np.sin(2.0 * np.pi * f2 * v + py)
    return out


def make_trajectories(obj: ArticulatedObject, n_frames: int,
                      rng: np.random.Generator) -> list[np.ndarray]:
    """Seeded smooth latent trajectories, one (n_frames, dof) array per joint.

    A closed chain (``obj.mechanism``) moves its own latent values back and forth over
    their limits and gets every joint's from the loop closure: one array per joint of
    ``obj.joints`` followed by one per joint of ``obj.loops``. Otherwise 1-DOF joints
    go back and forth over their whole limits (1.5-3 cycles per sequence, distinct
    numbers of cycles for the joints of one object, so that e.g. the cabinet's drawers
    move independently, also in overlapping periods); the planar joint follows
    :func:`table_trajectory`; a joint of more DOF (a ball joint) cycles each of its
    latent values independently (2.5, 4.2 and 5.9 cycles and a little, so the path
    covers the range rather than following one curve); rigid joints get (n_frames, 0).
    """
    tau = np.linspace(0.0, 1.0, n_frames) if n_frames > 1 else np.zeros(1)
    mech = obj.mechanism
    if mech is not None:
        u = np.stack([lo + (hi - lo) * cycle_profile(tau, 1.5 + 0.7 * k + rng.uniform(0, 0.3),
                                                    rng)
                      for k, (lo, hi) in enumerate(mech.limits)], axis=1)
        return mech.joint_latents(u)
    one_dof = [i for i, j in enumerate(obj.joints) if j.dof == 1]
    cycles = 1.5 + 0.55 * rng.permutation(len(one_dof)) + rng.uniform(0.0, 0.3, len(one_dof))
    cyc = dict(zip(one_dof, cycles, strict=True))
    out = []
    for i, j in enumerate(obj.joints):
        if j.dof == 0:
            out.append(np.zeros((n_frames, 0)))
        elif j.type == "planar":
            out.append(table_trajectory(n_frames, j.limits, rng))
        elif j.dof == 1:
            lo, hi = j.limits[0]
            out.append((lo + (hi - lo) * cycle_profile(tau, cyc[i], rng))[:, None])
        else:  # a generic multi-DOF joint (a ball): independent cycles per dimension,
            # numbers far apart so the path folds over the whole range, not one curve
            cols = [lo + (hi - lo) * cycle_profile(tau, 2.5 + 1.7 * k + rng.uniform(0, 0.3),
                                                   rng)
                    for k, (lo, hi) in enumerate(j.limits)]
            out.append(np.stack(cols, axis=1))
    return out


# ---------------------------------------------------------------------------------------
# Observations


def facing(cam_T_marker: np.ndarray, threshold: float = FACING_THRESHOLD) -> np.ndarray:
    """(n,) bool: the marker's z axis points towards the camera (dot > ``threshold``)."""
    return np.cos(view_angles(cam_T_marker)) > threshold


def flip_poses(cam_T_marker: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Flipped-pose outliers (n, 4, 4) of true poses ``cam_T_marker`` (n, 4, 4).

    The planar-marker ambiguity: the orientation is rotated about the in-plane axis
    perpendicular to the viewing direction by twice the viewing angle (at least
    :data:`MIN_FLIP_ANGLE`; a random in-plane axis for near-frontal views), so the
    normal is mirrored about the line of sight; the position moves by 2-5 cm in a
    random direction.
    """
    n = len(cam_T_marker)
    R = cam_T_marker[:, :3, :3]
    t = cam_T_marker[:, :3, 3]
    v = np.einsum("nji,nj->ni", R, -t / np.linalg.norm(t, axis=1, keepdims=True))  # marker frame
    view_angle = np.arccos(np.clip(v[:, 2], -1.0, 1.0))
    axis = np.stack([-v[:, 1], v[:, 0], np.zeros(n)], axis=1)  # z x v, in the marker plane
    norm = np.linalg.norm(axis, axis=1)
    rand = rng.uniform(0.0, 2.0 * np.pi, n)
    rand_axis = np.stack([np.cos(rand), np.sin(rand), np.zeros(n)], axis=1)
    small = norm < 1e-3
    axis[small] = rand_axis[small]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = np.maximum(2.0 * view_angle, MIN_FLIP_ANGLE)
    out = cam_T_marker.copy()
    out[:, :3, :3] = R @ Rotation.from_rotvec(axis * angle[:, None]).as_matrix()
    shift = rng.normal(size=(n, 3))
    shift *= rng.uniform(*FLIP_SHIFT_M, n)[:, None] / np.linalg.norm(shift, axis=1, keepdims=True)
    out[:, :3, 3] += shift
    return out


@dataclass
class SimResult:
    """A simulated recording: ground truth and camera <- marker observations.

    Attributes
    ----------
    object : ArticulatedObject
        The simulated object.
    time : ndarray of shape (n,)
        Seconds, frame / fps.
    q : list of ndarray of shape (n, dof)
        Latent values per joint of the tree (radians for rotational, metres otherwise).
    world_T_part : dict of str to ndarray of shape (n, 4, 4)
        Ground-truth part poses in the world.
    cam_T_world : ndarray of shape (4, 4)
        The default camera (OpenCV frame) looking at the object.
    cam_T_marker : dict of int to ndarray of shape (n, 4, 4)
        Ground-truth, noiseless marker poses in the camera frame.
    tracks : Tracks
        Observations with noise, missing rows and outliers; extra column ``visible``
        (1 when the marker faces the camera).
    outlier_mask : dict of int to ndarray of shape (n,), bool
        Frames whose observation of the marker is a flipped-pose outlier.
    fps : float
        Frames per second.
    q_loops : list of ndarray of shape (n, dof)
        Latent values per loop-closing joint of a closed chain (consistent with ``q``).
    """

    object: ArticulatedObject
    time: np.ndarray
    q: list[np.ndarray]
    world_T_part: dict[str, np.ndarray]
    cam_T_world: np.ndarray
    cam_T_marker: dict[int, np.ndarray]
    tracks: Tracks
    outlier_mask: dict[int, np.ndarray]
    fps: float = 30.0
    q_loops: list[np.ndarray] = field(default_factory=list)

    @property
    def n_frames(self) -> int:
        """Number of simulated frames."""
        return len(self.time)

    def world_T_marker(self) -> dict[int, np.ndarray]:
        """Ground-truth ``world_T_marker`` (n_frames, 4, 4) per marker id, metres."""
        return self.object.world_T_markers(self.world_T_part)

    def ground_truth(self) -> dict:
        """JSON-ready ground truth.

        ``{"object", "parts": [{"name", "markers", "frame_marker"}], "links": [{"parent",
        "child", "type", "joint", "dof", "axis", "center", "range", "limits", ...}]}``.
        ``type`` is the learner's model for the link, ``joint`` the simulator's joint
        type; ``axis`` (unit) and ``center`` (metres) are in the parent part's contract
        frame (its lowest-id marker's frame), None where not defined (lle_gp links; the
        planar link adds ``plane_normal`` in that frame); ``range`` is the observed
        [min, max] of each latent value, ``limits`` the joint's. The loop-closing joints
        of a closed chain follow the tree's with ``"loop": true``; ``dof`` is the whole
        mechanism's number of degrees of freedom.
        """
        obj = self.object
        parts = [{"name": p, "markers": obj.markers_of(p), "frame_marker": obj.frame_marker(p)}
                 for p in obj.parts]
        links = []
        for j, q, loop in zip(obj.joints + obj.loops, self.q + self.q_loops,
                              [False] * len(obj.joints) + [True] * len(obj.loops),
                              strict=True):
            fm = obj.marker(obj.frame_marker(j.parent))
            marker_T_part = invert(fm.part_T_marker)[0]
            R, t = marker_T_part[:3, :3], marker_T_part[:3, 3]
            learner = learner_type(j.type)
            axis = center = None
            family = LINK_MODELS.get(j.type)
            if family is not None and j.axis is not None:
                axis = (R @ j.axis).tolist()
            if family is not None and j.center is not None:
                center = (R @ j.center + t).tolist()
            link = {"parent": j.parent, "child": j.child, "type": learner, "joint": j.type,
                    "dof": j.dof, "axis": axis, "center": center,
                    "range": [[float(q[:, k].min()), float(q[:, k].max())]
                              for k in range(j.dof)] if len(q) else [],
                    "limits": j.limits.tolist(),
                    "parent_marker": fm.id,
                    "child_marker": obj.frame_marker(j.child), "loop": loop}
            if family is not None:
                link.update(family.sim_truth(j.axis, j.center, j.params))
            if j.type == "planar":
                link["plane_normal"] = (R @ j.axis).tolist()
            if j.type == "garage":
                link["rail"] = {k: float(v) for k, v in j.params.items()}
            links.append(link)
        return {"object": obj.name, "n_frames": self.n_frames, "fps": self.fps,
                "parts": parts, "links": links, "dof": obj.dof,
                "markers": [{"id": m.id, "part": m.part, "size_m": m.size_m}
                            for m in sorted(obj.markers, key=lambda m: m.id)],
                "cam_T_world": self.cam_T_world.tolist()}


def _check_args(n_frames: int, fps: float, noise: tuple[float, float], missing: float,
                outliers: float) -> tuple[float, float]:
    if int(n_frames) != n_frames or n_frames < 1:
        raise VisionArticError(f"simulate: n_frames must be a positive integer, got {n_frames}")
    if not fps > 0:
        raise VisionArticError(f"simulate: fps must be positive, got {fps}")
    try:
        sp, sr = (float(x) for x in noise)
    except (TypeError, ValueError):
        raise VisionArticError(f"simulate: noise must be (metres, radians), got {noise!r}"
                               ) from None
    if not (sp >= 0 and sr >= 0):
        raise VisionArticError(f"simulate: noise std must be >= 0, got {noise!r}")
    for name, v in (("missing", missing), ("outliers", outliers)):
        if not 0.0 <= v < 1.0:
            raise VisionArticError(f"simulate: {name} must be a fraction in [0, 1), got {v}")
    return sp, sr


def simulate(obj: str | ArticulatedObject, n_frames: int = 300, fps: float = 30.0,
             seed: int = 0, noise: tuple[float, float] = (0.0, 0.0), missing: float = 0.0,
             outliers: float = 0.0) -> SimResult:
    """Simulate a recording of an articulated object seen by its default camera.

    Parameters
    ----------
    obj : str or ArticulatedObject
        A name from OBJECT_NAMES or an object.
    n_frames : int
        Number of frames.
    fps : float
        Frame rate; ``time = frame / fps`` seconds.
    seed : int
        Seeds the trajectory, the noise, the dropping and the outliers (independently).
    noise : (float, float)
        Std of the position noise (metres, isotropic) and of the orientation noise
        (radians per axis of a rotation vector applied in the marker frame).
    missing : float
        Probability that an observation (frame, marker) is dropped.
    outliers : float
        Probability that a kept observation is replaced by a flipped pose.

    Returns
    -------
    SimResult
    """
    sp, sr = _check_args(n_frames, fps, noise, missing, outliers)
    n_frames = int(n_frames)
    if isinstance(obj, str):
        obj = make_object(obj)
    rng_traj, rng_noise, rng_drop, rng_out = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    q = make_trajectories(obj, n_frames, rng_traj)
    q, q_loops = q[:len(obj.joints)], q[len(obj.joints):]
    world_T_part = obj.world_T_parts(q)
    cam_T_world = obj.cam_T_world()
    time = np.arange(n_frames) / float(fps)
    cam_T_marker: dict[int, np.ndarray] = {}
    outlier_mask: dict[int, np.ndarray] = {}
    rows = []
    for m in sorted(obj.markers, key=lambda m: m.id):
        T = cam_T_world[None] @ world_T_part[m.part] @ m.part_T_marker[None]
        cam_T_marker[m.id] = T
        # draw every stream for all frames so that the options do not shift each other
        dp = rng_noise.normal(scale=1.0, size=(n_frames, 3)) * sp
        dr = rng_noise.normal(scale=1.0, size=(n_frames, 3)) * sr
        keep = rng_drop.random(n_frames) >= missing
        is_out = (rng_out.random(n_frames) < outliers) & keep
        flipped = flip_poses(T, rng_out)
        obs = T.copy()
        obs[:, :3, 3] += dp
        obs[:, :3, :3] = obs[:, :3, :3] @ Rotation.from_rotvec(dr).as_matrix()
        obs[is_out] = flipped[is_out]
        outlier_mask[m.id] = is_out
        vis = facing(T).astype(np.int64)
        idx = np.flatnonzero(keep)
        rows.append((idx, np.full(len(idx), m.id), obs[idx], vis[idx]))
    frames = np.concatenate([r[0] for r in rows])
    poses = np.concatenate([r[2] for r in rows])
    tracks = Tracks(
        frame=frames, time=frames / float(fps), marker=np.concatenate([r[1] for r in rows]),
        position=poses[:, :3, 3],
        quat_xyzw=Rotation.from_matrix(poses[:, :3, :3]).as_quat(canonical=True),
        extra={"visible": np.concatenate([r[3] for r in rows])},
        source=f"<sim {obj.name} seed {seed}>").sorted()
    return SimResult(obj, time, q, world_T_part, cam_T_world, cam_T_marker, tracks,
                     outlier_mask, fps=float(fps), q_loops=q_loops)
