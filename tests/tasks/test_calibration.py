"""Calibration facts (S4, S6; docs/calibration.md), measured by the same functions as
`python -m tasks.calibrate`."""

import pytest

from tasks import ball_facts, calibrate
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


def _with(config, **task):
    with config.task.unlocked():
        for k, v in task.items():
            setattr(config.task, k, v)
    return config


@pytest.mark.parametrize("layout", ["shape_1", "shape_2", "shape_3", "complex", "gen:0", "gen:7"])
def test_ball_row_sits_in_the_middle_third_before_a_curve(config, layout):
    """1e (D-CAL-7): every ball centre inside the middle third of the path, a curve ahead."""
    row = ball_facts.row_position(_with(config, layout=layout).task)
    assert row["in_middle_third"] and row["passes_a_curve"], row
    assert len(row["ball_centres_s_m"]) == config.task.ball_count


def test_ball_row_rule_can_fail(config):
    """The D-CAL-6 row (past shape_1's last curve) is outside the middle third."""
    row = ball_facts.row_position(_with(config, ball_start_s=0.46).task)
    assert not row["in_middle_third"] and not row["passes_a_curve"], row


@pytest.mark.slow
@pytest.mark.parametrize("dp", [0.018, 0.02])
def test_k1000_follower_pushes_the_balls_round_the_curve(config, dp):
    """1c (D-CAL-7): at K = 1000 the follower pushes the row round the second curve and reaches
    the goal within 100 actions, every end-of-action sample at most 20 N (5 N under the limit)."""
    ok = follow(config.task, config.controller, k=1000.0, dp=dp, actions=100, gamma=0.9)
    assert ok["success"] and not ok["violation"], ok
    assert ok["end_force_max_n"] <= config.task.force_threshold - 5.0, ok
    # The row jams at the curve: the push must be held for 10 or more actions that gain almost
    # nothing (docs/ladder.md, "Why the learners stop at the curve"); 12 at 2 cm.
    assert ok["longest_stall_actions"] >= 10, ok


@pytest.mark.slow
def test_no_stall_in_the_open_maze(config):
    """The stall count can fail: without balls the K = 1000 follower never stalls."""
    _with(config, ball_count=0)
    ok = follow(config.task, config.controller, k=1000.0, dp=0.02, actions=100, gamma=0.9)
    assert ok["success"] and ok["longest_stall_actions"] == 0, ok


@pytest.mark.slow
@pytest.mark.parametrize("dp", calibrate.FOLLOW_DPS)
def test_k300_follower_is_stuck_at_the_balls(config, dp):
    """1c (D-CAL-7): at K = 300 (at most K x dp_max = 9 N) no move size takes the row to the goal
    within the paper's 500 actions, and none violates: the follower ends in the ball row."""
    res = follow(config.task, config.controller, k=300.0, dp=dp, actions=500, gamma=0.9)
    assert not res["success"] and not res["violation"], res
    row = ball_facts.row_position(config.task)
    assert res["furthest_progress_m"] < row["ball_centres_s_m"][-1], (res, row)


@pytest.mark.slow
@pytest.mark.parametrize("layout", ["shape_2", "shape_3", "complex"])
def test_other_layouts_separate_the_stiffnesses(config, layout):
    """1c on every named layout (D-CAL-7): K = 1000 with 1.8 cm moves takes its middle-third row
    to the goal within 100 actions without a violation; K = 300 with 3 cm moves does not reach it
    within 500."""
    _with(config, layout=layout)
    hard = follow(config.task, config.controller, k=1000.0, dp=0.018, actions=100, gamma=0.9)
    assert hard["success"] and not hard["violation"], hard
    soft = follow(config.task, config.controller, k=300.0, dp=0.03, actions=500, gamma=0.9)
    assert not soft["success"] and not soft["violation"], soft


@pytest.mark.slow
def test_paper_straight_is_the_earlier_task(config):
    """The scenario 'paper_straight' rebuilds the D-CAL-6 task (row past the second curve, the
    balls' own friction on MuJoCo's default floor): K = 1000 with 3 cm moves reaches the goal in
    30 actions at 12.85 N, as before D-CAL-7."""
    from tasks.scenarios import apply_scenario

    with config.task.unlocked():
        config.task.scenario = "paper_straight"
        apply_scenario(config.task)
    res = follow(config.task, config.controller, k=1000.0, dp=0.03, actions=100, gamma=0.9)
    assert res["success"] and res["steps"] == 30, res
    assert res["end_force_max_n"] == pytest.approx(12.85, abs=0.3), res


@pytest.mark.slow
def test_push_window_is_at_least_8_n_wide(config):
    """1e (D-CAL-7): pushes K x dp from 13 to 21 N at K = 1000 all take the row to the goal
    within 500 actions without a violation: a window a learner can find."""
    w = ball_facts.push_window(config.task, config.controller, 0.9, pushes=(13.0, 17.0, 21.0))
    assert w["width_n"] >= 8.0, w


@pytest.mark.slow
def test_push_window_can_be_empty(config):
    """The window scan reports no window when the pushes cannot move the row (K = 1000 at 5 N)."""
    w = ball_facts.push_window(config.task, config.controller, 0.9, pushes=(5.0,), actions=60)
    assert w["window_n"] is None and w["width_n"] == 0.0, w


@pytest.mark.slow
def test_random_actions_are_healthy(config):
    res = calibrate.random_actions(config.task, config.controller, n=1000, seed=0)
    assert not res["nan"]
    assert res["torque_limit_fraction"] < 0.01
    assert res["max_joint_speed_ratio"] < 1.0
    assert res["outside_channel_actions"] == 0
    assert res["max_penetration_m"] < 0.003
