"""D-LEARN-10: the obstacle-mass curriculum. The factor rises linearly from the start mass to the
task's; a training env's obstacles weigh it, an evaluation env's never; lighter obstacles move
further under the same scripted pushes; the trainer sets it from its step counter."""

from __future__ import annotations

import numpy as np
import pytest

from tasks.curriculum import train_mass_scale
from tasks.env import MazeEnv
from tasks.follower import LOOKAHEAD, follower_move
from tasks.scenarios import apply_scenario


def _paper(config):
    with config.task.unlocked():
        config.task.scenario = "paper"
        apply_scenario(config.task)
    return config


def test_the_factor_rises_linearly_to_one(config):
    t = config.task
    assert train_mass_scale(t, 0) == 1.0  # off by default
    t.train_ball_mass_from, t.train_ball_mass_steps = 0.5, 1000
    first = 0.5 / t.ball_mass
    assert train_mass_scale(t, 0) == pytest.approx(first)
    assert train_mass_scale(t, 500) == pytest.approx((first + 1.0) / 2)
    assert train_mass_scale(t, 1000) == train_mass_scale(t, 10**6) == 1.0


def test_training_episodes_weigh_the_factor_and_tests_never(config):
    _paper(config)
    train = MazeEnv(config.task, config.controller, 0, training=True)
    test = MazeEnv(config.task, config.controller, 0, training=False)
    om = train.task._obstacle_mass
    balls = om.bodies[om.mass0 > 0.1]  # the balls themselves, not their attachment frames
    assert len(balls) == config.task.ball_count
    assert np.allclose(om.mass0[om.mass0 > 0.1], config.task.ball_mass)
    for env in (train, test):
        env.task.ball_mass_scale = 0.25
        env.reset()
    assert np.allclose(train.physics.model.body_mass[balls], 0.25 * config.task.ball_mass)
    assert np.allclose(test.physics.model.body_mass[balls], config.task.ball_mass)
    inertia0 = om.inertia0[om.mass0 > 0.1]
    assert np.allclose(train.physics.model.body_inertia[balls], 0.25 * inertia0)
    train.task.ball_mass_scale = 1.0
    train.reset()  # back to the compiled values exactly
    assert np.array_equal(train.physics.model.body_mass[om.bodies], om.mass0)
    assert np.array_equal(train.physics.model.body_inertia[om.bodies], om.inertia0)


def _push(env, actions: int) -> float:
    """K = 300 follower moves of 3 cm from the entrance; the progress reached."""
    lay, cfg = env.layout, env.task_cfg
    env.reset(start_xy=lay.point_at(cfg.start_offset))
    info = {"progress_m": 0.0}
    for _ in range(actions):
        move = follower_move(lay, env.task.position[:2], 0.03, LOOKAHEAD)
        _, _, term, trunc, info = env.step(np.array([-1.0, -1.0, *move / cfg.dp_max]))
        if term or trunc:
            break
    return float(info["progress_m"])


@pytest.mark.slow
def test_lighter_obstacles_move_further(config):
    """The factor reaches the physics: at K = 300 the nominal row stops the follower at the
    curve (test_calibration), a row of a third of the mass does not."""
    _paper(config)
    env = MazeEnv(config.task, config.controller, 0, training=True)
    heavy = _push(env, 60)
    env.task.ball_mass_scale = 1.0 / 3.0
    light = _push(env, 60)
    assert light > heavy + 0.1, (light, heavy)


def test_the_trainer_sets_the_factor_from_its_step_counter(tmp_path):
    from srlvic.core import trainer
    from tests.srlvic.test_trainer import smoke_config

    config = smoke_config(tmp_path / "datasets", episodes=3, algorithm="sac")
    config.task.ball_count = 3
    config.task.train_ball_mass_from = 0.3
    config.task.train_ball_mass_steps = 30
    run, state = trainer.open_trial(config, tmp_path / "trial", None)
    try:
        balls = run.env.task._obstacle_mass.bodies[run.env.task._obstacle_mass.mass0 > 0.1]
        for _ in range(3):
            expected = train_mass_scale(config.task, state.counters.global_step)
            trainer.train_episode(run, state)
            assert run.env.task.ball_mass_scale == expected
            assert np.allclose(run.env.physics.model.body_mass[balls],
                               expected * config.task.ball_mass)
            state.counters.episode += 1
        assert run.env.task.ball_mass_scale > 0.3 / config.task.ball_mass  # it rose
        run.eval_env.reset()
        assert np.allclose(run.eval_env.physics.model.body_mass[balls], config.task.ball_mass)
    finally:
        run.scalar_log.close()
