"""srlvic.study: a study file resolves into validated trials; the smoke study runs end to end."""

from __future__ import annotations

import glob
import os
import re
import subprocess
import sys
from pathlib import Path

import ml_collections
import pytest

from srlvic.run import cli, plan
from srlvic.run import study as S

STUDIES = sorted(p.stem for p in Path("experiments/studies").glob("[a-z]*.py"))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "srlvic.study", *args], capture_output=True,
                          text=True)


def test_grid_points_and_names():
    points = S.grid_points({"agent.eps_risk": (0.5, 0.7), "agent.gamma_risk": (0.65,)})
    assert points == [{"agent.eps_risk": 0.5, "agent.gamma_risk": 0.65},
                      {"agent.eps_risk": 0.7, "agent.gamma_risk": 0.65}]
    assert S.point_suffix(points[0]) == "-eps_risk0.5-gamma_risk0.65"
    assert S.grid_points({}) == [{}]


@pytest.mark.parametrize("current, text, expected", [
    (0.7, "0.5", 0.5), (3, "7", 7), (True, "false", False), ("paper", "progress", "progress"),
    (1.0, 2, 2.0), ((1.0, 2.0), "(3.0, 4.0)", (3.0, 4.0)),
])
def test_set_path_keeps_the_config_type(current, text, expected):
    config = ml_collections.ConfigDict({"agent": {"x": current}})
    S.set_path(config, "agent.x", text)
    assert config.agent.x == expected and type(config.agent.x) is type(expected)


@pytest.mark.parametrize("current, text", [(0.7, "abc"), (3, "1.5"), (True, "yes"), ("a", 3)])
def test_set_path_refuses_other_types(current, text):
    config = ml_collections.ConfigDict({"agent": {"x": current}})
    with pytest.raises(cli.LaunchError, match="agent.x="):
        S.set_path(config, "agent.x", text)
    assert config.agent.x == current


@pytest.mark.parametrize("path, words", [
    ("agent.eps_rsk", "agent.eps_rsk: no such config field (did you mean eps_risk?)"),
    ("agnt.eps_risk", "agnt.eps_risk: no such config field (did you mean agent?)"),
    ("agent", "agent: no such config field"),
])
def test_set_path_names_the_nearest_fields(path, words):
    config = ml_collections.ConfigDict({"agent": {"eps_risk": 0.5}})
    with pytest.raises(cli.LaunchError, match=re.escape(words)):
        S.set_path(config, path, "0.7")
    assert config.to_dict() == {"agent": {"eps_risk": 0.5}}  # nothing added


@pytest.mark.parametrize("stem", STUDIES)
def test_every_study_file_resolves_validated(stem, tmp_path):
    """Smoke test of every study file: all its trials (both variants) resolve and validate."""
    for variant in ("", ":smoke"):
        study = S.load_study(f"experiments/studies/{stem}.py{variant}")
        trials = S.resolve_trials(study, str(tmp_path), {})
        assert len(trials) == len(study["experiments"]) * len(plan.parse_seeds(study["seeds"]))
        stems = {S.entry_parts(e)[0] for e in study["experiments"]}
        assert {c.name.split("-")[0] for c, _, _ in trials} == stems
        assert all(state == "new" for *_, state in trials)
    assert not any(tmp_path.iterdir())  # resolving touches nothing


def test_grid_trials_get_names_of_their_own(tmp_path):
    study = {"name": "g", "experiments": ["srl_vic"], "variant": "smoke", "seeds": "0",
             "overrides": {}, "grid": {"agent.eps_risk": [0.5, 0.6]}}
    trials = S.resolve_trials(study, str(tmp_path), {"task.reward": "progress"})
    assert [c.name for c, _, _ in trials] == ["srl_vic-smoke-eps_risk0.5",
                                              "srl_vic-smoke-eps_risk0.6"]
    assert [c.agent.eps_risk for c, _, _ in trials] == [0.5, 0.6]
    assert all(c.task.reward == "progress" for c, _, _ in trials)


