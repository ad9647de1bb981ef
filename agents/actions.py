"""Action parameterisations: a policy's action in [-1, 1]^d -> a (rows, cols) height command in mm.

A raw 100-dim height action is hard to learn, so the policy can instead act through one of these
maps (applied by ``wrappers.ActionMapWrapper``). Each is a pure function of the action and the raw
(unwrapped, unscaled) observation, so a trained policy runs on any shapeball env, simulated or
hardware. ``heights`` maps forward; ``action`` maps a height surface back (exact on the map's
range, a least-squares projection otherwise) for round trips and for imitating the APF.

- ``raw``: the normalised heights, h = (a + 1) / 2 * h_max, one entry per actuator (row-major).
- ``repulsor``: the APF's own PPF parameterisation (Eq. 9 with Eq. 10-11's bump placement as a
  free choice): a = (dx, dy, h) places one Gaussian bump of variance sigma2 at the ball position
  plus ``radius_px`` * (dx, dy) with peak (h + 1) / 2 * ``peak_max_mm``. 3 dims.
- ``dct``: the k x k lowest 2-D DCT-II frequencies (as ArrayBot's low-frequency pillar actions):
  h = h_max / 2 * (1 + sum_kl a_kl psi_kl), psi_kl the orthonormal DCT basis images scaled to peak
  1, so a_00 alone sweeps the flat surface from 0 to h_max. k^2 dims.
- ``residual``: the APF's surface (Algorithm 1) plus a learned correction, h = h_APF +
  ``scale_mm`` * delta(a), delta the raw (per actuator) or DCT image of the action. a = 0 is the APF.
- ``repulsors``: one ``repulsor`` bump per controlled ball (multi-ball envs), composed by the maximum
  (Eq. 23): the centralised APF's own output space. 3 dims per ball.
- ``apf_bump``: the APF with a residual in its own parameters (``baselines.apf.residual``): its bump
  (Eqs. 9-11) moved by ``radius_px`` * (dx, dy) and its peak changed by ``scale_mm`` * dh. a = 0 is
  the APF. 3 dims.

Every map clips its result to [0, h_max]. ``heights_batch(actions, obs)`` maps B actions and the
batched raw observations of a vector env at once (B, rows, cols), equal to ``heights`` per world
to rounding. Units: positions pixel, heights mm.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from baselines.apf import TABLE_I, APFPolicy, Geometry, ppf
from baselines.apf.batched import BatchedAPFPolicy
from baselines.apf.params import APFParams
from baselines.apf.residual import BumpResidual
from shapeball_env.envs.batch_core import core_of
from shapeball_env.observation import ObservationSpec


class ActionMap:
    """Base: ``space`` (the policy's Box in [-1, 1]), ``heights(action, obs)``, ``action(heights, obs)``."""

    name = "map"
    space: spaces.Box

    def __init__(self, geometry: Geometry):
        self.geometry = geometry
        self.shape = (geometry.rows, geometry.cols)
        self.h_max = float(geometry.max_height_mm)

    @classmethod
    def from_env(cls, env, **kwargs) -> ActionMap:
        """The map for a shapeball env (wrapped or not; a vector env's worlds)."""
        return cls(Geometry.of(core_of(env).cfg), **kwargs)

    def heights(self, action: np.ndarray, obs: Any) -> np.ndarray:
        raise NotImplementedError

    def action(self, heights_mm: np.ndarray, obs: Any) -> np.ndarray:
        raise NotImplementedError

    def heights_batch(self, actions: np.ndarray, obs: Any) -> np.ndarray:
        """(B, rows, cols) mm for B actions and batched raw observations (per world by default)."""
        worlds = [{k: v[i] for k, v in obs.items()} if isinstance(obs, dict) else obs[i] for i in range(len(actions))]
        return np.stack([self.heights(a, o) for a, o in zip(actions, worlds)])

    def _box(self, n: int) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (n,), np.float32)

    def _clip(self, h: np.ndarray) -> np.ndarray:
        return np.clip(h, 0.0, self.h_max)


class RawHeights(ActionMap):
    """h = (a + 1) / 2 * h_max per actuator, a flattened row-major (rows * cols,)."""

    name = "raw"

    def __init__(self, geometry: Geometry):
        super().__init__(geometry)
        self.space = self._box(geometry.rows * geometry.cols)

    def heights(self, action, obs=None):
        a = np.clip(np.asarray(action, float).reshape(self.shape), -1.0, 1.0)
        return self._clip((a + 1.0) * 0.5 * self.h_max)

    def action(self, heights_mm, obs=None):
        h = self._clip(np.asarray(heights_mm, float).reshape(self.shape))
        return (2.0 * h / self.h_max - 1.0).ravel().astype(np.float32)

    def heights_batch(self, actions, obs=None):
        a = np.clip(np.asarray(actions, float).reshape(-1, *self.shape), -1.0, 1.0)
        return self._clip((a + 1.0) * 0.5 * self.h_max)


