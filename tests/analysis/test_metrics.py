"""analysis.metrics against hand-computed answers (S28, S29, S30, S32)."""

import math

import numpy as np
import pandas as pd
import pytest

from analysis import metrics
from analysis.load import load_runs
from tests.analysis.synthetic import episodes_frame, probe_frame, write_trial

R2 = math.sqrt(2.0)


@pytest.fixture
def runs(tmp_path):
    # Seed 1 has a 4th episode that seed 0 lacks: it must not enter the curves.
    write_trial(tmp_path, "srl_vic-smoke", 0,
                episodes=episodes_frame([1, 0, 1], [0, 1, 0], returns=[-1, -2, -3]),
                done={"episodes": 3, "wall_time_s": 7200.0})
    write_trial(tmp_path, "srl_vic-smoke", 1,
                episodes=episodes_frame([0, 0, 1, 1], [1, 1, 0, 0], returns=[-4, -5, -6, -7],
                                        wall_step_s=900.0))
    return load_runs(tmp_path)


def curve(curves, metric):
    return curves[curves["metric"] == metric].sort_values("episode")


def test_ratio_and_cumulative_curves(runs):
    curves = metrics.learning_curves(runs.episodes)
    ratio = curve(curves, "ratio")
    # seed 0: S=1,1,2 V=0,1,1 -> 2, 1, 1.5; seed 1: S=0,0,1 V=1,2,2 -> 1/2, 1/3, 2/3.
    assert ratio["episode"].tolist() == [1, 2, 3]
    np.testing.assert_allclose(ratio["mean"], [1.25, 2 / 3, 13 / 12])
    # SE with the population std over two seeds: |a - b| / 2 / sqrt(2).
    np.testing.assert_allclose(ratio["se"], [0.75 / R2, (2 / 3) / 2 / R2, (5 / 6) / 2 / R2])
    assert ratio["n_seeds"].tolist() == [2, 2, 2]
    np.testing.assert_allclose(curve(curves, "cum_successes")["mean"], [0.5, 0.5, 1.5])
    np.testing.assert_allclose(curve(curves, "cum_violations")["mean"], [0.5, 1.5, 1.5])
    np.testing.assert_allclose(curve(curves, "reward")["mean"], [-2.5, -3.5, -4.5])


def test_reward_window_and_quirk(runs):
    smooth = curve(metrics.learning_curves(runs.episodes, window=2), "reward")
    # Valid mode: episode 1 has no full window; then mean of (-1.5, -4.5) and (-2.5, -5.5).
    assert np.isnan(smooth["mean"].iloc[0])
    np.testing.assert_allclose(smooth["mean"].iloc[1:], [-3.0, -4.0])

    quirk = curve(metrics.learning_curves(runs.episodes, reward_quirk=True), "reward")
    # Seed 0 violates at episode 2: episodes 2 AND 3 (safe) are masked; seed 1 violates at once.
    assert quirk["mean"].iloc[0] == -1.0 and quirk["n_seeds"].iloc[0] == 1
    assert quirk["mean"].iloc[1:].isna().all()

    both = metrics.reward_per_episode(runs.episodes, window=2, reward_quirk=True)
    seed0 = both[both["seed"] == 0]["reward"].tolist()
    assert np.isnan(seed0[0]) and seed0[1] == -1.0 and np.isnan(seed0[2])


def test_final_test_table(tmp_path):
    write_trial(tmp_path, "srl_vic-smoke", 0, evaluation=episodes_frame(
        [1, 1, 0], [0, 0, 1], returns=[-1, -2, -3], recovery_steps=[1, 2, 3]))
    write_trial(tmp_path, "srl_vic-smoke", 1, evaluation=episodes_frame(
        [1, 1, 1], [0, 0, 0], returns=[0, 0, 0]))
    table = metrics.final_test_table(load_runs(tmp_path).evaluation)
    row = table.iloc[0]
    assert row["label"] == "srl_vic-smoke"
    assert (row["n_seeds"], row["episodes"], row["successes"], row["violations"]) == (2, 6, 5, 1)
    assert row["successes_per_seed"] == 2.5 and row["violations_per_seed"] == 0.5
    assert row["mean_return"] == pytest.approx(-1.0)
    assert row["recovery_use"] == pytest.approx(6 / 60)


def test_training_time_table(runs):
    row = metrics.training_time_table(runs.configs).iloc[0]
    # Seed 0 from DONE (7200 s = 2 h), seed 1 from the sum of its episode rows (4 x 900 s = 1 h).
    assert (row["n_seeds"], row["n_done"]) == (2, 1)
    assert row["hours_mean"] == pytest.approx(1.5)
    assert row["hours_std"] == pytest.approx(math.sqrt(0.5))


