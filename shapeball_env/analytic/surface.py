"""The skin as the analytic backend sees it: height and its first and second derivatives at points.

Same interpolation as ``shapeball_env.models.skin`` (the PyBullet skin's vertices): actuator (i, j) at
(i + 0.5, j + 0.5) pixel, s = x - 0.5 in actuator-index units, i0 = floor(s), t = s - i0, knots
i0-1 .. i0+2 (indices clamped to the grid, i.e. the edge heights held beyond the outer centres) with

  Catmull-Rom: w(t) = 0.5 [-t + 2t^2 - t^3, 2 - 5t^2 + 3t^3, t + 4t^2 - 3t^3, -t^2 + t^3]
  bilinear:    w(t) = [0, 1 - t, t, 0]
  square:      w(t) = [0, 1 - s, s, 0], s the C2 edge of width w pixel (``models.skin.square_weights``)
  domed:       the square weights times q(t) = 1 - c sin^2(pi t) (``models.skin.dome_factor``)
  membrane:    the tension Hermite weights of ``models.skin.membrane_weights``

h(x, y) = sum_ab wx_a wy_b H[i0x - 1 + a, i0y - 1 + b]; derivatives use dw/dt, d^2w/dt^2 of the same
polynomials divided by the pitch (per metre). The analytic surface is the continuous spline, where
PyBullet sees it sampled at the skin vertices and triangulated.

Units: heights in m (``padded_heights`` converts from mm), positions in m; h in m, grad h
dimensionless, Hess h in 1/m. Everything is elementwise per point (no BLAS), so a world's numbers do
not depend on how many worlds share the arrays.
"""

from __future__ import annotations

import numpy as np

from ..models.skin import dome_factor, membrane_weights, square_weights

PAD = 2  # heights padded by 2 edge copies per side: knots i0-1 .. i0+2 for i0 in [-1, n-1]
METHODS = ("catmull-rom", "bilinear", "square", "domed", "membrane")


def weights(t: np.ndarray, method: str, transition_px=0.5, shape: float = 0.0) -> tuple[list, list, list]:
    """Knot weights w, dw/dt, d^2w/dt^2 (4 knots each, arrays shaped like t) at offsets t in [0, 1].

    Catmull-Rom factored: w0 = -t (1-t)^2 / 2, w1 = 1 - 5t^2/2 + 3t^3/2, w3 = -t^2 (1-t) / 2 and
    w2 = 1 - w0 - w1 - w3 (partition of unity); derivatives likewise."""
    if method == "catmull-rom":
        u = 1.0 - t
        tu = t * u
        w0, w1, w3 = -0.5 * tu * u, 1.0 + t * t * (1.5 * t - 2.5), -0.5 * t * tu
        d0, d1, d3 = -0.5 * u * (1.0 - 3.0 * t), t * (4.5 * t - 5.0), -0.5 * t * (2.0 - 3.0 * t)
        e0, e1, e3 = 2.0 - 3.0 * t, 9.0 * t - 5.0, 3.0 * t - 1.0
        return ([w0, w1, 1.0 - w0 - w1 - w3, w3], [d0, d1, -(d0 + d1 + d3), d3], [e0, e1, 4.0 - 9.0 * t, e3])
    if method == "bilinear":
        z, one = np.zeros_like(t), np.ones_like(t)
        return [z, 1.0 - t, t, z], [z, -one, one, z], [z, z, z, z]
    if method == "square":
        z = np.zeros_like(t)
        sq, ds, dds = square_weights(t, transition_px)
        return [z, 1.0 - sq, sq, z], [z, -ds, ds, z], [z, -dds, dds, z]
    if method == "domed":  # square pads times q (shape: the dome fraction)
        z = np.zeros_like(t)
        sq, ds, dds = square_weights(t, transition_px)
        q, dq, ddq = dome_factor(t, shape)
        w1, w2 = (1.0 - sq) * q, sq * q
        d1, d2 = -ds * q + (1.0 - sq) * dq, ds * q + sq * dq
        e1, e2 = -dds * q - 2.0 * ds * dq + (1.0 - sq) * ddq, dds * q + 2.0 * ds * dq + sq * ddq
        return [z, w1, w2, z], [z, d1, d2, z], [z, e1, e2, z]
    if method == "membrane":  # shape: the membrane length (pixel)
        return membrane_weights(t, shape)
    raise ValueError(f"unknown interpolation {method!r}; choose one of {METHODS}")


