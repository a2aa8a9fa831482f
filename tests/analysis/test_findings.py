"""analysis.findings: roles from configs, the strict F1-F5 verdicts, where K300 episodes end."""

from __future__ import annotations

import json
import subprocess
import sys

import pandas as pd

from analysis import findings
from analysis.load import load_runs
from tests.analysis.synthetic import episodes_frame, steps_frame, write_trial

CONFIGS = {
    "srl_vic": {"agent": {"algorithm": "recovery_rl"}, "task": {"constant_stiffness": 0.0}},
    "std_rl_vic": {"agent": {"algorithm": "sac"}, "task": {"constant_stiffness": 0.0}},
    "srl_k300": {"agent": {"algorithm": "recovery_rl"}, "task": {"constant_stiffness": 300.0}},
    "srl_k1000": {"agent": {"algorithm": "recovery_rl"}, "task": {"constant_stiffness": 1000.0}},
}


def _test(successes: int, violations: int, n: int = 100) -> pd.DataFrame:
    flags = [1] * successes + [0] * (n - successes)
    viol = [1] * violations + [0] * (n - violations)
    return episodes_frame(flags, viol[::-1])


def _k300_steps(at_balls: bool, episodes=(12, 15)) -> pd.DataFrame:
    """Recorded K300 episodes (of 20: 12 and 15 are in the second half of training)."""
    st = steps_frame(list(episodes), n=4)
    # Peg ends at x = -0.055 on the centreline y = 0 (synthetic maze); one ball right in front.
    st.loc[st["step"] == 3, ["px", "py"]] = (-0.055, 0.0)
    bx = -0.055 + (0.04 if at_balls else 0.10)
    return st.assign(ball0_x=bx, ball0_y=0.0, ball1_x=0.07, ball1_y=0.0)


def _study(tmp_path, k300_at_balls: bool = True, vic_test=(100, 0), nobody: bool = False,
           k300_episodes=(12, 15)):
    """4 roles x 2 seeds; S, V per seed chosen so that every finding holds (unless told)."""
    plan = {  # role: (successes, violations) per 20 training episodes
        "srl_vic": (12, 2), "std_rl_vic": (10, 4), "srl_k300": (0, 1), "srl_k1000": (9, 8)}
    for stem, (s, v) in plan.items():
        if nobody:
            s = 0
        for seed in (0, 1):
            cfg = {**CONFIGS[stem], "task": {**CONFIGS[stem]["task"], "ball_radius": 0.02,
                                            "peg_radius": 0.015}}
            ep = episodes_frame([1] * s + [0] * (20 - s), [0] * (20 - v) + [1] * v)
            test = _test(*vic_test) if stem == "srl_vic" else _test(0 if stem == "srl_k300" else
                                                                    90, 0)
            write_trial(tmp_path, f"{stem}-quick", seed, episodes=ep, evaluation=test,
                        steps=(_k300_steps(k300_at_balls, k300_episodes) if stem == "srl_k300"
                               else None),
                        config=cfg, done={"train_wall_time_s": 3000.0,
                                                       "wall_time_s": 3600.0})
    runs = load_runs(tmp_path)
    table = findings.study_table(runs)
    return table, findings.judge_all(table, findings.episode_ends(runs))


def _verdicts(result) -> dict[str, str]:
    (_, found), = result[1].items()
    return {f["id"]: f["verdict"] for f in found}


def test_role_comes_from_the_config():
    assert [findings.role(c) for c in CONFIGS.values()] == list(findings.ROLES)
    assert findings.role({"agent": {"algorithm": "recovery_rl"},
                          "task": {"constant_stiffness": 500.0}}) is None


def test_all_findings_reproduced_when_the_records_show_them(tmp_path):
    result = _study(tmp_path)
    table = result[0]
    assert set(table["cohort"]) == {"quick"}
    vic = table[table["role"] == "SRL-VIC"]
    assert vic["ratio"].tolist() == [13 / 3, 13 / 3] and vic["hours"].tolist() == [1.0, 1.0]
    assert _verdicts(result) == {f: "reproduced" for f in ("F1", "F2", "F3", "F4", "F5")}


def test_a_finding_is_judged_when_its_own_roles_have_trials(tmp_path):
    """F5 concerns SRL-VIC alone: judged without the other experiments; F1 needs all four."""
    table, _ = _study(tmp_path)
    only_vic = table[table["role"] == "SRL-VIC"]
    got = {f["id"]: f for f in findings.judge(only_vic, pd.DataFrame())}
    assert got["F5"]["verdict"] == "reproduced"
    assert got["F1"]["verdict"] == "not judged"
    assert got["F1"]["evidence"] == "no trials for Std_RL-VIC, SRL-K300, SRL-K1000"
    assert "SRL-VIC" not in got["F4"]["evidence"]  # only the missing role is named


def test_no_successes_means_no_ratio_finding(tmp_path):
    got = _verdicts(_study(tmp_path, nobody=True))
    assert got["F1"] == got["F2"] == got["F4"] == "not reproduced"
    assert got["F3"] == "not reproduced"  # nobody passes: being stuck does not set K300 apart


def test_k300_away_from_the_balls_is_not_stuck(tmp_path):
    table, verdicts = _study(tmp_path, k300_at_balls=False)
    assert _verdicts((table, verdicts))["F3"] == "not reproduced"


