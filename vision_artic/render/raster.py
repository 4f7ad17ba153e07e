"""Rendering one frame: textured planar quads, a depth test, lens distortion, the sensor.

How a frame is made (exact for planes):

1. Every planar quad (a box face, a marker with its quiet zone) is mapped from its
   texture to a *supersampled undistorted* canvas by its exact homography
   ``K_ss [r1 r2 t] A`` (``A`` maps texels to metres on the plane, ``K_ss`` is the
   camera's K scaled by the supersampling factor and shifted to the canvas), with
   ``cv2.warpPerspective`` (restricted to the quad's bounding box): bilinear from the
   texture magnified to about two samples a texel, so that edges inside the texture
   land at their true sub-sample position; the quad's outline is nearest-sample.
   Occlusion is a per-pixel depth test on inverse depth, which is affine in the
   pixel coordinates for a plane; markers carry a small depth bias so that they win
   over the face they are printed on. Back-facing quads are not drawn.
2. The lens distortion is applied once, per pixel, at the supersampled resolution,
   with ``cv2.remap`` and maps computed once per camera: for each distorted output
   pixel, :meth:`~vision_artic.core.camera.CameraIntrinsics.undistort_points`
   (``cv2.undistortPoints`` or ``cv2.fisheye.undistortPoints``, iterated to
   convergence) gives the ideal pixel to sample; that smooth table is interpolated to
   the supersampled grid. So straight edges curve as the lens bends them, for a
   fisheye too (its ideal canvas is the pinhole image of the same rays, which holds
   rays up to, not including, 90 degrees off the axis). The samples are then
   averaged per pixel (``cv2.resize`` INTER_AREA): the anti-aliasing. Remapping
   before the averaging keeps edges where they are whatever their sub-pixel phase.
3. Defocus (Gaussian blur), a lighting gradient with vignetting
   (:mod:`~vision_artic.render.backdrop`), and sensor noise are applied at output
   resolution. Motion blur is the average of sub-frame canvases (see
   :mod:`vision_artic.render.scene`).

The canvas is larger than the image by what the barrel distortion pulls in from
outside the ideal field of view, plus a margin (for a wide fisheye, several times the
image: at 74 degrees off the axis the ideal pixel is 2.5 times as far out as the
fisheye's).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from vision_artic.errors import VisionArticError
from vision_artic.geometry import transform_points
from vision_artic.render.camera import Camera

#: Quads are clipped at this depth in front of the camera [m].
NEAR_PLANE_M = 0.01
#: Depth bias of a marker towards the camera for the depth test [m] (markers lie on faces).
MARKER_DEPTH_BIAS_M = 0.003


@dataclass
class Quad:
    """A textured planar rectangle.

    Attributes
    ----------
    cam_T_quad : ndarray of shape (4, 4)
        Frame of the rectangle's centre in the camera frame: x right and y up along the
        texture (texture row 0 at +y), z the face normal (out of the visible side).
    width_m, height_m : float
        Extents along x and y, metres.
    texture : ndarray of shape (th, tw, 4), uint8
        BGRA texture stretched over the rectangle; alpha 0 texels are transparent.
    depth_bias_m : float
        Moves the quad towards the camera by this much for the depth test only.
    key : int or None
        An id to report visibility for (the marker id), None for no report.
    """

    cam_T_quad: np.ndarray
    width_m: float
    height_m: float
    texture: np.ndarray
    depth_bias_m: float = 0.0
    key: int | None = None


@dataclass
class QuadCoverage:
    """Where a drawn quad landed on the canvas, for the occlusion report."""

    key: int | None
    roi: tuple[int, int, int, int]          # x0, y0, x1, y1 (exclusive), global samples
    mask: np.ndarray                        # (y1-y0, x1-x0) bool, quad covers the sample
    inv_depth: np.ndarray                   # (y1-y0, x1-x0) float32, 1/z with the bias


@dataclass
class Canvas:
    """The supersampled undistorted canvas of one (sub-)frame, or a rectangle of it.

    ``offset`` is the global sample coordinate (x, y) of ``image[0, 0]``.
    """

    image: np.ndarray                       # (h, w, 3) uint8 BGR
    inv_depth: np.ndarray                   # (h, w) float32, 0 = nothing drawn
    drawn: list[QuadCoverage] = field(default_factory=list)
    offset: tuple[int, int] = (0, 0)

    def copy(self) -> Canvas:
        return Canvas(self.image.copy(), self.inv_depth.copy(), list(self.drawn), self.offset)

    def crop(self, rect: tuple[int, int, int, int]) -> Canvas:
        """A copy of the global rectangle ``rect`` (x0, y0, x1, y1) of this full canvas."""
        x0, y0, x1, y1 = rect
        return Canvas(self.image[y0:y1, x0:x1].copy(), self.inv_depth[y0:y1, x0:x1].copy(),
                      [], (x0, y0))


class Rasterizer:
    """Renders quads for one camera; holds the canvas geometry and the distortion maps.

    Parameters
    ----------
    camera : Camera
        Intrinsics, distortion and image size (the pose is not used here: quads are
        given in the camera frame).
    supersample : int
        Samples per pixel along each axis (4 gives 16 samples per pixel).
    margin_px : int
        Extra canvas border beyond the distorted field of view, output pixels.
    """

    def __init__(self, camera: Camera, supersample: int = 4, margin_px: int = 3) -> None:
        if int(supersample) < 1:
            raise VisionArticError(f"supersample must be >= 1, got {supersample}")
        self.camera = camera
        self.s = int(supersample)
        w, h = camera.width, camera.height
        s = self.s
        # ideal (undistorted) pixel of every output pixel, on a grid one pixel larger than
        # the image on each side (so that the supersampled maps interpolate, not clamp)
        xs, ys = np.meshgrid(np.arange(-1, w + 1, dtype=np.float64),
                             np.arange(-1, h + 1, dtype=np.float64))
        ideal = camera.undistort_pixels(np.stack([xs.ravel(), ys.ravel()], axis=1))
        if not np.all(np.isfinite(ideal)):
            raise VisionArticError(
                f"cannot render this {camera.intrinsics.model} camera: part of its "
                f"{w}x{h} image sees 90 degrees or more off the axis")
        ideal = ideal.reshape(h + 2, w + 2, 2)
        lo = np.floor(ideal.reshape(-1, 2).min(axis=0)).astype(int) - margin_px
        hi = np.ceil(ideal.reshape(-1, 2).max(axis=0)).astype(int) + margin_px
        #: ideal pixel coordinates of canvas pixel (0, 0)
        self.origin = lo
        self.canvas_size = (int(hi[0] - lo[0] + 1), int(hi[1] - lo[1] + 1))  # (w, h)
        # canvas sample j <-> canvas pixel (j + 0.5) / s - 0.5 <-> ideal pixel - origin
        K = camera.K
        self.K_ss = np.array([
            [K[0, 0] * s, K[0, 1] * s, s * (K[0, 2] - lo[0] + 0.5) - 0.5],
            [0.0, K[1, 1] * s, s * (K[1, 2] - lo[1] + 0.5) - 0.5],
            [0.0, 0.0, 1.0]])
        self.K_ss_inv = np.linalg.inv(self.K_ss)
        # remap tables at the supersampled output resolution: the smooth 1x table
        # interpolated (resize uses the same pixel-centre convention), then cropped
        ss_canvas = s * (ideal - lo + 0.5) - 0.5
        big = cv2.resize(ss_canvas.astype(np.float32), ((w + 2) * s, (h + 2) * s),
                         interpolation=cv2.INTER_LINEAR)[s:s + h * s, s:s + w * s]
        self.map1, self.map2 = cv2.convertMaps(np.ascontiguousarray(big), None,
                                               cv2.CV_16SC2)
        # magnified textures by (id of the texture, factor); the texture is kept too, so
        # that its id cannot be reused while cached
        self._texture_cache: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    @property
    def supersampled_size(self) -> tuple[int, int]:
        """(width, height) of the supersampled canvas."""
        return self.canvas_size[0] * self.s, self.canvas_size[1] * self.s

    def new_canvas(self, background: np.ndarray) -> Canvas:
        """A canvas showing ``background`` (resized to the supersampled canvas)."""
        ws, hs = self.supersampled_size
        bg = np.asarray(background)
        if bg.shape[:2] != (hs, ws):
            bg = cv2.resize(bg, (ws, hs), interpolation=cv2.INTER_LINEAR)
        return Canvas(np.ascontiguousarray(bg, dtype=np.uint8).copy(),
                      np.zeros((hs, ws), np.float32))

    def draw(self, canvas: Canvas, quads: list[Quad]) -> None:
        """Draw quads onto ``canvas`` with the depth test (any order gives the same image)."""
        for q in quads:
            self._draw_quad(canvas, q)

    def quad_bounds(self, q: Quad) -> tuple[int, int, int, int] | None:
        """Global sample rectangle (x0, y0, x1, y1) a quad may cover; None if not drawn."""
        T = np.asarray(q.cam_T_quad, dtype=np.float64)
        R, t = T[:3, :3], T[:3, 3]
        if float(R[:, 2] @ t) >= 0.0:          # back-facing or edge-on: hidden
            return None
        hw, hh = q.width_m / 2.0, q.height_m / 2.0
        local = np.array([[-hw, hh, 0], [hw, hh, 0], [hw, -hh, 0], [-hw, -hh, 0]])
        poly = _clip_near(transform_points(T, local), NEAR_PLANE_M)
        if len(poly) < 3:
            return None
        uvw = poly @ self.K_ss.T
        uv = uvw[:, :2] / uvw[:, 2:3]
        ws, hs = self.supersampled_size
        x0 = max(int(np.floor(uv[:, 0].min())) - 1, 0)
        y0 = max(int(np.floor(uv[:, 1].min())) - 1, 0)
        x1 = min(int(np.ceil(uv[:, 0].max())) + 2, ws)
        y1 = min(int(np.ceil(uv[:, 1].max())) + 2, hs)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def _magnified(self, q: Quad, bounds: tuple[int, int, int, int]) -> np.ndarray:
        """``q.texture`` with each texel repeated k x k times (nearest), k such that a
        texel covers at most about two canvas samples (so the bilinear ramp at an edge
        is at most two samples wide), at most 4096 texels a side; cached (up to 64 MB)."""
        tex = q.texture
        th, tw = tex.shape[:2]
        x0, y0, x1, y1 = bounds
        footprint = max((x1 - x0) / tw, (y1 - y0) / th)  # canvas samples per texel, about
        k = int(np.clip(np.ceil(footprint / 2.0), 1, max(1, 4096 // max(th, tw))))
        if k == 1 or th * tw == 1:  # a one-texel face has no edge inside to place
            return tex
        key = (id(tex), k)
        hit = self._texture_cache.get(key)
        if hit is None:
            if sum(big.nbytes for _, big in self._texture_cache.values()) > 64 << 20:
                self._texture_cache.clear()
            hit = (tex, np.repeat(np.repeat(tex, k, axis=0), k, axis=1))
            self._texture_cache[key] = hit
        return hit[1]

    def _draw_quad(self, canvas: Canvas, q: Quad) -> None:
        bounds = self.quad_bounds(q)
        if bounds is None:
            return
        ox, oy = canvas.offset
        ch, cw = canvas.inv_depth.shape
        x0, y0 = max(bounds[0], ox), max(bounds[1], oy)
        x1, y1 = min(bounds[2], ox + cw), min(bounds[3], oy + ch)
        if x1 <= x0 or y1 <= y0:
            return
        T = np.asarray(q.cam_T_quad, dtype=np.float64)
        R, t = T[:3, :3], T[:3, 3]
        n = R[:, 2]
        d = float(n @ t)                       # plane: n . X = d in the camera frame
        hw, hh = q.width_m / 2.0, q.height_m / 2.0
        tex = self._magnified(q, bounds)
        th, tw = tex.shape[:2]
        # texel (a, b) -> plane (x, y): texel centres at integers, edges at -0.5 and tw-0.5
        A = np.array([[q.width_m / tw, 0.0, q.width_m / tw * 0.5 - hw],
                      [0.0, -q.height_m / th, hh - q.height_m / th * 0.5],
                      [0.0, 0.0, 1.0]])
        H = self.K_ss @ np.column_stack([R[:, 0], R[:, 1], t]) @ A
        H = np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]) @ H
        H_inv = np.linalg.inv(H)               # ROI pixel -> texel, in double precision
        w, h = x1 - x0, y1 - y0
        # Colours bilinear from the magnified texture: an edge between texels becomes a
        # ramp centred on its true position, so the box filter of the resolve step puts
        # it there at any sub-sample phase (nearest texels would snap it to the sample
        # grid). The quad's own outline (alpha, nearest) stays on the sample grid;
        # markers' edges lie inside their quiet zone.
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        warped = cv2.warpPerspective(tex, H_inv, (w, h), flags=flags,
                                     borderMode=cv2.BORDER_REPLICATE)
        inside = cv2.warpPerspective(tex[..., 3], H_inv, (w, h),
                                     flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                                     borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        warped[..., 3] = inside
        # inverse depth of the (biased) plane at each sample: affine in the pixel coords
        g = n @ self.K_ss_inv / (d + q.depth_bias_m)
        inv_z = np.add.outer((g[1] * np.arange(y0, y1) + g[2]).astype(np.float32),
                             (g[0] * np.arange(x0, x1)).astype(np.float32))
        z_roi = canvas.inv_depth[y0 - oy:y1 - oy, x0 - ox:x1 - ox]
        win = cv2.compare(inv_z, z_roi, cv2.CMP_GT)          # 0 / 255
        cv2.bitwise_and(win, warped[..., 3], dst=win)
        img_roi = canvas.image[y0 - oy:y1 - oy, x0 - ox:x1 - ox]
        tmp = np.ascontiguousarray(img_roi)
        cv2.copyTo(cv2.cvtColor(warped, cv2.COLOR_BGRA2BGR), win, tmp)
        img_roi[...] = tmp
        np.copyto(z_roi, inv_z, where=win > 0)
        if q.key is not None:
            cover = (warped[..., 3] > 0) & (inv_z > 0)
            canvas.drawn.append(QuadCoverage(q.key, (x0, y0, x1, y1), cover, inv_z))

    def visible_fractions(self, canvas: Canvas,
                          drawn: list[QuadCoverage] | None = None) -> dict[int, float]:
        """Per quad key: the fraction of its samples on the canvas not hidden by others.

        ``canvas`` is a full canvas (offset 0) holding the final depths; ``drawn``
        defaults to the quads drawn on it.
        """
        out: dict[int, float] = {}
        for c in canvas.drawn if drawn is None else drawn:
            x0, y0, x1, y1 = c.roi
            total = int(c.mask.sum())
            if total == 0:
                out[c.key] = 0.0
                continue
            front = canvas.inv_depth[y0:y1, x0:x1] <= c.inv_depth * (1 + 1e-6)
            out[c.key] = float((front & c.mask).sum()) / total
        return out

    def resolve(self, canvas: Canvas) -> np.ndarray:
        """The canvas through the lens, one sample per pixel: float32 (H, W, 3).

        Distortion is applied at the supersampled resolution (``cv2.remap``, bilinear),
        then the samples are averaged per pixel (``cv2.resize`` INTER_AREA).
        """
        dist = cv2.remap(canvas.image, self.map1, self.map2, interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
        if self.s == 1:
            return dist.astype(np.float32)
        return cv2.resize(dist, (self.camera.width, self.camera.height),
                          interpolation=cv2.INTER_AREA).astype(np.float32)

    def resolve_region(self, image_ss: np.ndarray,
                       rect: tuple[int, int, int, int]) -> np.ndarray:
        """:meth:`resolve` of the output pixels ``rect`` (x0, y0, x1, y1) only.

        ``image_ss`` is the full supersampled canvas image. Returns (y1-y0, x1-x0, 3)
        float32, identical to the same block of the full :meth:`resolve`.
        """
        x0, y0, x1, y1 = rect
        s = self.s
        m1 = self.map1[y0 * s:y1 * s, x0 * s:x1 * s]
        m2 = self.map2[y0 * s:y1 * s, x0 * s:x1 * s]
        dist = cv2.remap(image_ss, m1, m2, interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
        if s == 1:
            return dist.astype(np.float32)
        return cv2.resize(dist, (x1 - x0, y1 - y0),
                          interpolation=cv2.INTER_AREA).astype(np.float32)

    def image_bounds(self, quads: list[Quad], margin_px: int = 3,
                     samples_per_edge: int = 8) -> tuple[int, int, int, int] | None:
        """Output pixel rectangle (x0, y0, x1, y1) the quads may change after distortion.

        None when none is drawn; the whole image when one crosses the near plane.
        """
        pts = []
        full = (0, 0, self.camera.width, self.camera.height)
        u = np.linspace(0.0, 1.0, samples_per_edge, endpoint=False)
        for q in quads:
            if self.quad_bounds(q) is None:
                continue
            T = np.asarray(q.cam_T_quad, dtype=np.float64)
            hw, hh = q.width_m / 2.0, q.height_m / 2.0
            c = np.array([[-hw, hh, 0], [hw, hh, 0], [hw, -hh, 0], [-hw, -hh, 0]])
            edge = np.concatenate([c[k] + u[:, None] * (c[(k + 1) % 4] - c[k]) for k in range(4)])
            p = transform_points(T, edge)
            if np.any(p[:, 2] < NEAR_PLANE_M):
                return full
            pts.append(p)
        if not pts:
            return None
        uv = self.camera.project(np.concatenate(pts))
        x0 = max(int(np.floor(uv[:, 0].min())) - margin_px, 0)
        y0 = max(int(np.floor(uv[:, 1].min())) - margin_px, 0)
        x1 = min(int(np.ceil(uv[:, 0].max())) + margin_px + 1, self.camera.width)
        y1 = min(int(np.ceil(uv[:, 1].max())) + margin_px + 1, self.camera.height)
        if x1 <= x0 or y1 <= y0:
            return None
        return x0, y0, x1, y1

    def finish(self, image: np.ndarray, blur_sigma_px: float = 0.0,
               lighting: np.ndarray | None = None, noise: float = 0.0,
               rng: np.random.Generator | None = None) -> np.ndarray:
        """Blur, light and add noise to a resolved frame -> (H, W, 3) uint8.

        Parameters
        ----------
        image : ndarray of shape (H, W, 3), float32
            From :meth:`resolve` (or an average of several, for motion blur).
        blur_sigma_px : float
            Standard deviation of the Gaussian defocus blur, output pixels (0: none).
        lighting : ndarray of shape (H, W) or None
            Multiplicative illumination field (1 = unchanged).
        noise : float
            Standard deviation of additive Gaussian sensor noise, 8-bit gray levels.
        rng : numpy Generator
            Source of the noise (required when ``noise > 0``).
        """
        img = np.array(image, dtype=np.float32)
        if blur_sigma_px > 0:
            img = cv2.GaussianBlur(img, (0, 0), float(blur_sigma_px))
        if lighting is not None:
            img *= lighting[..., None].astype(np.float32)
        if noise > 0:
            if rng is None:
                raise ValueError("noise > 0 needs an rng")
            n = rng.standard_normal(img.shape, dtype=np.float32)
            n *= np.float32(noise)
            img += n
        img += np.float32(0.5)                 # round to nearest on the cast below
        np.clip(img, 0, 255, out=img)
        return img.astype(np.uint8)


def _clip_near(poly: np.ndarray, near: float) -> np.ndarray:
    """Clip a polygon (m, 3) in the camera frame to z >= near (Sutherland-Hodgman)."""
    out = []
    m = len(poly)
    for i in range(m):
        a, b = poly[i], poly[(i + 1) % m]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            s = (near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out).reshape(-1, 3)
