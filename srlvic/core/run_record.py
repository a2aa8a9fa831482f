"""The run record (S37): `config.json`, written once per trial directory by its one writer.

The resolved config as plain JSON data, its identity hash (`analysis.confighash`, shared with the
analysis), the package versions, the numerics of this process and the git commit. The launcher
writes it before a trial starts (`srlvic.run.identity.prepare_trial`); a trial run without the
launcher (`trainer.run_trial` called directly) gets the same record from the same function.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Mapping
from typing import Any

import ml_collections

from analysis import confighash
from srlvic.core import numerics, records

CONFIG_FILE = "config.json"
VERSION_PACKAGES = (
    "torch", "mujoco", "dm_control", "numpy", "ml_collections", "absl-py", "submitit",
)
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _canonical(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [_canonical(v) for v in value]
    return value


def config_dict(config: ml_collections.ConfigDict) -> dict[str, Any]:
    """The resolved config as plain JSON data (tuples become lists)."""
    return _canonical(config.to_dict())


def config_hash(config: ml_collections.ConfigDict | Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON of the whole resolved config, seed included (trial identity),
    without the keys that cannot act on it (`analysis.confighash`, shared with the analysis)."""
    d = config_dict(config) if isinstance(config, ml_collections.ConfigDict) else _canonical(config)
    return confighash.config_hash(d)


def package_versions() -> dict[str, str | None]:
    from importlib import metadata

    versions: dict[str, str | None] = {"python": sys.version.split()[0]}
    for name in VERSION_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


# `git archive` writes the commit into this file (.gitattributes: export-subst), so a tree
# unpacked from an archive, without .git, still names its code (dirty: unknown).
ARCHIVE_COMMIT = os.path.join(REPO, "srlvic", "ARCHIVE_COMMIT")


def _archive_commit() -> dict[str, Any] | None:
    try:
        with open(ARCHIVE_COMMIT) as f:
            text = f.read().strip()
    except OSError:
        return None
    if len(text) == 40 and all(c in "0123456789abcdef" for c in text):
        return {"commit": text, "dirty": None, "source": "git archive"}
    return None


def git_commit() -> dict[str, Any] | None:
    """The source tree's commit and whether it had uncommitted changes; for a tree unpacked from
    `git archive`, the archived commit; else None."""
    root = REPO
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=10
        )
        if commit.returncode != 0:
            return _archive_commit()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root, capture_output=True, text=True, timeout=10,
        )
        return {"commit": commit.stdout.strip(), "dirty": bool(dirty.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return _archive_commit()


def run_record(config: ml_collections.ConfigDict) -> dict[str, Any]:
    """S37 config.json: resolved config, its hash, package versions and the git commit."""
    return {
        "name": config.name,
        "seed": config.seed,
        "config_hash": config_hash(config),
        "config": config_dict(config),
        "versions": package_versions(),
        "numerics": numerics.record(),  # D-REPRO-1: what agent.reproducible set in this process
        "git": git_commit(),
        "created_unix": time.time(),
    }


def write_once(config: ml_collections.ConfigDict, path: str | os.PathLike) -> None:
    """Creates the trial directory and its config.json (once; a resumed trial keeps its record)."""
    os.makedirs(path, exist_ok=True)
    record_path = os.path.join(path, CONFIG_FILE)
    if not os.path.isfile(record_path):
        records.write_json_atomic(record_path, run_record(config))
