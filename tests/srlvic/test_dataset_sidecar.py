"""A cached offline dataset is checked against its sidecar (content hash, row count) on every reuse
(D-REL-7): a swapped, changed or truncated file gives one line naming it and what to do. A real
dataset collected on the real MazeEnv (smoke task, 60 transitions), real files, the real CLI."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from experiments import srl_vic
from srlvic.core import offline, rollout
from srlvic.run import plan

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TRANSITIONS = 60


def _config():
    config = srl_vic.get_config("smoke")
    config.offline.transitions = TRANSITIONS
    plan.resolve_scenario(config, {})
    return config


@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    """(dataset dir, data, npz bytes, sidecar text) of one real collection."""
    directory = tmp_path_factory.mktemp("datasets")
    data, meta = offline.load_or_collect(_config(), directory, rollout.make_env)
    npz, sidecar = offline.dataset_paths(directory, offline.collection_hash(_config()))
    assert meta["sha256"] == offline.content_sha256(data)
    return directory, data, npz.read_bytes(), sidecar.read_text()


@pytest.fixture
def cache(tmp_path, collected):
    """A fresh copy of the collected dataset: (npz path, sidecar path, data)."""
    _, data, raw, side = collected
    npz, sidecar = offline.dataset_paths(tmp_path, offline.collection_hash(_config()))
    npz.write_bytes(raw)
    sidecar.write_text(side)
    return npz, sidecar, data


def _savez(path, data) -> None:
    buf = io.BytesIO()
    np.savez(buf, **data)
    path.write_bytes(buf.getvalue())


def test_an_intact_dataset_is_reused(cache):
    npz, sidecar, data = cache
    got, meta = offline.load_or_collect(_config(), npz.parent, rollout.make_env)
    assert meta["transitions"] == TRANSITIONS
    assert all(np.array_equal(got[k], data[k]) for k in data)


def test_a_swapped_dataset_with_fewer_rows_is_refused(cache):
    npz, sidecar, data = cache
    _savez(npz, {k: v[: TRANSITIONS // 2] for k, v in data.items()})  # valid, but 30 rows
    with pytest.raises(offline.DatasetError) as err:
        offline.load_or_collect(_config(), npz.parent, rollout.make_env)
    assert str(err.value) == (
        f"offline dataset {npz} holds {TRANSITIONS // 2} transitions, its sidecar says "
        f"{TRANSITIONS}; delete {npz} and {sidecar.name} beside it and relaunch: the dataset is "
        "collected again")


def test_changed_content_with_the_same_rows_is_refused(cache):
    npz, sidecar, data = cache
    _savez(npz, {**data, "cost": 1.0 - data["cost"]})
    with pytest.raises(offline.DatasetError, match="does not match the content hash"):
        offline.load_or_collect(_config(), npz.parent, rollout.make_env)


def test_a_truncated_dataset_names_the_file_and_what_to_do(cache):
    npz, sidecar, _ = cache
    npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    with pytest.raises(offline.DatasetError) as err:
        offline.load_or_collect(_config(), npz.parent, rollout.make_env)
    line = str(err.value)
    assert line.startswith(f"offline dataset {npz} is unreadable (BadZipFile"), line
    assert f"delete {npz}" in line and "\n" not in line
    assert not zipfile.is_zipfile(npz)


def test_a_sidecar_from_before_the_hash_is_checked_by_its_rows(cache):
    npz, sidecar, data = cache
    meta = json.loads(sidecar.read_text())
    del meta["sha256"]
    sidecar.write_text(json.dumps(meta))
    offline.load_or_collect(_config(), npz.parent, rollout.make_env)  # accepted
    _savez(npz, {k: v[:10] for k, v in data.items()})
    with pytest.raises(offline.DatasetError, match="holds 10 transitions"):
        offline.load_or_collect(_config(), npz.parent, rollout.make_env)


def test_the_launcher_refuses_a_swapped_dataset_before_any_work(tmp_path, cache):
    npz, sidecar, data = cache
    _savez(npz, {k: v[:10] for k, v in data.items()})
    workdir = tmp_path / "runs"
    out = subprocess.run(
        [sys.executable, "-m", "srlvic.launch", "--config=experiments/srl_vic.py:smoke",
         f"--workdir={workdir}", f"--config.offline.dataset_dir={npz.parent}",
         f"--config.offline.transitions={TRANSITIONS}", "--noprogress"],
        capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 2, out.stderr[-2000:]
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"error: offline dataset {npz} holds 10 "), lines
    assert not (workdir / "srl_vic-smoke").exists()
