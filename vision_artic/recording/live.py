"""The live recording stream: where it goes (a viewer) and what a frame or a model adds.

Paths and timelines are the saved recording's (:mod:`vision_artic.recording.schema`), so
the viewer shows the live run with the stored blueprint's layout: the camera image
(JPEG, one per frame) with the detections, each marker's provisional pose
``cam_T_marker`` (the lower-reprojection-error solution; the final tracks resolve the
ambiguity along each track), and each new model at the frame it was learned up to
(:func:`vision_artic.recording.model.log_model`: summary, graph, link drawings, costs).
"""

from __future__ import annotations

import logging
import os
import sys
from urllib.parse import quote

import cv2
import numpy as np
import rerun as rr

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.core.model import KinematicModel
from vision_artic.core.process_config import VIEWER_MODES
from vision_artic.errors import VisionArticError
from vision_artic.recording import schema
from vision_artic.recording.blueprint import blueprint
from vision_artic.recording.model import log_model
from vision_artic.recording.stream import Clock
from vision_artic.recording.style import MARKER_AXIS_M, color_of
from vision_artic.recording.tracks import log_camera, marker_group_index
from vision_artic.tracking.detector import Detections

log = logging.getLogger(__name__)

#: JPEG quality of the images sent to the viewer (0-100).
JPEG_QUALITY = 75
#: Port of the web viewer (``serve-web``).
WEB_PORT = 9090


def has_display() -> bool:
    """A native viewer window can open: macOS, Windows, or an X11 / Wayland display."""
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def check_viewer(mode: str, url: str | None = None) -> None:
    """VisionArticError (one line) unless ``mode`` is one of :data:`VIEWER_MODES` and
    ``connect`` comes with a gRPC ``url``."""
    if mode not in VIEWER_MODES:
        raise VisionArticError(f"viewer must be one of {', '.join(VIEWER_MODES)}, got {mode!r}")
    if mode == "connect" and not url:
        raise VisionArticError("viewer 'connect' needs a viewer's gRPC URL, e.g. "
                               "rerun+http://127.0.0.1:9876/proxy")


def open_viewer_stream(mode: str, url: str | None = None) -> rr.RecordingStream | None:
    """A recording stream sending to the viewer of ``mode`` (see :data:`VIEWER_MODES`);
    None when the stream goes nowhere (no display with ``auto``, or ``none``)."""
    check_viewer(mode, url)
    if mode == "auto":
        mode = "spawn" if has_display() else "none"
    if mode == "none":
        return None
    rec = rr.RecordingStream(schema.APP_ID)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    bp = blueprint(has_camera=True, has_model=True)
    if mode == "connect":
        rec.set_sinks(rr.GrpcSink(url), default_blueprint=bp)
    elif mode == "spawn":
        rec.spawn(default_blueprint=bp)
    else:
        grpc_url = rec.serve_grpc(default_blueprint=bp)
        rr.serve_web_viewer(web_port=WEB_PORT, open_browser=False, connect_to=grpc_url)
        print(f"live: web viewer at http://localhost:{WEB_PORT}/?url={quote(grpc_url, safe='')}",
              file=sys.stderr)
    return rec


class LiveStream:
    """Per-frame and per-model logging of a live run into ``rec``.

    Parameters
    ----------
    rec : rr.RecordingStream
        The stream (see :func:`open_viewer_stream`).
    intrinsics : CameraIntrinsics
        The camera: pinhole at ``camera/image``.
    """

    def __init__(self, rec: rr.RecordingStream, intrinsics: CameraIntrinsics) -> None:
        self.rec = rec
        log_camera(rec, intrinsics)
        self._shown: set[int] = set()
        self._colour: dict[int, int] = {}
        self._groups: list[list[int]] | None = None
        self._links: dict[str, int | None] = {}  # link name -> its parent part's frame marker
        self._previous: dict[str, str] = {}

    def _set_time(self, frame: int, t: float) -> None:
        self.rec.set_time(schema.FRAME_TIMELINE, sequence=int(frame))
        self.rec.set_time(schema.TIME_TIMELINE, duration=float(t))

    def _colour_of(self, marker: int) -> list[int]:
        if marker not in self._colour:
            self._colour = marker_group_index(sorted(set(self._colour) | {marker}),
                                              self._groups)
        return color_of(self._colour[marker])

    def log_poses(self, frame: int, t: float, detections: Detections,
                  poses: dict[int, np.ndarray]) -> None:
        """Frame ``frame`` (time ``t``, seconds): the detections' quads and the markers'
        provisional poses (``cam_T_marker`` (4, 4), metres); markers not seen any more are
        cleared, link drawings follow their parent part's frame marker."""
        rec = self.rec
        self._set_time(frame, t)
        for m, T in sorted(poses.items()):
            rec.log(schema.marker_path(m),
                    rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]),
                    rr.TransformAxes3D(axis_length=MARKER_AXIS_M),
                    rr.Points3D([[0.0, 0.0, 0.0]], colors=[self._colour_of(m)],
                                labels=[str(m)], radii=-3.0))
        for m in sorted(self._shown - set(poses)):
            rec.log(schema.marker_path(m), rr.Clear(recursive=False))
        self._shown = set(poses)
        for name, marker in self._links.items():
            if marker is not None and marker in poses:
                T = poses[marker]
                rec.log(schema.link_path(name),
                        rr.Transform3D(translation=T[:3, 3], mat3x3=T[:3, :3]))
        quads = [np.vstack([c, c[:1]]) for c in detections.corners]
        rgba = [self._colour_of(int(m)) for m in detections.ids]
        rec.log(schema.DETECTIONS, rr.LineStrips2D(quads, colors=rgba or None,
                                                   labels=[str(int(m)) for m in detections.ids],
                                                   radii=-1.5))

    def log_image(self, frame: int, t: float, image: np.ndarray) -> None:
        """The camera image of frame ``frame`` (BGR), JPEG-compressed."""
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        if not ok:
            return
        self._set_time(frame, t)
        self.rec.log(schema.IMAGE, rr.EncodedImage(contents=jpeg.tobytes(),
                                                   media_type="image/jpeg"))

    def log_model(self, frame: int, t: float, model: KinematicModel) -> None:
        """A model learned on the frames up to ``frame`` (time ``t``, seconds)."""
        self._previous = log_model(self.rec, model, None, frame=frame, clock=Clock({frame: t}),
                                   previous=self._previous,
                                   title=f"Kinematic model (frames 0-{frame}, live)")
        self._groups = [list(model.markers[p]) for p in model.parts]
        self._colour = marker_group_index(sorted(self._colour), self._groups)
        self._links = {}
        for lk in model.links:
            markers = sorted(int(m) for m in model.markers.get(lk.parent, []))
            self._links[lk.name] = markers[0] if markers else None
            if not markers:  # a static camera's part: the camera frame itself
                self._set_time(frame, t)
                self.rec.log(schema.link_path(lk.name), rr.Transform3D())

    def close(self) -> None:
        """Send what is buffered and disconnect."""
        self.rec.flush()
        self.rec.disconnect()
