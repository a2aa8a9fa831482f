"""D-FIG-8: the final-test figure's counts: one outcome per episode, violation first."""

import pandas as pd

from analysis import final_test_figure as ftf


def _rows(label, seed, outcomes):
    flags = {"s": (1, 0, 0), "v": (0, 1, 0), "sv": (1, 1, 0), "e": (0, 0, 1), "h": (0, 0, 0)}
    return pd.DataFrame([{"label": label, "seed": seed, "success": flags[o][0],
                          "violation": flags[o][1], "left_entrance": flags[o][2]}
                         for o in outcomes])


def test_outcome_counts_partition_each_seed_and_count_a_violating_success_as_a_violation():
    test = pd.concat([_rows("a", 0, ["s", "s", "v", "sv", "e", "h", "h"]),
                      _rows("a", 1, ["h"]), _rows("b", 0, ["e", "s"])], ignore_index=True)
    counts = ftf.outcome_counts(test).set_index(["label", "seed"])
    assert counts.loc[("a", 0)].tolist() == [2, 2, 1, 2]  # success, violation, entrance, horizon
    assert counts.loc[("a", 1)].tolist() == [0, 0, 0, 1]
    assert counts.loc[("b", 0)].tolist() == [1, 0, 1, 0]
    assert (counts.sum(axis=1) == test.groupby(["label", "seed"]).size()).all()


def test_figure_has_one_panel_per_test_kind_with_rows_and_none_without(tmp_path):
    det = _rows("a", 0, ["s", "v", "h"])
    assert ftf.write({"evaluation": det.iloc[:0]}, tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()
    fig = ftf.final_test_figure({"evaluation": det, "evaluation_stochastic": det})
    assert [ax.get_title() for ax in fig.axes] == ["deterministic test", "stochastic test"]
    path = ftf.write({"evaluation": det}, tmp_path / "f.png")
    assert path.stat().st_size > 1000
