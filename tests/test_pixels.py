"""Frame pixels: GL's RGBA buffer to the encoder's YUV 4:2:0 (BT.601, flipped), RGB round trips, path strokes."""

import numpy as np

from armsim.sim.pixels import pack_rgb, rgb_to_rgba, rgba_to_rgb, rgba_to_yuv420, stroke_into


def _gl_buffer(rgb: np.ndarray) -> np.ndarray:
    pixels = np.zeros(rgb.shape[:2], dtype=np.uint32)
    rgb_to_rgba(rgb, pixels)
    return pixels


def test_rgb_and_gl_buffer_round_trip_with_rows_flipped(rng):
    rgb = rng.integers(0, 256, size=(6, 8, 3), dtype=np.uint8)
    pixels = _gl_buffer(rgb)
    assert np.array_equal(rgba_to_rgb(pixels), rgb)
    # GL's buffer is bottom row first, R in the low byte, opaque.
    bottom_left = pixels[0, 0]
    assert bottom_left == pack_rgb(rgb[-1, 0])
    assert bottom_left >> 24 == 255


def test_yuv420_is_bt601_limited_range_of_the_flipped_picture(rng):
    height, width = 48, 64
    rgb = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    rgb[:8] = 0          # black and white bands: the range ends
    rgb[8:16] = 255
    out = np.empty(height * width * 3 // 2, dtype=np.uint8)
    rgba_to_yuv420(_gl_buffer(rgb), out)

    r, g, b = (rgb[..., k].astype(float) for k in range(3))
    y_ref = 16 + (65.738 * r + 129.057 * g + 25.064 * b) / 256
    y = out[: height * width].reshape(height, width).astype(float)
    assert np.abs(y - y_ref).max() <= 1.0
    assert y[:8].max() == 16 and y[8:16].min() == 235

    # Chroma of each 2x2 block's mean colour.
    mean = rgb.astype(float).reshape(height // 2, 2, width // 2, 2, 3).mean(axis=(1, 3))
    mr, mg, mb = mean[..., 0], mean[..., 1], mean[..., 2]
    u_ref = 128 + (-37.945 * mr - 74.494 * mg + 112.439 * mb) / 256
    v_ref = 128 + (112.439 * mr - 94.154 * mg - 18.285 * mb) / 256
    quarter = height * width // 4
    u = out[height * width: height * width + quarter].reshape(height // 2, width // 2).astype(float)
    v = out[height * width + quarter:].reshape(height // 2, width // 2).astype(float)
    assert np.abs(u - u_ref).max() <= 1.5 and np.abs(v - v_ref).max() <= 1.5
    assert np.all(u[:4] == 128) and np.all(v[4:8] == 128)  # grays carry no chroma


def test_stroke_marks_each_pixel_once_inside_the_frame():
    height, width = 20, 30
    seen = np.zeros((height, width), dtype=np.bool_)
    out = np.empty(height * width, dtype=np.int64)
    # A horizontal line through row 10 running off the right edge, then back over itself; a NaN point is skipped.
    points = np.array([[2.5, 10.5], [40.0, 10.5], [2.5, 10.5], [np.nan, 3.0]])
    count = stroke_into(points, 2, seen, out, 0)
    marked = out[:count]
    assert len(np.unique(marked)) == count  # once each, although drawn twice
    assert np.all((marked >= 0) & (marked < height * width))
    rows, columns = np.divmod(marked, width)
    rows = height - 1 - rows  # the buffer is bottom row first
    assert set(rows) == {9, 10}  # two pixels wide: the centres 9.5 and 10.5 lie in [9.5, 11.5)
    assert columns.min() == 1 and columns.max() == width - 1
    assert seen.sum() == count
    # Extending the stroke appends only new pixels.
    more = stroke_into(np.array([[5.5, 2.5], [5.5, 15.5]]), 2, seen, out, count)
    assert more > count and len(np.unique(out[:more])) == more
