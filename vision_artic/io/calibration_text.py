"""The text of a calibration file checked before OpenCV's ``FileStorage`` parses it.

``FileStorage`` raises plain ``cv2.error`` on a matrix whose ``data`` holds a non-number
or the wrong count, and once in a few hundred damaged files dies with SIGSEGV, which no
``try`` catches (TOOLCHAIN.md). So the text is parsed first by a YAML parser (PyYAML) or
an XML parser (the standard library's), and every ``opencv-matrix`` node's ``rows``,
``cols``, ``dt`` and ``data`` checked: only a file whose structure OpenCV reads safely
reaches it.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import yaml

from vision_artic.errors import VisionArticError

#: OpenCV's element type letters (``dt``), optionally after a channel count (``3d``).
_DT = re.compile(r"^\s*([1-9][0-9]?)?\s*([ucwsifdh])\s*$")
#: Largest ``rows * cols * channels`` a calibration matrix may declare.
MAX_MATRIX_ELEMENTS = 10_000
#: The tag prefix of OpenCV's matrix nodes as PyYAML spells ``!!opencv-...``.
_OPENCV_TAG = "tag:yaml.org,2002:opencv-"


class _OpenCVNode(dict):
    """A YAML mapping that carried an ``!!opencv-...`` tag (``tag`` its suffix)."""

    tag = ""


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader that also reads OpenCV's ``!!opencv-matrix`` nodes as maps."""


def _opencv_node(loader: _Loader, suffix: str, node: yaml.Node) -> _OpenCVNode:
    if not isinstance(node, yaml.MappingNode):
        raise yaml.constructor.ConstructorError(
            None, None, f"!!opencv-{suffix} must be a map (rows, cols, dt, data)",
            node.start_mark)
    out = _OpenCVNode(loader.construct_mapping(node, deep=True))
    out.tag = suffix
    return out


_Loader.add_multi_constructor(_OPENCV_TAG, _opencv_node)


def check_calibration_text(text: str, path: Path, is_xml: bool) -> None:
    """Refuse a calibration text OpenCV's FileStorage must not parse.

    Raises
    ------
    VisionArticError
        ``path`` and what is wrong: not parseable YAML / XML (with the line), not a map at
        the top, or an ``opencv-matrix`` node whose ``rows``, ``cols``, ``dt`` or ``data``
        (a list of ``rows * cols * channels`` numbers) is wrong.
    """
    if is_xml:
        _check_xml(text, path)
    else:
        _check_yaml(text, path)


def _check_yaml(text: str, path: Path) -> None:
    body = text.lstrip("\ufeff")
    first, _, rest = body.partition("\n")
    if first.startswith("%YAML"):  # OpenCV writes "%YAML:1.0", which PyYAML refuses
        body = "\n" + rest  # keep the line numbers
    try:
        docs = [d for d in yaml.load_all(body, Loader=_Loader) if d is not None]
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or "parse error"
        raise VisionArticError(
            f"{path}: not a readable YAML calibration ({where}{problem})") from None
    except (ValueError, TypeError, RecursionError):  # e.g. a timestamp PyYAML cannot build
        raise VisionArticError(f"{path}: not a readable YAML calibration") from None
    if len(docs) != 1 or not isinstance(docs[0], dict):
        raise VisionArticError(
            f"{path}: not a readable calibration: the YAML must be one map of keys "
            "(image_width, image_height, camera_matrix, distortion_coefficients)")
    for key, value in docs[0].items():
        if not isinstance(key, str):
            raise VisionArticError(f"{path}: key {key!r} is not a name")
        for name, node in _yaml_matrices(key, value):
            _check_matrix(path, name, node.get("rows"), node.get("cols"), node.get("dt"),
                          node.get("data"), node.tag)


def _yaml_matrices(name: str, value: object) -> Iterator[tuple[str, _OpenCVNode]]:
    """Every ``!!opencv-...`` node under ``value`` with its key path."""
    if isinstance(value, _OpenCVNode):
        yield name, value
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from _yaml_matrices(f"{name}.{k}", v)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            yield from _yaml_matrices(f"{name}[{i}]", v)


def _check_xml(text: str, path: Path) -> None:
    try:
        root = ET.fromstring(text.lstrip("\ufeff \t\r\n"))
    except ET.ParseError as exc:
        line = exc.position[0] if getattr(exc, "position", None) else None
        where = f"line {line}" if line else "parse error"
        raise VisionArticError(f"{path}: not a readable OpenCV XML calibration ({where})"
                               ) from None
    if root.tag != "opencv_storage":
        raise VisionArticError(f"{path}: not an OpenCV XML calibration (root element "
                               f"<{root.tag}>, expected <opencv_storage>)")
    for el in root.iter():
        type_id = el.get("type_id", "")
        if not type_id.startswith("opencv-"):
            continue

        def child(tag: str, el: ET.Element = el) -> object:
            c = el.find(tag)
            return None if c is None else (c.text or "").strip()

        data = child("data")
        values = None if data is None else data.split()
        rows, cols = _xml_int(child("rows")), _xml_int(child("cols"))
        _check_matrix(path, el.tag, rows, cols, child("dt"), values, type_id[len("opencv-"):])


def _xml_int(text: object) -> object:
    try:
        return int(str(text))
    except ValueError:
        return text


def _check_matrix(path: Path, name: str, rows: object, cols: object, dt: object,
                  data: object, tag: str) -> None:
    def bad(what: str) -> VisionArticError:
        return VisionArticError(f"{path}: {name}: {what}")

    if tag != "matrix":
        raise bad(f"opencv-{tag} is not a calibration matrix (use opencv-matrix)")
    for key, v in (("rows", rows), ("cols", cols)):
        if not isinstance(v, int) or isinstance(v, bool) or v < 1:
            raise bad(f"'{key}' must be a positive whole number, got {v!r}")
    m = _DT.match(dt) if isinstance(dt, str) else None
    if m is None:
        raise bad(f"'dt' must be an OpenCV element type such as d or f, got {dt!r}")
    channels = int(m.group(1) or 1)
    n = rows * cols * channels
    if n > MAX_MATRIX_ELEMENTS:
        raise bad(f"{rows}x{cols} is too large for a calibration matrix")
    if not isinstance(data, list):
        raise bad("'data' must be a list of numbers")
    if len(data) != n:
        raise bad(f"'data' holds {len(data)} values, rows x cols is {n}")
    for i, v in enumerate(data):
        if not _is_number(v):
            raise bad(f"'data' value {i + 1} is not a number: {v!r}")


def _is_number(v: object) -> bool:
    if isinstance(v, bool):
        return False
    if isinstance(v, int):
        return abs(v) < 2 ** 63
    if isinstance(v, float):
        return True
    if isinstance(v, str):  # what PyYAML leaves as text: 1e-3, .Nan (OpenCV's NaN)
        if v.strip().lower().lstrip("+-") in (".nan", ".inf"):
            return True
        try:
            float(v)
        except ValueError:
            return False
        return True
    return False
