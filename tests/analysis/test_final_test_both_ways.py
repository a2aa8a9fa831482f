"""D-LEARN-4 in the analysis: evaluation_stochastic.csv is the trainer's stochastic final test.

It is loaded on its own (never as a post-hoc test on a layout called 'stochastic'), shown in the
report and the study table next to the deterministic test, and never judged: F5 reads
evaluation.csv alone.
"""

from __future__ import annotations

from analysis import findings
from analysis.ladder import ladder_table
from analysis.load import load_runs
from analysis.report import build_report
from tests.analysis.synthetic import episodes_frame, write_trial
from tests.analysis.test_findings import _study, _test, _verdicts


def test_the_stochastic_test_is_loaded_apart_from_post_hoc_tests(tmp_path):
    trial = write_trial(tmp_path, "srl_vic-smoke", 0, episodes=episodes_frame([1], [0]),
                        evaluation=episodes_frame([1, 1], [0, 0]))
    episodes_frame([0, 1, 0], [1, 0, 0]).to_csv(trial / "evaluation_stochastic.csv", index=False)
    episodes_frame([1], [0]).to_csv(trial / "evaluation_shape_2_1ep.csv", index=False)
    runs = load_runs(tmp_path)
    assert runs.evaluation["success"].tolist() == [1, 1]
    assert runs.evaluation_stochastic["success"].tolist() == [0, 1, 0]
    assert runs.evaluation_stochastic["seed"].tolist() == [0, 0, 0]  # the trial's seed
    assert set(runs.evaluation_layouts["layout"]) == {"shape_2"}
    table = ladder_table(runs.episodes, runs.evaluation, 50, runs.evaluation_stochastic)
    row = table.iloc[0]
    assert (row["test_successes"], row["test_stochastic_successes"],
            row["test_stochastic_violations"], row["test_stochastic_episodes"]) == (2, 1, 1, 3)
    assert "test_stochastic_successes" not in ladder_table(runs.episodes, runs.evaluation, 50)


def test_findings_show_the_stochastic_test_and_judge_the_deterministic_one(tmp_path):
    plain = _study(tmp_path / "plain")
    assert "test_stochastic_successes" not in findings.findings_markdown(*plain, last=50)
    root = tmp_path / "both"
    _study(root)  # F5 holds on the deterministic test (100/100, 0 per seed)
    for seed in (0, 1):
        _test(40, 7).to_csv(root / "srl_vic-quick" / f"seed_{seed}" / "evaluation_stochastic.csv",
                            index=False)
    runs = load_runs(root)
    table = findings.study_table(runs)
    result = (table, findings.judge_all(table, findings.episode_ends(runs)))
    assert _verdicts(result)["F5"] == "reproduced"
    vic = table[table["role"] == "SRL-VIC"]
    assert vic["test_stochastic_successes"].tolist() == [40, 40]
    assert vic["test_stochastic_violations"].tolist() == [7, 7]
    text = findings.findings_markdown(*result, last=50)
    assert "test_stochastic_successes" in text and "test_stochastic_violations" in text


def test_report_shows_both_final_tests(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    trial = write_trial(runs, "srl_vic-smoke", 0, episodes=episodes_frame([0, 1], [1, 0]),
                        evaluation=episodes_frame([1, 1], [0, 0]))
    assert "stochastic policy" not in build_report(runs, out).read_text()
    episodes_frame([0, 1, 0], [1, 0, 0]).to_csv(trial / "evaluation_stochastic.csv", index=False)
    text = build_report(runs, tmp_path / "out2").read_text()
    assert "Final test, stochastic policy (evaluation_stochastic.csv)" in text
    section = text.split("Final test, stochastic policy")[1].split("##")[0]
    assert "| srl_vic-smoke | 1 | 3 | 1 | 1 |" in section  # label, seeds, episodes, S, V
    assert "Post-hoc tests" not in text  # not taken for a test on a layout 'stochastic'
