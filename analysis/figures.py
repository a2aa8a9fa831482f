"""Figures of the paper from run records (S28, S30, S31): seaborn on the Agg backend.

Every function takes tidy frames from `analysis.load` / `analysis.metrics`, writes one PNG and
returns its path. `styles` gives each experiment one colour (Okabe-Ito, colour-blind safe; the
paper's four experiments always the same one) and each group (study or results sub-folder) one
line style, so a label keeps its look across figures and reports.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402
from matplotlib.patches import Circle, Ellipse, Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402
from matplotlib.transforms import Affine2D  # noqa: E402

from analysis.load import maze_walls  # noqa: E402

DPI = 110
# Okabe & Ito's colour-blind-safe palette. The paper's four experiments (file stems, S23-S25) keep
# fixed colours in every report; other experiments take the rest in sorted order (D-FIG-2).
OKABE_ITO = {"blue": "#0072B2", "vermillion": "#D55E00", "green": "#009E73",
             "orange": "#E69F00", "sky": "#56B4E9", "purple": "#CC79A7", "black": "#000000",
             "yellow": "#F0E442"}
KNOWN_COLOURS = {"srl_vic": OKABE_ITO["blue"], "std_rl_vic": OKABE_ITO["vermillion"],
                 "srl_k300": OKABE_ITO["green"], "srl_k1000": OKABE_ITO["orange"]}
_OTHER_COLOURS = [OKABE_ITO[k] for k in ("sky", "purple", "black", "yellow")]
PROTOCOL_VARIANTS = ("paper", "quick", "smoke")
LINESTYLES = ["-", "--", ":", "-."]  # one per group (study / results sub-folder), sorted
CURVE_TITLES = {"ratio": "(successes + 1) / (violations + 1), log scale",
                "reward": "episode reward",
                "cum_successes": "cumulative successes", "cum_violations": "cumulative violations"}
CURVE_YLABELS = {"ratio": "(S + 1) / (V + 1)", "reward": "reward per episode",
                 "cum_successes": "successes (count)", "cum_violations": "violations (count)"}
COUNT_METRICS = ("cum_successes", "cum_violations")
# D-FIG-5: with this many seeds or fewer each seed's own line is drawn (thin) under the mean, and
# no SE band (two or three seeds give no useful one); the reward is drawn as a trailing mean
# over REWARD_SMOOTH episodes (the raw per-episode reward of one seed is noise at a glance).
SMALL_N = 3
REWARD_SMOOTH = 10


@dataclasses.dataclass(frozen=True)
class Style:
    colour: Any
    linestyle: str


def split_label(label: str) -> tuple[str, str]:
    """(group, experiment) of an analysis.load label ('group/experiment' or 'experiment')."""
    group, _, experiment = label.rpartition("/")
    return group, experiment


def _paper_stem(experiment: str) -> str | None:
    """'srl_vic-quick' -> 'srl_vic'; None for anything but a paper experiment on a protocol
    variant (e.g. 'srl_vic-quick-paper_reward' is another experiment and gets its own colour)."""
    stem, _, variant = experiment.partition("-")
    return stem if stem in KNOWN_COLOURS and variant in ("", *PROTOCOL_VARIANTS) else None


def styles(labels: list[str]) -> dict[str, Style]:
    """One colour per experiment, one line style per group, for every label."""
    pairs = sorted({split_label(label) for label in labels})
    experiments = sorted({e for _, e in pairs})
    colours = {e: KNOWN_COLOURS[_paper_stem(e)] for e in experiments if _paper_stem(e)}
    spare = _OTHER_COLOURS + [c for c in KNOWN_COLOURS.values() if c not in colours.values()]
    others = [e for e in experiments if e not in colours]
    colours.update({e: spare[i % len(spare)] for i, e in enumerate(others)})
    groups = sorted({g for g, _ in pairs})
    return {label: Style(colours[split_label(label)[1]],
                         LINESTYLES[groups.index(split_label(label)[0]) % len(LINESTYLES)])
            for label in labels}


def palette(labels: list[str]) -> dict[str, Any]:
    """The colour of each label (`styles` without the line styles)."""
    return {label: style.colour for label, style in styles(labels).items()}


def slug(text: str) -> str:
    """A file-name-safe form of a label."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "run"


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return path


def _curve_panels(reward_of: dict[str, str]) -> list[tuple[str, str | None]]:
    """(metric, reward variant): the counts once, the reward once per variant (its own axis)."""
    variants = sorted(set(reward_of.values())) or ["–"]
    rewards = [("reward", v) for v in variants]
    if len(rewards) == 1:  # the paper's 2 x 2 layout
        return [("ratio", None), rewards[0], ("cum_successes", None), ("cum_violations", None)]
    return [("ratio", None), ("cum_successes", None), ("cum_violations", None), *rewards]


