"""The scripted offline moves of S21 (tasks.scripted_moves)."""

import numpy as np
import pytest

from tasks import scripted_moves


def test_split_counts():
    assert scripted_moves.split_counts(40_000, 6) == [6667, 6667, 6667, 6667, 6666, 6666]
    assert sum(scripted_moves.split_counts(13, 6)) == 13


def test_random_move_in_box_with_uniform_directions():
    rng = np.random.default_rng(0)
    moves = np.stack([scripted_moves.random_move(rng) for _ in range(4000)])
    assert np.all(np.abs(moves) <= 1.0)
    assert np.linalg.norm(moves[:, 2:], axis=1).max() <= 1.0 + 1e-12
    angles = np.degrees(np.arctan2(moves[:, 3], moves[:, 2])) % 360.0
    hist, _ = np.histogram(angles, bins=4, range=(0, 360))
    assert hist.min() > 850  # ~1000 per quadrant


# -- contact starts (D-SAFE-4) -------------------------------------------------------------------
def _env(config, seed=0):
    from tasks.env import MazeEnv

    env = MazeEnv(config.task, config.controller, seed=seed)
    env.reset()
    return env


def test_contact_sites_of_shape_1(config):
    env = _env(config)
    sites = scripted_moves.contact_sites(env)
    names = [s.name for s in sites]
    # The first and the last straight (+y), both sides each, then the first ball: the middle
    # straight (+x) holds the ball row (D-CAL-7), and without the balls it has its sites too.
    assert names == ["wall-x", "wall+x", "wall-x", "wall+x", "balls"]
    lay, cfg = env.layout, config.task
    margin = cfg.channel_width / 2 + cfg.corner_chamfer + cfg.peg_radius
    for site in sites[:-1]:
        for lo, hi in site.intervals:
            assert hi >= lo
            # never near a turn, the entrance or the goal, never on the ball row
            ends = [0.0, *lay.turn_s, lay.length]
            assert min(abs(s - e) for s in (lo, hi) for e in ends) >= margin - 1e-12
            row = (cfg.ball_start_s - 0.04, cfg.ball_start_s + 2 * cfg.ball_spacing + 0.04)
            assert not (row[0] < lo < row[1] or row[0] < hi < row[1])
        d = np.asarray(site.direction)
        for u in (0.0, 0.5, 1.0):  # pushing across the channel, perpendicular to it
            s = lay.progress(site.point(lay, u))
            assert abs(float(np.dot(d, lay.direction_at(s)))) < 1e-9
    ball = np.asarray(env.task.ball_start_xy()[0])
    start = sites[-1].point(lay, 0.3)
    gap = np.linalg.norm(ball - start) - cfg.ball_radius - cfg.peg_radius
    assert scripted_moves.BALL_GAP <= gap < 0.01  # close to the ball, never touching it
    assert np.allclose(sites[-1].direction, (ball - start) / np.linalg.norm(ball - start))
    for j in ([0.005, 0.005], [-0.005, -0.005]):  # a jittered start clears the walls too
        xy = sites[-1].jittered(lay, 0.0, np.array(j))
        assert scripted_moves.wall_clearance(lay, xy, cfg.peg_radius) > 0
    assert scripted_moves.wall_clearance(lay, lay.point_at(0.1), cfg.peg_radius) == (
        pytest.approx(cfg.channel_width / 2 - cfg.peg_radius))
    config.task.ball_count = 0
    open_names = [s.name for s in scripted_moves.contact_sites(_env(config))]
    assert open_names == ["wall-x", "wall+x", "wall+y", "wall-y", "wall-x", "wall+x"]


@pytest.mark.parametrize("name", ["wall+x", "wall-x", "wall+y", "wall-y", "balls"])
def test_press_reaches_the_force(config, name):
    if name in ("wall+y", "wall-y"):  # the middle straight's walls: free without the balls
        config.task.ball_count = 0
    env = _env(config)
    site = next(s for s in scripted_moves.contact_sites(env) if s.name == name)
    # The ball row rolls away from pushes of about 11 N and more (D-CAL-7): 5 N holds it.
    for force in (5.0,) if name == "balls" else (5.0, 15.0):
        env.reset(start_xy=site.point(env.layout, 0.5))
        obs, f, pushes = scripted_moves.press(env, site.direction, force)
        assert obs is not None and pushes <= scripted_moves.PRESS_ACTIONS
        assert f == pytest.approx(float(np.hypot(obs[0], obs[1])))
        assert abs(f - force) <= max(scripted_moves.PRESS_REL_TOL * force,
                                     scripted_moves.PRESS_ABS_TOL)
        # The environment pushes back against the press (the force points out of the contact).
        assert float(np.dot(obs[:2], site.direction)) < 0
    # 20 N: the ball row gives way (D-CAL-7); the press then ends in its closest contact state,
    # restored, from which the episode goes on.
    env.reset(start_xy=site.point(env.layout, 0.5))
    obs, f, _ = scripted_moves.press(env, site.direction, 20.0)
    assert obs is not None and f >= 5.0 and f == pytest.approx(float(np.hypot(*env._obs()[:2])))
    assert env.step(np.array([-1.0, -1.0, 0.0, 0.0]))[0].shape == (9,)


@pytest.mark.slow
def test_collect_with_contact_and_ball_starts(config):
    o = config.offline
    o.transitions, o.contact_starts, o.ball_starts = 24, 0.5, 0.25
    config.task.horizon = 20
    env = _env(config)
    data = scripted_moves.collect(env, o, np.random.default_rng(0))
    assert len(data["cost"]) == 24
    counts = np.bincount(data["point"], minlength=8)
    assert counts[6] == 6 and counts[7] == 12 and counts[:6].sum() == 6
    f_start = np.hypot(data["obs"][:, 0], data["obs"][:, 1])
    contact, ball = data["point"] == 7, data["point"] == 6
    # Every contact start is pressed into its contact, at about one of the listed forces.
    assert np.all(f_start[contact] >= 1.0), f_start[contact]
    err = np.min(np.abs(f_start[contact][:, None] - np.asarray(o.contact_forces)[None]), axis=1)
    assert np.mean(err <= np.maximum(0.1 * np.asarray(o.contact_forces).min(), 1.0)) >= 0.75
    # Ball starts: in front of the first ball (point noise), not yet touching it.
    site = scripted_moves.contact_sites(env)[-1]
    d = np.linalg.norm(data["obs"][ball, 6:8] - site.point(env.layout, 0.0), axis=1)
    assert np.all(d < o.point_noise * np.sqrt(2) + 1e-3) and np.all(f_start[ball] == 0.0)
    assert np.all(f_start[data["point"] < 6] == 0.0)  # the S21 starts: free space after a reset
    assert scripted_moves.start_counts(o, 24) == (6, 12)
