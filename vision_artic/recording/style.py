"""How things look in a recording: colours, axis lengths and labels of markers and parts."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

#: Length of the axes drawn at a marker, a part and a ghost pose of a link model, metres.
MARKER_AXIS_M = 0.03
PART_AXIS_M = 0.06
GHOST_AXIS_M = 0.025
#: A ghost pose's axes are this fraction of the link's size (the extent of its child's
#: poses and their distance from the parent), between GHOST_AXIS_M and MAX_GHOST_AXIS_M.
GHOST_AXIS_PER_SIZE = 0.07
MAX_GHOST_AXIS_M = 0.25
#: A part label lists its markers when it has at most this many, else counts them.
LABEL_MARKERS = 3

# tab10 brightened: each colour reads on the 3D view's dark background and over a grey
# or dark video frame (tab10's dark blue vanished on a grey floor); as RGB
PALETTE = np.array([
    [70, 170, 255], [255, 140, 30], [70, 220, 70], [255, 95, 95], [190, 140, 255],
    [255, 230, 40], [255, 120, 210], [0, 230, 230], [200, 240, 80], [255, 255, 255],
], dtype=np.uint8)

#: Colour of a part without markers (the static camera, the tracks' fixed frame).
FIXED_FRAME_COLOUR = [230, 230, 230, 255]

# the colour of each candidate kind in the cost plots is its family's
# (LinkModel.colour / cost_colour)


def color_of(index: int, alpha: int = 255) -> list[int]:
    """RGBA colour of group/part number ``index`` (tab10, cycling)."""
    return [*map(int, PALETTE[index % len(PALETTE)]), alpha]


def part_colours(part_ids: Sequence[str], markers: Mapping[str, Sequence[int]]
                 ) -> dict[str, list[int]]:
    """RGBA colour of each part: the parts with markers take the palette in order (as
    their markers' groups do); a part without markers (``camera``) is light grey."""
    out: dict[str, list[int]] = {}
    index = 0
    for pid in part_ids:
        if markers.get(pid):
            out[pid] = color_of(index)
            index += 1
        else:
            out[pid] = list(FIXED_FRAME_COLOUR)
    return out


def marker_label(marker: int, names: Mapping[int, str]) -> str:
    """``"3"``, or ``"3 door"`` when the marker's body has a name."""
    name = names.get(int(marker))
    return f"{int(marker)} {name}" if name else str(int(marker))


def part_label(part: str, markers: Sequence[int] | None, names: Mapping[str, str]) -> str:
    """A short label: ``"p0 [1, 2]"``, ``"p0 door [1, 2]"`` with a name, ``"p0 (18
    markers)"`` beyond :data:`LABEL_MARKERS` markers (the summary lists them all),
    ``"camera"`` without markers."""
    name = names.get(part)
    head = f"{part} {name}" if name else part
    if not markers:
        return head
    if len(markers) > LABEL_MARKERS:
        return f"{head} ({len(markers)} markers)"
    return f"{head} {list(markers)}"


def ghost_axis_length(child_positions: np.ndarray) -> float:
    """Axis length (metres) of a link's ghost poses, scaled to the link: the extent of
    its child's positions (n, 3) in the parent frame and their distance from the parent's
    origin, times :data:`GHOST_AXIS_PER_SIZE`, kept within GHOST_AXIS_M ..
    MAX_GHOST_AXIS_M."""
    p = np.asarray(child_positions, dtype=np.float64).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) == 0:
        return GHOST_AXIS_M
    size = max(float(np.linalg.norm(np.ptp(p, axis=0))),
               float(np.median(np.linalg.norm(p, axis=1))))
    return float(np.clip(GHOST_AXIS_PER_SIZE * size, GHOST_AXIS_M, MAX_GHOST_AXIS_M))