def _legend_below(fig: plt.Figure, axes, ncol: int = 4, spare: plt.Axes | None = None) -> None:
    """One legend for the figure from every panel's labelled artists (first of each name); in
    the `spare` (unused) panel when there is one, else below the panels."""
    seen: dict[str, Any] = {}
    for ax in axes:
        for handle, name in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(name, handle)
    if not seen:
        return
    if spare is not None:
        spare.set_visible(True)
        spare.axis("off")
        spare.legend(list(seen.values()), list(seen), loc="center", frameon=False, fontsize=8)
        return
    # Hung from the bottom edge of the panels: the saved figure (bbox "tight") ends right under
    # it, so no empty band is left whatever its number of rows (D-FIG-5).
    fig.legend(list(seen.values()), list(seen), loc="upper center", frameon=False,
               ncol=min(ncol, len(seen)), bbox_to_anchor=(0.5, 0.0), fontsize=8,
               handlelength=2.5, columnspacing=1.2)


def learning_curves(curves: pd.DataFrame, looks: dict[str, Style], path: str | Path,
                    reward_of: dict[str, str] | None = None,
                    reward_desc: str = "episode return", seeds: pd.DataFrame | None = None,
                    reward_smooth: int = REWARD_SMOOTH) -> Path:
    """`learning_curves_figure` written to `path`."""
    return _save(learning_curves_figure(curves, looks, reward_of, reward_desc, seeds,
                                        reward_smooth), path)


def _smooth(values: pd.Series, metric: str, window: int) -> pd.Series:
    if metric != "reward" or window <= 1:
        return values
    return values.rolling(window, min_periods=1).mean()


def x_column(curves: pd.DataFrame) -> str:
    """'env_step' for curves over environment steps, else 'episode'."""
    return "env_step" if "env_step" in curves.columns and "episode" not in curves.columns \
        else "episode"


X_LABELS = {"episode": "training episode", "env_step": "environment steps (training)"}


def _draw_curve(ax: plt.Axes, metric: str, df: pd.DataFrame, seeds: pd.DataFrame | None,
                look: Style, label: str, smooth: int) -> None:
    """One label's curve: the mean, and either each seed's line (n <= SMALL_N) or the SE band;
    over training episodes or environment steps, whichever axis `df` has (`x_column`)."""
    x = x_column(df)
    df = df.sort_values(x)
    n = int(df["n_seeds"].max()) if len(df) else 0
    own = None if seeds is None or metric not in seeds else seeds[seeds["label"] == label]
    if own is not None and 1 < n <= SMALL_N:
        for _, e in own.sort_values(x).groupby("seed"):
            ax.plot(e[x], _smooth(e[metric], metric, smooth), color=look.colour,
                    ls=look.linestyle, lw=0.6, alpha=0.45)
    elif n > SMALL_N:
        lo, hi = df["mean"] - df["se"], df["mean"] + df["se"]
        if metric == "ratio":  # the ratio is > 0; keep the band on the log axis
            lo = lo.clip(lower=float(df["mean"].min()) / 2)
        ax.fill_between(df[x], _smooth(lo, metric, smooth), _smooth(hi, metric, smooth),
                        color=look.colour, alpha=0.2, lw=0)
    ax.plot(df[x], _smooth(df["mean"], metric, smooth), color=look.colour,
            ls=look.linestyle, lw=1.5, label=f"{label} (n={n})")


