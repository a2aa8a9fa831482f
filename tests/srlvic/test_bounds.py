"""Bounds checked before any work (D-REL-6, D-REL-8, D-REL-9): seeds per launch, the arm's reach,
the constraint buffer's capacity, experiment and study names confined to experiments/. Each gives
one line and exit 2; real configs, real layout files, the real CLIs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from experiments import srl_vic, std_rl_vic
from srlvic.core import run_record
from srlvic.core.train_state import TrainState
from srlvic.run import bounds, cli, config_checks, identity, plan, study
from tasks import layouts

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _run(module: str, *args: str, timeout: int = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", module, *args, "--noprogress"],
                          capture_output=True, text=True, cwd=ROOT, timeout=timeout)


def _one_error(out: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert out.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: "), out.stderr
    return lines[0]


# -- seeds ----------------------------------------------------------------------------------------
def test_seed_ranges_are_bounded():
    assert plan.parse_seeds(f"0-{bounds.MAX_SEEDS - 1}")[-1] == bounds.MAX_SEEDS - 1
    for text in (f"0-{bounds.MAX_SEEDS}", "0-600,700-1300", "0-100000000000"):
        start = time.perf_counter()
        with pytest.raises(cli.LaunchError, match=f"{bounds.MAX_SEEDS} seeds at most"):
            plan.parse_seeds(text)
        assert time.perf_counter() - start < 1.0  # counted, never expanded


def test_a_huge_seed_range_exits_2_at_once(tmp_path):
    start = time.perf_counter()
    out = _run("srlvic.launch", "--config=experiments/srl_vic.py:smoke",
               f"--workdir={tmp_path / 'w'}", "--seeds=0-100000")
    assert "1000 seeds at most" in _one_error(out)
    assert time.perf_counter() - start < 60 and not (tmp_path / "w").exists()


# -- the arm's reach ------------------------------------------------------------------------------
def _flat(config) -> dict:
    return config_checks._flatten(config.to_dict())


def test_every_named_and_generated_layout_is_in_reach():
    for name in layouts.available_layouts() + ["gen:0", "gen:7", "gen:*"]:
        config = srl_vic.get_config("smoke")
        config.task.layout = name
        config_checks.validate(config)


def test_a_layout_with_a_10_m_straight_is_out_of_reach(tmp_path, monkeypatch):
    spec = json.loads(open(os.path.join(config_checks.layout_dir(), "straight.json")).read())
    spec.update(name="long", segments=[{"straight": 10.0}])
    (tmp_path / "long.json").write_text(json.dumps(spec))
    monkeypatch.setenv("SRLVIC_LAYOUT_PATH", str(tmp_path))  # D-LAY-1
    config = srl_vic.get_config("smoke")
    config.task.layout = "long"
    path, value, allowed = bounds.reach(_flat(config))
    assert (path, value) == ("task.layout", "long")
    assert "reaches (0.000, 10.000) m" in allowed and "outside the arm's reach" in allowed
    config.task.layout = "straight"
    assert bounds.reach(_flat(config)) is None


def test_a_maze_moved_out_of_reach_exits_2(tmp_path):
    out = _run("srlvic.launch", "--config=experiments/srl_vic.py:smoke",
               f"--workdir={tmp_path / 'w'}", "--config.task.maze_origin=(1.4, -0.1, 0.0)")
    line = _one_error(out)
    assert "config.task.layout='shape_1'" in line and "outside the arm's reach" in line, line
    assert not (tmp_path / "w").exists()


# -- the constraint buffer ------------------------------------------------------------------------
def test_the_constraint_buffer_must_hold_the_offline_data():
    config = srl_vic.get_config("quick")
    config.agent.replay_capacity = 5000
    with pytest.raises(config_checks.ConfigError) as err:
        config_checks.validate(config)
    assert str(err.value).startswith("config.agent.replay_capacity=5000: must be >= "
                                     "offline.transitions=10000")
    config.agent.constraint_capacity = 9999
    with pytest.raises(config_checks.ConfigError, match="config.agent.constraint_capacity=9999"):
        config_checks.validate(config)
    config.agent.constraint_capacity = 10000
    config_checks.validate(config)
    state = TrainState(config)
    assert state.constraint_buffer.capacity == 10000 and state.task_buffer.capacity == 5000
    sac = std_rl_vic.get_config("quick")  # no constraint buffer, nothing to hold
    sac.agent.replay_capacity = 5000
    config_checks.validate(sac)


@pytest.mark.parametrize("key, default, other", [
    ("constraint_capacity", 0, 20000),  # D-REL-9: 0 = as before the key
    ("gate_relieve_tangential", 2.0, 0.3),  # D-SAFE-10: 2.0 bounds nothing
    ("gate_relieve_tangential_below", 0.0, 5.0),  # D-SAFE-13: the bound in every contact
    ("gate_soft", False, True),  # D-SAFE-12: the gate's actions keep their stiffness
    ("risk_obs", "wrench", "wrench_position"),  # D-SAFE-11: the paper's critic input
    ("critic", "target", "crossq"),  # D-LEARN-12: SAC's critic, the actor every step, beta1
    ("policy_delay", 1, 3),
    ("adam_beta1", 0.9, 0.5),
    ("critic_heads", 2, 10),  # D-LEARN-13: SAC's twins, the target's minimum over both
    ("critic_target_heads", 2, 1),
])
def test_a_key_at_its_as_before_value_keeps_every_trial_identity(key, default, other):
    config = srl_vic.get_config("quick")
    plain = run_record.config_dict(config)
    assert plain["agent"].pop(key) == default
    assert identity.config_hash(config) == identity.config_hash(plain)
    config.agent[key] = other
    assert identity.config_hash(config) != identity.config_hash(plain)


# -- experiment and study names -------------------------------------------------------------------
def _study_file(tmp_path, experiments) -> str:
    path = tmp_path / "s.py"
    path.write_text("def get_study(variant=None):\n"
                    f"    return {{'name': 's', 'experiments': {experiments!r}, "
                    "'variant': 'smoke', 'seeds': '0'}\n")
    return str(path)


def test_experiment_names_resolve_inside_experiments(tmp_path):
    outside = "../scripts/compare_records"  # a real file, outside experiments/
    assert os.path.isfile(os.path.join(study.EXPERIMENTS_DIR, outside + ".py"))
    spec = study.load_study(_study_file(tmp_path, [outside]))
    with pytest.raises(cli.LaunchError, match="not a name in .*experiments"):
        study.resolve_trials(spec, str(tmp_path / "w"), {})
    out = _run("srlvic.study", f"--study={_study_file(tmp_path, [outside])}",
               f"--workdir={tmp_path / 'w'}")
    assert "give an explicit path ending in .py" in _one_error(out)
    explicit = os.path.join(ROOT, "experiments", "srl_vic.py")  # an explicit path is taken as is
    trials = study.resolve_trials(study.load_study(_study_file(tmp_path, [explicit])),
                                  str(tmp_path / "w"), {})
    assert [cfg.name for cfg, _, _ in trials] == ["srl_vic-smoke"]


def test_a_study_name_is_a_file_of_experiments_studies():
    assert study.load_study("quick:smoke")["name"] == "quick-smoke"
    with pytest.raises(cli.LaunchError, match="not a name in"):
        study.load_study("../../tests/x:smoke")
