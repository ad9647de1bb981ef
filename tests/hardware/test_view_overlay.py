"""The live view's picture: the surface panel carries its colour scale (mm) and axes (surface
pixels), and the strip follows each ball's speed and distance to goal over the last seconds."""

import cv2
import numpy as np

from shapeball_env.hardware.view_overlay import BALL_BGR, HISTORY_S, STRIP_PX, strip_chart, surface_panel


def _near(img, bgr, tol=40) -> np.ndarray:
    return np.abs(img.astype(int) - np.array(bgr)).sum(axis=2) < tol


def _viridis(level: int) -> tuple:
    return tuple(int(c) for c in cv2.applyColorMap(np.array([[level]], np.uint8), cv2.COLORMAP_VIRIDIS)[0, 0])


def test_the_surface_panel_shows_its_colour_scale_from_zero_to_the_height_limit():
    flat = surface_panel(np.zeros((10, 10)), 20.0, np.zeros((0, 2)), np.zeros(0, bool), None, 400)
    top = _near(flat, _viridis(255))  # the height limit's colour: on a flat command, only on the scale
    v, u = np.nonzero(top)
    assert len(u) > 50 and v.mean() < 0.2 * flat.shape[0], (len(u), v.mean())
    bar = sorted(set(u))
    column = flat[:, bar[len(bar) // 2]]
    levels = [k for k in range(0, 256, 32)]
    rows = [np.nonzero(_near(column[:, None], _viridis(k), 30)[:, 0])[0] for k in levels]
    assert all(len(r) for r in rows)
    assert np.all(np.diff([r.mean() for r in rows]) < 0)  # higher levels higher up the scale
    full = surface_panel(np.full((10, 10), 20.0), 20.0, np.zeros((0, 2)), np.zeros(0, bool), None, 400)
    assert _near(full, _viridis(255)).sum() > 100 * len(u)  # the command itself in the limit's colour


def test_the_surface_panel_has_axes_labelled_in_surface_pixels():
    panel = surface_panel(np.zeros((10, 10)), 20.0, np.zeros((0, 2)), np.zeros(0, bool), None, 400)
    # tick labels and axis titles are light grey text around the map, outside it
    text = (panel.min(axis=2) > 150) & (np.ptp(panel.astype(int), axis=2) < 40)
    assert text[:, :30].sum() > 50  # y labels left of the map
    assert text[-30:, :].sum() > 50  # x labels and title below it


def test_the_strip_follows_the_values_and_leaves_gaps_where_they_are_unknown():
    t = np.linspace(-HISTORY_S, 0, 101)  # s before now
    speed = np.where(t < -5, 1.0, 9.0)[:, None]  # px/s: slow, then fast
    speed[(t > -8) & (t < -7)] = np.nan  # unknown for a second
    img = strip_chart(400, t, speed, "speed (px/s)")
    assert img.shape == (STRIP_PX, 400, 3)
    v, u = np.nonzero(_near(img, BALL_BGR[0], 60))
    early, late = v[u < 150], v[(u > 250) & (u < 380)]
    assert len(early) and len(late) and early.mean() > late.mean() + 40, (early.mean(), late.mean())
    left, right = 46, 400 - 12  # the plot's pixel columns
    gap = (u > left + (right - left) * 0.22) & (u < left + (right - left) * 0.28)
    assert not gap.any()  # nothing drawn where the speed was unknown
