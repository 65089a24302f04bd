"""Compiled pixel kernels of the video frames: GL's RGBA picture to the encoder's YUV 4:2:0, and path strokes.

A frame lives as GL reads it back: ``(height, width)`` ``uint32`` words, one RGBA pixel each (R in the low byte),
bottom row first. Converting that buffer to planar YUV 4:2:0 here, with the vertical flip folded in, costs about
0.3 ms at 640x480; ffmpeg's own RGB conversion costs about 1.3 ms of the encoder's core, and the pipe then carries
half the bytes. The coefficients are ITU-R BT.601 in limited range (Y in 16..235), what ffmpeg's conversion uses and
what players assume for an untagged H.264 stream of this size.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_U = np.uint32
#: An opaque pixel's alpha byte.
OPAQUE = np.uint32(0xFF000000)


def pack_rgb(rgb) -> np.uint32:
    """One RGB colour (three 0..255 values) as an opaque RGBA word."""
    r, g, b = (int(v) for v in rgb)
    return np.uint32(r | (g << 8) | (b << 16)) | OPAQUE


@njit(cache=True, nogil=True, fastmath=True, boundscheck=False)
def _luma_row(src, dst, width):
    for j in range(width):
        x = src[j]
        dst[j] = np.uint8(((_U(66) * (x & _U(255)) + _U(129) * ((x >> _U(8)) & _U(255))
                            + _U(25) * ((x >> _U(16)) & _U(255)) + _U(128)) >> _U(8)) + _U(16))


@njit(cache=True, nogil=True, fastmath=True, boundscheck=False)
def _chroma_row(row0, row1, du, dv, half_width):
    # The 2x2 block's mean colour: R and B summed in the two 16-bit halves of one word, G in another.
    mask = _U(0x00FF00FF)
    for j in range(half_width):
        a, b, c, d = row0[2 * j], row0[2 * j + 1], row1[2 * j], row1[2 * j + 1]
        red_blue = (a & mask) + (b & mask) + (c & mask) + (d & mask)
        green = ((a >> _U(8)) & mask) + ((b >> _U(8)) & mask) + ((c >> _U(8)) & mask) + ((d >> _U(8)) & mask)
        r = ((red_blue & _U(0xFFFF)) + _U(2)) >> _U(2)
        bl = ((red_blue >> _U(16)) + _U(2)) >> _U(2)
        g = ((green & _U(0xFFFF)) + _U(2)) >> _U(2)
        # +32896 = 128 << 8 (the chroma offset) + 128 (rounding): keeps the unsigned sums from going negative.
        du[j] = np.uint8((_U(112) * bl + _U(32896) - _U(38) * r - _U(74) * g) >> _U(8))
        dv[j] = np.uint8((_U(112) * r + _U(32896) - _U(94) * g - _U(18) * bl) >> _U(8))


@njit(cache=True, nogil=True, boundscheck=False)
def rgba_to_yuv420(pixels, out):
    """GL's RGBA words ``pixels`` (height, width; bottom row first) into ``out``: planar YUV 4:2:0 (Y, then U,
    then V; top row first), ``height * width * 3 // 2`` bytes. Height and width must be even."""
    height, width = pixels.shape
    plane, half = height * width, width // 2
    quarter = plane // 4
    for i in range(height):
        _luma_row(pixels[height - 1 - i], out[i * width:(i + 1) * width], width)
    for i in range(height // 2):
        start = i * half
        _chroma_row(pixels[height - 1 - 2 * i], pixels[height - 2 - 2 * i],
                    out[plane + start:plane + start + half],
                    out[plane + quarter + start:plane + quarter + start + half], half)


def rgba_to_rgb(pixels: np.ndarray) -> np.ndarray:
    """GL's RGBA words (bottom row first) as a new (height, width, 3) uint8 RGB image, top row first."""
    height, width = pixels.shape
    return np.ascontiguousarray(pixels.view(np.uint8).reshape(height, width, 4)[::-1, :, :3])


def rgb_to_rgba(rgb: np.ndarray, pixels: np.ndarray) -> None:
    """A (height, width, 3) RGB image (top row first) into GL's RGBA words ``pixels`` (bottom row first)."""
    height, width = pixels.shape
    view = pixels.view(np.uint8).reshape(height, width, 4)
    view[::-1, :, :3] = rgb
    view[:, :, 3] = 255


@njit(cache=True, nogil=True)
def stroke_into(points, width, seen, out, count):
    """Append to ``out[count:]`` the pixels of a polyline not in ``seen`` yet, and mark them; returns the new count.

    ``points`` (M, 2) are pixel coordinates (x right, y down, pixel centres at +0.5); the stroke is a ``width`` px
    square brush swept along each segment. ``seen`` (height, width) is the stroke's mask so far; ``out`` holds
    indices into the flattened RGBA buffer (bottom row first), at most one per pixel.
    """
    height, columns = seen.shape
    half = 0.5 * width
    for k in range(points.shape[0] - 1):
        x0, y0 = points[k, 0], points[k, 1]
        dx, dy = points[k + 1, 0] - x0, points[k + 1, 1] - y0
        if not (np.isfinite(x0) and np.isfinite(y0) and np.isfinite(dx) and np.isfinite(dy)):
            continue
        samples = int(2.0 * max(abs(dx), abs(dy))) + 1  # half a pixel apart at most
        for s in range(samples + 1):
            t = s / samples
            # The pixels whose centres lie in [x - width/2, x + width/2) (and the same in y).
            column0 = int(np.ceil(x0 + t * dx - half - 0.5))
            row0 = int(np.ceil(y0 + t * dy - half - 0.5))
            for row in range(max(row0, 0), min(row0 + width, height)):
                for column in range(max(column0, 0), min(column0 + width, columns)):
                    if not seen[row, column]:
                        seen[row, column] = True
                        out[count] = (height - 1 - row) * columns + column
                        count += 1
    return count
