"""The silicone skin as a smooth surface interpolated from the actuator heights.

Actuator (i, j) sits at (i + 0.5, j + 0.5) pixel. The skin is sampled on a vertex grid spanning
[0, rows] x [0, cols] with ``vertices_per_pixel`` intervals per pixel. Interpolation is separable:
``skin = Wx @ H @ Wy.T`` with precomputed weight matrices, so one update is two small matmuls.
Beyond the outer actuator centres the edge heights are held (clamped indices).

Kernels (weights on knots i0-1 .. i0+2 at the offset t in [0, 1) from centre i0):
  catmull-rom  the bicubic spline through the centres (smooth, overshoots at steps);
  bilinear     [0, 1 - t, t, 0];
  square       flat square pads (Sec. III-A: square actuators under the silicone) joined by a smooth
               edge of width w = ``transition_px`` centred half-way between two centres:
               u = clip((t - 1/2) / w + 1/2, 0, 1), s = 10u^3 - 15u^4 + 6u^5 (C2), weights [0, 1 - s, s, 0];
               the edge's steepest slope is 1.875 dH / w (dH the step between pads), where the spline's
               is about 1.25 dH per pixel. PyBullet sees it through the vertex grid: use at least 3 / w
               vertices per pixel.
  domed        square pads whose tops bulge (an electrohydraulic pouch): the square-pad surface times
               q(t) = 1 - c sin^2(pi t) per axis, c = ``dome_fraction``: a raised pad is H at its centre,
               (1 - c) H where two equal pads meet, (1 - c)^2 H at a corner of four (a pocket); the
               dome's curvature at a pad's centre is -2 pi^2 c H per pixel^2. Flat where H = 0.
  membrane     a pre-tensioned elastic skin: between two centres it obeys D h^(4) = T h^(2) (bending
               stiffness D, tension T), h = c0 + c1 tau + c2 cosh(tau / l) + c3 sinh(tau / l) with
               tau = t - 1/2 and l = sqrt(D / T) = ``membrane_length_px`` (pixel), through the two
               centres' heights with Catmull-Rom's slopes there ((H_{i+1} - H_{i-1}) / 2). l -> infinity:
               bending dominates, the cubic Hermite (Catmull-Rom); l -> 0: tension dominates, straight
               between centres with the bend within about l of each.
"""

from __future__ import annotations

import numpy as np


def _catmull_rom_weights(t: np.ndarray) -> np.ndarray:
    """Weights on knots (i-1, i, i+1, i+2) for fractional offsets t in [0, 1); shape (len(t), 4)."""
    t2, t3 = t * t, t * t * t
    return 0.5 * np.stack([-t + 2 * t2 - t3, 2 - 5 * t2 + 3 * t3, t + 4 * t2 - 3 * t3, -t2 + t3], axis=1)


