"""What surrounds the rendered objects: a textured background and a lighting field."""

from __future__ import annotations

import cv2
import numpy as np


def textured_background(width: int, height: int, seed: int = 0,
                        base_bgr: tuple[int, int, int] = (150, 160, 165)) -> np.ndarray:
    """A seeded, low-contrast textured background (height, width, 3) uint8.

    Smooth noise at two scales plus a few soft-edged rectangles and lines (clutter with
    edges, as a room has), never darker than a mid-gray nor saturated.
    """
    rng = np.random.default_rng([int(seed), 7919])
    img = np.empty((height, width, 3), np.float32)
    img[:] = np.asarray(base_bgr, np.float32)
    for cells, amp, chroma in ((6, 22.0, 5.0), (40, 8.0, 2.0)):
        gw, gh = max(2, cells), max(2, int(round(cells * height / max(width, 1))))
        lum = rng.normal(0.0, amp, (gh, gw, 1))
        col = rng.normal(0.0, chroma, (gh, gw, 3))
        field_ = (lum + col).astype(np.float32)
        img += cv2.resize(field_, (width, height), interpolation=cv2.INTER_CUBIC)
    for _ in range(14):
        gray = rng.uniform(70, 220)
        c = tuple(float(gray + v) for v in rng.normal(0, 12, 3))
        x0, y0 = int(rng.uniform(0, width)), int(rng.uniform(0, height))
        if rng.uniform() < 0.6:
            x1 = x0 + int(rng.uniform(0.05, 0.3) * width)
            y1 = y0 + int(rng.uniform(0.05, 0.3) * height)
            layer = img.copy()
            cv2.rectangle(layer, (x0, y0), (x1, y1), c, -1, cv2.LINE_AA)
            img = cv2.addWeighted(img, 0.7, layer, 0.3, 0)
        else:
            x1, y1 = int(rng.uniform(0, width)), int(rng.uniform(0, height))
            cv2.line(img, (x0, y0), (x1, y1), c, max(1, int(0.004 * width)), cv2.LINE_AA)
    return np.clip(img, 40, 235).astype(np.uint8)


def lighting_field(width: int, height: int, rng: np.random.Generator,
                   strength: float = 1.0) -> np.ndarray:
    """A smooth multiplicative lighting field (height, width) float32 around 1.

    A random linear gradient (up to +-12% across the image) times a vignetting that
    darkens the corners by about 15%, both scaled by ``strength`` (0: flat).
    """
    x = (np.arange(width, dtype=np.float32) / max(width - 1, 1) - 0.5)[None, :]
    y = (np.arange(height, dtype=np.float32) / max(height - 1, 1) - 0.5)[:, None]
    gx, gy = rng.uniform(-0.12, 0.12, 2)
    r2 = (x * x + (y * height / width) ** 2) / (0.25 + 0.25 * (height / width) ** 2)
    f = (1.0 + gx * x * 2 + gy * y * 2) * (1.0 - 0.15 * r2)
    return (1.0 + strength * (f - 1.0)).astype(np.float32)