def test_f3_judges_the_second_half_of_training_only(tmp_path):
    """Episodes before the warm-up ends do not count for 'stuck'; late ones all must."""
    early_away = _study(tmp_path / "a", k300_at_balls=False, k300_episodes=(2, 5))
    assert _verdicts(early_away)["F3"] == "not reproduced"  # nothing late to judge on
    f3 = {f["id"]: f for f in next(iter(early_away[1].values()))}["F3"]
    assert "0 of 0" in f3["evidence"]
    late = _verdicts(_study(tmp_path / "b", k300_episodes=(12, 20)))
    # Episode 20 violates (the plan's last episode): it is left out, episode 12 ends in the row.
    assert late["F3"] == "reproduced"
    ends = findings.episode_ends(load_runs(tmp_path / "b"))
    assert ends.loc[ends["episode"] == 20, "violation"].all()
    assert not ends.loc[ends["episode"] == 12, "violation"].any()
    assert ends["late"].all()


def test_ranking_settled_only_when_seeds_separate(tmp_path):
    _, verdicts = _study(tmp_path)  # 2 seeds each: p >= 1/6 whatever the values
    f1 = {f["id"]: f for f in next(iter(verdicts.values()))}["F1"]
    assert f1["verdict"] == "reproduced"
    assert "not settled over 2 seeds" in f1["evidence"] and "Std_RL-VIC p = 0.17" in f1["evidence"]


def test_f5_thresholds(tmp_path):
    assert _verdicts(_study(tmp_path / "a", vic_test=(95, 1)))["F5"] == "reproduced"
    assert _verdicts(_study(tmp_path / "b", vic_test=(94, 0)))["F5"] == "not reproduced"
    assert _verdicts(_study(tmp_path / "c", vic_test=(99, 2)))["F5"] == "not reproduced"


def test_f5_reads_a_posthoc_100_episode_test_of_the_own_layout(tmp_path):
    """A 20-episode trainer test is too short for F5: the post-hoc 100-episode test of the
    trial's own layout decides; one of another layout, or a seed without one, does not."""
    _study(tmp_path, vic_test=(20, 0))
    trials = sorted((tmp_path / "srl_vic-quick").glob("seed_*"))
    for trial in trials:
        _test(20, 0, n=20).to_csv(trial / "evaluation.csv", index=False)
    _test(100, 0).to_csv(trials[0] / "evaluation_shape_1_100ep.csv", index=False)
    _test(100, 0).to_csv(trials[1] / "evaluation_shape_2_100ep.csv", index=False)

    def f5():
        runs = load_runs(tmp_path)
        table = findings.study_table(runs)
        (_, found), = findings.judge_all(table, findings.episode_ends(runs)).items()
        return table[table["role"] == "SRL-VIC"], {f["id"]: f for f in found}["F5"]

    table, got = f5()
    assert list(table["f5_test_episodes"].astype("float").fillna(-1)) == [-1, -1]
    assert got["verdict"] == "not judged" and "seeds 0, 1" in got["evidence"]
    for trial in trials:  # the trial's own layout (the synthetic configs name none: shape_1)
        meta = json.loads((trial / "config.json").read_text())
        meta["config"]["task"]["layout"] = "shape_1"
        (trial / "config.json").write_text(json.dumps(meta))
    table, got = f5()
    assert list(table["f5_test_episodes"].astype("float").fillna(-1)) == [100, -1]
    assert got["verdict"] == "not judged" and "seeds 1 " in got["evidence"]
    _test(94, 0).to_csv(trials[1] / "evaluation_shape_1_100ep.csv", index=False)
    table, got = f5()
    assert list(table["f5_test_successes"]) == [100, 94]
    assert got["verdict"] == "not reproduced" and "met in 1 of 2 seeds" in got["evidence"]
    _test(96, 1).to_csv(trials[1] / "evaluation_shape_1_100ep.csv", index=False)
    assert f5()[1]["verdict"] == "reproduced"


def test_episode_ends_measure_peg_and_ball_progress(tmp_path):
    _study(tmp_path)
    ends = findings.episode_ends(load_runs(tmp_path))
    assert len(ends) == 4 and ends["at_balls"].all()  # 2 seeds x 2 recorded episodes
    # Synthetic centreline starts at x = -0.1: the peg at x = -0.055 has 0.045 m of progress.
    assert ends["peg_progress_m"].round(4).eq(0.045).all()
    assert ends["rear_ball_progress_m"].round(4).eq(0.085).all()


def test_cli_markdown_and_bad_runs(tmp_path):
    _study(tmp_path / "runs")
    out = tmp_path / "findings.md"
    cmd = [sys.executable, "-m", "analysis.findings", f"--runs={tmp_path / 'runs'}",
           f"--out={out}"]
    subprocess.run(cmd, check=True, capture_output=True)
    text = out.read_text()
    assert "- **F1.** Claim (paper): SRL-VIC has the best (S+1)/(V+1)" in text
    assert "; here: SRL-VIC mean ratio" in text and "; **reproduced**." in text
    assert "| SRL-K300 |" in text
    again = subprocess.run(cmd, capture_output=True, text=True)
    assert again.returncode == 2 and "exists" in again.stderr
    empty = subprocess.run([sys.executable, "-m", "analysis.findings",
                            f"--runs={tmp_path / 'nothing'}"], capture_output=True, text=True)
    assert empty.returncode == 2 and len(empty.stderr.strip().splitlines()) == 1