def square_weights(t: np.ndarray, transition_px: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The square-pad edge: s, ds/dt, d^2s/dt^2 at offsets t in [0, 1] (weight s on knot i0 + 1, 1 - s on i0)."""
    inv_w = 1.0 / transition_px
    u = np.clip((t - 0.5) * inv_w + 0.5, 0.0, 1.0)
    v = 1.0 - u
    return u * u * u * (10.0 + u * (6.0 * u - 15.0)), 30.0 * u * u * v * v * inv_w, 60.0 * u * v * (v - u) * inv_w**2


def dome_factor(t: np.ndarray, dome_fraction: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The domed pads' q = 1 - c sin^2(pi t), dq/dt, d^2q/dt^2."""
    c = dome_fraction
    return (
        1.0 - c * np.sin(np.pi * t) ** 2,
        -c * np.pi * np.sin(2.0 * np.pi * t),
        -2.0 * c * np.pi**2 * np.cos(2.0 * np.pi * t),
    )


def membrane_weights(t: np.ndarray, membrane_length_px: float) -> tuple[list, list, list]:
    """Weights on knots (i-1, i, i+1, i+2), their d/dt and d^2/dt^2, of the membrane kernel at t in [0, 1].

    With lam = 1 / l, tau = t - 1/2, Ch, Sh = cosh, sinh(lam / 2): A = (cosh(lam tau) - Ch) / (2 lam Sh),
    B = (sinh(lam tau) - lam Ch tau) / (2 Sh - lam Ch), C = (tau - B) / 4:
    w = [A/2 - C, 1/2 - B - A/2 - C, 1/2 + B - A/2 + C, A/2 + C]."""
    lam = 1.0 / membrane_length_px
    tau = t - 0.5
    ch, sh = np.cosh(0.5 * lam), np.sinh(0.5 * lam)
    c_t, s_t = np.cosh(lam * tau), np.sinh(lam * tau)
    den = 2.0 * sh - lam * ch
    a, da, dda = (c_t - ch) / (2.0 * lam * sh), s_t / (2.0 * sh), lam * c_t / (2.0 * sh)
    b, db, ddb = (s_t - lam * ch * tau) / den, lam * (c_t - ch) / den, lam * lam * s_t / den
    c, dc, ddc = 0.25 * (tau - b), 0.25 * (1.0 - db), -0.25 * ddb
    return (
        [0.5 * a - c, 0.5 - b - 0.5 * a - c, 0.5 + b - 0.5 * a + c, 0.5 * a + c],
        [0.5 * da - dc, -db - 0.5 * da - dc, db - 0.5 * da + dc, 0.5 * da + dc],
        [0.5 * dda - ddc, -ddb - 0.5 * dda - ddc, ddb - 0.5 * dda + ddc, 0.5 * dda + ddc],
    )


def interpolation_matrix(
    n_actuators: int,
    coords_px: np.ndarray,
    method: str = "catmull-rom",
    transition_px: float = 0.5,
    dome_fraction: float = 0.2,
    membrane_length_px: float = 0.1,
) -> np.ndarray:
    """(len(coords_px), n_actuators) matrix mapping actuator heights to heights at ``coords_px``."""
    s = np.asarray(coords_px, dtype=float) - 0.5  # in actuator-index units
    i0 = np.floor(s).astype(int)
    t = s - i0
    if method == "catmull-rom":
        offsets, weights = np.arange(-1, 3), _catmull_rom_weights(t)
    elif method == "bilinear":
        offsets, weights = np.arange(0, 2), np.stack([1 - t, t], axis=1)
    elif method in ("square", "domed"):
        sq = square_weights(t, transition_px)[0]
        q = dome_factor(t, dome_fraction)[0] if method == "domed" else 1.0
        offsets, weights = np.arange(0, 2), np.stack([(1 - sq) * q, sq * q], axis=1)
    elif method == "membrane":
        offsets, weights = np.arange(-1, 3), np.stack(membrane_weights(t, membrane_length_px)[0], axis=1)
    else:
        raise ValueError(f"unknown interpolation {method!r}")
    m = np.zeros((len(s), n_actuators))
    idx = np.clip(i0[:, None] + offsets[None, :], 0, n_actuators - 1)
    np.add.at(m, (np.repeat(np.arange(len(s)), len(offsets)), idx.ravel()), weights.ravel())
    return m


class Skin:
    """Vertex grid of the skin and the maps from actuator heights (mm) to vertex heights (mm)."""

    def __init__(
        self,
        rows: int,
        cols: int,
        vertices_per_pixel: int,
        method: str = "catmull-rom",
        transition_px: float = 0.5,
        dome_fraction: float = 0.2,
        membrane_length_px: float = 0.1,
    ):
        self.rows, self.cols, self.method, self.transition_px = rows, cols, method, transition_px
        self._shape = (transition_px, dome_fraction, membrane_length_px)
        self.x_px = np.linspace(0.0, rows, rows * vertices_per_pixel + 1)
        self.y_px = np.linspace(0.0, cols, cols * vertices_per_pixel + 1)
        self._wx = interpolation_matrix(rows, self.x_px, method, *self._shape)
        self._wy_t = interpolation_matrix(cols, self.y_px, method, *self._shape).T.copy()

    @property
    def shape(self) -> tuple[int, int]:
        """(vertices along x, vertices along y)."""
        return (len(self.x_px), len(self.y_px))

    def vertices_mm(self, heights_mm: np.ndarray) -> np.ndarray:
        """Vertex heights (nx, ny) in mm for actuator heights (rows, cols) in mm."""
        return self._wx @ heights_mm @ self._wy_t

    def grid_value_at(self, grid: np.ndarray, x_px: float, y_px: float) -> float:
        """Bilinear value at (x_px, y_px) of a quantity given on the vertex grid (nx, ny), clamped to the grid."""
        fx = min(max(x_px * (len(self.x_px) - 1) / self.rows, 0.0), len(self.x_px) - 1.0)
        fy = min(max(y_px * (len(self.y_px) - 1) / self.cols, 0.0), len(self.y_px) - 1.0)
        i, j = min(int(fx), len(self.x_px) - 2), min(int(fy), len(self.y_px) - 2)
        tx, ty = fx - i, fy - j
        g = grid[i : i + 2, j : j + 2]
        return float((1 - tx) * ((1 - ty) * g[0, 0] + ty * g[0, 1]) + tx * ((1 - ty) * g[1, 0] + ty * g[1, 1]))

    def height_at_mm(self, heights_mm: np.ndarray, x_px: float, y_px: float) -> float:
        """The interpolated skin height (mm) at one point, exactly as the interpolation defines it."""
        wx = interpolation_matrix(self.rows, np.array([x_px]), self.method, *self._shape)[0]
        wy = interpolation_matrix(self.cols, np.array([y_px]), self.method, *self._shape)[0]
        return float(wx @ heights_mm @ wy)
