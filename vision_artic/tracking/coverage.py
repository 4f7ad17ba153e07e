"""How well calibration views of a ChArUco board cover the image, and what to film
more of.

:func:`coverage_report` says what the chosen views leave out: which regions of the image
(a grid of :data:`COVERAGE_GRID` cells) no board corner reached, the spread of the
board's tilts (left/right and up/down, degrees), and each view's reprojection error; its
warnings say what to film more of.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics

#: Image regions of the coverage report: (columns, rows).
COVERAGE_GRID = (5, 5)
#: A view is "tilted" left/right or up/down when the board turns at least this much, degrees.
TILT_DEG = 15.0
#: Fewer views tilted each way than this is warned about.
MIN_TILTED_VIEWS = 2
#: A view whose RMS error is above this many times the median, and above
#: :data:`BAD_VIEW_MIN_PX`, fits much worse than the rest: it is named in a warning (and
#: :func:`~vision_artic.tracking.calibrate.calibrate_charuco` leaves it out).
BAD_VIEW_FACTOR = 3.0
BAD_VIEW_MIN_PX = 0.5


@dataclass
class ViewReport:
    """One used view of the board.

    Attributes
    ----------
    frame : int
        Frame index in the input.
    rms_px : float
        RMS reprojection error of its corners, pixels.
    n_corners : int
        ChArUco corners seen.
    tilt_deg : float
        Angle between the board's normal and the camera's optical axis, degrees.
    yaw_deg, pitch_deg : float
        The board turned left/right (about the camera's y axis) and up/down (about its x
        axis), degrees; 0 when it faces the camera.
    file : str
        The image file's name for an image folder or glob ("" for a video).
    """

    frame: int
    rms_px: float
    n_corners: int
    tilt_deg: float
    yaw_deg: float
    pitch_deg: float
    file: str = ""

    @property
    def label(self) -> str:
        """How reports name the view: its file's name, else ``frame N``."""
        return self.file or f"frame {self.frame}"


@dataclass
class CoverageReport:
    """What the calibration's views cover.

    Attributes
    ----------
    grid : ndarray of shape (rows, cols), int
        Board corners that fell in each image region (:data:`COVERAGE_GRID`), all views.
    views : list of ViewReport
        The used views, in frame order.
    warnings : list of str
        What is missing and what to film more of (empty when nothing is).
    """

    grid: np.ndarray
    views: list[ViewReport]
    warnings: list[str]

    @property
    def covered_fraction(self) -> float:
        """Fraction of the image regions some board corner reached."""
        return float(np.mean(self.grid > 0))

    def lines(self) -> list[str]:
        """The report as text lines: the coverage map, tilts, per-view errors."""
        rows, cols = self.grid.shape
        out = [f"coverage: board corners reached {int(np.sum(self.grid > 0))} of "
               f"{rows * cols} image regions ({cols}x{rows} grid; # reached, . not):"]
        out += ["  " + "".join("#" if v else "." for v in row) for row in self.grid]
        yaw = [v.yaw_deg for v in self.views]
        pitch = [v.pitch_deg for v in self.views]
        tilt = [v.tilt_deg for v in self.views]
        out.append(f"tilts: left/right {min(yaw):+.0f} to {max(yaw):+.0f} deg, up/down "
                   f"{min(pitch):+.0f} to {max(pitch):+.0f} deg, median tilt "
                   f"{np.median(tilt):.0f} deg")
        out.append("per-view RMS (px): " + ", ".join(f"{v.label} {v.rms_px:.2f}"
                                                      for v in self.views))
        return out


def project_board(intr: CameraIntrinsics, obj: np.ndarray, rvec: np.ndarray,
             tvec: np.ndarray) -> np.ndarray:
    """Pixels (n, 2) of board points ``obj`` (n, 3) [m] seen from the view (rvec, tvec)."""
    R = cv2.Rodrigues(np.asarray(rvec, np.float64).reshape(3))[0]
    p_cam = obj.reshape(-1, 3).astype(np.float64) @ R.T + np.asarray(tvec).reshape(1, 3)
    return intr.project_points(p_cam)


