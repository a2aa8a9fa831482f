"""analysis.safety: AUC, calibration and the safety layer's record figures (D-SAFE-5), and the
report's audit section, on hand-built records."""

import json

import numpy as np
import pandas as pd
import pytest

from analysis import safety
from analysis.report import build_report
from tests.analysis.synthetic import episodes_frame, write_trial


def _pairwise_auc(score, label):
    pos, neg = score[label], score[~label]
    wins = (pos[:, None] > neg[None]).sum() + 0.5 * (pos[:, None] == neg[None]).sum()
    return wins / (len(pos) * len(neg))


def test_roc_auc_is_the_pairwise_probability_ties_count_half():
    rng = np.random.default_rng(0)
    score = rng.integers(0, 6, size=300) / 5.0  # many ties
    label = rng.random(300) < 0.2 + 0.5 * score
    assert safety.roc_auc(score, label) == pytest.approx(_pairwise_auc(score, label), abs=1e-12)
    assert safety.roc_auc([0.1, 0.2, 0.9], [False, False, True]) == 1.0
    assert safety.roc_auc([0.9, 0.2, 0.1], [False, False, True]) == 0.0
    assert np.isnan(safety.roc_auc([0.1, 0.2], [False, False]))
    fpr, tpr = safety.roc_points([0.1, 0.2, 0.9], [False, False, True])
    assert fpr[0] == tpr[0] == 0 and fpr[-1] == tpr[-1] == 1


def test_calibration_bins():
    cal = safety.calibration([0.05, 0.07, 0.55, 0.58, 1.0], [False, True, True, True, True])
    assert len(cal) == 10 and cal["actions"].sum() == 5
    first, sixth, last = cal.iloc[0], cal.iloc[5], cal.iloc[9]
    assert first["actions"] == 2 and first["violation_rate"] == 0.5
    assert sixth["mean_risk"] == pytest.approx(0.565) and sixth["violation_rate"] == 1.0
    assert last["actions"] == 1  # risk 1.0 falls in the last bin


def _steps(rows):
    cols = ["episode", "step", "fx", "fy", "dpx", "dpy", "recovery"]
    return pd.DataFrame(rows, columns=cols)


def test_record_figures_follow_the_definitions():
    rows = [(0, 1, 0.0, 0.0, 0.01, 0.0, 0)]
    # episode 0: pressed at 10 N (force +x: the wall is on the peg's -x side), then 21 recovery
    # actions; the first ten push into the wall (-x) and keep 10 N, the rest move away (+x).
    rows += [(0, 2, 10.0, 0.0, -0.01, 0.0, 0)]
    rows += [(0, 3 + i, 10.0, 0.0, -0.01, 0.0, 1) for i in range(10)]
    rows += [(0, 13 + i, 0.0, 0.0, 0.01, 0.0, 1) for i in range(11)]
    # episode 1: a recovery action violates; episode 2: a task action violates from free space
    rows += [(1, 1, 5.0, 0.0, 0.0, 0.0, 0), (1, 2, 30.0, 0.0, -0.01, 0.0, 1)]
    rows += [(2, 1, 0.0, 0.0, 0.0, 0.0, 0), (2, 2, 28.0, 0.0, 0.02, 0.0, 0)]
    episodes = pd.DataFrame({"episode": [0, 1, 2], "violation": [0, 1, 1]})
    frame = safety.steps_frame(_steps(rows), episodes)
    assert list(frame.loc[frame["episode"] == 1, "f_before"]) == [0.0, 5.0]
    fig = safety.record_figures(frame)
    # in contact before: ep 0 steps 3..13 (11 actions: ten keep 10 N, step 13 relieves), ep 1
    assert fig["in_contact_recovery"] == 12
    assert fig["in_contact_recovery_relieves"] == pytest.approx(1 / 12)
    assert fig["in_contact_recovery_into_contact"] == pytest.approx(11 / 12)
    assert fig["in_contact_recovery_violates"] == pytest.approx(1 / 12)
    assert fig["longest_recovery_run"] == 21 and fig["traps"] == 1
    assert fig["episodes_with_trap"] == 1 and fig["recovery_steps"] == 22
    assert fig["violations"] == 2 and fig["violations_by_recovery"] == 1
    assert fig["violations_by_recovery_share"] == 0.5
    # episode 1 violates from 5 N, episode 2 from free space (0 N before its last action)
    assert fig["violations_from_free_space"] == 1
    assert fig["violations_from_free_space_share"] == 0.5
    assert safety.run_lengths(frame) == [21, 1]


