"""analysis.generalisation: the side-by-side table of several matrices, from written CSVs."""

import pandas as pd

from analysis import generalisation


def _matrix(path, seed, cells):
    """A generalisation.csv with one row per episode: cells = [(factor, value, [(S, V), ...])]."""
    rows = [{"trial": "t", "seed": seed, "condition": f"{f}={v}", "factor": f, "value": v,
             "success": s, "violation": v_}
            for f, v, episodes in cells for s, v_ in episodes]
    path.mkdir(parents=True)
    pd.DataFrame(rows).to_csv(path / generalisation.MATRIX_CSV, index=False)


def test_compare_pools_generated_layouts_and_seeds(tmp_path):
    _matrix(tmp_path / "m" / "gen-trained" / "seed_0", 0, [
        ("layout", "shape_1", [(1, 0), (1, 0)]),
        ("layout", "gen:1000000", [(1, 0), (0, 1)]),
        ("layout", "gen:1000001", [(0, 0), (0, 0)]),
        ("flange_cm", 2.0, [(0, 1), (0, 1)]),
    ])
    _matrix(tmp_path / "m" / "gen-trained" / "seed_1", 1, [
        ("layout", "shape_1", [(0, 1), (1, 0)]),
        ("layout", "gen:1000000", [(1, 0), (1, 0)]),
        ("flange_cm", 2.0, [(1, 0), (0, 0)]),
    ])
    _matrix(tmp_path / "m" / "shape_1-trained" / "seed_0", 0, [
        ("layout", "shape_1", [(1, 0), (0, 0)]),
    ])
    table = generalisation.compare(tmp_path).set_index("condition")
    assert list(table.index) == ["layout=shape_1", "layout=generated", "flange_cm=2.0"]
    assert list(table.columns) == ["m/gen-trained s0", "m/gen-trained s1", "m/gen-trained all",
                                   "m/shape_1-trained s0", "m/shape_1-trained all"]
    assert table.loc["layout=generated", "m/gen-trained s0"] == "1/4 (1)"
    assert table.loc["layout=generated", "m/gen-trained all"] == "3/6 (1)"
    assert table.loc["flange_cm=2.0", "m/gen-trained all"] == "1/4 (2)"
    assert table.loc["layout=shape_1", "m/shape_1-trained s0"] == "1/2 (0)"
    assert pd.isna(table.loc["flange_cm=2.0", "m/shape_1-trained all"])  # not in that matrix
    md = "".join(generalisation.report_section(tmp_path, tmp_path))
    assert "All matrices side by side" in md and "3/6 (1)" in md


def test_compare_without_matrices_is_empty(tmp_path):
    assert generalisation.compare(tmp_path).empty
