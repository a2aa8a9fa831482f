"""Paper Fig. 11 (S31): the force, move and stiffness profiles of recorded episodes, against the
progress along the maze (D-FIG-6). A figure module of its own beside `analysis.figures`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

from analysis.figures import _save  # noqa: E402
from analysis.load import progress_along  # noqa: E402


def _along(maze: dict[str, Any] | None, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(progress along the maze's centreline of each point of xy (n, 2), the turns' progress),
    in m; None without a centreline."""
    line = np.asarray((maze or {}).get("centreline") or [], dtype=float)
    if len(line) < 2:
        return None
    seg = np.diff(line, axis=0)
    heading = np.arctan2(seg[:, 1], seg[:, 0])
    bend = np.abs(np.angle(np.exp(1j * np.diff(heading)))) > np.radians(10)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    return progress_along(line, xy), cum[1:-1][bend]


def profiles(steps: pd.DataFrame, episodes: list[int], path: str | Path, title: str = "",
             maze: dict[str, Any] | None = None) -> Path:
    """Paper Fig. 11 (S31): force Fy, move dPx and stiffness Ky against the progress along the
    maze (the arc length of the peg's closest centreline point, D-FIG-6: against y the steps
    after a turn pile up at one y); against y without a centreline in `maze`."""
    sns.set_theme(style="whitegrid", context="paper")
    df = steps[steps["episode"].isin(episodes)].sort_values(["episode", "step"]).copy()
    along = _along(maze, df[["px", "py"]].to_numpy(dtype=float)) if len(df) else None
    df["x_axis"] = df["py"] if along is None else along[0]
    xlabel = "y position (m)" if along is None else "progress along the maze (m)"
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), sharex=True)
    colours = dict(zip(episodes, sns.color_palette("viridis", len(episodes)), strict=True))
    for ax, col, ylabel, what in [(axes[0], "fy", "Fy (N)", "contact force Fy"),
                                  (axes[1], "dpx", "dPx (m)", "commanded move dPx"),
                                  (axes[2], "ky_star", "Ky* (N/m)", "commanded stiffness Ky*")]:
        for episode, e in df.groupby("episode"):
            ax.plot(e["x_axis"], e[col], lw=1.0, color=colours[episode],
                    label=f"episode {episode}")
        ax.set_title(what, fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
    if along is not None and len(along[1]):
        for ax in axes:
            for turn in along[1]:
                ax.axvline(float(turn), color="0.5", lw=0.8, ls="--")
        axes[0].plot([], [], color="0.5", lw=0.8, ls="--", label="turn of the maze")
    axes[0].legend(loc="best", fontsize=7, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)
