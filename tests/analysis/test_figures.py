"""analysis.figures: styles, the learning-curve panels and the trajectory panels."""

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle

from analysis import figures, metrics
from analysis.load import load_runs
from tests.analysis.synthetic import MAZE, episodes_frame, steps_frame, write_trial


def test_one_colour_per_experiment_one_line_style_per_group():
    labels = ["open/srl_vic-quick", "paper/srl_vic-quick", "open/srl_vic-quick-paper_reward",
              "open/std_rl_vic-quick", "straight/zzz"]
    looks = figures.styles(labels)
    assert looks["open/srl_vic-quick"].colour == looks["paper/srl_vic-quick"].colour
    assert looks["open/srl_vic-quick"].colour == figures.KNOWN_COLOURS["srl_vic"]
    # Another experiment of the same file stem is another colour; every colour is Okabe-Ito.
    assert looks["open/srl_vic-quick-paper_reward"].colour != looks["open/srl_vic-quick"].colour
    assert {s.colour for s in looks.values()} <= set(figures.OKABE_ITO.values())
    assert len({looks[label].colour for label in labels}) == 4
    styles = {g: looks[label].linestyle for label in labels for g in [label.split("/")[0]]}
    assert len(set(styles.values())) == 3  # open, paper, straight
    assert looks["open/srl_vic-quick"].linestyle == looks["open/std_rl_vic-quick"].linestyle
    # Stable: the paper experiments' colours do not depend on what else is in the report.
    assert figures.styles(["srl_vic-paper"])["srl_vic-paper"].colour == looks[
        "open/srl_vic-quick"].colour


def _reward_runs(tmp_path):
    runs = tmp_path / "runs"
    for name, reward, scale in [("srl_vic-quick", "paper", 100.0), ("std_rl_vic-quick",
                                                                    "progress", 1.0)]:
        cfg = {"agent": {"algorithm": "sac"}, "task": {"reward": reward}}
        write_trial(runs, name, 0, episodes=episodes_frame(
            [0, 1, 1, 1], [1, 0, 0, 0], returns=[-scale * i for i in range(4)]), config=cfg)
    return load_runs(runs)


def test_ratio_on_a_log_axis_and_one_reward_panel_per_variant(tmp_path):
    runs = _reward_runs(tmp_path)
    curves = metrics.learning_curves(runs.episodes)
    labels = sorted(runs.labels.values())
    looks = figures.styles(labels)
    reward_of = dict(zip(runs.configs["label"], runs.configs["reward"], strict=True))
    fig = figures.learning_curves_figure(curves, looks, reward_of)
    by_title = {ax.get_title(): ax for ax in fig.axes if ax.get_title()}
    ratio = next(ax for t, ax in by_title.items() if t.startswith("(successes + 1)"))
    assert ratio.get_yscale() == "log"
    for variant, label in [("paper", "srl_vic-quick"), ("progress", "std_rl_vic-quick")]:
        ax = next(ax for t, ax in by_title.items() if f"task.reward={variant}" in t)
        lines = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
        assert [ln.get_label() for ln in lines] == [f"{label} (n=1)"]  # never shared
        assert lines[0].get_color() == looks[label].colour
    plt.close(fig)


def test_trajectories_cropped_with_balls_and_violation_in_the_legend():
    steps = steps_frame([1, 2], n=6)
    for i in range(2):  # two balls that move during the episode
        steps[f"ball{i}_x"] = 0.02 * i + 0.001 * steps["step"]
        steps[f"ball{i}_y"] = 0.0
    fig = figures.trajectories_figure(steps, MAZE, [1, 2], ends={1: "success", 2: "violation"},
                                      ball_radius=0.01)
    panels = [ax for ax in fig.axes if ax.get_title().startswith("episode")]
    assert [ax.get_title() for ax in panels] == ["episode 1: success", "episode 2: violation"]
    lo, hi = figures.maze_box(MAZE)
    for ax in panels:
        assert np.allclose(ax.get_xlim(), (lo[0], hi[0])) and np.allclose(ax.get_ylim(),
                                                                           (lo[1], hi[1]))
        circles = [p for p in ax.patches if isinstance(p, Circle)]
        assert len(circles) == 4  # 2 balls at start + 2 at end
        assert {c.center for c in circles} >= {(0.0, 0.0), (0.02 + 0.005, 0.0)}
    names = [t.get_text() for t in fig.legends[0].get_texts()]
    # The legend gathers every panel: the violation cross is only in the second one.
    for needle in ["violation (|F| > limit)", "balls at start", "balls at end", "path",
                   "motion dP", "recovery acted (K* ellipse red)"]:
        assert needle in names, needle
    plt.close(fig)


def test_maze_box_covers_rotated_walls_entrance_and_goal():
    lo, hi = figures.maze_box(MAZE, margin=0.0)
    assert lo[0] <= -0.1 and hi[0] >= 0.1  # walls span x in [-0.1, 0.1], entrance at -0.1
    assert figures.maze_box({}) is None


def test_curves_read_at_a_glance(tmp_path):
    """D-FIG-5: every panel has a y label, counts have integer ticks from 0 (also when all are
    0), and with n <= SMALL_N each seed gets its own thin line under the mean."""
    runs = tmp_path / "runs"
    for seed in (0, 1):
        write_trial(runs, "srl_vic-quick", seed, episodes=episodes_frame(
            [0, 0, 0, 0], [1, 0, seed, 1]), config={"task": {"reward": "paper"}})
    data = load_runs(runs)
    fig = figures.learning_curves_figure(
        metrics.learning_curves(data.episodes), figures.styles(sorted(set(data.labels.values()))),
        seeds=metrics.reward_per_episode(data.episodes))
    axes = [ax for ax in fig.axes if ax.get_visible() and ax.get_title()]
    assert len(axes) == 4 and all(ax.get_ylabel() for ax in axes)
    for ax in axes:
        if "cumulative" in ax.get_title():
            ticks = [t for t in ax.get_yticks() if ax.get_ylim()[0] <= t <= ax.get_ylim()[1]]
            assert ticks and all(float(t).is_integer() for t in ticks), ticks
            assert ax.get_ylim()[0] == 0 and ax.get_ylim()[1] >= 1
        # n = 2: one thin line per seed plus the mean, and no SE band.
        assert len(ax.get_lines()) == 3 and not ax.collections, ax.get_title()
    plt.close(fig)
