"""Short marker clips under randomised, seeded imaging conditions, with their truth.

For judging tracker changes on footage unlike the shipped videos: each seed draws a
camera (focal length, lens distortion), a few markers (side, distance 0.5-3 m, angle to
the line of sight 0-70 degrees, slow motion through tilt and across the view), defocus
blur, motion blur, sensor noise and a codec (x264 at several crf values, or OpenCV's
``mp4v``: MPEG-4 Part 2, as many cameras and ``cv2.VideoWriter`` write).
:func:`garage_like` is one fixed draw of conditions where the planar pose ambiguity
(the mirrored pose branch) is hard to resolve: a 6 cm marker about 2 m away seen 9-18
degrees off head-on, with distortion, blur, noise and ``mp4v``.

Poses are ``cam_T_marker`` (OpenCV's marker frame: x right, y up, z out of the face),
metres; the camera is static.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.errors import VisionArticError
from vision_artic.geometry import marker_corners, transform_points, view_angles
from vision_artic.render.backdrop import lighting_field, textured_background
from vision_artic.render.camera import Camera
from vision_artic.render.marker_images import marker_quads
from vision_artic.render.raster import Rasterizer

#: Codecs of :class:`Conditions`: x264 at a crf, or OpenCV's MPEG-4 Part 2.
CODECS = ("h264-18", "h264-23", "h264-28", "h264-33", "mp4v")
DICTIONARY = "DICT_APRILTAG_36h11"


@dataclass
class MarkerMotion:
    """One marker's path: at time ``u`` in [0, 1] it sits at ``centre + u * drift``
    (camera frame, metres), its normal ``angle_deg + swing_deg * sin(2 pi u + phase)``
    from the line of sight, tilted about ``tilt_axis_deg`` (the axis's direction in the
    image plane, degrees from x) and rolled ``roll_deg + spin_deg * u`` about its normal."""

    marker_id: int
    side_m: float
    centre: tuple[float, float, float]
    drift: tuple[float, float, float]
    angle_deg: float
    swing_deg: float
    phase: float
    tilt_axis_deg: float
    roll_deg: float
    spin_deg: float

    def pose(self, u: float) -> np.ndarray:
        """``cam_T_marker`` (4, 4) at time ``u`` in [0, 1], metres."""
        t = np.asarray(self.centre) + u * np.asarray(self.drift)
        sight = -t / np.linalg.norm(t)  # from the marker to the camera
        # the marker's z towards the camera, then tilted away about an axis across the sight
        facing = _facing(sight)
        a = np.deg2rad(self.tilt_axis_deg)
        axis = facing.apply(np.array([np.cos(a), np.sin(a), 0.0]))
        tilt = np.deg2rad(self.angle_deg + self.swing_deg * np.sin(2 * np.pi * u + self.phase))
        R = (Rotation.from_rotvec(tilt * axis) * facing
             * Rotation.from_euler("z", self.roll_deg + self.spin_deg * u, degrees=True))
        T = np.eye(4)
        T[:3, :3] = R.as_matrix()
        T[:3, 3] = t
        return T


def _facing(sight: np.ndarray) -> Rotation:
    """A rotation whose z axis is ``sight`` (unit) and whose x axis is near the camera's x."""
    z = sight / np.linalg.norm(sight)
    x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x /= np.linalg.norm(x)
    return Rotation.from_matrix(np.c_[x, np.cross(z, x), z])


