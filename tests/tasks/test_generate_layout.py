"""S3, S34, D-GEN-1..4: generated layouts (tasks/generate_layout.py), gen:<seed> and gen:*."""

from __future__ import annotations

import copy
import json
import subprocess
import sys

import numpy as np
import pytest

from srlvic.run import config_checks
from tasks import generate_layout as gen
from tasks.follow import follow
from tasks.generate_layout import load_layout
from tasks.layout_geometry import ROW_TURN_GAP
from tasks.layouts import Layout, LayoutError, check_layout

GEOMETRY = (0.05, 0.01, 0.03)  # base.py channel width, wall thickness, chamfer
SEEDS = range(100)


def _corners(w) -> np.ndarray:
    c, yaw = np.asarray(w.center), w.yaw
    ax, ay = np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])
    return np.array([c + sx * w.half_length * ax + sy * w.half_thickness * ay
                     for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))])


def _overlap(a, b, tol=1e-6) -> bool:
    """Separating-axis test of two rotated wall boxes (touching within tol is no overlap)."""
    pa, pb = _corners(a), _corners(b)
    for yaw in (a.yaw, b.yaw):
        for axis in (np.array([np.cos(yaw), np.sin(yaw)]), np.array([-np.sin(yaw), np.cos(yaw)])):
            qa, qb = pa @ axis, pb @ axis
            if qa.max() <= qb.min() + tol or qb.max() <= qa.min() + tol:
                return False
    return True


def overlapping_walls(lay: Layout) -> list[tuple[int, int]]:
    """Pairs of wall boxes that overlap, other than neighbours on the same wall face (which meet at
    a corner by construction). Independent of check_layout: it looks at the built boxes."""
    n_left = len(lay._face(+1.0)) - 1  # the left face's walls come first (Layout._build_walls)
    pairs = []
    for i in range(len(lay.walls)):
        for j in range(i + 1, len(lay.walls)):
            same_face = (i < n_left) == (j < n_left)
            if same_face and j == i + 1:
                continue
            if _overlap(lay.walls[i], lay.walls[j]):
                pairs.append((i, j))
    return pairs


def test_every_generated_layout_is_valid_and_inside_the_workspace():
    shapes = set()
    for seed in SEEDS:
        spec = gen.generate_spec(seed)
        check_layout(spec, f"gen:{seed}", *GEOMETRY)  # raises on any problem
        lay = Layout(spec, *GEOMETRY)
        assert lay.length == pytest.approx(gen.DEFAULT_LENGTH, abs=1e-3)
        assert len(lay.turn_s) == gen.DEFAULT_TURNS
        assert len(spec["offline_points_s"]) == gen.DEFAULT_POINTS
        assert all(gen.in_workspace(v) for v in lay.centreline)
        # The ball row sits in the middle third, its front ball 3.95 cm before a turn (D-CAL-7).
        front = spec["ball_start_s"] + 2 * 0.042
        assert lay.length / 3 <= spec["ball_start_s"] and front <= 2 * lay.length / 3
        assert any(abs(t - front - ROW_TURN_GAP) < 1e-3 for t in lay.turn_s), (spec, lay.turn_s)
        shapes.add("".join(s["turn"][0] for s in spec["segments"] if "turn" in s))
    assert len(shapes) >= 2  # not one shape over and over


@pytest.mark.parametrize("turns,length", [(0, 0.6), (1, 0.7), (3, 0.8), (4, 0.9), (5, 1.0)])
def test_other_turn_counts_are_valid(turns, length):
    for seed in range(20):
        spec = gen.generate_spec(seed, turns=turns, length=length)
        check_layout(spec, f"gen:{seed}", *GEOMETRY)
        assert sum("turn" in s for s in spec["segments"]) == turns


def test_no_wall_overlaps_itself_across_the_maze():
    for name in ("shape_1", "shape_2", "shape_3"):  # the check itself, on the named layouts
        assert overlapping_walls(load_layout(name, *GEOMETRY)) == [], name
    for seed in SEEDS:
        assert overlapping_walls(Layout(gen.generate_spec(seed), *GEOMETRY)) == [], seed
    for seed in range(20):
        spec = gen.generate_spec(seed, turns=5, length=1.0)
        assert overlapping_walls(Layout(spec, *GEOMETRY)) == [], seed


def test_walls_of_a_tight_u_turn_overlap_and_check_layout_refuses_it():
    """Centrelines 6.5 cm apart: each channel is clear (the old centreline check passes), but
    the two 1 cm walls between them overlap."""
    spec = {"name": "u", "heading": [0.0, 1.0], "segments": [
        {"straight": 0.3}, {"turn": "right"}, {"straight": 0.065}, {"turn": "right"},
        {"straight": 0.2}], "offline_points_s": [0.1]}
    assert overlapping_walls(Layout(spec, *GEOMETRY))
    with pytest.raises(LayoutError, match="straights 0 and 2 come 0.065 m close"):
        check_layout(spec, "u", *GEOMETRY)


def test_same_seed_same_layout_and_names():
    assert gen.generate_spec(7) == gen.generate_spec(7)
    assert gen.generate_spec(7)["segments"] != gen.generate_spec(8)["segments"]
    assert load_layout("gen:7", *GEOMETRY).as_dict() == load_layout("gen:7", *GEOMETRY).as_dict()
    assert gen.is_generated("gen:7") and gen.is_generated("gen:*")
    assert not gen.is_generated("gen:") and not gen.is_generated("gen:-1")
    with pytest.raises(gen.GenerationError, match="--turns=9"):
        gen.generate_spec(0, turns=9)
    with pytest.raises(gen.GenerationError, match="--length=0.2"):
        gen.generate_spec(0, turns=2, length=0.2)


