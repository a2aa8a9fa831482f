"""Every experiment file (S23-S26, S40): its variants load and validate, it overrides only what its
docs/design.md entry says, `quick` touches only the S26 levers, and its smoke variant runs end to
end."""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys

import pytest

from experiments import base, variants
from srlvic.run import config_checks, identity

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# What each experiment changes relative to base.py (besides its name), per its docs/design.md entry.
EXPERIMENTS = {
    "srl_vic": {},  # S23
    "std_rl_vic": {"agent.algorithm": "sac"},  # S24
    "srl_k300": {"task.constant_stiffness": 300.0},  # S25
    "srl_k1000": {"task.constant_stiffness": 1000.0},  # S25
}
# S26: `quick` may scale the episodes, updates per step, network width and horizon (plus the size
# of the offline stage and how often it evaluates / records steps), never the task itself.
QUICK_LEVERS = {
    "protocol.episodes", "task.horizon", "agent.updates_per_step", "agent.hidden",
    "agent.risk_hidden", "agent.recovery_hidden", "offline.transitions", "offline.pretrain_updates",
    "protocol.eval_every", "protocol.steps_every",
    # the ladder's levers beyond S26: learned temperature (S19 option), a deterministic budget
    "agent.learn_alpha", "protocol.step_budget",
    # the learner set of D-LEARN-11: offline data in the task batches, LayerNorm critics, offline
    # moves in contact, a 20-episode final test, and the safety layer's options (Recovery RL only)
    "agent.offline_task_fraction", "agent.critic_layernorm", "offline.contact_starts",
    "offline.ball_starts", "protocol.final_test_episodes",
    "protocol.final_test_stochastic_episodes",
    "agent.recovery_loss_action", "agent.gate_recheck", "agent.gate_relieve",
    "agent.gate_relieve_retreat",
}


def _flat(config) -> dict:
    return config_checks._flatten(config.to_dict())


def _diff(a, b) -> dict:
    fa, fb = _flat(a), _flat(b)
    assert fa.keys() == fb.keys()
    return {k: fb[k] for k in fa if fa[k] != fb[k]}


def _get(stem: str, variant: str | None):
    return importlib.import_module(f"experiments.{stem}").get_config(variant)


def test_experiment_files_are_the_expected_ones():
    files = {f[:-3] for f in os.listdir(os.path.join(ROOT, "experiments"))
             if f.endswith(".py")
             and f not in ("__init__.py", "base.py", "variants.py", "from_record.py")}
    assert files == set(EXPERIMENTS)


def _committed_records() -> list[str]:
    found = []
    for dirpath, _, files in os.walk(os.path.join(ROOT, "results")):
        if "config.json" in files and "episodes.csv" in files:
            found.append(os.path.relpath(dirpath, ROOT))
    return sorted(found)


@pytest.mark.parametrize("run", _committed_records())
def test_from_record_rebuilds_every_committed_trial(run):
    """experiments/from_record.py: the record's own values, the keys added since filled in as
    the code behaved before them, and a config the launcher accepts."""
    from experiments import from_record

    with open(os.path.join(ROOT, run, "config.json")) as f:
        recorded = config_checks._flatten(json.load(f)["config"])
    config = from_record.get_config(os.path.join(ROOT, run))
    flat = _flat(config)
    assert set(_flat(base.get_config())) <= set(flat)  # nothing the code reads is missing
    assert {k: flat[k] for k in recorded} == {k: tuple(v) if isinstance(v, list) else v
                                              for k, v in recorded.items()}
    for key, value in from_record.AS_BEFORE.items():
        if key not in recorded:
            assert flat[key] == value
    config_checks.validate(config)


def test_from_record_needs_a_run():
    from experiments import from_record

    with pytest.raises(ValueError, match="from_record.py:RUN"):
        from_record.get_config(None)