def learning_curves_figure(curves: pd.DataFrame, looks: dict[str, Style],
                           reward_of: dict[str, str] | None = None,
                           reward_desc: str = "episode return",
                           seeds: pd.DataFrame | None = None,
                           reward_smooth: int = REWARD_SMOOTH) -> plt.Figure:
    """Paper Fig. 7: ratio (log axis), cumulative successes and violations, and the reward with
    one panel per reward variant (`reward_of`: label -> task.reward; the variants' scales differ
    by 100x, so they never share an axis). Mean line; SE band, or each seed's own line when
    `seeds` (per seed and episode, the metrics as columns) is given and n <= SMALL_N; the reward
    as a trailing mean over `reward_smooth` episodes. Colour = experiment, line style = group."""
    sns.set_theme(style="whitegrid", context="paper")
    labels = sorted(curves["label"].unique())
    reward_of = reward_of or {}
    reward_of = {label: str(reward_of.get(label, "–")) for label in labels}
    panels = _curve_panels(reward_of)
    ncols = 2 if len(panels) == 4 else 3
    nrows = math.ceil(len(panels) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5 * ncols, 3.4 * nrows), squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.set_visible(False)
    for ax, (metric, variant) in zip(axes.flat, panels, strict=False):
        data = curves[curves["metric"] == metric]
        for label, df in data.groupby("label"):
            if variant is None or reward_of[label] == variant:
                _draw_curve(ax, metric, df, seeds, looks[label], label, reward_smooth)
        title = CURVE_TITLES[metric]
        if variant is not None:
            smoothed = f", {reward_smooth}-episode mean" if reward_smooth > 1 else ""
            title = f"{title}, task.reward={variant}\n({reward_desc}{smoothed})"
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(X_LABELS[x_column(curves)])
        ax.set_ylabel(CURVE_YLABELS[metric])
        ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))
        if metric in COUNT_METRICS:  # from 0, at least to 1: no fractional ticks when all 0
            ax.yaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))
            ax.set_ylim(0, max(ax.get_ylim()[1], 1.0))
        if metric == "ratio":
            ax.set_yscale("log")
    spare = axes.flat[len(panels)] if len(panels) < axes.size else None
    _legend_below(fig, axes.flat, spare=spare)
    fig.tight_layout()
    return fig


