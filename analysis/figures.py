"""Figures of the paper from run records (S28, S30, S31): seaborn on the Agg backend.

Every function takes tidy frames from `analysis.load` / `analysis.metrics`, writes one PNG and
returns its path. Colours are keyed by experiment name (`palette`) so an experiment keeps its colour
across figures and reports.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402
from matplotlib.patches import Ellipse, Rectangle  # noqa: E402
from matplotlib.transforms import Affine2D  # noqa: E402

from analysis.load import maze_walls  # noqa: E402

DPI = 110
# Fixed colours for the paper's four experiments (by file stem, S23-S25); others take the rest of
# the colour-blind palette in sorted order.
_BASE = sns.color_palette("colorblind", 10)
KNOWN_COLOURS = {"srl_vic": _BASE[0], "std_rl_vic": _BASE[3], "srl_k300": _BASE[2],
                 "srl_k1000": _BASE[1]}
CURVE_TITLES = {"ratio": "(successes + 1) / (violations + 1)", "reward": "episode reward",
                "cum_successes": "cumulative successes", "cum_violations": "cumulative violations"}


def _stem(label: str) -> str:
    """'quick/srl_vic-quick' -> 'srl_vic'."""
    return label.rsplit("/", 1)[-1].split("-", 1)[0]


def palette(labels: list[str]) -> dict[str, Any]:
    """A colour per label: the paper experiments' fixed colours first, others in sorted order."""
    colours: dict[str, Any] = {}
    used: set[int] = set()
    for label in sorted(set(labels)):
        colour = KNOWN_COLOURS.get(_stem(label))
        if colour is not None and _BASE.index(colour) not in used:
            colours[label] = colour
            used.add(_BASE.index(colour))
    known = {_BASE.index(c) for c in KNOWN_COLOURS.values()}
    order = [i for i in range(len(_BASE)) if i not in known] + sorted(known)
    for label in sorted(set(labels)):
        if label not in colours:
            free = [i for i in order if i not in used]
            i = free[0] if free else order[len(colours) % len(order)]
            colours[label] = _BASE[i]
            used.add(i)
    return colours