def test_the_relief_is_split_into_light_and_firm_contact():
    # a touch at 2 N, a recovery action that presses to 9 N (light, does not relieve), one that
    # lifts off from 9 N (firm, relieves); a touch at 3 N and a recovery to 1 N (light, relieves)
    rows = [(0, 1, 2.0, 0.0, -0.01, 0.0, 0), (0, 2, 9.0, 0.0, 0.01, 0.0, 1),
            (0, 3, 0.0, 0.0, 0.01, 0.0, 1), (0, 4, 3.0, 0.0, -0.01, 0.0, 0),
            (0, 5, 1.0, 0.0, 0.01, 0.0, 1)]
    frame = safety.steps_frame(_steps(rows), pd.DataFrame({"episode": [0], "violation": [0]}))
    fig = safety.record_figures(frame)
    assert fig["in_contact_recovery"] == 3 and fig["in_contact_recovery_light"] == 2
    assert fig["in_contact_recovery_relieves"] == pytest.approx(2 / 3)
    assert fig["in_contact_recovery_relieves_light"] == pytest.approx(1 / 2)
    assert fig["in_contact_recovery_relieves_firm"] == 1.0


def test_report_includes_a_trials_audit(tmp_path):
    runs, out = tmp_path / "runs", tmp_path / "out"
    audited = write_trial(runs, "srl_vic-smoke", 0, episodes=episodes_frame([0, 1], [1, 0]))
    write_trial(runs, "srl_vic-smoke", 1, episodes=episodes_frame([0, 1], [1, 0]))
    d = audited / safety.AUDIT_DIR
    d.mkdir()
    flat = {"auc_audit": 0.91, "recovery_relieves": 0.95, "records_traps": 0,
            "records_longest_recovery_run": 7, "buffer_steps": 90, "buffer_traps": 2,
            "buffer_longest_recovery_run": 23}
    (d / safety.SUMMARY_JSON).write_text(json.dumps({"flat": flat}))
    (d / safety.FIGURE).write_bytes(b"png")  # linked, never read
    text = build_report(runs, out).read_text()
    section = text.split("## Safety audit")[1].split("\n## ")[0]
    assert "| srl_vic-smoke | 0 | 0.91 |" in section and "| srl_vic-smoke | 1 |" not in section
    assert "| 23 | 2 |" in section  # every online step (the buffers) wins over steps.csv
    assert "(../runs/srl_vic-smoke/seed_0/safety_audit/audit.png)" in section
    (d / safety.SUMMARY_JSON).unlink()
    assert "## Safety audit" not in build_report(runs, out).read_text()


def test_by_force_splits_the_in_contact_actions_by_kind_and_force():
    rows = pd.DataFrame({
        "kind": ["recovery", "recovery", "recovery", "task", "grid", "recovery"],
        "f_before": [3.0, 4.0, 18.0, 18.0, 18.0, 0.5],  # the last one is not in contact
        "f_after": [9.0, 2.0, 9.0, 30.0, 1.0, 9.0],
        "relieves": [0, 1, 1, 0, 1, 0], "violation": [0, 0, 0, 1, 0, 0],
        "into_contact": [1, 0, 1, 1, 0, 1]})
    table = safety.by_force(rows).set_index(["kind", "f_bin"])
    assert list(table.index) == [("recovery", "[1.0, 5.0)"), ("recovery", "[15.0, 20.0)"),
                                 ("task", "[15.0, 20.0)")]
    low = table.loc[("recovery", "[1.0, 5.0)")]
    assert (low["actions"], low["relieves"], low["into_contact"]) == (2, 0.5, 0.5)
    assert (low["f_before"], low["f_after"]) == (3.5, 5.5)
    assert table.loc[("task", "[15.0, 20.0)"), "violates"] == 1.0


def test_online_recovery_steps_become_rows_of_their_own_kind():
    frame = pd.DataFrame({
        "episode": [0, 0, 0, 1], "step": [1, 2, 3, 1], "recovery": [True, False, True, True],
        "fx_before": [6.0, 6.0, 0.0, -2.0], "fy_before": [8.0, 0.0, 0.0, 0.0],
        "f_after": [2.0, 1.0, 0.0, 3.0], "dpx": [-0.6, 1.0, 0.2, 1.0],
        "dpy": [-0.8, 0.0, 0.0, 0.0], "violation": [False, False, False, True]})
    frame["f_before"] = np.hypot(frame["fx_before"], frame["fy_before"])
    rows = safety.online_recovery_rows(frame)
    assert rows["kind"].tolist() == ["online"] * 3 and rows["relieves"].tolist() == [1, 0, 0]
    assert rows["into_contact"].tolist() == [True, False, True]
    table = safety.by_force(rows).set_index(["kind", "f_bin"])  # the step at 0 N is not in contact
    assert table.loc[("online", "[10.0, 15.0)"), "relieves"] == 1.0
    assert table.loc[("online", "[1.0, 5.0)"), "violates"] == 1.0


def test_a_move_along_the_contact_to_float_precision_is_not_into_it():
    # The gate's relief (D-SAFE-9) leaves dot products of about 1e-7 once stored in float32:
    # along the wall, not into it.
    fx, fy = np.array([6.0, 6.0, 6.0]), np.array([8.0, 8.0, 8.0])
    dpx = np.array([0.8, 0.8, 0.8], dtype=np.float32)
    dpy = np.array([-0.6, -0.6 - 1e-3, 0.0], dtype=np.float32)
    assert safety.into_contact(dpx, dpy, fx, fy).tolist() == [False, True, False]
