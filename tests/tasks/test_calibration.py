"""Calibration facts (S4, S6), measured by the same functions as `python -m tasks.calibrate`."""

import pytest

from tasks import calibrate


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
def test_balls_stop_k300_but_not_k1000(config):
    low = calibrate.ball_push(config.task, config.controller, 300.0)
    high = calibrate.ball_push(config.task, config.controller, 1000.0)
    assert not low["passed"], low
    assert high["passed"] and high["passed_at_action"] <= 100, high


@pytest.mark.slow
def test_k1000_can_push_the_balls_past_the_curve_without_violation(config):
    """S4 (c): with moves of at most 2 cm a K = 1000 push passes the balls below the threshold."""
    safe = calibrate.ball_push(config.task, config.controller, 1000.0, actions=150,
                               dp_max=calibrate.SAFE_PUSH_DP)
    assert safe["passed"], safe
    assert safe["violations"] == 0 and safe["end_force_max_n"] < config.task.force_threshold, safe


@pytest.mark.slow
def test_random_actions_are_healthy(config):
    res = calibrate.random_actions(config.task, config.controller, n=1000, seed=0)
    assert not res["nan"]
    assert res["torque_limit_fraction"] < 0.01
    assert res["max_joint_speed_ratio"] < 1.0
    assert res["outside_channel_actions"] == 0
    assert res["max_penetration_m"] < 0.003
