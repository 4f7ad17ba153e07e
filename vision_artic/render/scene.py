"""A simulated articulated object rendered: its frames and their ground truth.

:func:`scene_renderer` runs the pose-level simulator (:mod:`vision_artic.sim`) for a
scene and prepares its camera (:attr:`RenderSettings.lens`); :meth:`SceneRenderer.render`
hands every frame to a sink (e.g. :class:`vision_artic.io.mp4.VideoWriter`) and returns a
:class:`RenderedScene`:

- ``tracks``: the contract's tracks, camera <- marker, for **every** marker in
  **every** frame, exactly the simulator's ``cam_T_marker``; extra columns: the
  projected corners ``c0x..c3y`` (OpenCV's order: top-left, top-right, bottom-right,
  bottom-left as printed; lens distortion included, either lens model), ``visible``
  (1 when the marker is inside the image, faces the camera and at least 80% of it is
  unoccluded), ``visible_fraction`` (unoccluded fraction of the marker and its quiet zone) and
  ``side_px`` (mean side of the projected square, pixels);
- ``ground_truth``: the simulator's ``ground_truth()`` plus the marker sizes,
  dictionary, camera and render settings (JSON-ready);
- ``intrinsics``: the camera (for the fisheye lens, equidistant with four coefficients).

The frame is rendered at the middle of its exposure: the ground truth of frame ``i`` is
the pose at ``time = i / fps``. Motion blur averages 3 or 5 sub-frames spread over the
exposure (half the frame period) when something moves by more than about a pixel.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.tracks import Tracks
from vision_artic.errors import VisionArticError
from vision_artic.geometry import (
    invert,
    marker_corners,
    quad_side_lengths,
    to_pq,
    transform_points,
)
from vision_artic.render.backdrop import lighting_field, textured_background
from vision_artic.render.camera import (
    DEFAULT_FOCAL_PER_WIDTH,
    FISHEYE_FOCAL_PER_WIDTH,
    Camera,
    default_camera,
    fisheye_camera,
)
from vision_artic.render.markers import dictionary_size, marker_texture, quad_scale
from vision_artic.render.raster import MARKER_DEPTH_BIAS_M, Quad, Rasterizer
from vision_artic.render.settings import RenderSettings

#: Fraction of the frame period the shutter is open (motion blur).
EXPOSURE_FRACTION = 0.5
#: A marker counts as visible with at least this unoccluded fraction.
MIN_VISIBLE_FRACTION = 0.8
#: Direction towards the light, world frame (z up): above, in front, from the left.
LIGHT_DIR = np.array([-0.35, -0.55, 0.76]) / np.linalg.norm([-0.35, -0.55, 0.76])

# face frames of a box: (axis of the normal, sign, x axis, y axis), right-handed
_FACES = [
    (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), (1, 2)),
    (np.array([-1.0, 0, 0]), np.array([0, -1.0, 0]), np.array([0, 0, 1.0]), (1, 2)),
    (np.array([0, 1.0, 0]), np.array([-1.0, 0, 0]), np.array([0, 0, 1.0]), (0, 2)),
    (np.array([0, -1.0, 0]), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), (0, 2)),
    (np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), (0, 1)),
    (np.array([0, 0, -1.0]), np.array([1.0, 0, 0]), np.array([0, -1.0, 0]), (0, 1)),
]


def scene_names() -> tuple[str, ...]:
    """Names of the scenes that can be rendered (the simulator's objects)."""
    from vision_artic.sim.catalog import OBJECT_NAMES

    return tuple(OBJECT_NAMES)


def _face_texture(color_bgr: tuple[float, float, float]) -> np.ndarray:
    tex = np.empty((1, 1, 4), np.uint8)
    tex[0, 0, :3] = np.clip(np.round(color_bgr), 0, 255)
    tex[0, 0, 3] = 255
    return tex



def _box_quads(cam_T_box: np.ndarray, world_R_box: np.ndarray, size: np.ndarray,
               color_bgr: tuple[int, int, int]) -> list[Quad]:
    out = []
    for normal, xa, ya, (iw, ih) in _FACES:
        k = int(np.flatnonzero(normal)[0])
        box_T_face = np.eye(4)
        box_T_face[:3, 0], box_T_face[:3, 1], box_T_face[:3, 2] = xa, ya, normal
        box_T_face[:3, 3] = normal * size[k] / 2.0
        shade = 0.55 + 0.45 * max(0.0, float((world_R_box @ normal) @ LIGHT_DIR))
        tex = _face_texture(tuple(shade * c for c in color_bgr))
        out.append(Quad(cam_T_box @ box_T_face, float(size[iw]), float(size[ih]), tex))
    return out


@dataclass
class RenderedScene:
    """What rendering a scene gives besides its frames (see the module docstring).

    Attributes
    ----------
    tracks : Tracks
        Ground-truth tracks of every marker in every frame, with corners and visibility.
    ground_truth : dict
        JSON-ready ground truth: the simulator's, the camera and the render settings.
    intrinsics : CameraIntrinsics
        The rendering camera.
    """

    tracks: Tracks
    ground_truth: dict
    intrinsics: CameraIntrinsics


class SceneRenderer:
    """Renders frames of one simulated recording (see :func:`scene_renderer`)."""

    def __init__(self, sim, settings: RenderSettings, camera: Camera | None = None) -> None:
        self.sim = sim
        self.st = settings
        obj = sim.object
        n_ids = dictionary_size(settings.dictionary)
        bad = [m.id for m in obj.markers if m.id >= n_ids]
        if bad:
            raise VisionArticError(f"marker ids {bad} of {obj.name} are not in "
                                   f"{settings.dictionary} (ids 0..{n_ids - 1})")
        make_camera = fisheye_camera if settings.lens == "fisheye" else default_camera
        self.camera = camera or make_camera(settings.width, settings.height, settings.fps,
                                            invert(sim.cam_T_world)[0])
        self.cam_T_world = self.camera.cam_T_world
        self.rast = Rasterizer(self.camera, settings.supersample)
        wc, hc = self.rast.canvas_size
        self.background = textured_background(wc, hc, settings.seed)
        rng = np.random.default_rng([settings.seed, 2])
        self.light = (lighting_field(self.camera.width, self.camera.height, rng,
                                     settings.lighting) if settings.lighting > 0 else None)
        self.flicker_phase = float(rng.uniform(0, 2 * np.pi))
        self.root = obj.parts[0]
        self.scale = quad_scale(settings.dictionary, settings.quiet_modules)
        # the root part does not move (nor does the camera): draw it once
        base = self.rast.new_canvas(self.background)
        self.rast.draw(base, self._quads(self._world_T_parts_at(0.0), parts={self.root}))
        self.base = base
        self.base_resolved = self.rast.resolve(base)
        self.moving = set(obj.parts) - {self.root}
        # the full canvas of the current frame: the base, plus the moving parts in `_dirty`
        self.work = base.copy()
        self._dirty: tuple[int, int, int, int] | None = None

    # -- poses ------------------------------------------------------------------------
    def _world_T_parts_at(self, frame: float) -> dict[str, np.ndarray]:
        """Part poses (4, 4) at a fractional frame index (latents interpolated linearly)."""
        n = self.sim.n_frames
        f = float(np.clip(frame, 0, n - 1))
        if f == int(f):
            return {p: T[int(f)] for p, T in self.sim.world_T_part.items()}
        idx = np.arange(n)
        q = [np.array([[np.interp(f, idx, qi[:, k]) for k in range(qi.shape[1])]])
             if qi.shape[1] else np.zeros((1, 0)) for qi in self.sim.q]
        return {p: T[0] for p, T in self.sim.object.world_T_parts(q).items()}

    def _quads(self, world_T_part: dict[str, np.ndarray], parts: set[str]) -> list[Quad]:
        obj = self.sim.object
        out: list[Quad] = []
        for b in obj.boxes:
            if b.part not in parts:
                continue
            world_T_box = world_T_part[b.part] @ b.part_T_box
            out += _box_quads(self.cam_T_world @ world_T_box, world_T_box[:3, :3],
                              np.asarray(b.size_m, float), b.color_bgr)
        for m in obj.markers:
            if m.part not in parts:
                continue
            T = self.cam_T_world @ world_T_part[m.part] @ m.part_T_marker
            side = m.size_m * self.scale
            tex = marker_texture(self.st.dictionary, m.id, self.st.quiet_modules)
            out.append(Quad(T, side, side, tex, MARKER_DEPTH_BIAS_M, m.id))
        return out

    def _motion_px(self, frame: int) -> float:
        """Largest image displacement of a moving part's corner over the exposure, px."""
        if not self.moving:
            return 0.0
        h = 0.5 * EXPOSURE_FRACTION
        pts = []
        for df in (-h, h):
            W = self._world_T_parts_at(frame + df)
            P = []
            for b in self.sim.object.boxes:
                if b.part in self.moving:
                    c = (np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
                         * np.asarray(b.size_m) / 2)
                    T = W[b.part] @ b.part_T_box
                    P.append(transform_points(T, c))
            P = np.concatenate(P) if P else np.zeros((0, 3))
            pts.append(self.camera.project_world(P))
        return float(np.max(np.linalg.norm(pts[1] - pts[0], axis=1), initial=0.0))

    # -- frames -----------------------------------------------------------------------
    def render_frame(self, frame: int) -> tuple[np.ndarray, dict[int, float]]:
        """Frame ``frame`` (H, W, 3) uint8 and the unoccluded fraction of each marker.

        Only the rectangle the moving parts cover is redrawn and re-resolved; the rest
        is the root part and background, rendered once (identical pixels).
        """
        st, rast = self.st, self.rast
        k = 1
        if st.blur:
            d = self._motion_px(frame)
            k = 1 if d < 0.75 else (3 if d < 4.0 else 5)
        offsets = ((np.arange(k) + 0.5) / k - 0.5) * EXPOSURE_FRACTION
        subs = [self._quads(self._world_T_parts_at(frame + off), self.moving)
                for off in offsets]
        all_quads = [q for quads in subs for q in quads]
        # restore the previous frame's rectangle to the base
        if self._dirty is not None:
            x0, y0, x1, y1 = self._dirty
            self.work.image[y0:y1, x0:x1] = self.base.image[y0:y1, x0:x1]
            self.work.inv_depth[y0:y1, x0:x1] = self.base.inv_depth[y0:y1, x0:x1]
            self._dirty = None
        boxes = [b for b in (rast.quad_bounds(q) for q in all_quads) if b is not None]
        out_rect = rast.image_bounds(all_quads)
        drawn = list(self.base.drawn)
        if boxes and out_rect is not None:
            rect = (min(b[0] for b in boxes), min(b[1] for b in boxes),
                    max(b[2] for b in boxes), max(b[3] for b in boxes))
            acc = None
            for off, quads in zip(offsets, subs, strict=True):
                sub = self.base.crop(rect)
                rast.draw(sub, quads)
                acc = (sub.image.astype(np.uint16) if acc is None
                       else acc + sub.image.astype(np.uint16))
                if off == 0.0:
                    central = sub
            x0, y0, x1, y1 = rect
            self.work.image[y0:y1, x0:x1] = (acc + k // 2) // k if k > 1 else acc
            self.work.inv_depth[y0:y1, x0:x1] = central.inv_depth
            drawn += central.drawn
            self._dirty = rect
            img = self.base_resolved.copy()
            ox0, oy0, ox1, oy1 = out_rect
            img[oy0:oy1, ox0:ox1] = rast.resolve_region(self.work.image, out_rect)
        else:
            img = self.base_resolved.copy()
        fractions = rast.visible_fractions(self.work, drawn)
        gain = 1.0 + 0.03 * np.sin(2 * np.pi * frame / (7.0 * st.fps) + self.flicker_phase)
        light = None if self.light is None else self.light * np.float32(gain)
        defocus = st.defocus_px * self.camera.width / 1280 if st.blur else 0.0
        rng = np.random.default_rng([st.seed, 3, frame])
        return rast.finish(img, defocus, light, st.noise, rng), fractions

    def ground_truth_tracks(self, fractions: list[dict[int, float]]) -> Tracks:
        """Tracks of every marker in every frame, exact poses, corners and visibility."""
        sim, cam = self.sim, self.camera
        W, H = cam.width, cam.height
        rows_f, rows_m, poses, corners, vis, frac, side_px = [], [], [], [], [], [], []
        for m in sorted(sim.object.markers, key=lambda m: m.id):
            T = sim.cam_T_marker[m.id]
            n = len(T)
            c3 = np.einsum("nij,kj->nki", T[:, :3, :3], marker_corners(m.size_m))
            c3 += T[:, None, :3, 3]
            uv = cam.project(c3.reshape(-1, 3)).reshape(n, 4, 2)
            in_front = np.all(c3[..., 2] > 0.01, axis=1)
            inside = in_front & np.all((uv[..., 0] >= 0) & (uv[..., 0] <= W - 1)
                                       & (uv[..., 1] >= 0) & (uv[..., 1] <= H - 1), axis=1)
            facing = np.einsum("ni,ni->n", T[:, :3, 2], T[:, :3, 3]) < 0
            fr = np.array([fractions[i].get(m.id, 0.0) for i in range(n)])
            rows_f.append(np.arange(n))
            rows_m.append(np.full(n, m.id))
            poses.append(T)
            corners.append(np.where(in_front[:, None, None], uv, np.nan).reshape(n, 8))
            vis.append((inside & facing & (fr >= MIN_VISIBLE_FRACTION)).astype(np.int64))
            frac.append(fr)
            side_px.append(quad_side_lengths(uv).mean(axis=1))
        P = np.concatenate(poses)
        pos, quat = to_pq(P)
        C = np.concatenate(corners)
        extra = {f"c{i}{a}": C[:, 2 * i + j] for i in range(4) for j, a in enumerate("xy")}
        extra["visible"] = np.concatenate(vis)
        extra["visible_fraction"] = np.round(np.concatenate(frac), 4)
        extra["side_px"] = np.round(np.concatenate(side_px), 3)
        frames = np.concatenate(rows_f)
        return Tracks(frames, frames / self.camera.fps, np.concatenate(rows_m), pos, quat,
                      extra, source=f"<render {sim.object.name}>").sorted()

    def render(self, write_frame: Callable[[np.ndarray], None],
               progress: bool | None = None) -> RenderedScene:
        """Render every frame in order, handing each ((H, W, 3) uint8 BGR) to
        ``write_frame``; ``progress``: a tqdm bar (default: when stderr is a terminal)."""
        if progress is None:
            progress = sys.stderr.isatty()
        fractions = []
        for i in tqdm(range(self.sim.n_frames), desc=f"render {self.sim.object.name}",
                      unit="frame", disable=not progress):
            img, fr = self.render_frame(i)
            write_frame(img)
            fractions.append(fr)
        return RenderedScene(self.ground_truth_tracks(fractions), self.ground_truth_json(),
                             self.camera.intrinsics)

    def ground_truth_json(self) -> dict:
        """JSON-ready ground truth: the simulator's plus the marker sizes, dictionary,
        camera and render settings."""
        gt = self.sim.ground_truth()
        cam, st = self.camera, self.st
        gt["marker_sizes"] = {str(m.id): m.size_m for m in self.sim.object.markers}
        gt["dictionary"] = st.dictionary
        gt["quiet_zone_modules"] = st.quiet_modules
        gt["camera"] = {"width": cam.width, "height": cam.height, "fps": cam.fps,
                        "camera_matrix": cam.K.tolist(),
                        "distortion_coefficients": cam.dist.tolist(),
                        "cam_T_world": self.cam_T_world.tolist()}
        if cam.intrinsics.is_fisheye:  # no "model" key: pinhole
            gt["camera"]["model"] = "fisheye"
        gt["render"] = {"seed": st.seed, "seconds": st.seconds, "n_frames": st.n_frames,
                        "noise": st.noise, "blur": st.blur, "defocus_px": st.defocus_px,
                        "supersample": st.supersample, "lighting": st.lighting,
                        "exposure_fraction": EXPOSURE_FRACTION,
                        "codec": "h264 (libx264, yuv420p, no B-frames)", "crf": st.crf,
                        "visible_rule": "inside the image, facing the camera, >= "
                                        f"{MIN_VISIBLE_FRACTION:.0%} unoccluded"}
        return gt


#: Camera distance of each scene relative to the simulator's default view: the simulator's
#: views are framed loosely; at fx = 900 px these bring the markers to 40-120 px.
VIEW_DISTANCE_SCALE = {"table_on_floor": 0.62, "cabinet": 0.7, "microwave": 0.65,
                       "garage_door": 0.7, "yard_stick": 0.58}
#: The fisheye camera's view distance relative to the pinhole's: the ratio of their focal
#: lengths, so that the object looks about as large in the middle of the image.
FISHEYE_VIEW_SCALE = FISHEYE_FOCAL_PER_WIDTH / DEFAULT_FOCAL_PER_WIDTH


def simulate_scene(scene: str, settings: RenderSettings):
    """The simulator's recording of ``scene`` for these settings (noiseless poses).

    The object's default view is moved closer by :data:`VIEW_DISTANCE_SCALE` (same
    target and direction; for the fisheye lens also by :data:`FISHEYE_VIEW_SCALE`)
    before simulating, so the simulator's ``cam_T_world`` and ``cam_T_marker`` are those
    of the rendering camera.
    """
    from vision_artic.sim.catalog import make_object
    from vision_artic.sim.simulate import simulate

    names = scene_names()
    if scene not in names:
        raise VisionArticError(f"unknown scene {scene!r}; valid scenes: {', '.join(names)}")
    obj = make_object(scene)
    obj.view = dict(obj.view)
    obj.view["distance"] = float(obj.view["distance"]) * VIEW_DISTANCE_SCALE.get(scene, 1.0)
    if settings.lens == "fisheye":
        obj.view["distance"] *= FISHEYE_VIEW_SCALE
    return simulate(obj, n_frames=settings.n_frames, fps=settings.fps, seed=settings.seed)


def scene_renderer(scene: str, settings: RenderSettings | None = None) -> SceneRenderer:
    """The renderer of a simulated scene: every check (the settings, validated here; the
    scene's name; its marker ids in the dictionary) is made before anything is rendered.

    Parameters
    ----------
    scene : str
        One of :func:`scene_names`.
    settings : RenderSettings, optional
        Size, length, noise, seed, dictionary, blur... (default: the defaults).
    """
    st = settings or RenderSettings()
    st.validate()
    return SceneRenderer(simulate_scene(scene, st), st)
