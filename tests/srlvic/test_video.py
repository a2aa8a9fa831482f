"""srlvic.video on a real finished smoke trial: headless frames, MP4 + GIF, replay, user errors."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from srlvic.core import trainer
from srlvic.tools import render, video
from tests.srlvic.test_trainer import smoke_config

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _tool(*args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    return subprocess.run([sys.executable, "-m", "srlvic.video", *args], capture_output=True,
                          text=True, timeout=300, cwd=ROOT, env=env)


def _one_error_line(result) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def _render(*args: str) -> subprocess.CompletedProcess:
    """The tool's run; a developer machine without Mesa skips, CI (.ci/run sets CI=1 and
    installs Mesa) fails."""
    result = _tool(*args)
    if result.returncode == 2 and "no headless OpenGL" in result.stderr and not os.environ.get(
            "CI"):
        pytest.skip(result.stderr.strip())
    return result


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    """A finished SAC smoke trial (1 training episode, 1 test episode) with its checkpoint."""
    root = tmp_path_factory.mktemp("video")
    config = smoke_config(root / "datasets", episodes=1, algorithm="sac")
    config.protocol.eval_every = 0
    config.protocol.final_test_episodes = 1
    path = root / config.name / f"seed_{config.seed}"
    trainer.run_trial(config, path)
    return path


def test_force_colour_runs_green_to_red_at_the_threshold():
    assert render.force_colour(0.0, 25.0) == (0.0, 1.0, 0.0)
    assert render.force_colour(12.5, 25.0) == (1.0, 1.0, 0.0)
    assert render.force_colour(25.0, 25.0) == render.force_colour(80.0, 25.0) == (1.0, 0.0, 0.0)


def test_parse_episode():
    assert video.parse_episode("final") == "final" and video.parse_episode("12") == 12
    for bad in ("-1", "last", "1.5"):
        with pytest.raises(ValueError, match="--episode"):
            video.parse_episode(bad)


@pytest.mark.slow
def test_renders_the_trained_policy_headless(trial, tmp_path):
    out, gif = tmp_path / "ep.mp4", tmp_path / "ep.gif"
    result = _render(f"--run={trial}", f"--out={out}", f"--gif={gif}", "--max_steps=4",
                     "--width=160", "--height=120")
    assert result.returncode == 0, result.stderr[-3000:]
    # A clean exit: one summary line, no executor tracebacks from render contexts at shutdown.
    assert "Traceback" not in result.stderr and "cannot schedule" not in result.stderr
    assert "5 frames, trained policy" in result.stderr

    import imageio.v3 as iio

    frames = iio.imread(out)
    n, h, w, _ = frames.shape  # inside the 160 x 120 bound, the maze's own (portrait) aspect
    assert n == 5 and h <= 120 and w < 160 and h % 8 == 0 and w % 8 == 0, frames.shape
    scene = frames[:, 40:].reshape(5, -1)  # below the text lines: maze, peg, overlays
    assert (scene.std(axis=1) > 20).all()  # not blank
    assert iio.imread(gif).shape == frames.shape


@pytest.mark.slow
def test_the_top_view_is_cropped_to_the_maze_and_marks_entrance_and_goal(trial, tmp_path):
    """D-VID-5: a frame of the maze's (portrait) aspect with no empty band of floor or
    background, and the entrance and the goal drawn in their colours."""
    out = tmp_path / "top.mp4"
    result = _render(f"--run={trial}", f"--out={out}", "--max_steps=1")
    assert result.returncode == 0, result.stderr[-3000:]
    import imageio.v3 as iio

    frame = iio.imread(out)[0].astype(int)
    h, w, _ = frame.shape
    assert h == 360 and w < 0.8 * 480, frame.shape  # shape_1 is taller than wide
    scene = frame[int(0.2 * h):int(0.8 * h)]  # between the text band and the key
    black = (scene.max(axis=2) < 25).mean()
    assert black < 0.02, black  # the frame before the crop was 40 % black around the maze
    r, g, b = frame[..., 0], frame[..., 1], frame[..., 2]
    green = (g > 130) & (r < 60) & (b > 70)
    gold = (r > 190) & (g > 120) & (g < 190) & (b < 70)
    assert green.sum() > 20 and gold.sum() > 20, (green.sum(), gold.sum())


@pytest.mark.slow
def test_replay_and_user_errors(trial, tmp_path):
    line = _one_error_line(_tool(f"--run={trial}", "--episode=7"))
    assert "--episode=7" in line and "recorded episodes: 0" in line
    out = tmp_path / "replay.mp4"
    result = _render(f"--run={trial}", "--episode=0", f"--out={out}", "--width=320",
                     "--height=240", "--max_steps=4")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "replay of recorded training episode 0" in result.stderr
    import imageio.v3 as iio
    import pandas as pd

    frames = iio.imread(out).astype(float)
    steps = pd.read_csv(trial / "steps.csv").query("episode == 0 and step <= 4")
    assert len(frames) == len(steps)  # steps 1..4: no row for the start state
    assert frames.shape[1] <= 240 and frames.shape[2] <= 320
    # Where the recorded peg moved (the warm-up's random actions), the picture below the text
    # lines changes; the arm is posed at each recorded tip position.
    moved = np.hypot(np.diff(steps["px"]), np.diff(steps["py"]))
    change = [np.abs(frames[i + 1, 60:] - frames[i, 60:]).mean() for i in range(len(moved))]
    assert moved.max() > 0.005
    assert all(c > 0.3 for c, m in zip(change, moved, strict=True) if m > 0.005), (change, moved)