def test_committed_study_trials_are_not_mixed_with_todays_task():
    """The committed quick study ran on the task before D-CAL-7 (now the scenario paper_straight)
    and before the keys added since: each trial's own config.json still hashes to the hash it
    records, and resolving today's study into that directory is refused with one line rather than
    resumed or counted as finished."""
    import json

    from srlvic.run import identity

    runs = "results/quick/earlier/progress"
    for cfg_file in sorted(glob.glob(f"{runs}/*/seed_*/config.json")):
        meta = json.load(open(cfg_file))
        assert identity.config_hash(meta["config"]) == meta["config_hash"], cfg_file
    with pytest.raises(S.cli.LaunchError, match="holds a different config"):
        S.resolve_trials(S.load_study("experiments/studies/quick.py"), runs,
                         {"task.reward": "progress"})


def test_the_committed_quick_study_is_todays_quick_study():
    """results/quick/progress holds today's quick study (D-VAR-1): with the dataset directory its
    trials ran with, every trial of `experiments/studies/quick.py` resolves there as finished
    (same config hash), so a rerun of the study command skips them all."""
    import json

    runs = "results/quick/progress"
    records = sorted(glob.glob(f"{runs}/*/seed_*/config.json"))
    extra = [r for r in records if int(r.split("seed_")[1].split("/")[0]) >= 3]  # quick.py:five
    assert len(records) - len(extra) == 12
    dataset_dir = json.load(open(records[0]))["config"]["offline"]["dataset_dir"]
    trials = S.resolve_trials(S.load_study("experiments/studies/quick.py"), runs,
                              {"offline.dataset_dir": dataset_dir})
    assert len(trials) == 12 and [t[2] for t in trials] == ["done"] * 12


def test_the_five_seed_variant_extends_the_committed_quick_study():
    """`quick.py:five` (D-STUDY-4) is the quick study's SRL-VIC and Std_RL-VIC at seeds 0-4: on the
    committed records its seeds 0-2 resolve as the finished quick-study trials (same identity), so
    the command runs only seeds 3 and 4, and every committed seed beyond them is finished too."""
    import json

    runs = "results/quick/progress"
    dataset_dir = json.load(open(sorted(glob.glob(f"{runs}/*/seed_*/config.json"))[0]))[
        "config"]["offline"]["dataset_dir"]
    trials = S.resolve_trials(S.load_study("experiments/studies/quick.py:five"), runs,
                              {"offline.dataset_dir": dataset_dir})
    assert [(c.name, c.seed) for c, _, _ in trials] == [
        (f"{e}-quick", s) for e in ("srl_vic", "std_rl_vic") for s in range(5)]
    states = {(c.name, c.seed): state for c, _, state in trials}
    assert all(states[(f"{e}-quick", s)] == "done" for e in ("srl_vic", "std_rl_vic")
               for s in range(3))
    for (name, seed), state in states.items():  # seeds 3-4: finished where committed, else new
        if seed >= 3:
            committed = os.path.exists(f"{runs}/{name}/seed_{seed}/config.json")
            assert state == ("done" if committed else "new"), (name, seed)


def test_the_demo_study_is_the_quick_studys_first_two_srl_vic_trials():
    """The README's first run (`demo.py`, D-STUDY-5) resolves onto the committed quick study as its
    finished SRL-VIC trials at seeds 0 and 1: the same identity, so the same records."""
    import json

    runs = "results/quick/progress"
    dataset_dir = json.load(open(f"{runs}/srl_vic-quick/seed_0/config.json"))["config"][
        "offline"]["dataset_dir"]
    trials = S.resolve_trials(S.load_study("demo"), runs, {"offline.dataset_dir": dataset_dir})
    assert [(c.name, c.seed, state) for c, _, state in trials] == [
        ("srl_vic-quick", 0, "done"), ("srl_vic-quick", 1, "done")]
    with pytest.raises(cli.LaunchError, match="unknown study variant 'five'"):
        S.load_study("demo:five")


