"""How things look in a recording: colours, axis lengths and labels of markers and parts."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

#: Length of the axes drawn at a marker, a part and a ghost pose of a link model, metres.
MARKER_AXIS_M = 0.03
PART_AXIS_M = 0.06
GHOST_AXIS_M = 0.025

# tab10, as RGB
PALETTE = np.array([
    [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
    [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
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
    """``"p0 [1, 2]"``, ``"p0 door [1, 2]"`` with a name, ``"camera"`` without markers."""
    name = names.get(part)
    head = f"{part} {name}" if name else part
    return f"{head} {list(markers)}" if markers else head