def coverage_report(intr: CameraIntrinsics, obj: list[np.ndarray], img: list[np.ndarray],
                    rvecs, tvecs, frames: list[int], files: list[str] | None = None
                    ) -> CoverageReport:
    """What calibration views cover, with warnings naming what to film more of.

    Parameters
    ----------
    intr : CameraIntrinsics
        The calibration (image size, lens).
    obj, img : list of ndarray
        Per view, the board corners (n_i, 3) in the board frame (metres) and their pixels
        (n_i, 2).
    rvecs, tvecs : sequence of ndarray
        Per view, the board's pose in the camera frame (``cam_T_board`` as a Rodrigues
        vector, radians, and a translation, metres), as the calibration found it.
    frames : list of int
        Per view, its frame index.
    files : list of str or None
        Per view, its image file's name (None for a video's frames).
    """
    cols, rows = COVERAGE_GRID
    grid = np.zeros((rows, cols), int)
    views = []
    names = files if files is not None else [""] * len(frames)
    for o, p, rv, tv, f, name in zip(obj, img, rvecs, tvecs, frames, names, strict=True):
        p = p.reshape(-1, 2)
        gx = np.clip((p[:, 0] / intr.width * cols).astype(int), 0, cols - 1)
        gy = np.clip((p[:, 1] / intr.height * rows).astype(int), 0, rows - 1)
        np.add.at(grid, (gy, gx), 1)
        err = np.linalg.norm(project_board(intr, o, rv, tv) - p, axis=1)
        n = cv2.Rodrigues(np.asarray(rv, np.float64).reshape(3))[0][:, 2]
        n = n if n[2] >= 0 else -n          # the normal pointing away from the camera
        views.append(ViewReport(int(f), float(np.sqrt(np.mean(err ** 2))), len(p),
                                float(np.degrees(np.arccos(np.clip(n[2], -1.0, 1.0)))),
                                float(np.degrees(np.arctan2(n[0], n[2]))),
                                float(np.degrees(np.arctan2(n[1], n[2]))), name))
    views.sort(key=lambda v: v.frame)
    return CoverageReport(grid, views, _coverage_warnings(grid, views))


def _coverage_warnings(grid: np.ndarray, views: list[ViewReport]) -> list[str]:
    rows, cols = grid.shape
    out = []
    corners = {"top-left": grid[0, 0], "top-right": grid[0, -1],
               "bottom-left": grid[-1, 0], "bottom-right": grid[-1, -1]}
    missing = [name for name, v in corners.items() if v == 0]
    if missing:
        out.append(f"no board corner reached the {', '.join(missing)} corner(s) of the image "
                   "(lens distortion is strongest there): film the board near "
                   f"{'them' if len(missing) > 1 else 'it'} too")
    edges = {"top": grid[0, 1:-1], "bottom": grid[-1, 1:-1], "left": grid[1:-1, 0],
             "right": grid[1:-1, -1]}
    empty = [name for name, v in edges.items() if not np.any(v)]
    if empty:
        out.append(f"no board corner reached the {', '.join(empty)} edge(s) of the image: "
                   "move the board along them too")
    for name, key in (("left/right", "yaw_deg"), ("up/down", "pitch_deg")):
        n_tilted = sum(abs(getattr(v, key)) >= TILT_DEG for v in views)
        if n_tilted < MIN_TILTED_VIEWS:
            out.append(f"only {n_tilted} of {len(views)} views turn the board {name} by "
                       f"{TILT_DEG:g} degrees or more: film it turned {name} by 20-45 degrees "
                       "too (the focal length needs tilted views)")
    med = float(np.median([v.rms_px for v in views]))
    bad = [v for v in views if v.rms_px > max(BAD_VIEW_FACTOR * med, BAD_VIEW_MIN_PX)]
    if bad:
        out.append("views fitting worse than the rest (blurred, or a bent board?): "
                   + ", ".join(f"{v.label} {v.rms_px:.2f} px" for v in bad)
                   + f" against a median {med:.2f} px; film those positions again, slower")
    return out
