"""Metrics over the tidy frames of `analysis.load` (S28, S29, S30, S32).

Definitions follow Recovery RL's `plotting/plot_runs.py`, so the curves are comparable with it:

- an episode is a violation when any of its steps violated the constraint: the `violation` column
  of episodes.csv already is that flag (S27); `success` is the recorded column (S28);
- cumulative successes S and violations V are running sums over episodes, per seed;
- ratio = (S + 1) / (V + 1), per seed, then averaged over seeds;
- bands are mean ± standard error over seeds, SE = std / sqrt(n_seeds) with the population std
  (ddof=0), as Recovery RL's `get_stats` computes it;
- seeds are compared per episode index only over the episodes every seed of the experiment has
  (Recovery RL truncates to the shortest run); a seed that is still running shortens the curve.

Recovery RL's reward curve has a quirk: it sets the reward to NaN where the *cumulative* violation
count is positive, so every episode from the first violation onward is dropped, then takes a
100-episode NaN-aware moving average. Here both parts are explicit options, off by default:
`reward_quirk=True` reproduces the masking, `window=100` the moving average.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

CURVE_METRICS = ["ratio", "reward", "cum_successes", "cum_violations"]
STEP_GRID_POINTS = 200  # points of the environment-step axis of a curve
_TRIAL = ["label", "seed"]


# D-START-2: an episode started "at the entrance" when no scripted lead-in ran and its start lies
# within ENTRANCE_START_M of arc length of the maze's entrance (S5: start_offset 2 cm, noise
# <= 5 mm per axis); records made before the start_m / lead_in columns count as such.
ENTRANCE_START_M = 0.04


def from_entrance(episodes: pd.DataFrame) -> pd.Series:
    """Per episode row, whether it started at the entrance (see ENTRANCE_START_M)."""
    lead = episodes["lead_in"] if "lead_in" in episodes else pd.Series(0, index=episodes.index)
    start = episodes["start_m"] if "start_m" in episodes else pd.Series(0.0,
                                                                          index=episodes.index)
    return (lead.fillna(0) == 0) & (start.fillna(0.0) <= ENTRANCE_START_M)


def cumulative(episodes: pd.DataFrame) -> pd.DataFrame:
    """Episodes with `cum_successes`, `cum_violations` and `ratio` = (S+1)/(V+1), per seed."""
    df = episodes.sort_values(_TRIAL + ["episode"], kind="stable").copy()
    grouped = df.groupby(_TRIAL, sort=False)
    df["cum_successes"] = grouped["success"].cumsum().astype(float)
    df["cum_violations"] = grouped["violation"].cumsum().astype(float)
    df["ratio"] = (df["cum_successes"] + 1.0) / (df["cum_violations"] + 1.0)
    df["env_step"] = grouped["steps"].cumsum().astype(float)  # at the end of the episode
    return df


def moving_average(values: pd.Series, window: int) -> pd.Series:
    """NaN-aware trailing mean over `window` values, 'valid' mode: the first window-1 are NaN.

    The value at episode e averages the non-NaN rewards of episodes e-window+1..e (NaN when all
    are NaN); Recovery RL's valid-mode curve is this one without its leading NaNs.
    """
    if window <= 1:
        return values.astype(float)
    mean = values.astype(float).rolling(window, min_periods=1).mean()
    mean.iloc[: window - 1] = np.nan
    return mean


def reward_per_episode(episodes: pd.DataFrame, window: int = 1,
                       reward_quirk: bool = False) -> pd.DataFrame:
    """Episodes with a `reward` column: the return, optionally masked and smoothed, per seed.

    reward_quirk: Recovery RL's masking, reward = NaN wherever the cumulative violation count is
    positive (from the first violation onward, not only on violating episodes).
    window: trailing moving-average window in episodes (1 = none); see `moving_average`.
    """
    df = cumulative(episodes)
    reward = df["return"].astype(float)
    if reward_quirk:
        reward = reward.mask(df["cum_violations"] > 0)
    df["reward"] = reward
    df["reward"] = df.groupby(_TRIAL, sort=False)["reward"].transform(
        lambda s: moving_average(s, window))
    return df


def common_episodes(df: pd.DataFrame) -> pd.DataFrame:
    """Rows of episode indices that every seed of the same label has."""
    n_seeds = df.groupby("label")["seed"].transform("nunique")
    n_have = df.groupby(["label", "episode"])["seed"].transform("nunique")
    return df[n_have == n_seeds]


def mean_se(df: pd.DataFrame, value: str, ddof: int = 0) -> pd.DataFrame:
    """Per label and episode: `mean`, `se` = std(ddof)/sqrt(n) over seeds, `n_seeds`.

    Only episodes every seed has enter (see `common_episodes`). NaN values (e.g. a quirk-masked
    reward) are skipped; `n_seeds` then counts the seeds with a value.
    """
    df = common_episodes(df)
    grouped = df.groupby(["label", "episode"])[value]
    out = pd.DataFrame({
        "mean": grouped.mean(),
        "std": grouped.std(ddof=ddof),
        "n_seeds": grouped.count(),
    }).reset_index()
    out["se"] = out["std"] / np.sqrt(out["n_seeds"].where(out["n_seeds"] > 0))
    # One seed has no spread; draw no band rather than a NaN hole in the line.
    out.loc[out["n_seeds"] == 1, "se"] = 0.0
    return out.drop(columns="std")


def mean_se_over_steps(df: pd.DataFrame, value: str, ddof: int = 0,
                       points: int = STEP_GRID_POINTS) -> pd.DataFrame:
    """Per label on a grid of environment steps: `env_step`, `mean`, `se`, `n_seeds`.

    Each seed's value at step g is its value after the last episode that ended by g (a step
    function). The grid spans the steps every seed covers, from the latest first-episode end to
    the earliest last-episode end, so the mean never changes its seeds along the line; under a
    step budget that is the whole budget, whatever the number of episodes per seed."""
    rows = []
    for label, lab in df.groupby("label", sort=True):
        by_seed = lab.groupby("seed")["env_step"]
        lo, hi = float(by_seed.min().max()), float(by_seed.max().min())
        grid = np.unique(np.round(np.linspace(lo, hi, points)))
        values = []
        for _, seed in lab.sort_values("env_step").groupby("seed"):
            # The grid lies within every seed's steps, so each point has an episode that ended
            # by it; a NaN value (a quirk-masked reward) leaves that seed out of the point.
            idx = np.searchsorted(seed["env_step"].to_numpy(), grid, side="right") - 1
            values.append(seed[value].to_numpy(dtype=float)[idx])
        stack = np.vstack(values)
        n = (~np.isnan(stack)).sum(axis=0)
        safe = np.where(n > 0, 1.0, np.nan)  # columns without any seed stay NaN, quietly
        mean = np.nansum(stack, axis=0) / np.maximum(n, 1) * safe
        dev = np.nansum((stack - mean) ** 2, axis=0)
        std = np.sqrt(dev / np.maximum(n - ddof, 1))
        se = np.where(n > 1, std / np.sqrt(np.maximum(n, 1)), 0.0)
        rows.append(pd.DataFrame({"label": label, "env_step": grid, "mean": mean, "se": se,
                                  "n_seeds": n}))
    out = pd.concat(rows, ignore_index=True)
    return out[out["n_seeds"] > 0].reset_index(drop=True)


def learning_curves(episodes: pd.DataFrame, window: int = 1, reward_quirk: bool = False,
                    ddof: int = 0, x: str = "episode") -> pd.DataFrame:
    """Long frame label, `x`, metric, mean, se, n_seeds for `CURVE_METRICS` (S28, Fig. 7).

    x = 'episode': per training episode over the episodes every seed has (Recovery RL's way);
    'env_step': on a grid of the environment steps every seed covers (`mean_se_over_steps`), the
    fair axis under a step budget, where seeds run different numbers of episodes."""
    if x not in ("episode", "env_step"):
        raise ValueError(f"x must be 'episode' or 'env_step', got {x!r}")
    if episodes.empty:
        return pd.DataFrame(columns=["label", x, "metric", "mean", "se", "n_seeds"])
    df = reward_per_episode(episodes, window=window, reward_quirk=reward_quirk)
    frames = []
    for metric in CURVE_METRICS:
        stats = mean_se(df, metric, ddof=ddof) if x == "episode" else mean_se_over_steps(
            df, metric, ddof=ddof)
        stats.insert(2, "metric", metric)
        frames.append(stats)
    return pd.concat(frames, ignore_index=True)


def final_test_table(evaluation: pd.DataFrame, by: tuple[str, ...] = ("label",)) -> pd.DataFrame:
    """The final test per experiment (S29), totals over seeds and means per seed.

    Columns: n_seeds, episodes (total), successes, violations, left_entrance (totals),
    successes_per_seed, violations_per_seed (means over seeds), mean_return (over all episodes),
    recovery_use = sum(recovery_steps) / sum(steps), the fraction of executed actions that came
    from the recovery policy (equal to mean(recovery_steps) / mean(steps)).
    """
    by = list(by)
    cols = by + ["n_seeds", "episodes", "successes", "violations", "left_entrance",
                 "successes_per_seed", "violations_per_seed", "mean_return", "recovery_use"]
    if evaluation.empty:
        return pd.DataFrame(columns=cols)
    df = evaluation.copy()
    for col in ["recovery_steps", "left_entrance"]:
        if col not in df:
            df[col] = np.nan
    per_seed = df.groupby(by + ["seed"]).agg(
        successes=("success", "sum"), violations=("violation", "sum")).reset_index()
    per_seed_mean = per_seed.groupby(by).agg(
        successes_per_seed=("successes", "mean"), violations_per_seed=("violations", "mean"))
    totals = df.groupby(by).agg(
        n_seeds=("seed", "nunique"), episodes=("success", "size"),
        successes=("success", "sum"), violations=("violation", "sum"),
        left_entrance=("left_entrance", "sum"), mean_return=("return", "mean"),
        recovery_steps=("recovery_steps", "sum"), steps=("steps", "sum"))
    totals["recovery_use"] = totals["recovery_steps"] / totals["steps"]
    out = totals.join(per_seed_mean).reset_index()
    for col in ["successes", "violations", "left_entrance", "episodes", "n_seeds"]:
        out[col] = out[col].astype(int)
    return out[cols]


def last_eval_table(evals: pd.DataFrame) -> pd.DataFrame:
    """The latest periodic evaluation of each seed (evals.csv, S37) as a `final_test_table`.

    `train_episode` is the latest training episode evaluated, taken per seed (the minimum over
    seeds is shown, so a lagging seed is visible).
    """
    if evals.empty or "train_episode" not in evals:
        return final_test_table(pd.DataFrame()).assign(train_episode=[])
    last = evals.groupby(["label", "seed"])["train_episode"].transform("max")
    latest = evals[evals["train_episode"] == last]
    table = final_test_table(latest)
    episode = latest.groupby("label")["train_episode"].min()
    table.insert(1, "train_episode", table["label"].map(episode).astype(int))
    return table


def training_time_table(configs: pd.DataFrame) -> pd.DataFrame:
    """The trial's time in hours (S32, D-UX-4: offline stage + training + final test,
    `analysis.trialtime`): mean and std (ddof=1; NaN for one seed) over seeds, and the mean of
    each part where DONE records it; `n_done` counts finished seeds. A trial without DONE counts
    the sum of its episode rows' wall times (already resolved per trial by `analysis.load`).
    """
    cols = ["label", "n_seeds", "n_done", "hours_mean", "hours_std", "offline_h", "training_h",
            "final_test_h"]
    if configs.empty:
        return pd.DataFrame(columns=cols)
    df = configs.assign(hours=configs["wall_time_s"] / 3600.0)
    for part in ("offline", "training", "final_test"):
        column = f"{part}_s"
        df[f"{part}_h"] = (pd.to_numeric(df[column], errors="coerce") / 3600.0
                           if column in df else float("nan"))
    out = df.groupby("label").agg(
        n_seeds=("seed", "nunique"), n_done=("done", "sum"),
        hours_mean=("hours", "mean"), hours_std=("hours", lambda h: h.std(ddof=1)),
        offline_h=("offline_h", "mean"), training_h=("training_h", "mean"),
        final_test_h=("final_test_h", "mean"))
    out["n_done"] = out["n_done"].astype(int)
    return out.reset_index()[cols]


def spearman(x: pd.Series, y: pd.Series) -> float:
    """Spearman's rho (pandas' rank correlation; ties share their mean rank, as scipy's spearmanr).

    Pairs with a NaN are dropped; NaN when fewer than two pairs remain or a side is constant.
    """
    pair = pd.DataFrame({"x": x, "y": y})
    return float(pair.corr(method="spearman", min_periods=2).loc["x", "y"])


def probe_correlations(probe: pd.DataFrame) -> pd.DataFrame:
    """Spearman rank correlation of the critic's risk with |K|, |dP| and |F| per trial (S30)."""
    cols = ["label", "seed", "n", "rho_k_norm", "rho_dp_norm", "rho_force_norm"]
    if probe.empty:
        return pd.DataFrame(columns=cols)
    rows = []
    for (label, seed), df in probe.groupby(["label", "seed"]):
        row = {"label": label, "seed": seed, "n": int(df["risk"].notna().sum())}
        for col in ["k_norm", "dp_norm", "force_norm"]:
            row[f"rho_{col}"] = spearman(df["risk"], df[col]) if col in df else float("nan")
        rows.append(row)
    return pd.DataFrame(rows, columns=cols)


def mann_whitney_greater(x, y) -> tuple[float, float]:
    """(U, p): the exact one-sided Mann-Whitney test that values `x` tend to exceed values `y`.

    U counts the pairs with x > y (ties count half); p is the share of the C(n + m, n) ways of
    splitting the pooled values into groups of n and m whose U is at least the observed one. Exact
    for the few seeds a study has (3 against 3 gives p >= 1/20 = 0.05)."""
    from itertools import combinations

    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if len(x) == 0 or len(y) == 0:
        return float("nan"), float("nan")

    def u_of(a: np.ndarray, b: np.ndarray) -> float:
        diff = a[:, None] - b[None, :]
        return float((diff > 0).sum() + 0.5 * (diff == 0).sum())

    pooled, n = np.concatenate([x, y]), len(x)
    observed = u_of(x, y)
    splits = hits = 0
    for chosen in combinations(range(len(pooled)), n):
        mask = np.zeros(len(pooled), dtype=bool)
        mask[list(chosen)] = True
        splits += 1
        hits += u_of(pooled[mask], pooled[~mask]) >= observed - 1e-12
    return observed, hits / splits
