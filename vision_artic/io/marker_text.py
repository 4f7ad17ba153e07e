"""The text syntax of marker ids (``0-3,7``) and per-marker sizes (``3=0.05,7=0.1``),
read from command-line options and from the batch list file's ``marker-sizes=`` key."""

from __future__ import annotations

import math

from vision_artic.errors import VisionArticError


def parse_ids(text: str, name: str = "ids") -> list[int]:
    """Marker ids from an option's text: ``"0-3,7"`` -> ``[0, 1, 2, 3, 7]`` (ranges
    inclusive, order kept, duplicates dropped); :class:`VisionArticError` naming ``name``
    (where the text came from) if malformed."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if not part:
                continue
            if "-" in part:
                a, b = (int(v) for v in part.split("-"))
                if b < a:
                    raise ValueError
                out.extend(range(a, b + 1))
            else:
                out.append(int(part))
    except ValueError:
        raise VisionArticError(f"{name}: cannot read {text!r}; write e.g. 0-7 or 0,3,10-12"
                               ) from None
    return list(dict.fromkeys(out))


def parse_marker_sizes(text: str | None, name: str = "marker sizes") -> dict[int, float]:
    """Per-marker sides from an option's text: ``"3=0.05,7=0.1"`` -> ``{3: 0.05, 7: 0.1}``
    (metres); :class:`VisionArticError` naming ``name`` if malformed, not positive or not
    finite."""
    out: dict[int, float] = {}
    if not text:
        return out
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        try:
            k, v = item.split("=")
            out[int(k)] = float(v)
        except ValueError:
            raise VisionArticError(
                f"{name}: cannot read {item!r}; write ID=METRES,... e.g. 3=0.05"
            ) from None
        if not (out[int(k)] > 0 and math.isfinite(out[int(k)])):
            raise VisionArticError(
                f"{name}: size of id {k} must be a positive number of metres, "
                f"got {v.strip()!r}")
    return out
