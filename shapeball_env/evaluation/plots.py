"""PNG figures of recorded trajectories (matplotlib, Agg backend: no screen needed).

``plot_result`` draws the figures an :class:`EvaluationResult`'s task asks for (``Task.plots``, with
the helpers here) and every task's returns; the ``fig*`` functions draw the paper's Figs. 4-6 from
lists of trajectories and are used by ``benchmarks/reproduce_paper.py``.
Positions in pixel, velocities pixel/s, time s.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ..fields import multi_agent  # noqa: E402
from ..tasks import task_class_of  # noqa: E402
from . import metrics as M  # noqa: E402
from .trajectory import Trajectory  # noqa: E402


def _save(fig, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _surface_axes(ax, rows=10, cols=10):
    ax.set_xlim(0, rows)
    ax.set_ylim(0, cols)
    ax.set_aspect("equal")
    ax.set_xlabel("x (pixel)")
    ax.set_ylabel("y (pixel)")
    ax.grid(alpha=0.3)


def kpf_error(traj: Trajectory, a_v: float = 1.5, r_v: float = 100.0, sigma_v2: float = 0.25) -> np.ndarray:
    """(T+1,) |v - v_des| of agent 0 (pixel/s): v_des is the task's field, or for goal tasks the
    paper's KPF, Eq. (19)-(21) with Table I gains (attractor to the goal, repulsion from obstacles)."""
    pos, vel = traj.agent_positions[:, 0], traj.agent_velocities[:, 0]
    des = traj.desired_velocity[:, 0]
    if np.all(np.isnan(des)) and len(traj.goals):
        des = multi_agent(pos, np.broadcast_to(traj.goals[0], pos.shape), traj.obstacles, a_v, r_v, sigma_v2)
    return M.velocity_error(vel, des)


def _mean_std_normalised(curves: Sequence[np.ndarray], samples: int = 201):
    q = np.linspace(0, 1, samples)
    res = np.stack([np.interp(q, np.linspace(0, 1, len(c)), c) for c in curves])
    return q, res.mean(axis=0), res.std(axis=0)


def fig_bundle(trajs: Sequence[Trajectory], path: Path, title: str = "", until_goal: bool = True) -> Path:
    """Fig. 5 style: (top) all trials' paths with start, goal, obstacles and the task's rings (e.g.
    the orbit band, ``Task.rings``); (bottom) |v - v_des| over normalised time (mean, +- std shaded)."""
    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(5, 8), gridspec_kw={"height_ratios": [3, 1.4]})
    meta = trajs[0].meta
    _surface_axes(ax, meta.get("rows", 10), meta.get("cols", 10))
    task = trajs[0].task
    for centre, r in task_class_of(task).rings(task):
        ax.add_patch(plt.Circle((float(centre[0]), float(centre[1])), r, fill=False, ls="--", color="grey"))
    curves = []
    for t in trajs:
        p = t.agent_positions[:, 0]
        n = len(p)
        if until_goal and len(t.goals):
            n = len(M.path_until(p, t.goals[0], task.get("success_radius", 0.5)))
        (line,) = ax.plot(p[:n, 0], p[:n, 1], lw=1, alpha=0.8)
        ax.plot(*p[0], "o", color=line.get_color(), ms=4)
        for g in t.goals[:1]:
            ax.plot(*g, "*", color=line.get_color(), ms=12, mec="k")
        curves.append(kpf_error(t)[:n])
    for o in trajs[0].obstacles:
        ax.add_patch(plt.Circle(o, 1 / 3, color="grey"))  # a 40 mm ball on 60 mm pixels
        ax.add_patch(plt.Circle(o, 1.0, fill=False, ls=":", color="grey"))
    ax.set_title(title)
    q, mu, sd = _mean_std_normalised(curves)
    ax2.plot(q, mu, "k")
    ax2.fill_between(q, mu - sd, mu + sd, alpha=0.3)
    ax2.set_xlabel("normalised time")
    ax2.set_ylabel("|v - v_des| (pixel/s)")
    ax2.grid(alpha=0.3)
    return _save(fig, path)


