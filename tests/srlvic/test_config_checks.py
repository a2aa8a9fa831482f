"""Validation before anything runs (S38): a bad value gets one line naming the field, exit status 2,
no traceback and no run directory. Needs no environment: every case fails before the trainer."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from experiments import base, srl_vic
from srlvic.run import config_checks

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SMOKE = os.path.join(ROOT, "experiments", "srl_vic.py") + ":smoke"


def _launch(tmp_path, *args: str, config: str = SMOKE) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "srlvic.launch", f"--workdir={tmp_path / 'runs'}"]
    if config:
        cmd.append(f"--config={config}")
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=60, cwd=tmp_path)


# (override or flag, text the one line must contain): at least 10 kinds of bad value.
BAD = [
    ("--config.task.k_min=2000", "task.k_max"),  # stiffness bounds k_min < k_max
    ("--config.task.k_min=-5", "task.k_min"),  # stiffness must be > 0
    ("--config.agent.eps_risk=1.5", "agent.eps_risk"),
    ("--config.agent.gamma_risk=0", "agent.gamma_risk"),
    ("--config.agent.gamma=1.0", "agent.gamma"),
    ("--config.task.layout=no_such_maze", "task.layout"),
    ("--config.task.reward=shaped", "task.reward"),
    ("--config.task.violation_signal=peak", "task.violation_signal"),
    ("--config.task.constant_stiffness=100", "task.constant_stiffness"),
    ("--config.protocol.episodes=0", "protocol.episodes"),
    ("--config.task.horizon=-1", "task.horizon"),
    ("--config.agent.hidden=0", "agent.hidden"),
    ("--config.agent.batch_size=0", "agent.batch_size"),
    ("--config.offline.num_points=5", "offline.num_points"),  # the layout lists 6 (S21)
    ("--config.agent.updates_per_step=0", "agent.updates_per_step"),
    ("--config.task.action_period=0.0015", "task.action_period"),
    ("--config.agent.pos_fraction=1", "agent.pos_fraction"),
    ("--config.agent.algorithm=ppo", "agent.algorithm"),
    ("--config.agent.risk_obs=position", "agent.risk_obs"),
    ("--config.agent.critic=redq", "agent.critic"),  # D-LEARN-12
    ("--config.agent.policy_delay=0", "agent.policy_delay"),
    ("--config.agent.adam_beta1=1.0", "agent.adam_beta1"),
    ("--config.agent.critic_heads=1", "agent.critic_heads"),  # D-LEARN-13
    ("--config.agent.critic_target_heads=3", "agent.critic_target_heads"),  # > the 2 heads
    ("--config.controller.implementation=slow", "controller.implementation"),
    ("--config.task.maze_origin=(1,2)", "task.maze_origin"),
    ("--config.name=../escape", "name"),
    # ml-collections' and absl's own errors
    ("--config.agent.no_such_key=1", "agent.no_such_key"),  # unknown key
    ("--config.agnt.eps_risk=0.5", "agnt.eps_risk"),  # unknown section
    ("--config.agent.hidden=1.5", "config.agent.hidden"),  # malformed (int expected)
    ("--config.agent.eps_risk=abc", "config.agent.eps_risk"),  # malformed (float expected)
    ("--no_such_flag=1", "no_such_flag"),  # absl: unknown flag
    ("--workers=x", "workers"),  # absl: malformed flag value
    ("--launcher=cloud", "launcher"),  # absl: enum
    ("--seeds=2-0", "--seeds"),
    ("--seeds=a", "--seeds"),
    ("--launcher=slurm", "slurm_partition"),
    # absl validators (srlvic.run.cli.require, lower_bound=): absl's "flag " prefix dropped
    ("--workdir=", "--workdir: required (root of the run directories)"),
    ("--workers=-1", "--workers=-1: -1 is not a non-negative integer"),
    ("--slurm_cpus=0", "--slurm_cpus=0: 0 is not a positive integer"),
    ("--slurm_time_min=0", "--slurm_time_min=0"),
    ("--slurm_mem_gb=0", "--slurm_mem_gb=0: 0 is not a positive integer"),
]


@pytest.mark.parametrize("arg,field", BAD, ids=[b[0] for b in BAD])
def test_bad_value_one_line_exit_2_no_dir(tmp_path, arg, field):
    result = _launch(tmp_path, arg)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert field in lines[0], lines[0]
    assert "Traceback" not in result.stderr
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    "config,field",
    [
        (os.path.join(ROOT, "experiments", "srl_vic.py") + ":fast", "unknown variant"),
        (os.path.join(ROOT, "experiments", "missing.py"), "--config"),
        ("", "--config"),
    ],
)
def test_bad_config_file_or_variant(tmp_path, config, field):
    result = _launch(tmp_path, config=config)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], result.stderr
    assert not (tmp_path / "runs").exists()


def test_defaults_and_every_variant_are_valid():
    config_checks.validate(base.get_config())
    for variant in ("paper", "quick", "smoke"):
        config_checks.validate(srl_vic.get_config(variant))


def test_every_declared_rule_names_a_real_field():
    """A rule for a key base.py no longer has would silently check nothing."""
    flat = config_checks._flatten(base.get_config().to_dict())
    assert not [path for path in config_checks.RULES if path not in flat]


def test_layouts_are_listed_from_disk():
    names = config_checks.available_layouts()
    assert base.get_config().task.layout in names


@pytest.mark.parametrize(
    "path,value",
    [("agent.eps_risk", 0.0), ("task.k_max", 200.0), ("agent.tau", 1.5), ("offline.transitions", 3),
     ("task.c_pos", float("nan")), ("agent.learn_alpha", 1), ("protocol.eval_every", 10**6),
     ("agent.compile", "yes"), ("agent.compile_after", -1)],
)
def test_validate_raises_config_error(path, value):
    config = srl_vic.get_config("smoke").to_dict()  # a plain dict: ml-collections would type-check
    section, key = path.split(".")
    config[section][key] = value
    with pytest.raises(config_checks.ConfigError, match=path.split(".")[-1]):
        config_checks.validate(config)


def test_constant_stiffness_in_range_is_valid():
    config = srl_vic.get_config("smoke")
    config.task.constant_stiffness = 300.0
    config_checks.validate(config)


# ------------------------------------------------------------------- files and sizes
@pytest.fixture()
def layout_file(tmp_path_factory, monkeypatch):
    """Writes <unique>.json into a temporary directory on the layout search path
    ($SRLVIC_LAYOUT_PATH, D-LAY-1; subprocesses inherit it), never into tasks/layouts/."""
    import uuid

    directory = tmp_path_factory.mktemp("layouts")
    monkeypatch.setenv("SRLVIC_LAYOUT_PATH", str(directory))

    def write(text_or_spec) -> str:
        name = f"zz_test_{uuid.uuid4().hex[:8]}"
        if isinstance(text_or_spec, dict):
            text_or_spec = json.dumps(dict(text_or_spec, name=name))
        (directory / f"{name}.json").write_text(text_or_spec)
        return name

    yield write


def _one_line_exit_2(result, *words):
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    for word in words:
        assert word in lines[0], lines[0]
    assert "Traceback" not in result.stderr


SHAPE_1 = {
    "heading": [0.0, 1.0], "offline_points_s": [0.08, 0.18, 0.24, 0.44, 0.52, 0.62],
    "segments": [{"straight": 0.2735}, {"turn": "right"}, {"straight": 0.15}, {"turn": "left"},
                 {"straight": 0.28}],
}


@pytest.mark.parametrize(
    "content,words",
    [
        ('{"heading": [0, 1], "segments": [', ["broken JSON", "line 1"]),
        (dict(SHAPE_1, segments=[{"straight": 0.3}, {"turn": "back"}, {"straight": 0.3}]),
         ["turn='back'"]),
        (dict(SHAPE_1, segments=[{"straight": -0.7}]), ["straight=-0.7"]),
        (dict(SHAPE_1, walls=[]), ["unknown key(s) 'walls'"]),
    ],
    ids=["broken-json", "unknown-turn", "negative-straight", "unknown-key"],
)
def test_bad_layout_file_one_line_exit_2_no_dir(tmp_path, layout_file, content, words):
    name = layout_file(content)
    result = _launch(tmp_path, f"--config.task.layout={name}")
    _one_line_exit_2(result, "task.layout", name, *words)
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    "arg,words",
    [
        ("--config.agent.batch_size=5000", ["agent.batch_size=5000", "offline.transitions=2000"]),
        # smoke: 3 episodes x 20 actions = 60 transitions at most in the replay
        ("--config.agent.batch_size=60", ["agent.batch_size=60", "must be < 60"]),
    ],
)
def test_batch_larger_than_the_data_can_supply(tmp_path, arg, words):
    _one_line_exit_2(_launch(tmp_path, arg), *words)
    assert not (tmp_path / "runs").exists()


def _launch_in(workdir, *args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "srlvic.launch", f"--workdir={workdir}", f"--config={SMOKE}"]
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=60, cwd=ROOT)


def test_workdir_that_is_a_file(tmp_path):
    file = tmp_path / "runs.txt"
    file.write_text("not a directory\n")
    _one_line_exit_2(_launch_in(file), "--workdir", "is a file")
    _one_line_exit_2(_launch_in(file / "sub"), "--workdir", "is a file, not a directory")
    assert file.read_text() == "not a directory\n"


def test_workdir_not_writable(tmp_path):
    if os.geteuid() != 0:  # permission bits stop everyone but root
        locked = tmp_path / "locked"
        locked.mkdir(mode=0o500)
        _one_line_exit_2(_launch_in(locked / "runs"), "--workdir", "cannot write")
    # sysfs refuses new entries even to root; a read-only mount reads the same (EROFS).
    if not os.path.isdir("/sys") or os.access("/sys", os.W_OK) and _can_create("/sys"):
        pytest.skip("no unwritable directory to try on this machine")
    _one_line_exit_2(_launch_in("/sys/srlvic-runs"), "--workdir", "cannot write in /sys")


def _can_create(directory: str) -> bool:
    import tempfile

    try:
        fd, path = tempfile.mkstemp(dir=directory)
    except OSError:
        return False
    os.close(fd)
    os.unlink(path)
    return True


@pytest.mark.parametrize("path, allowed", [
    ("task.obstacle", "OBSTACLES"), ("task.ball_condim", "CONDIMS"),
    ("task.floor_condim", "CONDIMS"), ("task.violation_signal", "VIOLATION_SIGNALS"),
    ("task.reward", "REWARDS"), ("task.friction_cone", "FRICTION_CONES"),
    ("controller.damping", "DAMPINGS"), ("controller.implementation", "IMPLEMENTATIONS"),
    ("agent.algorithm", None),
])
def test_categorical_rules_take_exactly_the_values_the_code_dispatches_on(path, allowed):
    """D-ARCH-11: each categorical field's allowed values are the tuple the code uses
    (tasks.choices; the learners' srlvic.agents.ALGORITHMS): every member passes, nothing else."""
    from srlvic.agents import ALGORITHMS
    from tasks import choices
    values = ALGORITHMS if allowed is None else getattr(choices, allowed)
    rule = config_checks.RULES[path]
    assert all(rule(v) is None for v in values)
    assert rule("no such value") is not None and rule(-1) is not None
    if path in ("task.reward", "task.violation_signal", "controller.implementation"):
        # the environment's own guard (for callers without the launcher) uses the same tuple
        from tasks import maze_task
        assert getattr(maze_task, allowed) is values