def safety_critic(probe: pd.DataFrame, path: str | Path, title: str = "") -> Path:
    """Paper Fig. 9: risk vs |K| and vs |dP| (coloured by violation), risk beside |F|/100."""
    sns.set_theme(style="whitegrid", context="paper")
    df = probe.sort_values("probe").copy()
    df["outcome"] = np.where(df["violation"] > 0, "violation", "safe")
    fig, axes = plt.subplots(1, 3, figsize=(14, 3.8))
    hue_order = ["safe", "violation"]
    for ax, col, xlabel, what in [(axes[0], "k_norm", "|K| (N/m)", "stiffness"),
                                  (axes[1], "dp_norm", "|dP| (m)", "move size")]:
        sns.scatterplot(data=df, x=col, y="risk", hue="outcome", hue_order=hue_order, s=14,
                        ax=ax, palette={"safe": OKABE_ITO["blue"],
                                        "violation": OKABE_ITO["vermillion"]})
        ax.set_title(f"predicted risk against the action's {what}", fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("risk Q_risk(s, a)")
        ax.set_ylim(-0.03, 1.03)
        ax.legend(title="what the action did", loc="best", frameon=False, fontsize=7,
                  title_fontsize=7)
    ax = axes[2]
    ax.plot(df["probe"], df["risk"], lw=1.0, color=OKABE_ITO["blue"], label="risk Q_risk")
    ax.plot(df["probe"], df["force_norm"] / 100.0, lw=1.0, color=OKABE_ITO["orange"],
            label="|F| / 100 (N)")
    ax.set_title("risk and the contact force it predicts, per probe action", fontsize=9)
    ax.set_xlabel("probe action")
    ax.set_ylabel("risk; |F| / 100 N")
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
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
    for key, marker, colour in [("entrance", "s", OKABE_ITO["green"]),
                                ("goal", "*", OKABE_ITO["orange"])]:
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


def maze_box(maze: dict[str, Any], margin: float = 0.01) -> tuple[np.ndarray, np.ndarray] | None:
    """(lo, hi) corners of the walls (each wall's box at its yaw), entrance and goal, plus
    `margin`; None without walls."""
    walls = maze_walls(maze)
    if not walls:
        return None
    pts = [maze[k] for k in ("entrance", "goal") if k in maze]
    for cx, cy, hx, hy, yaw in walls:
        c, s_ = math.cos(yaw), math.sin(yaw)
        pts += [(cx + c * dx - s_ * dy, cy + s_ * dx + c * dy)
                for dx in (-hx, hx) for dy in (-hy, hy)]
    pts = np.asarray(pts, dtype=float)
    return pts.min(axis=0) - margin, pts.max(axis=0) + margin


def _ball_columns(df: pd.DataFrame) -> list[tuple[str, str]]:
    return [(f"ball{i}_x", f"ball{i}_y") for i in range(64) if f"ball{i}_x" in df]


def _draw_balls(ax: plt.Axes, df: pd.DataFrame, radius: float) -> None:
    """Balls at the episode's first recorded step (dashed outline) and last step (filled)."""
    for cols in _ball_columns(df):
        (x0, y0), (x1, y1) = df[list(cols)].iloc[0], df[list(cols)].iloc[-1]
        ax.add_patch(Circle((x0, y0), radius, fill=False, ls="--", lw=0.8,
                            edgecolor=OKABE_ITO["black"], zorder=2))
        ax.add_patch(Circle((x1, y1), radius, facecolor=OKABE_ITO["vermillion"], alpha=0.5,
                            edgecolor="none", zorder=2))
    if _ball_columns(df):
        ax.plot([], [], "o", mfc="none", mec="k", ls="none", label="balls at start")
        ax.plot([], [], "o", color=OKABE_ITO["vermillion"], alpha=0.5, ls="none",
                label="balls at end")


def _draw_path(ax: plt.Axes, df: pd.DataFrame, every_k: int, k_scale: float) -> None:
    """Path, stiffness ellipses and motion arrows every k-th step, recovery steps marked."""
    task, rec_c = OKABE_ITO["purple"], OKABE_ITO["vermillion"]
    ax.plot(df["px"], df["py"], color=OKABE_ITO["blue"], lw=1.2, zorder=3, label="path")
    marks = df.iloc[::max(1, every_k)]
    for x, y, kx, ky, rec in marks[["px", "py", "kx_star", "ky_star", "recovery"]].to_numpy():
        ax.add_patch(Ellipse((x, y), kx * k_scale, ky * k_scale, fill=False, lw=0.7,
                             edgecolor=rec_c if rec > 0 else task, zorder=4))
    ax.plot([], [], "o", mfc="none", mec=task, ls="none", label="K* ellipse (task action)")
    ax.quiver(marks["px"], marks["py"], marks["dpx"], marks["dpy"], angles="xy",
              scale_units="xy", scale=1.0, width=0.004, color="k", zorder=6)
    ax.plot([], [], color="k", marker=r"$\rightarrow$", ms=12, ls="none", label="motion dP")
    rec = df[df["recovery"] > 0]
    if len(rec):
        ax.plot(rec["px"], rec["py"], ".", ms=3, color=rec_c, zorder=5,
                label="recovery acted (K* ellipse red)")


def trajectories(steps: pd.DataFrame, maze: dict[str, Any] | None, episodes: list[int],
                 path: str | Path, every_k: int = 5, title: str = "",
                 ends: dict[int, str] | None = None, ball_radius: float = 0.02) -> Path:
    """`trajectories_figure` written to `path`."""
    return _save(trajectories_figure(steps, maze, episodes, every_k, title, ends, ball_radius),
                 path)


def trajectories_figure(steps: pd.DataFrame, maze: dict[str, Any] | None, episodes: list[int],
                        every_k: int = 5, title: str = "", ends: dict[int, str] | None = None,
                        ball_radius: float = 0.02) -> plt.Figure:
    """Paper Fig. 6/10 (S31): top-down path per episode, cropped to the maze.

    Every `every_k`-th step gets an ellipse with axes proportional to (kx_star, ky_star), the
    largest stiffness in the figure drawn at a fixed fraction of the channel width, and an arrow
    along (dpx, dpy); recovery steps are marked. Balls (steps.csv ball columns) are drawn at the
    episode's first and last recorded step; `ends` (episode -> outcome) marks violations with a
    cross at the last position and names the outcome in the panel title.
    """
    sns.set_theme(style="white", context="paper")
    n = max(1, len(episodes))
    maze, ends = maze or {}, ends or {}
    box = maze_box(maze)
    aspect = 1.0 if box is None else float((box[1][0] - box[0][0]) / (box[1][1] - box[0][1]))
    panel_w = min(6.0, max(2.4, 3.8 * aspect + 1.0))  # the maze's shape, plus the y labels
    fig, axes = plt.subplots(1, n, figsize=(max(8.0, panel_w * n), 4.8), squeeze=False)
    width = float(maze.get("channel_width") or 0.2 * _maze_extent(maze))
    sel = steps[steps["episode"].isin(episodes)]
    k_max = float(np.nanmax(sel[["kx_star", "ky_star"]].to_numpy())) if len(sel) else 1.0
    k_scale = 0.8 * width / (k_max if k_max > 0 else 1.0)
    for ax, episode in zip(axes.flat, episodes, strict=False):
        draw_maze(ax, maze)
        df = steps[steps["episode"] == episode].sort_values("step")
        _draw_balls(ax, df, ball_radius)
        _draw_path(ax, df, every_k, k_scale)
        end = ends.get(episode, "")
        if end == "violation" and len(df):
            ax.plot(df["px"].iloc[-1], df["py"].iloc[-1], "X", ms=10, mec="k", zorder=7,
                    color=OKABE_ITO["vermillion"], label="violation (|F| > limit)")
        ax.set_title(f"episode {episode}" + (f": {end}" if end else ""))
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
        if box is not None:
            ax.set_xlim(box[0][0], box[1][0])
            ax.set_ylim(box[0][1], box[1][1])
    _legend_below(fig, axes.flat, ncol=4)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.1, 1, 1))
    return fig