def test_config_validation_accepts_generated_names(config):
    for name in ("gen:3", "gen:*"):
        config.task.layout = name
        config_checks.validate(config)
    config.task.layout = "gen:x"
    with pytest.raises(config_checks.ConfigError, match="gen:<seed>"):
        config_checks.validate(config)
    config.task.layout = "gen:3"
    config.offline.num_points = 5
    with pytest.raises(config_checks.ConfigError, match="offline.num_points=5: must be 6"):
        config_checks.validate(config)


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tasks.generate_layout", *args],
                          capture_output=True, text=True, timeout=120)


def test_cli_writes_a_layout_file_and_refuses_to_overwrite(tmp_path):
    out = tmp_path / "maze_a.json"
    res = _run("--seed=3", "--turns=3", "--length=0.8", f"--out={out}")
    assert res.returncode == 0, res.stderr
    spec = json.loads(out.read_text())
    assert spec == gen.generate_spec(3, turns=3, length=0.8, name="maze_a")
    check_layout(spec, "maze_a", *GEOMETRY)
    first = out.read_bytes()
    again = _run("--seed=3", "--turns=3", "--length=0.8", f"--out={out}")
    assert again.returncode == 2 and again.stderr.strip().splitlines() == [
        f"error: --out={out} exists already; add --overwrite to replace it"]
    assert _run("--seed=3", "--turns=3", "--length=0.8", f"--out={out}",
                "--overwrite").returncode == 0
    assert out.read_bytes() == first
    bad = _run("--seed=3", "--turns=9", f"--out={tmp_path / 'b.json'}")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1
    assert "--turns=9" in bad.stderr and not (tmp_path / "b.json").exists()


def _env(config, layout, **task):
    from tasks.env import MazeEnv

    cfg = copy.deepcopy(config)
    cfg.task.layout = layout
    for k, v in task.items():
        setattr(cfg.task, k, v)
    return MazeEnv(cfg.task, cfg.controller, seed=0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_generated_layout_resets_at_entrance_offline_points_and_along_the_centreline(config,
                                                                                     seed):
    env = _env(config, f"gen:{seed}")
    obs = env.reset()
    assert obs[8] == pytest.approx(config.task.tip_height, abs=1e-4)
    lay = env.layout
    balls = env.task.ball_positions()[:, :2]
    np.testing.assert_allclose(balls[0], lay.point_at(lay.ball_start_s), atol=1e-3)
    for p in lay.offline_points(6):
        obs = env.reset(start_xy=p)
        np.testing.assert_allclose(obs[6:8], p, atol=1e-4)
        assert np.linalg.norm(obs[:3]) < 1.0  # not started inside a wall or a ball
        assert np.min(np.linalg.norm(balls - p, axis=1)) > 0.035  # peg clear of every ball
    # The whole centreline lies in the reachable workspace: the start IK reaches every point.
    env = _env(config, f"gen:{seed}", ball_count=0)
    for s in np.arange(0.02, lay.length, 0.04).tolist() + [lay.length]:
        p = lay.point_at(s)
        obs = env.reset(start_xy=p)
        np.testing.assert_allclose(obs[6:8], p, atol=1e-4, err_msg=f"s={s:.2f}")


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scripted_follower_reaches_the_goal_without_balls(config, seed):
    cfg = copy.deepcopy(config)
    cfg.task.layout, cfg.task.ball_count = f"gen:{seed}", 0
    res = follow(cfg.task, cfg.controller, k=1000.0, dp=0.02, actions=150, gamma=0.9)
    assert res["success"] and not res["violation"], res
    assert res["layout"] == f"gen:{seed}"


@pytest.mark.slow
def test_family_draws_a_new_layout_every_episode_from_the_seeded_stream(config):
    env = _env(config, gen.FAMILY)
    names = []
    for episode in range(3):
        env.seed(100 + episode)
        obs = env.reset()
        names.append(env.layout.name)
        assert obs[7] == pytest.approx(config.task.start_offset, abs=0.006)
        env.step(np.array([0.0, 0.0, 0.0, 1.0]))
        # The compiled model holds exactly this episode's walls (rebuilt at reset).
        bound = env.physics.bind(env.task.arena.walls)
        assert len(env.task.arena.walls) == len(env.layout.walls)
        np.testing.assert_allclose(bound.pos[:, :2], [w.center for w in env.layout.walls])
        np.testing.assert_allclose(bound.size[:, 0], [w.half_length for w in env.layout.walls])
    assert len(set(names)) == 3 and all(gen.is_generated(n) and n != gen.FAMILY for n in names)
    env.seed(101)
    env.reset()
    assert env.layout.name == names[1]  # same episode seed, same layout


def test_family_offline_starts_use_each_episodes_own_maze(config):
    """gen:*: a start given as callable(layout) is resolved on the maze the reset has drawn, so
    offline point 0 of every episode lies on that episode's centreline."""
    env = _env(config, gen.FAMILY, ball_count=0)
    n = config.offline.num_points
    names = set()
    for _ in range(3):
        obs = env.reset(start_xy=lambda lay: lay.offline_points(n)[0])
        names.add(env.layout.name)
        np.testing.assert_allclose(obs[6:8], env.layout.offline_points(n)[0], atol=2e-3)
    assert len(names) == 3  # a new maze every episode
