"""S33, S34, D-GEN-5, D-GEN-7: obstacle kinds and named perturbation sets on the real task."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from srlvic.run import config_checks
from tasks import perturbations
from tasks.env import MazeEnv


def _env(config, **task):
    cfg = copy.deepcopy(config)
    for k, v in task.items():
        setattr(cfg.task, k, v)
    return MazeEnv(cfg.task, cfg.controller, seed=0)


def test_deploy_set_loads_and_validates(config):
    p = perturbations.load("deploy")
    assert p.ft_delay_steps == 2 and len(p.ft_bias) == 6
    assert p.task["ball_mass"] > config.task.ball_mass
    config.task.perturbation = "deploy"
    config_checks.validate(config)
    config.task.perturbation = "nope"
    with pytest.raises(config_checks.ConfigError, match="task.perturbation='nope'.*deploy"):
        config_checks.validate(config)


@pytest.mark.parametrize("spec,words", [
    ({"wind": 1}, "unknown key(s) 'wind'"),
    ({"task": {"horizon": 10}}, "unknown key(s) 'task.horizon' (allowed: peg_friction"),
    ({"ft_bias": [1, 2]}, "ft_bias=[1, 2] must be a list of 6"),
    ({"wall_solref": [-0.01, 1.0]}, "time constant"),
    ({"ft_delay_steps": 9}, "ft_delay_steps=9"),
])
def test_bad_perturbation_files_are_refused(spec, words):
    with pytest.raises(ValueError) as err:
        perturbations.check(spec, "bad", perturbations.PERTURBABLE_KEYS)
    assert words in str(err.value) and "\n" not in str(err.value)


def test_deploy_changes_the_model_and_the_sensor(config):
    nominal, deploy = _env(config), _env(config, perturbation="deploy")
    p = perturbations.load("deploy")
    obs0, obs1 = nominal.reset(), deploy.reset()
    assert np.allclose(obs0[:6], 0.0)  # no contact at the start
    # Biased and noisy F/T reading: within 4 sigma of the bias.
    assert np.all(np.abs(obs1[:6] - np.array(p.ft_bias)) <= 4 * np.array(p.ft_noise))
    walls = deploy.physics.bind(deploy.task.arena.walls)
    np.testing.assert_allclose(walls.solref, np.tile(p.wall_solref, (len(walls.solref), 1)))
    balls = deploy.physics.bind([b.geom for b in deploy.task.balls])
    np.testing.assert_allclose(balls.solimp[0], p.ball_solimp)
    body = deploy.physics.bind(deploy.task.balls[0].mjcf_model.find_all("body")[0])
    assert body.mass == pytest.approx(p.task["ball_mass"])
    # The maze sits base_offset away from where the robot believes it is.
    w0 = nominal.physics.bind(nominal.task.arena.walls).xpos
    np.testing.assert_allclose(walls.xpos[:, :2] - w0[:, :2], np.tile(p.base_offset, (len(w0), 1)),
                               atol=1e-12)
    np.testing.assert_allclose(obs1[6:8], obs0[6:8], atol=1e-9)  # same believed start
    deploy.step(np.zeros(4))
    assert len(deploy.task._ft_history) == p.ft_delay_steps + 1


@pytest.mark.parametrize("kind,bodies", [("ball", 3), ("box", 3), ("bolts", 6)])
def test_obstacle_kinds_reset_in_the_slots(config, kind, bodies):
    env = _env(config, obstacle=kind)
    env.reset()
    pos = env.task.ball_positions()
    assert pos.shape == (bodies, 3)
    lay = env.layout
    for i in range(3):  # every slot's obstacles sit around its centreline point
        centre = lay.point_at(config.task.ball_start_s + i * config.task.ball_spacing)
        slot = pos[i * bodies // 3:(i + 1) * bodies // 3, :2]
        assert np.all(np.linalg.norm(slot - centre, axis=1) < 0.005)
    for _ in range(3):
        obs, *_ = env.step(np.zeros(4))
    assert np.all(np.isfinite(obs)) and np.all(env.task.ball_positions()[:, 2] > 0.0)
