"""Atomic writers and TrialRecords (S37)."""

from __future__ import annotations

import json
import os

import pandas as pd
import pytest

from srlvic.core import records


def _episode(i: int) -> dict:
    return {
        "seed": 0, "episode": i, "steps": 20, "return": -123.456789012345 + i, "success": False,
        "violation": i == 1, "left_entrance": False, "recovery_steps": 3, "progress_m": 0.1 / 3,
        "sim_time_s": 2.0, "wall_time_s": 0.5, "layout": "shape_1",
        "start_m": 0.02, "lead_in": 0,
    }


def test_write_json_atomic_roundtrip_and_no_temp_left(tmp_path):
    path = tmp_path / "sub" / "a.json"
    records.write_json_atomic(path, {"b": 1, "a": [1.5, 2]})
    records.write_json_atomic(path, {"b": 2})
    assert json.loads(path.read_text()) == {"b": 2}
    assert os.listdir(path.parent) == ["a.json"]


def test_failed_write_leaves_old_file_and_no_temp(tmp_path):
    path = tmp_path / "a.json"
    records.write_json_atomic(path, {"ok": True})
    with pytest.raises(TypeError):
        records.write_json_atomic(path, {"bad": object()})
    assert json.loads(path.read_text()) == {"ok": True}
    assert os.listdir(tmp_path) == ["a.json"]


def test_an_exclusive_write_never_replaces_a_file_written_meanwhile(tmp_path):
    """A post-hoc tool checks for its output before it runs and writes it at the end: a second run
    that wrote the file in between is kept, and nothing else is left behind."""
    path = tmp_path / "evaluation_shape_1_100ep.csv"
    records.write_csv_atomic(path, [{"a": 1}], ["a"], exclusive=True)  # a new file: written
    assert path.read_text() == "a\n1\n"
    with pytest.raises(FileExistsError):
        records.write_csv_atomic(path, [{"a": 2}], ["a"], exclusive=True)
    assert path.read_text() == "a\n1\n" and os.listdir(tmp_path) == [path.name]
    records.write_csv_atomic(path, [{"a": 3}], ["a"])  # the default replaces
    assert path.read_text() == "a\n3\n"


def test_write_csv_column_order_bools_floats_and_dataframe(tmp_path):
    rows = [_episode(0), _episode(1)]
    path = tmp_path / "e.csv"
    records.write_csv_atomic(path, rows, records.EPISODE_COLUMNS)
    df = pd.read_csv(path)
    assert tuple(df.columns) == records.EPISODE_COLUMNS
    assert df["violation"].tolist() == [0, 1]
    assert df["return"].tolist() == [r["return"] for r in rows]  # exact float round trip
    records.write_csv_atomic(tmp_path / "f.csv", df, records.EPISODE_COLUMNS)
    assert (tmp_path / "f.csv").read_text() == path.read_text()
    with pytest.raises(KeyError):
        records.write_csv_atomic(path, [{"seed": 0}], records.EPISODE_COLUMNS)


def _step(i: int) -> dict:
    """A steps.csv row with two balls (their columns follow the S37 ones)."""
    return {**{c: i for c in records.STEP_COLUMNS},
            **records.ball_columns([(0.01 * i, 0.25), (0.05, 0.3)])}


def test_step_columns_append_the_balls_in_order():
    row = _step(1)
    assert records.step_columns([row]) == records.STEP_COLUMNS + (
        "ball0_x", "ball0_y", "ball1_x", "ball1_y")
    assert records.step_columns([{c: 0 for c in records.STEP_COLUMNS}]) == records.STEP_COLUMNS
    assert records.step_columns([]) == records.STEP_COLUMNS


def test_trial_records_reload_truncate_byte_identical(tmp_path):
    rec = records.TrialRecords(tmp_path)
    rec.write_all()
    for name in (records.EPISODES_CSV, records.EVALS_CSV, records.STEPS_CSV):
        assert (tmp_path / name).exists()
    for i in range(5):
        rec.add_episode(_episode(i))
        rec.add_evals([{**_episode(i), "train_episode": i}])
        rec.add_steps([_step(i)])
    rec3 = records.TrialRecords(tmp_path)
    for i in range(3):
        rec3.add_episode(_episode(i))
        rec3.add_evals([{**_episode(i), "train_episode": i}])
        rec3.add_steps([_step(i)])
    want = {n: (tmp_path / n).read_text() for n in
            (records.EPISODES_CSV, records.EVALS_CSV, records.STEPS_CSV)}

    # A 5-episode trial truncated to 3 equals a 3-episode one, byte for byte.
    (tmp_path / "b").mkdir()
    rec5 = records.TrialRecords(tmp_path)
    rec5.load()
    assert len(rec5.episodes) == 3  # rec3 wrote last
    rec_full = records.TrialRecords(tmp_path / "b")
    for i in range(5):
        rec_full.add_episode(_episode(i))
        rec_full.add_evals([{**_episode(i), "train_episode": i}])
        rec_full.add_steps([_step(i)])
    loaded = records.TrialRecords(tmp_path / "b").load()
    loaded.truncate(3)
    for n, text in want.items():
        assert (tmp_path / "b" / n).read_text() == text
    loaded.add_episode(_episode(3))
    assert pd.read_csv(tmp_path / "b" / records.EPISODES_CSV)["episode"].tolist() == [0, 1, 2, 3]


def test_scalar_log_writes_events(tmp_path):
    log = records.ScalarLog(tmp_path / "tb")
    log.scalars({"episode/return": 1.0}, step=3)
    log.close()
    assert any(p.name.startswith("events.out.tfevents") for p in (tmp_path / "tb").iterdir())


def test_concurrent_writers_never_expose_a_partial_file(tmp_path):
    """Two workers writing the same file (e.g. one offline dataset): readers see whole files."""
    import threading

    path = tmp_path / "d.json"
    payloads = [{"w": w, "data": list(range(5_000))} for w in range(2)]
    records.write_json_atomic(path, payloads[0])
    stop = threading.Event()
    bad = []

    def reader():
        while not stop.is_set():
            if json.loads(path.read_text())["data"][-1] != 4_999:
                bad.append(1)

    def writer(w):
        for _ in range(20):
            records.write_json_atomic(path, payloads[w])

    r = threading.Thread(target=reader)
    r.start()
    ws = [threading.Thread(target=writer, args=(w,)) for w in range(2)]
    for t in ws:
        t.start()
    for t in ws:
        t.join()
    stop.set()
    r.join()
    assert not bad
    assert os.listdir(tmp_path) == ["d.json"]
    assert path.stat().st_mode & 0o777 == records._FILE_MODE
