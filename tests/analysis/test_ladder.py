"""analysis.ladder: the learning-ladder table against hand-computed answers on synthetic records."""

import json
import subprocess
import sys

from analysis.ladder import ladder_table, target_summary
from analysis.load import load_runs
from tests.analysis.synthetic import episodes_frame, write_trial


def _ladder(tmp_path):
    # open: seed 0 learns (first success at episode 3, all of the last 4 succeed); seed 1 never.
    write_trial(tmp_path / "open", "srl_vic-quick", 0, episodes_frame(
        success=[0, 0, 1, 0, 1, 1, 1, 1], violation=[1, 1, 0, 1, 0, 0, 0, 0],
        recovery_steps=[5, 0, 0, 0, 0, 0, 0, 5], steps=10))
    write_trial(tmp_path / "open", "srl_vic-quick", 1, episodes_frame(
        success=[0] * 8, violation=[1, 0] * 4))
    write_trial(tmp_path / "paper", "srl_vic-quick", 0, episodes_frame(
        success=[0, 1, 0, 0], violation=[0, 0, 0, 1]))
    return load_runs(tmp_path)


def test_table_rows_and_targets(tmp_path):
    runs = _ladder(tmp_path)
    table = ladder_table(runs.episodes, runs.evaluation, last=4)
    row = table[(table.scenario == "open") & (table.seed == 0)].iloc[0]
    assert row["first_success"] == 3  # episodes are numbered from 1 in the synthetic records
    assert row["success_last4"] == 1.0
    assert (row["successes"], row["violations"], row["violations_last4"]) == (5, 3, 0)
    assert row["recovery_share"] == 10 / 80
    never = table[(table.scenario == "open") & (table.seed == 1)].iloc[0]
    assert never["first_success"] is None or str(never["first_success"]) == "<NA>"
    assert never["success_last4"] == 0.0
    summary = target_summary(table, last=4).set_index("scenario")
    assert summary.loc["open", "seeds"] == 2
    assert summary.loc["open", "seeds_with_success"] == 1
    assert summary.loc["open", "seeds_at_80pct"] == 1
    assert summary.loc["paper", "seeds_at_80pct"] == 0


def test_cli_prints_json(tmp_path):
    _ladder(tmp_path)
    out = subprocess.run([sys.executable, "-m", "analysis.ladder", f"--runs={tmp_path}",
                          "--last=4", "--json"], capture_output=True, text=True, check=True)
    res = json.loads(out.stdout)
    assert len(res["trials"]) == 3 and len(res["summary"]) == 2


def test_cli_without_records_exits_2(tmp_path):
    out = subprocess.run([sys.executable, "-m", "analysis.ladder", f"--runs={tmp_path}"],
                         capture_output=True, text=True)
    assert out.returncode == 2 and out.stderr.startswith("error: ")


def test_trials_with_other_starts_get_their_entrance_episodes_counted_apart(tmp_path):
    """D-START-2: successes after a lead-in or from an exploring start are not entrance successes;
    a trial whose episodes all start at the entrance gets no entrance_* columns."""
    ep = episodes_frame(success=[1, 1, 0, 1, 1], violation=[0, 0, 1, 0, 0]).assign(
        lead_in=[30, 0, 0, 0, 12], start_m=[0.4, 0.021, 0.02, 0.2, 0.3])
    write_trial(tmp_path / "paper", "std_rl_vic-quick", 0, ep)
    write_trial(tmp_path / "paper", "std_rl_vic-quick", 1, episodes_frame(
        success=[0, 1], violation=[0, 0]))
    runs = load_runs(tmp_path)
    table = ladder_table(runs.episodes, runs.evaluation, last=4).set_index("seed")
    assert table.loc[0, "successes"] == 4
    assert (table.loc[0, "entrance_episodes"], table.loc[0, "entrance_successes"]) == (2, 1)
    assert table.loc[0, "entrance_success_last4"] == 0.5
    assert str(table.loc[1, "entrance_episodes"]) == "<NA>"