@pytest.mark.parametrize("stem", EXPERIMENTS)
@pytest.mark.parametrize("variant", [None, *variants.VARIANTS])
def test_variant_loads_validates_and_is_named(stem, variant):
    config = _get(stem, variant)
    config_checks.validate(config)
    assert config.name == f"{stem}-{variant or 'paper'}"  # S36


@pytest.mark.parametrize("stem", EXPERIMENTS)
def test_paper_variant_overrides_only_its_spec_entry(stem):
    diff = _diff(base.get_config(), _get(stem, "paper"))
    diff.pop("name")
    assert diff == EXPERIMENTS[stem]


@pytest.mark.parametrize("stem", EXPERIMENTS)
def test_quick_scales_only_the_protocol(stem):
    diff = _diff(_get(stem, "paper"), _get(stem, "quick"))
    diff.pop("name")
    assert set(diff) <= QUICK_LEVERS
    assert not [k for k in diff if k.startswith("task.") and k != "task.horizon"]


def test_unknown_variant_is_refused():
    with pytest.raises(ValueError, match="unknown variant"):
        _get("srl_vic", "fast")


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("experiments_runs")


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory):
    # One offline-dataset cache for the whole test session (the dataset is keyed by its collection
    # config, so tests that share it get exactly what a fresh collection would give).
    return tmp_path_factory.getbasetemp() / "datasets"


@pytest.mark.slow
@pytest.mark.parametrize("stem", EXPERIMENTS)
def test_smoke_variant_runs_end_to_end(stem, workdir, dataset_dir):
    file = os.path.join(ROOT, "experiments", f"{stem}.py")
    cmd = [sys.executable, "-m", "srlvic.launch", f"--config={file}:smoke", f"--workdir={workdir}",
           f"--config.offline.dataset_dir={dataset_dir}", "--noprogress"]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]

    config = _get(stem, "smoke")
    config.offline.dataset_dir = str(dataset_dir)
    trial = workdir / f"{stem}-smoke" / "seed_0"
    record = json.loads((trial / "config.json").read_text())
    assert record["config_hash"] == identity.config_hash(config)
    assert set(record["versions"]) >= {"torch", "mujoco", "dm_control", "numpy"}
    summary = json.loads((trial / "DONE").read_text())
    assert summary["episodes"] == config.protocol.episodes

    def rows(name: str) -> int:
        return len((trial / name).read_text().strip().splitlines()) - 1

    assert rows("episodes.csv") == config.protocol.episodes
    assert rows("evaluation.csv") == config.protocol.final_test_episodes
    if config.agent.algorithm == "recovery_rl":
        assert rows("probe.csv") == config.protocol.probe_actions
    else:
        assert not (trial / "probe.csv").exists()


@pytest.mark.slow
def test_report_builds_from_the_smoke_runs(workdir, tmp_path):
    """`python -m analysis.report` on the real smoke records of every experiment file
    (the end-to-end test above filled `workdir`; run alone, this test makes them first)."""
    missing = [s for s in EXPERIMENTS if not (workdir / f"{s}-smoke" / "seed_0" / "DONE").exists()]
    for stem in missing:
        file = os.path.join(ROOT, "experiments", f"{stem}.py")
        subprocess.run([sys.executable, "-m", "srlvic.launch", f"--config={file}:smoke",
                        f"--workdir={workdir}", "--noprogress"], check=True, capture_output=True,
                       timeout=300, cwd=ROOT)
    out = tmp_path / "report"
    result = subprocess.run([sys.executable, "-m", "analysis.report", f"--runs={workdir}",
                             f"--out={out}"], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr[-3000:]
    report = (out / "report.md").read_text()
    for stem in EXPERIMENTS:
        assert f"{stem}-smoke" in report
    pngs = {p.name for p in out.glob("*.png")}
    assert "learning_curves.png" in pngs
    assert {f"traj_{s}-smoke.png" for s in EXPERIMENTS} <= pngs
    assert any(name.startswith("probe_srl_vic-smoke") for name in pngs)