def padded_heights(heights_mm: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """(N, rows + 4, cols + 4) heights in m with the edge values repeated (the clamped indices),
    written into ``out`` when given."""
    h = np.asarray(heights_mm, float)
    if out is None:
        out = np.empty((h.shape[0], h.shape[1] + 2 * PAD, h.shape[2] + 2 * PAD))
    np.multiply(h, 1e-3, out=out[:, PAD:-PAD, PAD:-PAD])
    out[:, :PAD, PAD:-PAD] = out[:, PAD : PAD + 1, PAD:-PAD]
    out[:, -PAD:, PAD:-PAD] = out[:, -PAD - 1 : -PAD, PAD:-PAD]
    out[:, :, :PAD] = out[:, :, PAD : PAD + 1]
    out[:, :, -PAD:] = out[:, :, -PAD - 1 : -PAD]
    return out


def kernel_shape(config) -> float:
    """The kernel's shape parameter of a ``DisplayConfig``: the dome fraction (domed), the membrane
    length (pixel, membrane), else 0."""
    return {"domed": config.skin_dome_fraction, "membrane": config.skin_membrane_length_px}.get(
        config.skin_interpolation, 0.0
    )


class SurfaceSampler:
    """Evaluates h, grad h, Hess h at M points, each on its own world's padded heights."""

    def __init__(self, rows: int, cols: int, pitch_m: float, method: str, transition_px=0.5, shape: float = 0.0):
        """``shape``: the domed pads' dome fraction or the membrane's length (pixel) (``kernel_shape``)."""
        if method not in METHODS:
            raise ValueError(f"unknown interpolation {method!r}; choose one of {METHODS}")
        self.rows, self.cols, self.pitch_m, self.method, self.shape = rows, cols, pitch_m, method, shape
        self.transition_px = transition_px  # square pads: a number, or one per point (M,) of ``evaluate``
        self._inv_pitch = 1.0 / pitch_m
        width = cols + 2 * PAD
        self._width, self._world_stride = width, (rows + 2 * PAD) * width
        self._stencil = (np.arange(4)[:, None] * width + np.arange(4)[None, :]).reshape(16, 1)
        self._lo, self._hi = np.array([[-1.0], [-1.0]]), np.array([[rows - 1.0], [cols - 1.0]])

    def world_offsets(self, worlds: np.ndarray) -> np.ndarray:
        """Flat offset of each point's world in the padded height array."""
        return np.asarray(worlds, dtype=np.intp) * self._world_stride

    def evaluate(self, padded_flat: np.ndarray, offsets: np.ndarray, p_m: np.ndarray, transition_px=None):
        """(h, hx, hy, hxx, hxy, hyy), each (M,), at points p_m (2, M) metres.

        ``padded_flat`` is ``padded_heights(...).ravel()``; ``offsets`` from ``world_offsets``;
        ``transition_px`` (a number or (M,)) overrides ``self.transition_px`` for these points."""
        s = p_m * self._inv_pitch - 0.5
        i0 = np.clip(np.floor(s), self._lo, self._hi)
        tp = self.transition_px if transition_px is None else transition_px
        w, d, e = (np.stack(k) for k in weights(s - i0, self.method, tp, self.shape))  # (4 knots, 2 axes, M) each
        i = i0.astype(np.intp)
        start = offsets + (i[0] + 1) * self._width + (i[1] + 1)  # knot (i0x - 1, i0y - 1), padded
        g = padded_flat.take(start + self._stencil).reshape(4, 4, -1)  # (x knot, y knot, M)
        a0 = g[:, 0] * w[0, 1] + g[:, 1] * w[1, 1] + g[:, 2] * w[2, 1] + g[:, 3] * w[3, 1]  # (x knot, M)
        a1 = g[:, 0] * d[0, 1] + g[:, 1] * d[1, 1] + g[:, 2] * d[2, 1] + g[:, 3] * d[3, 1]
        a2 = g[:, 0] * e[0, 1] + g[:, 1] * e[1, 1] + g[:, 2] * e[2, 1] + g[:, 3] * e[3, 1]
        wx, dx, ex = w[:, 0], d[:, 0], e[:, 0]
        k1, k2 = self._inv_pitch, self._inv_pitch * self._inv_pitch
        return (
            (wx * a0).sum(0),
            (dx * a0).sum(0) * k1,
            (wx * a1).sum(0) * k1,
            (ex * a0).sum(0) * k2,
            (dx * a1).sum(0) * k2,
            (wx * a2).sum(0) * k2,
        )