@dataclass
class Conditions:
    """Everything one clip is made of (JSON-serialisable)."""

    seed: int
    width: int
    height: int
    focal_px: float
    dist_coeffs: tuple[float, float, float, float, float]
    markers: list[MarkerMotion]
    n_frames: int = 30
    fps: float = 30.0
    blur_px: float = 0.0
    motion_blur: int = 1
    noise: float = 1.5
    lighting: float = 0.3
    codec: str = "h264-23"
    supersample: int = 2
    name: str = field(default="")

    def camera(self) -> Camera:
        """The clip's camera (principal point a little off the centre)."""
        K = np.array([[self.focal_px, 0.0, self.width / 2 + 3.7],
                      [0.0, self.focal_px, self.height / 2 - 2.1], [0.0, 0.0, 1.0]])
        return Camera(CameraIntrinsics(K, np.asarray(self.dist_coeffs, dtype=np.float64),
                                       self.width, self.height), self.fps)

    def markers_at(self, u: float) -> list[tuple[int, float, np.ndarray]]:
        """``(id, side m, cam_T_marker)`` of every marker at time ``u`` in [0, 1]."""
        return [(m.marker_id, m.side_m, m.pose(u)) for m in self.markers]

    def encoding(self) -> tuple[str, int]:
        """``(codec, crf)`` for :func:`vision_artic.io.mp4.write_video` ("h264" or
        "mp4v"; the crf only matters for h264)."""
        if self.codec == "mp4v":
            return "mp4v", 0
        if not self.codec.startswith("h264-"):
            raise VisionArticError(f"unknown codec {self.codec!r}; use one of "
                                   f"{', '.join(CODECS)}")
        return "h264", int(self.codec.split("-")[1])

    def to_json(self) -> str:
        return json.dumps(asdict(self))

    @staticmethod
    def from_json(text: str) -> Conditions:
        d = json.loads(text)
        d["markers"] = [MarkerMotion(**m) for m in d["markers"]]
        d["dist_coeffs"] = tuple(d["dist_coeffs"])
        return Conditions(**d)


def random_conditions(seed: int, width: int = 960, height: int = 540,
                      n_frames: int = 30) -> Conditions:
    """One seeded draw: 1-3 AprilTag 36h11 markers 0.5-3 m away, 0-70 degrees off their
    line of sight, each at least 22 px a side; focal length 0.6-0.9 of the width; radial
    distortion k1 in [-0.25, 0.05]; defocus blur 0-1.2 px; motion blur (2-3 sub-frames)
    in a third of the clips; noise 0.5-4 grey levels; a codec of :data:`CODECS`."""
    rng = np.random.default_rng([int(seed), 2207])
    f = float(rng.uniform(0.6, 0.9) * width)
    dist = (float(rng.uniform(-0.25, 0.05)), float(rng.uniform(-0.02, 0.06)),
            float(rng.normal(0, 5e-4)), float(rng.normal(0, 5e-4)), 0.0)
    markers = []
    for k in range(int(rng.integers(1, 4))):
        d = float(rng.uniform(0.5, 3.0))
        side = float(rng.uniform(max(0.04, 22.0 * d / f), max(0.16, 30.0 * d / f)))
        # within the middle of the view, so that the drift keeps it inside
        x = float(rng.uniform(-0.25, 0.25)) * width / f * d
        y = float(rng.uniform(-0.2, 0.2)) * height / f * d
        speed = float(rng.choice([0.0, 0.02, 0.08]))  # metres over the clip
        drift = tuple(float(v) for v in rng.normal(0, 1, 3) * speed)
        markers.append(MarkerMotion(
            marker_id=int(rng.integers(0, 587)) if k == 0 else int(markers[0].marker_id) + k,
            side_m=side, centre=(x, y, d), drift=drift,
            angle_deg=float(rng.uniform(0, 70)), swing_deg=float(rng.uniform(0, 12)),
            phase=float(rng.uniform(0, 2 * np.pi)),
            tilt_axis_deg=float(rng.uniform(0, 360)), roll_deg=float(rng.uniform(0, 360)),
            spin_deg=float(rng.uniform(-20, 20))))
    for m in markers:  # keep clear of the grazing cut at the swing's far end
        m.angle_deg = min(m.angle_deg, 70.0 - m.swing_deg)
        m.marker_id %= 587
    _spread_apart(markers, f)
    return Conditions(seed=int(seed), width=width, height=height, focal_px=f,
                      dist_coeffs=dist, markers=markers, n_frames=n_frames,
                      blur_px=float(rng.uniform(0.0, 1.2)),
                      motion_blur=int(rng.choice([1, 1, 2, 3])),
                      noise=float(rng.uniform(0.5, 4.0)),
                      lighting=float(rng.uniform(0.0, 0.6)),
                      codec=str(rng.choice(CODECS)), name=f"seed{int(seed):02d}")