def test_spearman():
    x = pd.Series([1.0, 2.0, 3.0, 4.0])
    assert metrics.spearman(x, np.exp(x)) == pytest.approx(1.0)
    assert metrics.spearman(x, -x ** 3) == pytest.approx(-1.0)
    # Ties share the average rank: ranks (1, 2.5, 2.5, 4) vs (1, 2, 3, 4) -> sqrt(0.9).
    assert metrics.spearman(pd.Series([1, 2, 2, 3]), x) == pytest.approx(math.sqrt(0.9))
    assert math.isnan(metrics.spearman(x, pd.Series([1.0, 1.0, 1.0, 1.0])))
    # Pairs with a NaN are dropped; one pair left is too few.
    assert metrics.spearman(pd.Series([1.0, np.nan, 3.0, 4.0]),
                            pd.Series([4.0, 2.0, np.nan, 1.0])) == pytest.approx(-1.0)
    assert math.isnan(metrics.spearman(pd.Series([1.0, np.nan]), pd.Series([np.nan, 2.0])))


def test_probe_correlations(tmp_path):
    probe = probe_frame()
    probe.loc[3, "risk"] = np.nan  # an experiment without a critic writes NaN risks
    write_trial(tmp_path, "srl_vic-smoke", 0, probe=probe)
    row = metrics.probe_correlations(load_runs(tmp_path).probe).iloc[0]
    assert row["n"] == 19
    for col in ["rho_k_norm", "rho_dp_norm", "rho_force_norm"]:
        assert row[col] == pytest.approx(1.0)


def test_last_eval_table(tmp_path):
    for seed, last in [(0, 20), (1, 10)]:
        evals = episodes_frame([0, 1, 1], [1, 0, 0]).assign(train_episode=[10, 10, 20])
        if last == 10:
            evals = evals.iloc[:2]
        trial = write_trial(tmp_path, "srl_vic-smoke", seed)
        evals.to_csv(trial / "evals.csv", index=False)
    row = metrics.last_eval_table(load_runs(tmp_path).evals).iloc[0]
    # Seed 0's latest is episode 20 (1 success); seed 1's is episode 10 (1 success, 1 violation).
    assert (row["train_episode"], row["episodes"], row["successes"], row["violations"]) == (
        10, 3, 2, 1)


def test_mann_whitney_exact_one_sided():
    from analysis.metrics import mann_whitney_greater

    # 3 against 3, fully separated: U = 9, and 1 of the C(6, 3) = 20 splits is as extreme.
    assert mann_whitney_greater([4, 5, 6], [1, 2, 3]) == (9.0, 0.05)
    # The reverse order is the least extreme: every split has U >= 0.
    assert mann_whitney_greater([1, 2, 3], [4, 5, 6]) == (0.0, 1.0)
    # One overlap: U = 8; splits with U >= 8 are {4,5,6}->9 and {3,5,6}->8: 2 of 20.
    assert mann_whitney_greater([3, 5, 6], [1, 2, 4]) == (8.0, 0.1)
    # Ties count half: x = y everywhere gives U = n m / 2 and p = 1.
    assert mann_whitney_greater([1, 1], [1, 1]) == (2.0, 1.0)


def test_curves_over_environment_steps_span_what_every_seed_covers():
    """Under a step budget seeds run different numbers of episodes: on the env-step axis the
    mean spans the steps all seeds cover, whatever their episode counts."""
    ep = pd.DataFrame({
        "label": "x", "seed": [0, 0, 1, 1, 1, 1],
        "episode": [0, 1, 0, 1, 2, 3], "steps": [100, 100, 50, 50, 50, 60],
        "success": [0, 1, 1, 1, 0, 1], "violation": [0, 0, 0, 0, 1, 0],
        "return": [0.0] * 6,
    })
    got = metrics.learning_curves(ep, x="env_step")
    s = got[got["metric"] == "cum_successes"].set_index("env_step")
    # From seed 0's first episode end (100) to seed 0's last (200); seed 1 runs 4 episodes there.
    assert s.index.min() == 100 and s.index.max() == 200
    assert (s["n_seeds"] == 2).all()
    # At 100 steps: seed 0 has S = 0 (one episode ended), seed 1 S = 2 (two ended).
    assert s.loc[100, "mean"] == 1.0
    # At 199: seed 0 still S = 0, seed 1 S = 2 (episode 2 failed at 150); at 200: 1 and 2.
    assert s.loc[199, "mean"] == 1.0 and s.loc[200, "mean"] == 1.5
    with pytest.raises(ValueError, match="env_step"):
        metrics.learning_curves(ep, x="steps")
