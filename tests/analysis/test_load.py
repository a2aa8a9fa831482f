"""analysis.load: trial discovery, labels, tolerance of missing records (S36, S37)."""

import ast
from pathlib import Path

from analysis.load import ID_COLUMNS, load_runs, maze_walls
from tests.analysis.synthetic import MAZE, MAZE_LAYOUT_FORM, episodes_frame, write_trial


def test_discovers_grouped_trials_and_labels(tmp_path):
    write_trial(tmp_path / "quick" / "progress", "srl_vic-quick", 0,
                episodes=episodes_frame([1, 0], [0, 1]))
    write_trial(tmp_path / "quick" / "progress", "srl_vic-quick", 1,
                episodes=episodes_frame([1], [0]))
    write_trial(tmp_path / "paper", "srl_vic-paper", 0, episodes=episodes_frame([0], [1]))
    runs = load_runs(tmp_path)
    assert [(t.group, t.experiment, t.seed) for t in runs.trials] == [
        ("paper", "srl_vic-paper", 0), ("quick/progress", "srl_vic-quick", 0),
        ("quick/progress", "srl_vic-quick", 1)]
    assert sorted(runs.episodes["label"].unique()) == [
        "paper/srl_vic-paper", "quick/progress/srl_vic-quick"]
    # The directory's seed wins over the file's seed column.
    assert sorted(runs.episodes["seed"].unique()) == [0, 1]
    assert len(runs.episodes) == 4
    row = runs.configs.set_index("label").loc["paper/srl_vic-paper"]
    assert row["variant"] == "paper" and row["algorithm"] == "recovery_rl"
    assert row["hidden"] == 256 and row["episodes_config"] == 1500


def test_single_group_labels_are_names_and_fallbacks(tmp_path):
    write_trial(tmp_path, "std_rl_vic-smoke", 0, episodes=episodes_frame([1], [0]))
    # No config.json: experiment from the parent directory, seed from seed_<n>.
    write_trial(tmp_path, "orphan", 3, episodes=episodes_frame([0], [0]), with_config=False,
                with_maze=False)
    runs = load_runs(tmp_path)
    assert {(t.experiment, t.seed) for t in runs.trials} == {
        ("std_rl_vic-smoke", 0), ("orphan", 3)}
    assert set(runs.labels.values()) == {"std_rl_vic-smoke", "orphan"}
    assert len(runs.mazes) == 1


def test_missing_optional_records_give_empty_frames(tmp_path):
    trial = write_trial(tmp_path, "srl_vic-smoke", 0, episodes=episodes_frame([1], [0]))
    (trial / "evals.csv").write_text("")  # empty file: tolerated
    runs = load_runs(tmp_path)
    for frame in [runs.evals, runs.evaluation, runs.evaluation_layouts, runs.steps, runs.probe]:
        assert frame.empty
        assert set(ID_COLUMNS) <= set(frame.columns)
    assert runs.configs["done"].tolist() == [False]


def test_other_layout_files(tmp_path):
    trial = write_trial(tmp_path, "srl_vic-smoke", 0, episodes=episodes_frame([1], [0]))
    episodes_frame([1, 1], [0, 0]).to_csv(trial / "evaluation_shape2.csv", index=False)
    runs = load_runs(tmp_path)
    assert runs.evaluation_layouts["layout"].tolist() == ["shape2", "shape2"]


def test_empty_or_missing_dir(tmp_path):
    assert load_runs(tmp_path).trials == []
    assert load_runs(tmp_path / "nope").trials == []


def test_analysis_imports_nothing_from_training():
    root = Path(__file__).resolve().parents[2] / "analysis"
    for path in root.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert name.split(".")[0] not in {"srlvic", "tasks", "experiments"}, path


def test_launcher_and_trainer_config_forms(tmp_path):
    # The launcher's config.json: config_hash and git {"commit", "dirty"}.
    write_trial(tmp_path / "runs", "dirname_a", 0, episodes=episodes_frame([1], [0]), meta={
        "name": "srl_vic-quick", "seed": 2, "config_hash": "h1",
        "config": {"name": "srl_vic-quick", "seed": 2}, "git": {"commit": "c1", "dirty": False}})
    # A trial started without the launcher: only {"config": ...}.
    write_trial(tmp_path / "runs", "dirname_b", 0, episodes=episodes_frame([1], [0]), meta={
        "config": {"name": "std_rl_vic-quick", "seed": 5}})
    runs = load_runs(tmp_path / "runs")
    cfg = runs.configs.set_index("label")
    assert cfg.loc["srl_vic-quick", "seed"] == 2 and cfg.loc["srl_vic-quick", "hash"] == "h1"
    assert cfg.loc["srl_vic-quick", "git_commit"] == "c1"
    assert cfg.loc["std_rl_vic-quick", "seed"] == 5


def test_maze_wall_forms():
    assert maze_walls(MAZE_LAYOUT_FORM) == [tuple(w) for w in MAZE["walls"]]
    assert maze_walls({}) == []