class Repulsor(ActionMap):
    """One Gaussian bump (Eq. 9) near the ball: a = (dx, dy, h) in [-1, 1]^3.

    x_rep = x_ball + radius_px * (dx, dy) (pixel), h_rep = (h + 1) / 2 * peak_max_mm (mm).
    Defaults: sigma2 from Table I (0.5625 pixel^2), peak_max_mm = 1.5 * 10 mm (Eq. 10 with the
    Sec. III-C5 cap, the APF's largest bump), radius_px = 2 pixel (covers Eq. 11's offset of 0.67
    pixel plus alpha * |v| up to 5 pixel/s). The ball (the first of ``spec``'s) is read through
    ``spec.split``."""

    name = "repulsor"

    def __init__(
        self,
        geometry: Geometry,
        spec: ObservationSpec,
        radius_px: float = 2.0,
        peak_max_mm: float | None = None,
        sigma2: float = TABLE_I.sigma2,
    ):
        super().__init__(geometry)
        if radius_px <= 0 or sigma2 <= 0:
            raise ValueError("radius_px and sigma2 must be > 0")
        self.spec = spec
        self.radius_px, self.sigma2 = float(radius_px), float(sigma2)
        self.peak_max_mm = float(peak_max_mm if peak_max_mm is not None else TABLE_I.h_rep_ratio * TABLE_I.h_req_max_mm)
        self.space = self._box(3)

    @classmethod
    def from_env(cls, env, **kwargs) -> Repulsor:
        return cls(Geometry.of(core_of(env).cfg), ObservationSpec.of(env), **kwargs)

    def ball_position(self, obs) -> np.ndarray:
        """The ball's (x, y) pixel from one raw observation."""
        return self.spec.split(obs).positions[0, 0]

    def bump(self, action, obs) -> tuple[np.ndarray, float]:
        """(x_rep (2,) pixel, h_rep mm) of an action."""
        a = np.clip(np.asarray(action, float).reshape(3), -1.0, 1.0)
        return self.ball_position(obs) + self.radius_px * a[:2], float((a[2] + 1.0) * 0.5 * self.peak_max_mm)

    def heights(self, action, obs):
        x_rep, h_rep = self.bump(action, obs)
        g = self.geometry
        return self._clip(ppf.gaussian_surface_mm(x_rep, np.array([h_rep]), self.sigma2, g.rows, g.cols)[0])

    def heights_batch(self, actions, obs):
        a = np.clip(np.asarray(actions, float).reshape(-1, 3), -1.0, 1.0)
        x_rep = self.spec.split(obs).positions[:, 0] + self.radius_px * a[:, :2]
        g = self.geometry
        return self._clip(
            ppf.gaussian_surface_mm(x_rep, (a[:, 2] + 1.0) * 0.5 * self.peak_max_mm, self.sigma2, g.rows, g.cols)
        )

    def action_for_bump(self, x_rep, h_rep_mm: float, obs) -> np.ndarray:
        """Inverse of ``bump`` (clipped to the action box)."""
        d = (np.asarray(x_rep, float) - self.ball_position(obs)) / self.radius_px
        a = np.array([d[0], d[1], 2.0 * h_rep_mm / self.peak_max_mm - 1.0])
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def action(self, heights_mm, obs):
        """Bump fitted to a surface: peak by a log-quadratic fit around the highest actuator."""
        h = np.asarray(heights_mm, float).reshape(self.shape)
        if h.max() <= 1e-9:
            return self.action_for_bump(self.ball_position(obs), 0.0, obs)
        i, j = np.unravel_index(np.argmax(h), h.shape)
        centre = np.array([i + 0.5, j + 0.5])
        offset = np.zeros(2)
        for axis, (di, dj) in enumerate(((1, 0), (0, 1))):
            lo, hi = (i - di, j - dj), (i + di, j + dj)
            if min(lo) < 0 or hi[0] >= h.shape[0] or hi[1] >= h.shape[1] or h[lo] <= 0 or h[hi] <= 0:
                continue
            # log of a Gaussian is a parabola: vertex from three samples one pixel apart
            l0, l1, l2 = np.log(h[lo]), np.log(h[i, j]), np.log(h[hi])
            denom = l0 - 2 * l1 + l2
            if denom < 0:
                offset[axis] = 0.5 * (l0 - l2) / denom
        x_rep = centre + offset
        peak = h[i, j] / np.prod(np.exp(-(offset**2) / (2 * self.sigma2)))
        return self.action_for_bump(x_rep, float(peak), obs)


