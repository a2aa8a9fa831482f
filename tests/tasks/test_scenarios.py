"""Task scenarios as data (tasks/scenarios/*.json): resolution, command-line precedence, errors."""

import copy
import json
import subprocess
import sys

import pytest

from tasks.scenarios import apply_scenario, available_scenarios, load_scenario


def test_the_ladder_scenarios_exist():
    assert {"straight", "open", "paper"} <= set(available_scenarios())


@pytest.mark.parametrize("name, layout, balls", [
    ("straight", "straight", 0), ("open", "shape_1", 0), ("paper", "shape_1", 3),
])
def test_apply_sets_layout_and_obstacles(config, name, layout, balls):
    task = copy.deepcopy(config.task)
    task.scenario = name
    apply_scenario(task)
    assert (task.layout, task.ball_count) == (layout, balls)


def test_explicit_keys_win(config):
    task = copy.deepcopy(config.task)
    task.scenario = "open"
    task.layout = "shape_2"
    apply_scenario(task, explicit=["task.layout"])
    assert (task.layout, task.ball_count) == ("shape_2", 0)


def test_paper_scenario_is_the_default_task(config):
    """The default config already holds the paper scenario's values (no resolution needed)."""
    assert config.task.scenario == "paper"
    for key, value in load_scenario("paper").items():
        assert config.task[key] == value


def test_unknown_scenario_names_the_choices(config):
    task = copy.deepcopy(config.task)
    task.scenario = "nope"
    with pytest.raises(ValueError, match="available: .*open"):
        apply_scenario(task)


@pytest.mark.slow
def test_follow_cli_resolves_the_scenario_and_reports_both_rewards(config):
    out = subprocess.run(
        [sys.executable, "-m", "tasks.follow", "--config.task.scenario=straight", "--k=1000",
         "--dp=0.03", "--actions=40", "--json"], capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    assert res["layout"] == "straight" and res["ball_count"] == 0
    assert res["success"] and not res["violation"] and res["steps"] <= 30
    assert set(res["return"]) == set(res["discounted_return"]) == {"paper", "progress"}
    # progress reward: c_progress x centreline gain from the start + r_goal (no violation, exit).
    t = config.task
    gain = res["progress_m"] - t.start_offset
    assert res["return"]["progress"] == pytest.approx(t.c_progress * gain + t.r_goal, abs=3)
    assert res["discounted_return"]["progress"] < res["return"]["progress"]


@pytest.mark.parametrize("args, match", [
    (["--config.task.scenario=nope"], "scenario"),
    (["--dp=0.5"], "--dp"),
    (["--k=0"], "--k"),
])
def test_follow_cli_bad_input_exits_2_with_one_line(args, match):
    out = subprocess.run([sys.executable, "-m", "tasks.follow", *args, "--actions=2"],
                         capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    lines = [ln for ln in out.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and match in lines[0], out.stderr
