"""What is drawn over the GL picture: the caption (glyphs cached), its text, and the paths' polylines."""

from __future__ import annotations

import numpy as np


def _polyline(points: np.ndarray, max_segments: int) -> np.ndarray:
    """At most ``max_segments + 1`` points of a path, evenly picked (first and last kept)."""
    if len(points) <= max_segments + 1:
        return points
    index = np.unique(np.linspace(0, len(points) - 1, max_segments + 1).round().astype(int))
    return points[index]


class _Caption:
    """One-line captions, dark on a white box in the top-left corner, set from cached glyphs: laying text out with
    FreeType for every frame costs about half a millisecond, a sixth of the whole frame."""

    MARGIN = (8, 6)  # text origin in the frame [px]

    def __init__(self, size: int):
        self.font = _font(size)
        ascent, descent = self.font.getmetrics()
        self.line = ascent + descent
        self.glyphs: dict[str, tuple[np.ndarray, float]] = {}

    def _glyph(self, char: str) -> tuple[np.ndarray, float]:
        from PIL import Image, ImageDraw

        if char not in self.glyphs:
            advance = float(self.font.getlength(char))
            canvas = Image.new("L", (int(np.ceil(advance)) + 2 * self.line // 3 + 1, self.line))
            ImageDraw.Draw(canvas).text((0, 0), char, fill=235, font=self.font)
            self.glyphs[char] = (np.asarray(canvas), advance)
        return self.glyphs[char]

    def box(self, text: str, height: int, width: int) -> tuple[int, int, np.ndarray]:
        """The caption's box in a ``height`` x ``width`` frame: its top row, left column, and gray levels (rows top
        first)."""
        x0, y0 = self.MARGIN
        glyphs = [self._glyph(char) for char in text]
        extent = int(np.ceil(sum(advance for _, advance in glyphs)))
        bottom, right = min(y0 + self.line + 3, height), min(x0 + extent + 4, width)
        ink = np.zeros((bottom - y0 + 3, right - x0 + 4 + 2 * self.line), dtype=np.uint8)
        pen = 4.0
        for mask, advance in glyphs:
            left = int(round(pen))
            region = ink[3:3 + mask.shape[0], left:left + mask.shape[1]]
            np.maximum(region, mask[: region.shape[0], : region.shape[1]], out=region)
            pen += advance
        top = y0 - 3
        return top, x0 - 4, 255 - ink[: bottom - top, : right - x0 + 4]


_FONTS: dict[int, object] = {}


def _font(size: int):
    from PIL import ImageFont

    if size not in _FONTS:
        try:
            _FONTS[size] = ImageFont.load_default(size=size)
        except TypeError:  # Pillow < 10.1 has one bitmap size
            _FONTS[size] = ImageFont.load_default()
    return _FONTS[size]


def frame_caption(log: dict, row: int) -> str:
    """The caption of the frame at log row ``row``: time and current minimum distance."""
    distance = log["min_distance"][row]
    return f"t = {log['t'][row]:5.2f} s   min distance = " + (
        f"{distance * 1000:6.1f} mm" if np.isfinite(distance) else "n/a")


def frame_trace(log: dict, row: int) -> np.ndarray:
    """The traced tip path drawn in the frame at log row ``row``: the tip every 10 ms up to then."""
    step = max(1, int(round(0.01 / max(float(log["t"][1] - log["t"][0]), 1e-9)))) if log["t"].size > 1 else 1
    return log["ee"][: row + 1: step]