def dct_basis(rows: int, cols: int, k: int) -> np.ndarray:
    """(k*k, rows, cols) orthonormal 2-D DCT-II basis images (frequencies u < k along x, v < k along y),
    each scaled to a peak |value| of 1."""
    if not 1 <= k <= min(rows, cols):
        raise ValueError(f"k must be in [1, {min(rows, cols)}], got {k}")

    def one_d(n):
        i = np.arange(n) + 0.5
        b = np.stack([np.cos(np.pi * u * i / n) for u in range(k)])
        return b / np.linalg.norm(b, axis=1, keepdims=True)

    bx, by = one_d(rows), one_d(cols)
    basis = np.einsum("ui,vj->uvij", bx, by).reshape(k * k, rows, cols)
    return basis / np.abs(basis).reshape(k * k, -1).max(axis=1)[:, None, None]


class DCT(ActionMap):
    """h = h_max / 2 * (1 + sum_kl a_kl psi_kl): k x k low-frequency DCT images, a in [-1, 1]^(k^2)."""

    name = "dct"

    def __init__(self, geometry: Geometry, k: int = 3):
        super().__init__(geometry)
        self.k = int(k)
        self.basis = dct_basis(geometry.rows, geometry.cols, self.k)
        self.space = self._box(self.k * self.k)

    def image(self, action) -> np.ndarray:
        """sum_kl a_kl psi_kl, unitless (rows, cols)."""
        a = np.clip(np.asarray(action, float).reshape(-1), -1.0, 1.0)
        return np.tensordot(a, self.basis, axes=1)

    def coefficients(self, image) -> np.ndarray:
        """Least-squares coefficients of a (rows, cols) image on the basis."""
        flat = self.basis.reshape(len(self.basis), -1).T
        return np.linalg.lstsq(flat, np.asarray(image, float).ravel(), rcond=None)[0]

    def heights(self, action, obs=None):
        return self._clip(0.5 * self.h_max * (1.0 + self.image(action)))

    def action(self, heights_mm, obs=None):
        c = self.coefficients(2.0 * np.asarray(heights_mm, float).reshape(self.shape) / self.h_max - 1.0)
        return np.clip(c, -1.0, 1.0).astype(np.float32)

    def images(self, actions) -> np.ndarray:
        """``image`` of B actions: (B, rows, cols), unitless."""
        a = np.clip(np.asarray(actions, float).reshape(len(actions), -1), -1.0, 1.0)
        return np.tensordot(a, self.basis, axes=1)

    def heights_batch(self, actions, obs=None):
        return self._clip(0.5 * self.h_max * (1.0 + self.images(actions)))


class ResidualAPF(ActionMap):
    """h = h_APF(obs) + scale_mm * delta(a): the APF's surface plus a learned correction (mm).

    ``basis`` "raw": delta = a per actuator; "dct": delta = the DCT image of a (k x k coefficients).
    The APF is a ``baselines.apf.APFPolicy`` with heights in mm on the raw observation (goal +
    obstacles, Eqs. 19-21, or the observed field); a batch is one ``BatchedAPF`` call."""

    name = "residual"

    def __init__(self, geometry: Geometry, apf: APFPolicy, scale_mm: float = 3.0, basis: str = "dct", k: int = 3):
        super().__init__(geometry)
        if basis not in ("raw", "dct"):
            raise ValueError(f"basis must be 'raw' or 'dct', got {basis!r}")
        if scale_mm <= 0:
            raise ValueError("scale_mm must be > 0")
        box = apf.action_space
        if np.any(box.low != 0) or not np.allclose(box.high, geometry.max_height_mm):
            raise ValueError("the residual's APF must act in heights (mm): build it with action_space=None")
        self.apf, self.scale_mm, self.basis_name = apf, float(scale_mm), basis
        self._dct = DCT(geometry, k) if basis == "dct" else None
        self.space = self._dct.space if self._dct else self._box(geometry.rows * geometry.cols)

    @classmethod
    def from_env(cls, env, params: APFParams | str = "table1", **kwargs) -> ResidualAPF:
        geometry = Geometry.of(core_of(env).cfg)
        return cls(geometry, APFPolicy(ObservationSpec.of(env), geometry, params), **kwargs)

    def apf_heights(self, obs) -> np.ndarray:
        """The APF's heights (mm, as its float32 action): (rows, cols), or (B, rows, cols) for a batch."""
        return np.asarray(self.apf.predict(obs)[0], float)

    def _delta(self, action):
        if self._dct is not None:
            return self._dct.image(action)
        return np.clip(np.asarray(action, float).reshape(self.shape), -1.0, 1.0)

    def heights(self, action, obs):
        return self._clip(self.apf_heights(obs) + self.scale_mm * self._delta(action))

    def action(self, heights_mm, obs):
        delta = (np.asarray(heights_mm, float).reshape(self.shape) - self.apf_heights(obs)) / self.scale_mm
        a = self._dct.coefficients(delta) if self._dct is not None else delta.ravel()
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def heights_batch(self, actions, obs):
        """The APF on the batch plus the corrections, (B, rows, cols) mm."""
        if self._dct is not None:
            delta = self._dct.images(actions)
        else:
            delta = np.clip(np.asarray(actions, float).reshape(-1, *self.shape), -1.0, 1.0)
        return self._clip(self.apf_heights(obs) + self.scale_mm * delta)


