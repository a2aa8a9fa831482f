"""Calibration facts (S4, S6; docs/calibration.md), measured by the same functions as
`python -m tasks.calibrate`."""

import pytest

from tasks import calibrate
from tasks.follow import follow


@pytest.mark.parametrize("k", [300.0, 1000.0])
def test_wall_push_force_is_k_times_dp(config, k):
    res = calibrate.wall_push(config.task, config.controller, k)
    assert abs(res["end_rel_err"]) < 0.05
    assert abs(res["settled_rel_err"]) < 0.05
    assert res["force_along_normal_n"] < 0  # the wall pushes the peg back (S2 sign)


def test_wall_push_violation_separates_k(config):
    assert calibrate.wall_push(config.task, config.controller, 1000.0)["violates"]
    assert not calibrate.wall_push(config.task, config.controller, 300.0)["violates"]


@pytest.mark.slow
def test_offline_violation_rate_near_the_papers(config):
    """1a on 1,200 moves (the full 40,000 are `python -m tasks.calibrate`): the paper's 0.46 %
    must lie inside the sample's 95 % interval, and the rate itself below 1.5 % (the target band
    is 0.2-1.0 % on the full sample; with 1,200 moves one violation is 0.08 %)."""
    res = calibrate.offline_violation_rate(config.task, config.controller, config.offline, 1200)
    lo, hi = res["rate_ci95"]
    assert lo <= 0.0046 <= hi, res
    assert res["rate"] < 0.015, res


@pytest.mark.slow
@pytest.mark.parametrize("dp", [0.02, 0.03])
def test_k1000_follower_pushes_the_balls_to_the_goal(config, dp):
    """1c (D-CAL-6): at K = 1000 the follower pushes the balls along the last straight and reaches
    the goal within 100 actions, every end-of-action sample under the threshold."""
    ok = follow(config.task, config.controller, k=1000.0, dp=dp, actions=100, gamma=0.9)
    assert ok["success"] and not ok["violation"], ok
    assert ok["end_force_max_n"] < config.task.force_threshold


@pytest.mark.slow
@pytest.mark.parametrize("dp", [0.015, 0.03])
def test_k300_follower_is_stuck_at_the_balls(config, dp):
    """1c (D-CAL-6): at K = 300 the follower cannot push the balls to the goal inside the quick
    horizon (150 actions): it ends within 12 cm of where the ball row started (the goal is 24 cm
    past it), never violating."""
    res = follow(config.task, config.controller, k=300.0, dp=dp, actions=150, gamma=0.9)
    assert not res["success"] and not res["violation"], res
    assert res["furthest_progress_m"] < config.task.ball_start_s + 0.12, res


@pytest.mark.slow
def test_random_actions_are_healthy(config):
    res = calibrate.random_actions(config.task, config.controller, n=1000, seed=0)
    assert not res["nan"]
    assert res["torque_limit_fraction"] < 0.01
    assert res["max_joint_speed_ratio"] < 1.0
    assert res["outside_channel_actions"] == 0
    assert res["max_penetration_m"] < 0.003
