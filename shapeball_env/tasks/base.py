"""What a task is: starts, goals, rewards, success and termination as functions of ball state.

Tasks know nothing of PyBullet or serial ports; one task serves the single-ball env, the multi-ball
envs and the hardware. Positions in pixels, velocities in pixel/s, time in seconds.
"""

from __future__ import annotations

import warnings
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar

if TYPE_CHECKING:  # the evaluation package imports the envs, which import the tasks
    from ..evaluation.trajectory import Trajectory

import numpy as np

from ..config import check_number
from ..world_streams import WorldDraw

MAX_DRAWS = 10000  # random draws any sampling loop may take before it gives up with a clear error
CANDIDATES = 16  # candidate points per world and round of rejection sampling

Ring = tuple[Sequence[float], float]  # a circle the views draw: centre (x, y) pixel, radius pixel


class Task(ABC):
    """A task over ``n_agents`` controlled balls and fixed ``obstacles`` (k, 2) pixel.

    A task object holds only its fixed parameters. ``draw_batch`` returns the start positions and
    per-episode parameters of the episodes of k worlds at once (``episode``: arrays named in
    ``episode_shapes``, e.g. ``goals`` (k, n_agents, 2) pixel), each world's from its own random
    stream (``world_streams``); ``draw`` is one episode from a generator. A task defines either (the
    built-in ones ``draw_batch``; the other comes from it). The batch core keeps the parameters of B
    worlds in arrays with a leading B, and
    every scoring method is a pure function of them and the balls' state (B, n_agents, 2).
    ``goal_conditioned`` tasks have ``goals``; field tasks a ``desired_velocity``. ``lost_is_failure``
    says whether a ball leaving the surface is a failure (penalised) or the natural end of the
    episode (a ball crossing a uniform field). ``option_keys`` are the ``draw`` options the task
    accepts; a draw validates every option before it draws anything.

    A task also owns its episodes' meaning outside the env: ``metadata`` (the parameters a recorded
    trajectory stores), ``trajectory_metrics`` and ``bundle_metrics`` (the harness's numbers, computed
    from a trajectory and those stored parameters, so a loaded file is scored by its task class),
    ``metric_info`` (label and unit of each number), ``plots`` (its figures), ``overlay`` and
    ``rings`` (what the top view and the path plots draw), and what a policy needs to know
    (``reports_success``, ``formation``).
    """

    name: str = "task"
    goal_conditioned: bool = False
    lost_is_failure: bool = True
    option_keys: tuple[str, ...] = ("start",)
    formation: bool = False  # the APF steers the balls to a formation about their centroid (Eqs. 24-25)
    # metric name -> (label, unit) of the numbers ``trajectory_metrics`` and ``bundle_metrics`` return
    metric_info: ClassVar[dict[str, tuple[str, str]]] = {
        "return": ("episode return", "reward"),
        "steps": ("control steps", "count"),
        "duration_s": ("duration", "s"),
        "balls_lost": ("balls lost", "count"),
        "effort_mean_mm": ("mean height command", "mm"),
        "effort_max_mm": ("max height command", "mm"),
        "success": ("success at the end", "0/1"),
        "success_rate": ("success rate", "fraction"),
        "min_clearance": ("min clearance to obstacles", "pixel"),
        "min_ball_gap": ("min gap between balls", "pixel"),
        "time_to_goal": ("time to goal", "s"),
        "settling_error": ("settling error", "pixel"),
        "overshoot": ("overshoot", "pixel"),
        "final_distance": ("final distance to goal", "pixel"),
        "reached": ("goal reached", "0/1"),
        "path_spread": ("path spread", "pixel"),
    }

    def __init__(self, rows: int = 10, cols: int = 10, n_agents: int = 1, obstacles=()):
        self.rows, self.cols, self.n_agents = rows, cols, n_agents
        self.obstacles = self._points(obstacles, "task_params.obstacles")
        self._check_inside(self.obstacles, "task_params.obstacles")

    def episode_shapes(self) -> dict[str, tuple[int, ...]]:
        """Name -> shape (without the leading B) of each per-episode parameter ``draw`` returns."""
        return {}

    def draw(
        self, rng: np.random.Generator, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """One episode: the agents' start positions (n_agents, 2) pixel and its parameters."""
        if type(self).draw_batch is Task.draw_batch:
            raise TypeError(f"task {type(self).__name__} must define draw(rng, options) or draw_batch(draw, options)")
        starts, params = self.draw_batch(WorldDraw.of(rng), options)
        return starts[0], {key: value[0] for key, value in params.items()}

    def draw_batch(
        self, draw: WorldDraw, options: Mapping[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The episodes of ``draw.k`` worlds: start positions (k, n_agents, 2) pixel and parameters
        (each (k, *shape)). Here: ``draw`` once per world, from a generator seeded by its stream."""
        episodes = [self.draw(rng, options) for rng in draw.generators()]
        starts = np.stack([np.asarray(start, dtype=float) for start, _ in episodes])
        return starts, {key: np.stack([params[key] for _, params in episodes]) for key in self.episode_shapes()}

    @abstractmethod
    def reward(self, episode: Mapping[str, np.ndarray], positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """(B, n_agents) reward of each agent for the state after a step (before any loss penalty);
        positions (B, n_agents, 2) pixel, velocities (B, n_agents, 2) pixel/s."""

    @property
    def reports_success(self) -> bool:
        """Whether the task overrides ``success`` (then the envs' ``info`` carries ``is_success``)."""
        return type(self).success is not Task.success

    def success(self, episode, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray | None:
        """(B, n_agents) bool, or None where the task has no notion of success."""
        return None

    def desired_velocity(self, episode, positions: np.ndarray) -> np.ndarray | None:
        """The task's desired velocity (B, n_agents, 2) pixel/s at ``positions``, or None."""
        return None

    def max_desired_speed(self) -> float:
        """Upper bound of |desired_velocity| over the surface and 2 pixel beyond it (pixel/s)."""
        return 0.0

    def metrics(self, episode, positions: np.ndarray, velocities: np.ndarray) -> dict[str, np.ndarray]:
        """Task-specific numbers for ``info``, each with a leading B (distance to goal, clearance, ...)."""
        return {}

    # -- the task's episodes outside the env: stored parameters, metrics, figures, drawing --
    def metadata(self, episode: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """JSON-able name and parameters (of the task and of one world's ``episode``) that the metrics,
        plots and drawing need; stored as a recorded trajectory's ``meta["task"]``, so keep keys stable."""
        return {"name": self.name}

    @classmethod
    def trajectory_metrics(
        cls,
        traj: Trajectory,
        params: Mapping[str, Any],
        *,
        success_radius: float | None = None,
        settle_window_s: float = 1.0,
    ) -> dict[str, float]:
        """Scalar metrics of one recorded episode ``traj`` whose stored parameters are ``params``
        (``metadata``), from ``evaluation.metrics``: any task's totals; with goals, time_to_goal,
        settling_error, overshoot, final_distance and reached within ``success_radius`` (pixel; default
        the stored one, else 0.5); contacts (clearance, ball gap). Tasks add their own after these."""
        from ..evaluation import metrics as M

        out = M.episode_totals(traj)
        if len(traj.goals):
            out.update(M.goal_metrics(traj, success_radius or params.get("success_radius", 0.5), settle_window_s))
        out.update(M.contact_metrics(traj))
        return out

    @classmethod
    def bundle_metrics(cls, trajs: Sequence[Trajectory], params: Mapping[str, Any]) -> dict[str, float]:
        """Metrics over all episodes of one policy: success_rate where the task reports success; with
        goals, where the episodes share agent 0's goal and start within 1 pixel (a bundle of trials),
        the path_spread of agent 0's paths up to the goal (pixel)."""
        from ..evaluation import metrics as M

        out: dict[str, float] = {}
        if trajs and trajs[0].meta.get("has_success"):
            out["success_rate"] = float(np.mean([np.all(t.success[-1] & ~t.lost[-1]) for t in trajs]))
        if len(trajs) > 1 and len(trajs[0].goals) and _same_start_and_goal(trajs):
            r = params.get("success_radius", 0.5)
            out["path_spread"] = M.path_spread([M.path_until(t.agent_positions[:, 0], t.goals[0], r) for t in trajs])
        return out

    @classmethod
    def rings(cls, params: Mapping[str, Any]) -> list[Ring]:
        """Thin circles the top view and the path plots draw (e.g. a band), from stored ``params``."""
        return []

    @classmethod
    def plots(
        cls, trajectories: Mapping[str, Sequence[Trajectory]], params: Mapping[str, Any], out: Path, title: str
    ) -> list[Path]:
        """The task's PNG figures of each policy's episodes (policy -> trajectories) into ``out``;
        ``title`` names the env (the harness adds everyone's returns). With goals: one agent's paths
        per policy (``paths_<policy>.png``) and the distance to goal over time (``distance_to_goal.png``)."""
        from ..evaluation import metrics as M
        from ..evaluation import plots as P

        first = next(iter(trajectories.values()))[0]
        if not len(first.goals):
            return []
        curves = {
            n: [(t.time_s, M.distance_to_goal(t.agent_positions[:, 0], t.goals[0])) for t in ts]
            for n, ts in trajectories.items()
        }
        radius = params.get("success_radius", 0.5)
        return [
            *P.path_bundles(trajectories, out, title),
            P.fig_over_time(curves, out / "distance_to_goal.png", "distance to goal (pixel)", hlines=[radius]),
        ]

    def overlay(self, episode: Mapping[str, np.ndarray]) -> dict[str, list]:
        """What the top view draws over one world's surface and balls: ``goals`` (one (x, y) pixel per
        agent, crosshair rings in its ball's colour) and ``rings`` (``rings(metadata(episode))``)."""
        goals = list(episode["goals"]) if "goals" in episode else []
        return {"goals": goals, "rings": self.rings(self.metadata(episode))}

    # -- helpers shared by tasks --
    @staticmethod
    def _plain(value) -> Any:
        """``value`` as plain JSON-able Python (arrays as lists, numpy scalars as numbers)."""
        if isinstance(value, (np.ndarray, list, tuple)):
            return np.asarray(value).tolist()
        return value.item() if isinstance(value, np.generic) else value

    def _check_options(self, options) -> Mapping[str, Any]:
        """``options`` as a mapping (ValueError otherwise); unknown keys are ignored with a warning (API
        checkers such as PettingZoo's pass made-up options)."""
        if options is None:
            return {}
        if not isinstance(options, Mapping):
            raise ValueError(
                f"reset options must be a dict (keys {list(self.option_keys)}), got {type(options).__name__}"
            )
        unknown = sorted(set(options) - set(self.option_keys), key=str)
        if unknown:
            warnings.warn(
                f"ignoring unknown reset option(s) {unknown} for task {self.name!r}; valid: {list(self.option_keys)}",
                stacklevel=5,
            )
        return options

    def _option_points(self, options, key, default) -> np.ndarray | None:
        """Option (or parameter default) ``key``: n_agents points on the surface, or None."""
        value = options.get(key, default) if options else default
        if value is None:
            return None
        what = f"options[{key!r}]" if options and key in options else f"task_params.{key}"
        pts = self._points(value, what)
        if pts.shape[0] != self.n_agents:
            raise ValueError(f"{what} needs {self.n_agents} point(s), got {pts.shape[0]}")
        self._check_inside(pts, what)
        return pts

    @staticmethod
    def _points(value, what: str) -> np.ndarray:
        """(k, 2) float points from ``value``; ValueError naming ``what`` if it is not numbers in pairs."""
        try:
            pts = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{what} must be (x, y) points in pixel, got {value!r}") from None
        if pts.size % 2:
            raise ValueError(f"{what} must be (x, y) points in pixel, got {value!r}")
        return pts.reshape(-1, 2)

    def _check_inside(self, pts: np.ndarray, what: str) -> None:
        if (
            not np.all(np.isfinite(pts))
            or np.any(pts < 0)
            or np.any(pts[:, 0] > self.rows)
            or np.any(pts[:, 1] > self.cols)
        ):
            raise ValueError(
                f"{what} must lie on the surface [0, {self.rows}] x [0, {self.cols}] pixel, got {pts.tolist()}"
            )

    def _sample_points(
        self, rng: np.random.Generator, n: int, margin: float, avoid: np.ndarray, min_gap: float
    ) -> np.ndarray:
        """n points uniform in the surface less ``margin``, each >= min_gap from ``avoid`` and each
        other (one episode's ``_sample_points_batch``, keyed from ``rng``)."""
        return self._sample_points_batch(WorldDraw.of(rng), n, margin, avoid, min_gap)[0]

    def _sample_points_batch(
        self,
        draw: WorldDraw,
        n: int,
        margin: float,
        avoid: np.ndarray,
        min_gap: float,
        accept: Callable[[int, np.ndarray, np.ndarray], np.ndarray] | None = None,
        fix: str = "lower task_params.obstacle_gap or margin",
    ) -> np.ndarray:
        """(k, n, 2) points, per world n uniform in the surface less ``margin``, each >= min_gap from
        that world's ``avoid`` ((a, 2) or (k, a, 2) pixel) and from its earlier points, and where given
        ``accept(i, q, worlds)`` ((p, c) bool for the p pending worlds' c candidates q (p, c, 2) of
        point i). Rejection in rounds of ``CANDIDATES`` per pending world, the first accepted one kept;
        ValueError ending in ``fix`` after ``MAX_DRAWS`` candidates."""
        k = draw.k
        avoid = np.asarray(avoid, dtype=float)
        avoid = np.broadcast_to(avoid.reshape(-1, 2) if avoid.ndim < 3 else avoid, (k, *avoid.shape[-2:]))
        taken = np.concatenate([avoid, np.full((k, n, 2), np.inf)], axis=1)  # inf: not placed yet
        low = np.array([margin, margin], dtype=float)
        span = np.array([self.rows - 2 * margin, self.cols - 2 * margin], dtype=float)
        for i in range(n):
            pending = np.arange(k)
            for _ in range(MAX_DRAWS // CANDIDATES):
                q = low + span * draw.subset(pending).random((CANDIDATES, 2))  # (p, c, 2)
                gaps = np.sqrt((np.square(q[:, :, None, :] - taken[pending, None, :, :])).sum(axis=-1))
                ok = np.all(gaps >= min_gap, axis=2)
                if accept is not None:
                    ok &= accept(i, q, pending)
                found = ok.any(axis=1)
                first = np.argmax(ok, axis=1)
                taken[pending[found], avoid.shape[1] + i] = q[found, first[found]]
                pending = pending[~found]
                if not len(pending):
                    break
            else:
                raise ValueError(
                    f"could not place {n} point(s) {min_gap:g} pixel apart and from {avoid.shape[1]} other(s) in "
                    f"{MAX_DRAWS} draws; {fix}"
                )
        return taken[:, avoid.shape[1] :].copy()

    def _check_placeable(self, n: int, margin: float, avoid: np.ndarray, min_gap: float, what: str) -> None:
        """ValueError unless n points >= min_gap apart and from ``avoid`` fit in the surface less
        ``margin`` (greedy on a 0.05 pixel grid: what random placement can find in practice)."""
        xs = np.arange(margin, self.rows - margin + 1e-9, 0.05)
        ys = np.arange(margin, self.cols - margin + 1e-9, 0.05)
        grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), axis=-1).reshape(-1, 2)
        free = np.ones(len(grid), bool)
        for q in avoid.reshape(-1, 2):
            free &= np.linalg.norm(grid - q, axis=1) >= min_gap
        for _ in range(n):
            if not free.any():
                raise ValueError(
                    f"{what}: {n} point(s) {min_gap:g} pixel apart (and from the {len(avoid)} "
                    f"obstacle(s)) do not fit in the {self.rows} x {self.cols} surface less a "
                    f"{margin:g} pixel margin"
                )
            q = grid[np.argmax(free)]
            free &= np.linalg.norm(grid - q, axis=1) >= min_gap

    def _check_margin(self, margin, name: str = "task_params.margin") -> float:
        """A margin from the edges (pixel) that leaves some of the surface."""
        return check_number(name, margin, 0, 0.5 * min(self.rows, self.cols) - 1e-6)


def _same_start_and_goal(trajs, start_tol_px: float = 1.0) -> bool:
    """All episodes share agent 0's goal and start within ``start_tol_px`` (a bundle of trials)."""
    goals = np.array([t.goals[0] for t in trajs])
    starts = np.array([t.agent_positions[0, 0] for t in trajs])
    return bool(np.allclose(goals, goals[0]) and np.linalg.norm(starts - starts[0], axis=1).max() <= start_tol_px)