def test_cohort_entries_get_their_own_overrides_and_names(tmp_path):
    study = {"name": "c", "variant": "smoke", "seeds": "0", "overrides": {"task.reward": "paper"},
             "grid": {}, "experiments": [
                 "srl_vic",
                 {"experiment": "srl_vic", "suffix": "gen",
                  "overrides": {"task.layout": "gen:*", "task.reward": "progress"}}]}
    trials = S.resolve_trials(study, str(tmp_path), {})
    assert [c.name for c, _, _ in trials] == ["srl_vic-smoke", "srl_vic-smoke-gen"]
    assert [c.task.layout for c, _, _ in trials] == ["shape_1", "gen:*"]
    assert [c.task.reward for c, _, _ in trials] == ["paper", "progress"]
    # --set wins over a cohort's own overrides.
    again = S.resolve_trials(study, str(tmp_path), {"task.reward": "paper"})
    assert [c.task.reward for c, _, _ in again] == ["paper", "paper"]


@pytest.mark.parametrize("entry", [
    {"experiment": "srl_vic", "suffix": "a/b"}, {"stem": "srl_vic"}, 3,
    {"experiment": "srl_vic", "overrides": ["task.layout"]},
])
def test_bad_cohort_entries_are_refused(tmp_path, entry):
    path = tmp_path / "bad.py"
    path.write_text("def get_study(variant=None):\n    return {'name': 'b', 'variant': 'smoke', "
                    f"'seeds': '0', 'experiments': ['srl_vic', {entry!r}]}}\n")
    with pytest.raises(cli.LaunchError, match="experiment entry|suffix|overrides of"):
        S.load_study(str(path))


@pytest.mark.parametrize("args, match", [
    (["--study=experiments/studies/quick.py:nope"], "unknown study variant"),
    (["--study=experiments/studies/none.py"], "is not a file"),
    (["--study=experiments/studies/quick.py:smoke", "--set=agent.eps_risk=abc"], "not a float"),
    (["--study=experiments/studies/quick.py:smoke", "--set=agent.nope=1"], "no such config"),
    (["--study=experiments/studies/quick.py:smoke", "--set=agent.eps_risk=1.5"], "eps_risk"),
    (["--study=experiments/studies/quick.py:smoke", "--set=oops"], "PATH=VALUE"),
    (["--study=experiments/studies/quick.py:smoke", "--launcher=slurm"],
     "--slurm_partition: required with --launcher=slurm"),
    (["--study=experiments/studies/quick.py:smoke", "--workers=-1"], "--workers=-1"),
    (["--study="], "--study: required"),
])
def test_bad_input_exits_2_with_one_line_before_any_work(tmp_path, args, match):
    out = _cli(*args, f"--workdir={tmp_path / 'w'}")
    assert out.returncode == 2, out.stderr
    errors = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(errors) == 1 and errors[0].startswith("error:") and match in errors[0], out.stderr
    assert not (tmp_path / "w").exists()


@pytest.mark.slow
def test_smoke_study_runs_every_experiment_and_reports(tmp_path):
    out = _cli("--study=experiments/studies/quick.py:smoke", f"--workdir={tmp_path}",
               "--noprogress")
    assert out.returncode == 0, out.stderr[-3000:]
    for stem in ("srl_vic", "std_rl_vic", "srl_k300", "srl_k1000"):
        assert (tmp_path / f"{stem}-smoke" / "seed_0" / "DONE").is_file(), stem
        assert f"{stem}-smoke" in out.stdout
    assert (tmp_path / "report" / "report.md").is_file()
    assert "(S+1)/(V+1)" in out.stdout and "report:" in out.stdout
    again = _cli("--study=experiments/studies/quick.py:smoke", f"--workdir={tmp_path}",
                 "--noprogress", "--noreport")
    assert again.returncode == 0 and "4 finished already" in again.stderr, again.stderr
