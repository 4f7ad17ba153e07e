"""Readers of option texts shared by several subcommands (and the batch list file's
``marker-sizes=`` key): marker ids and per-marker sizes."""

from __future__ import annotations

import math

from vision_artic.errors import VisionArticError


def parse_ids(text: str) -> list[int]:
    """Marker ids from an option's text: ``"0-3,7"`` -> ``[0, 1, 2, 3, 7]`` (ranges
    inclusive, order kept, duplicates dropped); :class:`VisionArticError` if malformed."""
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
        raise VisionArticError(f"--ids: cannot read {text!r}; write e.g. 0-7 or 0,3,10-12"
                               ) from None
    return list(dict.fromkeys(out))


def parse_marker_sizes(text: str | None) -> dict[int, float]:
    """Per-marker sides from an option's text: ``"3=0.05,7=0.1"`` -> ``{3: 0.05, 7: 0.1}``
    (metres); :class:`VisionArticError` if malformed, not positive or not finite."""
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
                f"--marker-sizes: cannot read {item!r}; write ID=METRES,... e.g. 3=0.05"
            ) from None
        if not (out[int(k)] > 0 and math.isfinite(out[int(k)])):
            raise VisionArticError(
                f"--marker-sizes: size of id {k} must be a positive number of metres, "
                f"got {v.strip()!r}")
    return out