def fig_rise_box(
    rise: Mapping[float, Sequence[float]],
    path: Path,
    bounds: Mapping[float, float] | None = None,
    xlabel: str = "v (pixel/s)",
    title: str = "",
) -> Path:
    """Fig. 4a: box plot of 10-90 % rise times (s) per speed, dashed line through the means, and the
    paper's stated bound on the median as red ticks. Trials that never reach 90 % are left out and
    counted in the x labels."""
    keys = list(rise)
    data = [np.asarray(rise[k], float) for k in keys]
    ok = [d[np.isfinite(d)] for d in data]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.boxplot([d if len(d) else [np.nan] for d in ok], positions=range(len(keys)))
    ax.plot(range(len(keys)), [d.mean() if len(d) else np.nan for d in ok], "k--", lw=1, label="mean")
    if bounds:
        ax.plot(
            range(len(keys)), [bounds.get(k, np.nan) for k in keys], "r_", ms=20, mew=2, label="paper: median below"
        )
    ax.set_xticks(range(len(keys)), [f"{k:g}\n({len(o)}/{len(d)})" for k, o, d in zip(keys, ok, data)])
    ax.set_xlabel(xlabel + "  (trials reaching 90 %)")
    ax.set_ylabel("10-90 % rise time (s)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def fig_mean_trajectories(
    groups: Mapping[float, tuple[Sequence[np.ndarray], np.ndarray]], path: Path, title: str = ""
) -> Path:
    """Fig. 4b: the normalised mean trajectory of each group (Sec. III-C1 processing) with the
    field's direction as a dashed ray; groups map a label (n_theta) to (paths, direction)."""
    fig, ax = plt.subplots(figsize=(5, 5))
    for k, (paths, e) in groups.items():
        mean = M.normalised_mean_trajectory(paths)
        (line,) = ax.plot(mean[:, 0], mean[:, 1], lw=2, label=f"n_theta={k:g}")
        e = np.asarray(e) / np.linalg.norm(e)
        ax.plot([0, e[0]], [0, e[1]], ls="--", color=line.get_color(), lw=1)
    ax.add_patch(plt.Circle((0, 0), 1, fill=False, color="grey", lw=0.5))
    ax.set_xlim(-0.1, 1.1)
    ax.set_ylim(-0.1, 1.1)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(title)
    ax.set_xlabel("normalised x")
    ax.set_ylabel("normalised y")
    return _save(fig, path)


def fig_formation(
    trajs: Sequence[Trajectory],
    path: Path,
    target_side: float,
    target_area: float,
    field_side: float | None = None,
    field_area: float | None = None,
) -> Path:
    """Fig. 6b-c: side lengths and area of the three balls' triangle over time (mean, +- std shaded)
    with the paper's targets dashed (and the field's own equilibrium dotted)."""
    n = min(len(t.time_s) for t in trajs)
    t = trajs[0].time_s[:n]
    sides = np.stack([M.side_lengths(tr.agent_positions[:n]) for tr in trajs])  # (trials, T, 3)
    areas = np.stack([M.triangle_area(tr.agent_positions[:n]) for tr in trajs])
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6, 6), sharex=True)
    for k in range(3):
        mu, sd = sides[:, :, k].mean(0), sides[:, :, k].std(0)
        a1.plot(t, mu, label=f"side {k + 1}")
        a1.fill_between(t, mu - sd, mu + sd, alpha=0.2)
    a1.axhline(target_side, ls="--", color="k", label=f"paper target {target_side:g}")
    if field_side:
        a1.axhline(field_side, ls=":", color="k", label=f"field equilibrium {field_side:.2f}")
    a1.set_ylabel("side length (pixel)")
    a1.legend(fontsize=8)
    mu, sd = areas.mean(0), areas.std(0)
    a2.plot(t, mu, "k")
    a2.fill_between(t, mu - sd, mu + sd, alpha=0.3)
    a2.axhline(target_area, ls="--", color="k")
    if field_area:
        a2.axhline(field_area, ls=":", color="k")
    a2.set_ylabel("area (pixel^2)")
    a2.set_xlabel("t (s)")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    return _save(fig, path)


def fig_over_time(
    curves: Mapping[str, Sequence[tuple[np.ndarray, np.ndarray]]],
    path: Path,
    ylabel: str,
    title: str = "",
    hlines: Sequence[float] = (),
) -> Path:
    """One line per (t, y) curve, one colour per policy."""
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for i, (name, cs) in enumerate(curves.items()):
        for j, (t, y) in enumerate(cs):
            ax.plot(t, y, color=f"C{i}", alpha=0.7, lw=1, label=name if j == 0 else None)
    for h in hlines:
        ax.axhline(h, ls="--", color="grey")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    return _save(fig, path)


def path_bundles(trajectories: Mapping[str, Sequence[Trajectory]], out: Path, title: str) -> list[Path]:
    """``paths_<policy>.png`` (``fig_bundle``) per policy, titled "<policy> on <title>", where the
    episodes have one agent; none otherwise."""
    first = next(iter(trajectories.values()))[0]
    if first.n_agents != 1:
        return []
    return [
        fig_bundle(ts, out / f"paths_{safe_name(n)}.png", title=f"{n} on {title}") for n, ts in trajectories.items()
    ]


def plot_result(result, out_dir: str | Path) -> list[Path]:
    """The figures the result's task draws (``Task.plots``, its class looked up by the stored name)
    and the returns of every policy; returns the PNGs."""
    out = Path(out_dir)
    trajs = result.trajectories
    task = next(iter(trajs.values()))[0].task
    pngs = list(task_class_of(task).plots(trajs, task, out, result.env_id))
    pngs.append(_fig_returns(result, out / "returns.png"))
    return pngs


def _fig_returns(result, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(max(3, 1.2 * len(result.policies) + 1), 3.5))
    data = [[r["return"] for r in result.rows if r["policy"] == p] for p in result.policies]
    ax.boxplot(data)
    ax.set_xticks(range(1, len(data) + 1), result.policies)
    ax.set_ylabel("episode return")
    ax.grid(alpha=0.3)
    return _save(fig, path)


def safe_name(name: str) -> str:
    """``name`` with every character but letters, digits and ``-_.`` replaced by ``_`` (a file name)."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
