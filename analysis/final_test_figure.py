"""The final test as a figure (S29, D-FIG-8): how every seed's test episodes ended.

One panel per test kind (the deterministic test of evaluation.csv and, where the trials ran it,
the sampled one of evaluation_stochastic.csv, D-LEARN-4); one horizontal bar per experiment and
seed, split into successes, violations, exits through the entrance and episodes that reached the
horizon. An episode that violates is a violation whatever else it did, as in the final-test table.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

from analysis.figures import DPI  # noqa: E402

OUTCOMES = ("success", "violation", "left the entrance", "horizon")
# Okabe-Ito: green for success, vermillion for violation, grey-blue for the others.
OUTCOME_COLOURS = {"success": "#009E73", "violation": "#D55E00",
                   "left the entrance": "#56B4E9", "horizon": "#999999"}
KINDS = (("evaluation", "deterministic test"), ("evaluation_stochastic", "stochastic test"))


def outcome_counts(test: pd.DataFrame) -> pd.DataFrame:
    """Per label and seed, the number of test episodes of each outcome (columns `OUTCOMES`,
    which sum to the seed's episodes)."""
    if test.empty:
        return pd.DataFrame(columns=["label", "seed", *OUTCOMES])
    violation = test["violation"].astype(bool)
    success = test["success"].astype(bool) & ~violation
    left = test["left_entrance"].astype(bool) & ~violation & ~success
    frame = pd.DataFrame({"label": test["label"], "seed": test["seed"],
                          "success": success, "violation": violation,
                          "left the entrance": left, "horizon": ~(violation | success | left)})
    counts = frame.groupby(["label", "seed"])[list(OUTCOMES)].sum().astype(int)
    return counts.reset_index().sort_values(["label", "seed"], ignore_index=True)


def final_test_figure(tests: dict[str, pd.DataFrame]) -> plt.Figure | None:
    """The figure of `tests` (kind -> that test's rows, e.g. {'evaluation': ...}); None when no
    test has rows."""
    panels = [(title, outcome_counts(tests[kind])) for kind, title in KINDS
              if kind in tests and not tests[kind].empty]
    if not panels:
        return None
    sns.set_theme(style="whitegrid", context="paper")
    rows = max(len(counts) for _, counts in panels)
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 0.9 + 0.32 * rows),
                             squeeze=False, sharey=False)
    for ax, (title, counts) in zip(axes.flat, panels, strict=True):
        names = [f"{label}  s{seed}" for label, seed in zip(counts["label"], counts["seed"],
                                                              strict=True)]
        left = pd.Series(0, index=counts.index)
        for outcome in OUTCOMES:
            ax.barh(names, counts[outcome], left=left, color=OUTCOME_COLOURS[outcome],
                    label=outcome, height=0.7)
            left = left + counts[outcome]
        ax.invert_yaxis()
        ax.set_xlabel("test episodes")
        ax.set_title(title)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(OUTCOMES), frameon=False,
               bbox_to_anchor=(0.5, -0.02))
    fig.tight_layout(rect=(0, 0.08, 1, 1))
    return fig


def write(tests: dict[str, pd.DataFrame], path: str | Path, dpi: int = DPI) -> Path | None:
    """`final_test_figure` saved to `path`; None (nothing written) when no test has rows."""
    fig = final_test_figure(tests)
    if fig is None:
        return None
    path = Path(path)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path
