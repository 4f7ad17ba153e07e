"""One printed page as a bilevel raster at an exact resolution.

Page coordinates are metres from the page's top-left corner, x right, y down. A length of
``L`` metres is ``L * dpi / 0.0254`` pixels; an edge at ``x`` metres falls on the pixel
boundary ``round(x * px_per_m)``, so every drawn square is within half a pixel of its
true place and size whatever the resolution. Marker modules are drawn the same way, one
rectangle per module between rounded edges, so a marker's black square is ``side``
metres across on paper within half a pixel.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from PIL import Image, ImageDraw, ImageFont

#: Metres per inch.
INCH_M = 0.0254
#: Metres per typographic point (1/72 inch).
POINT_M = INCH_M / 72.0


@lru_cache(maxsize=32)
def font(size_px: int) -> ImageFont.FreeTypeFont:
    """Pillow's built-in scalable font at ``size_px`` pixels (em height)."""
    return ImageFont.load_default(size=max(int(size_px), 1))


class Page:
    """A white page of ``paper_m`` (width, height) metres rasterised at ``dpi``.

    The raster is ``round(width * px_per_m)`` by ``round(height * px_per_m)`` pixels;
    :meth:`image` gives it as a Pillow mode ``"1"`` image (black and white only).
    """

    def __init__(self, paper_m: tuple[float, float], dpi: float) -> None:
        self.dpi = float(dpi)
        self.px_per_m = self.dpi / INCH_M
        self.paper_m = (float(paper_m[0]), float(paper_m[1]))
        w, h = (int(round(v * self.px_per_m)) for v in self.paper_m)
        self.pixels = np.full((h, w), 255, np.uint8)
        self._text: list[tuple[float, float, str, float, str]] = []

    def px(self, metres: float) -> int:
        """The pixel boundary nearest to ``metres`` from the page's edge."""
        return int(round(metres * self.px_per_m))

    def fill(self, x_m: float, y_m: float, w_m: float, h_m: float, value: int = 0) -> None:
        """Fill the rectangle with top-left ``(x_m, y_m)`` and size ``(w_m, h_m)``, metres."""
        x0, y0 = self.px(x_m), self.px(y_m)
        x1, y1 = self.px(x_m + w_m), self.px(y_m + h_m)
        self.pixels[y0:y1, x0:x1] = value

    def modules(self, bits: np.ndarray, x_m: float, y_m: float, side_m: float) -> None:
        """Draw a square grid of modules (``bits``: (n, n) uint8, 0 black, 255 white) with
        its top-left corner at ``(x_m, y_m)`` and ``side_m`` metres across."""
        n = bits.shape[0]
        edges = np.arange(n + 1) * (side_m / n)
        xs = np.round((x_m + edges) * self.px_per_m).astype(int)
        ys = np.round((y_m + edges) * self.px_per_m).astype(int)
        block = np.repeat(np.repeat(bits, np.diff(ys), axis=0), np.diff(xs), axis=1)
        self.pixels[ys[0]:ys[-1], xs[0]:xs[-1]] = block

    def text(self, x_m: float, y_m: float, line: str, size_m: float,
             anchor: str = "la") -> None:
        """Write ``line`` with its anchor (Pillow's anchors, default left-ascender) at
        ``(x_m, y_m)``, ``size_m`` metres high (em)."""
        self._text.append((x_m, y_m, line, size_m, anchor))

    def text_width_m(self, line: str, size_m: float) -> float:
        """Width of ``line`` written ``size_m`` metres high, metres."""
        return font(self.px(size_m)).getlength(line) / self.px_per_m

    def scale_bar(self, x_m: float, y_m: float, length_m: float, size_m: float) -> None:
        """A bar ``length_m`` long (top-left at ``(x_m, y_m)``) with a tick every 10 mm and
        its length written below it, for the user to measure after printing."""
        thick = 0.0015
        self.fill(x_m, y_m, length_m, thick)
        n = int(round(length_m / 0.01))
        for k in range(n + 1):
            tick = 0.003 if k in (0, n) or k % 5 == 0 else 0.002
            self.fill(x_m + k * length_m / n - 0.00015, y_m - tick, 0.0003, tick)
        self.text(x_m + length_m / 2, y_m + thick + 0.0008,
                  f"{length_m * 1000:g} mm: measure this bar after printing", size_m, "ma")

    def image(self) -> Image.Image:
        """The page as a Pillow mode ``"1"`` image, text drawn (threshold at mid-gray)."""
        img = Image.fromarray(self.pixels)
        draw = ImageDraw.Draw(img)
        for x_m, y_m, line, size_m, anchor in self._text:
            draw.text((x_m * self.px_per_m, y_m * self.px_per_m), line, fill=0,
                      font=font(self.px(size_m)), anchor=anchor)
        return img.point(lambda v: 255 if v >= 128 else 0, mode="1")