def slug(text: str) -> str:
    """A file-name-safe form of a label."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "run"


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def learning_curves(curves: pd.DataFrame, colours: dict[str, Any], path: str | Path,
                    reward_title: str = CURVE_TITLES["reward"]) -> Path:
    """Paper Fig. 7: ratio, reward, cumulative successes and violations; mean line, SE band."""
    sns.set_theme(style="whitegrid", context="paper")
    fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    for ax in axes[0]:
        ax.tick_params(labelbottom=True)
    titles = dict(CURVE_TITLES, reward=reward_title)
    for ax, metric in zip(axes.flat, ["ratio", "reward", "cum_successes", "cum_violations"],
                          strict=True):
        data = curves[curves["metric"] == metric]
        for label, df in data.groupby("label"):
            df = df.sort_values("episode")
            colour = colours[label]
            n = int(df["n_seeds"].max()) if len(df) else 0
            ax.plot(df["episode"], df["mean"], color=colour, lw=1.4, label=f"{label} (n={n})")
            ax.fill_between(df["episode"], df["mean"] - df["se"], df["mean"] + df["se"],
                            color=colour, alpha=0.25, lw=0)
        ax.set_title(titles[metric])
        ax.set_xlabel("episode")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="lower center", ncol=min(4, len(handles)),
                   bbox_to_anchor=(0.5, -0.02), frameon=False)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return _save(fig, path)


def safety_critic(probe: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """Paper Fig. 9: risk vs |K| and vs |dP| (coloured by violation), risk beside |F|/100."""
    sns.set_theme(style="whitegrid", context="paper")
    df = probe.sort_values("probe").copy()
    df["outcome"] = np.where(df["violation"] > 0, "violation", "safe")
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    hue_order = ["safe", "violation"]
    for ax, col, xlabel in [(axes[0], "k_norm", "|K| (N/m)"), (axes[1], "dp_norm", "|dP| (m)")]:
        sns.scatterplot(data=df, x=col, y="risk", hue="outcome", hue_order=hue_order, s=14,
                        ax=ax, palette={"safe": _BASE[0], "violation": _BASE[3]})
        ax.set_xlabel(xlabel)
        ax.set_ylabel("risk Q_risk")
    ax = axes[2]
    ax.plot(df["probe"], df["risk"], lw=1.0, color=_BASE[0], label="risk")
    ax.plot(df["probe"], df["force_norm"] / 100.0, lw=1.0, color=_BASE[1], label="|F| / 100 (N)")
    ax.set_xlabel("probe action")
    ax.legend(loc="upper right", frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def draw_maze(ax: plt.Axes, maze: dict[str, Any]) -> None:
    """Walls as rotated rectangles (centre, half sizes, yaw), centreline, entrance and goal."""
    for cx, cy, hx, hy, yaw in maze_walls(maze):
        rect = Rectangle((cx - hx, cy - hy), 2 * hx, 2 * hy, facecolor="0.55", edgecolor="0.3",
                         lw=0.5, zorder=1)
        rect.set_transform(Affine2D().rotate_around(cx, cy, yaw) + ax.transData)
        ax.add_patch(rect)
    centre = np.asarray(maze.get("centreline", []), dtype=float)
    if len(centre):
        ax.plot(centre[:, 0], centre[:, 1], ls=":", lw=0.8, color="0.4", zorder=2)
    for key, marker, colour in [("entrance", "s", _BASE[2]), ("goal", "*", _BASE[1])]:
        if key in maze:
            ax.plot(*maze[key], marker=marker, ms=9, color=colour, ls="none", zorder=5,
                    label=key)
    ax.set_aspect("equal")
    ax.autoscale_view()


def _maze_extent(maze: dict[str, Any]) -> float:
    walls = np.asarray(maze_walls(maze), dtype=float)
    if walls.size == 0:
        return 0.1
    span = np.ptp(walls[:, 0]) + np.ptp(walls[:, 1])
    return float(span / 2) or 0.1


def trajectories(steps: pd.DataFrame, maze: dict[str, Any] | None, episodes: list[int],
                 path: str | Path, every_k: int = 5, title: str = "") -> Path:
    """Paper Fig. 6/10 (S31): top-down path per episode, stiffness ellipses and motion arrows.

    Every `every_k`-th step gets an ellipse with axes proportional to (kx_star, ky_star), the
    largest stiffness in the figure drawn at a fixed fraction of the channel width, and an arrow
    along (dpx, dpy). Steps where the recovery policy acted are marked red.
    """
    sns.set_theme(style="white", context="paper")
    n = max(1, len(episodes))
    fig, axes = plt.subplots(1, n, figsize=(4.2 * n, 4.4), squeeze=False)
    maze = maze or {}
    width = float(maze.get("channel_width") or 0.2 * _maze_extent(maze))
    sel = steps[steps["episode"].isin(episodes)]
    k_max = float(np.nanmax(sel[["kx_star", "ky_star"]].to_numpy())) if len(sel) else 1.0
    k_scale = 0.8 * width / (k_max if k_max > 0 else 1.0)
    for ax, episode in zip(axes.flat, episodes, strict=False):
        draw_maze(ax, maze)
        df = steps[steps["episode"] == episode].sort_values("step")
        ax.plot(df["px"], df["py"], color=_BASE[0], lw=1.2, zorder=3, label="path")
        marks = df.iloc[::max(1, every_k)]
        for x, y, kx, ky, rec in marks[["px", "py", "kx_star", "ky_star", "recovery"]].to_numpy():
            colour = _BASE[3] if rec > 0 else _BASE[4]
            ax.add_patch(Ellipse((x, y), kx * k_scale, ky * k_scale, fill=False, lw=0.7,
                                 edgecolor=colour, zorder=4))
        ax.quiver(marks["px"], marks["py"], marks["dpx"], marks["dpy"], angles="xy",
                  scale_units="xy", scale=1.0, width=0.004, color="k", zorder=6)
        rec = df[df["recovery"] > 0]
        if len(rec):
            ax.plot(rec["px"], rec["py"], ".", ms=3, color=_BASE[3], zorder=5, label="recovery")
        ax.set_title(f"episode {episode}")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        ax.autoscale_view()
    handles, names = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=len(handles), fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, -0.02))
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.05, 1, 1))
    return _save(fig, path)


def profiles(steps: pd.DataFrame, episodes: list[int], path: str | Path, title: str = "") -> Path:
    """Paper Fig. 11 (S31): force Fy, move dPx and stiffness Ky against the y-position."""
    sns.set_theme(style="whitegrid", context="paper")
    df = steps[steps["episode"].isin(episodes)].sort_values(["episode", "step"])
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), sharex=True)
    colours = dict(zip(episodes, sns.color_palette("viridis", len(episodes)), strict=True))
    for ax, col, ylabel in [(axes[0], "fy", "Fy (N)"), (axes[1], "dpx", "dPx (m)"),
                            (axes[2], "ky_star", "Ky* (N/m)")]:
        for episode, e in df.groupby("episode"):
            ax.plot(e["py"], e[col], lw=1.0, color=colours[episode], label=f"episode {episode}")
        ax.set_xlabel("y position (m)")
        ax.set_ylabel(ylabel)
    axes[0].legend(loc="best", fontsize=7, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)