def _spread_apart(markers: list[MarkerMotion], f: float) -> None:
    """Move markers sideways until their image discs (1.5 sides) do not overlap."""
    for i, m in enumerate(markers):
        for other in markers[:i]:
            for _ in range(20):
                a = np.asarray(m.centre[:2]) / m.centre[2] * f
                b = np.asarray(other.centre[:2]) / other.centre[2] * f
                need = 1.5 * f * (m.side_m / m.centre[2] + other.side_m / other.centre[2])
                if np.linalg.norm(a - b) > need:
                    break
                step = np.sign(a[0] - b[0] + 1e-9) * need / f * m.centre[2] * 0.5
                m.centre = (m.centre[0] + step, m.centre[1], m.centre[2])


def garage_like(seed: int = 0, n_frames: int = 60) -> Conditions:
    """Far and near-frontal: a 6 cm marker on a door panel 2.1 m away, its
    normal 9-18 degrees off the line of sight (the panel turning slowly), with a second
    marker on the frame 25 degrees off; lens distortion, 0.8 px defocus blur, noise of
    2.5 grey levels, ``mp4v``, 1280x720 at f = 1000 px. ``seed`` draws only the noise,
    the background and the roll of the markers."""
    rng = np.random.default_rng([int(seed), 9133])
    markers = [
        MarkerMotion(marker_id=12, side_m=0.06, centre=(0.12, 0.05, 2.1),
                     drift=(0.0, -0.01, 0.02), angle_deg=13.5, swing_deg=4.5, phase=-0.5 * np.pi,
                     tilt_axis_deg=90.0 + float(rng.uniform(-10, 10)),
                     roll_deg=float(rng.uniform(-5, 5)), spin_deg=0.0),
        MarkerMotion(marker_id=11, side_m=0.06, centre=(-0.35, -0.05, 2.2),
                     drift=(0.0, 0.0, 0.0), angle_deg=25.0, swing_deg=0.0, phase=0.0,
                     tilt_axis_deg=90.0, roll_deg=float(rng.uniform(-5, 5)), spin_deg=0.0),
    ]
    return Conditions(seed=int(seed), width=1280, height=720, focal_px=1000.0,
                      dist_coeffs=(-0.06, 0.02, 5e-4, -3e-4, 0.0), markers=markers,
                      n_frames=n_frames, blur_px=0.8, motion_blur=1, noise=2.5,
                      lighting=0.3, codec="mp4v", name=f"garage_like{int(seed)}")


def in_view(conditions: Conditions, max_angle_deg: float = 74.0
            ) -> list[tuple[int, int, np.ndarray]]:
    """``(frame, marker id, cam_T_marker)`` of every marker whole in the image and within
    ``max_angle_deg`` of its line of sight."""
    cam = conditions.camera()
    out = []
    for i in range(conditions.n_frames):
        for mid, side, T in conditions.markers_at(_time(i, conditions.n_frames)):
            uv = cam.project(transform_points(T, marker_corners(side)))
            inside = np.all((uv >= 1) & (uv < [cam.width - 1, cam.height - 1]))
            if inside and view_angles(T[None])[0] < np.deg2rad(max_angle_deg):
                out.append((i, mid, T))
    return out


def _time(i: int, n: int) -> float:
    return i / max(n - 1, 1)


def render_frames(conditions: Conditions) -> list[np.ndarray]:
    """The clip's frames before encoding, (height, width, 3) BGR uint8 each."""
    cam = conditions.camera()
    rast = Rasterizer(cam, conditions.supersample)
    wc, hc = rast.canvas_size
    background = textured_background(wc, hc, conditions.seed)
    light = lighting_field(cam.width, cam.height, np.random.default_rng(
        [conditions.seed, 3]), conditions.lighting) if conditions.lighting > 0 else None
    rng = np.random.default_rng([conditions.seed, 5])
    n, sub = conditions.n_frames, max(1, int(conditions.motion_blur))
    frames = []
    for i in range(n):
        acc = None
        for j in range(sub):  # sub-frames over the exposure: half a frame interval
            u = _time(i, n) + (j / max(sub - 1, 1) - 0.5) * 0.5 / max(n - 1, 1) * (sub > 1)
            canvas = rast.new_canvas(background)
            rast.draw(canvas, marker_quads(conditions.markers_at(u), DICTIONARY))
            img = rast.resolve(canvas).astype(np.float32)
            acc = img if acc is None else acc + img
        frames.append(rast.finish(acc / sub, conditions.blur_px, light, conditions.noise, rng))
    return frames