class Repulsors(ActionMap):
    """One ``Repulsor`` bump per controlled ball, the surface their maximum (Eq. 23): a in [-1, 1]^(3 n).

    Ball k's bump sits at its ball + radius_px * (a[3k], a[3k+1]) pixel with peak (a[3k+2] + 1) / 2 *
    peak_max_mm; the n = ``spec.n_balls`` positions read from the global vector through ``spec.split``."""

    name = "repulsors"

    def __init__(
        self, geometry: Geometry, spec: ObservationSpec, radius_px: float = 2.0, peak_max_mm: float | None = None
    ):
        super().__init__(geometry)
        self.one = Repulsor(geometry, spec, radius_px, peak_max_mm)
        self.spec, self.n = spec, spec.n_balls
        self.space = self._box(3 * self.n)

    @classmethod
    def from_env(cls, env, **kwargs) -> Repulsors:
        return cls(Geometry.of(core_of(env).cfg), ObservationSpec.of(env), **kwargs)

    def heights(self, action, obs):
        return self.heights_batch(np.asarray(action, float).reshape(1, -1), obs)[0]

    def heights_batch(self, actions, obs):
        n, one, g = self.n, self.one, self.geometry
        a = np.clip(np.asarray(actions, float).reshape(-1, n, 3), -1.0, 1.0)
        x_rep = self.spec.split(obs).positions + one.radius_px * a[..., :2]
        peaks = (a[..., 2] + 1.0) * 0.5 * one.peak_max_mm
        bumps = ppf.gaussian_surface_mm(x_rep.reshape(-1, 2), peaks.ravel(), one.sigma2, g.rows, g.cols)
        return self._clip(bumps.reshape(len(a), n, g.rows, g.cols).max(axis=1))

    def action(self, heights_mm, obs):
        raise NotImplementedError("a max of bumps has no unique inverse")


class APFBump(ActionMap):
    """The single-ball APF's bump with a residual in its parameters, a = (dx, dy, dh) in [-1, 1]^3:
    centre x_rep (Eq. 11) + ``radius_px`` * (dx, dy) pixel, peak h_rep (Eq. 10) + ``scale_mm`` * dh
    mm (``baselines.apf.residual.BumpResidual``). a = 0 is the APF's batched surface exactly."""

    name = "apf_bump"

    def __init__(self, geometry: Geometry, apf: BatchedAPFPolicy, radius_px: float = 1.0, scale_mm: float = 5.0):
        super().__init__(geometry)
        self.apf, self.residual = apf, BumpResidual(radius_px, scale_mm)
        self.space = self._box(3)

    @classmethod
    def from_env(cls, env, params: APFParams | str = "table1", **kwargs) -> APFBump:
        geometry = Geometry.of(core_of(env).cfg)
        return cls(geometry, BatchedAPFPolicy(ObservationSpec.of(env), geometry, params), **kwargs)

    def heights(self, action, obs):
        return self.heights_batch(np.asarray(action, float).reshape(1, 3), _batch_of(obs))[0]

    def heights_batch(self, actions, obs):
        parts = self.apf.spec.split(obs)
        desired = self.apf.desired(parts)
        bumps = self.residual.bumps(self.apf.apf, parts.positions, parts.velocities, desired, actions)
        return self._clip(self.apf.apf.compose(bumps))


def _batch_of(obs):
    """One observation (vector or goal Dict) as a batch of one."""
    if isinstance(obs, dict):
        return {k: np.asarray(v)[None] for k, v in obs.items()}
    return np.asarray(obs)[None]


ACTION_MAPS: dict[str, type[ActionMap]] = {
    m.name: m for m in (RawHeights, Repulsor, DCT, ResidualAPF, Repulsors, APFBump)
}


def make_action_map(name: str, env, **kwargs) -> ActionMap:
    """An action map by name for a shapeball env (wrapped or not); unknown names raise ValueError."""
    if name not in ACTION_MAPS:
        raise ValueError(f"unknown action map {name!r}; choose one of {sorted(ACTION_MAPS)}")
    return ACTION_MAPS[name].from_env(env, **kwargs)
