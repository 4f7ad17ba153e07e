"""Camera calibration files: OpenCV YAML (contract: calib/*.yaml), OpenCV XML, ROS camera_info.

The kind of file is found from its content, whatever its extension:

- **OpenCV FileStorage YAML or XML**: ``image_width``, ``image_height``, ``camera_matrix``
  and ``distortion_coefficients`` as ``opencv-matrix`` nodes, optional ``rms``; the lens
  model is ``distortion_model`` (as in ROS) when present, else fisheye when
  ``fisheye_model`` (OpenCV's calibration sample) is non-zero, else pinhole.
- **ROS camera_info YAML** (as written by ROS ``camera_calibration``): the same keys with
  ``camera_matrix: {rows, cols, data}`` and ``distortion_coefficients: {rows, cols,
  data}``, ``distortion_model`` ``plumb_bob``, ``rational_polynomial`` or ``equidistant``
  (missing: ``plumb_bob``); ``camera_name``, ``rectification_matrix`` and
  ``projection_matrix`` are not needed (they describe the rectified image, K and the
  distortion describe the image as recorded).

Both are read with ``cv2.FileStorage`` (its map API for the ROS layout, whose matrices
have no ``dt`` and make ``FileNode.mat()`` fail), after
:func:`~vision_artic.io.calibration_text.check_calibration_text` has checked the text
(FileStorage raises ``cv2.error`` or crashes on some damaged files).
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from vision_artic.core.camera import CameraIntrinsics
from vision_artic.errors import VisionArticError
from vision_artic.io.atomic import atomic_path
from vision_artic.io.calibration_text import check_calibration_text

#: ``distortion_model`` values (ROS's names, and OpenCV's ``fisheye``) to lens models.
DISTORTION_MODELS = {"plumb_bob": "pinhole", "rational_polynomial": "pinhole",
                     "equidistant": "fisheye", "fisheye": "fisheye"}

#: What ``write_calibration`` writes as ``distortion_model`` for a fisheye camera.
FISHEYE_DISTORTION_MODEL = "equidistant"

#: Calibration files are small; anything larger is not one (e.g. a video given by mistake).
MAX_CALIBRATION_BYTES = 10_000_000


def read_calibration(path: str | os.PathLike) -> CameraIntrinsics:
    """Read a calibration file of any supported kind (see the module docstring).

    Raises
    ------
    VisionArticError
        One line naming the file and what is wrong: not found, not readable, a required
        key missing (``image_width``, ``image_height``, ``camera_matrix``,
        ``distortion_coefficients``, or a matrix's ``data``), or values that cannot be
        a camera (K not 3x3, focal lengths not positive, wrong number of coefficients).
    """
    path = Path(path)
    if not path.is_file():
        raise VisionArticError(f"{path}: calibration file not found")
    text = _read_text(path)
    is_xml = text.lstrip("\ufeff \t\r\n").startswith("<")
    kind = "OpenCV XML" if is_xml else "YAML"
    fmt = cv2.FILE_STORAGE_FORMAT_XML if is_xml else cv2.FILE_STORAGE_FORMAT_YAML
    check_calibration_text(text, path, is_xml)
    try:
        fs = cv2.FileStorage(text, cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_MEMORY | fmt)
    except (cv2.error, SystemError) as exc:  # OpenCV 5.1 raises SystemError on a parse error
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else "parse error"
        raise VisionArticError(f"{path}: not a readable {kind} calibration ({msg})") from None
    try:
        if not fs.isOpened() or not fs.root().isMap():
            raise VisionArticError(f"{path}: not a readable {kind} calibration")
        K_node = fs.getNode("camera_matrix")
        if K_node.empty():
            raise VisionArticError(
                f"{path}: camera_matrix missing (not a calibration file?)")
        if not is_xml:
            ros = K_node.isMap() and "dt" not in K_node.keys()
            kind = "ROS camera_info YAML" if ros else "OpenCV YAML"
        K = _matrix(K_node, "camera_matrix", path)
        D = _matrix(_required(fs, "distortion_coefficients", path, kind),
                    "distortion_coefficients", path)
        w = _size(fs, "image_width", path, kind)
        h = _size(fs, "image_height", path, kind)
        model = _lens_model(fs, path)
        rms_node = fs.getNode("rms")
        rms = None if rms_node.empty() else float(rms_node.real())
    except cv2.error as exc:  # what the text check let through
        raise VisionArticError(f"{path}: not a readable {kind} calibration "
                               f"({_cv_message(exc)})") from None
    finally:
        fs.release()
    if K.size != 9:
        raise VisionArticError(f"{path}: camera_matrix must be 3x3, got {K.size} values")
    K = K.reshape(3, 3)
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(D))):
        raise VisionArticError(f"{path}: camera_matrix or distortion_coefficients not finite")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise VisionArticError(f"{path}: focal lengths must be positive, got {K[0, 0]}, {K[1, 1]}")
    try:
        return CameraIntrinsics(K, D.reshape(-1), w, h, rms, model=model)
    except VisionArticError as exc:
        raise VisionArticError(f"{path}: {exc}") from None


def write_calibration(path: str | os.PathLike, cam: CameraIntrinsics) -> None:
    """Write ``cam`` as OpenCV FileStorage YAML, atomically.

    A fisheye camera also gets ``distortion_model: equidistant`` (ROS's name), so that
    :func:`read_calibration` gives the same camera back.
    """
    with atomic_path(path, suffix=".yaml") as tmp:
        fs = cv2.FileStorage(str(tmp), cv2.FILE_STORAGE_WRITE)
        fs.write("image_width", int(cam.width))
        fs.write("image_height", int(cam.height))
        fs.write("camera_matrix", cam.camera_matrix)
        fs.write("distortion_coefficients", cam.dist_coeffs.reshape(1, -1))
        if cam.is_fisheye:
            fs.write("distortion_model", FISHEYE_DISTORTION_MODEL)
        if cam.rms is not None:
            fs.write("rms", float(cam.rms))
        for k, v in cam.extra.items():
            fs.write(k, float(v))
        fs.release()


def _cv_message(exc: cv2.error) -> str:
    """OpenCV's own words from a ``cv2.error`` (``(-215) ... in function ...``), short."""
    text = str(exc).strip().splitlines()
    return (text[-1] if text else "OpenCV error")[:200]


def _read_text(path: Path) -> str:
    """The file as text; :class:`VisionArticError` when it cannot be a calibration file."""
    if path.stat().st_size > MAX_CALIBRATION_BYTES:
        raise VisionArticError(f"{path}: {path.stat().st_size} bytes: too large to be a "
                               "calibration file (a video or image given as the calibration?)")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        text = "\0"
    if "\0" in text:
        raise VisionArticError(f"{path}: not a readable calibration (binary, not YAML or XML)")
    return text


def _required(fs: cv2.FileStorage, key: str, path: Path, kind: str) -> cv2.FileNode:
    node = fs.getNode(key)
    if node.empty():
        raise VisionArticError(f"{path}: {key} missing ({kind} calibration)")
    return node


def _size(fs: cv2.FileStorage, key: str, path: Path, kind: str) -> int:
    """A positive whole number of pixels."""
    node = fs.getNode(key)
    if node.empty():
        raise VisionArticError(
            f"{path}: {key} missing ({kind} calibration); add image_width and image_height, "
            "the size in pixels of the images it was calibrated on")
    v = node.real() if node.isInt() or node.isReal() else float("nan")
    if not (v > 0 and v == int(v)):
        raise VisionArticError(f"{path}: {key} must be a positive whole number of pixels")
    return int(v)


def _matrix(node: cv2.FileNode, key: str, path: Path) -> np.ndarray:
    """An ``opencv-matrix`` node, or a ROS ``{rows, cols, data}`` map, as an array."""
    if node.isMap() and "dt" in node.keys():
        m = node.mat()
        if m is None:
            raise VisionArticError(f"{path}: {key} is not a readable matrix")
        return np.asarray(m, dtype=np.float64)
    if not node.isMap():
        raise VisionArticError(f"{path}: {key} must be a matrix (rows, cols, data)")
    data = node.getNode("data")
    if data.empty():
        raise VisionArticError(f"{path}: {key}.data missing")
    if not data.isSeq() or not all(data.at(i).isInt() or data.at(i).isReal()
                                   for i in range(data.size())):
        raise VisionArticError(f"{path}: {key}.data must be a list of numbers")
    values = np.array([data.at(i).real() for i in range(data.size())], dtype=np.float64)
    rows, cols = node.getNode("rows"), node.getNode("cols")
    if rows.empty() or cols.empty():
        return values
    shape = (int(rows.real()), int(cols.real()))
    # ROS writers are known to write cols: 5 whatever the count: then trust data
    return values.reshape(shape) if shape[0] * shape[1] == len(values) else values


def _lens_model(fs: cv2.FileStorage, path: Path) -> str:
    node = fs.getNode("distortion_model")
    if not node.empty():
        raw = node.string() if node.isString() else str(node.real())
        name = raw.strip().lower()
        if name not in DISTORTION_MODELS:
            raise VisionArticError(
                f"{path}: distortion_model {raw!r} not supported; "
                f"use one of {', '.join(DISTORTION_MODELS)}")
        return DISTORTION_MODELS[name]
    flag = fs.getNode("fisheye_model")
    return "fisheye" if not flag.empty() and flag.real() != 0 else "pinhole"
