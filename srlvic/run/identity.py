"""Run identity and the run record (S36, S37): what a trial directory is.

A trial is one seed of one experiment in `DIR/<config.name>/seed_<n>/`, identified by the sha256 of
its whole resolved config (`config_hash`). `config.json` holds that config, its hash, the package
versions and the git commit; `trial_state` tells a new trial from a finished one (DONE) and from one
to resume, and refuses a directory that holds another config. `load_trial` gives the post-hoc tools
the config and final agents of a finished trial.
"""

from __future__ import annotations

import json
import os
from typing import Any

import ml_collections

from srlvic.core import run_record
from srlvic.core.run_record import CONFIG_FILE, config_hash, package_versions
from srlvic.run.cli import LaunchError

DONE_FILE = "DONE"


def trial_dir(workdir: str, config: ml_collections.ConfigDict) -> str:
    """S36: DIR/<config.name>/seed_<n>/."""
    return os.path.join(workdir, config.name, f"seed_{config.seed}")


def versions_differ(path: str, running: dict[str, str | None] | None = None) -> str:
    """'torch 2.13.0 -> 2.14.0, mujoco 4.0.1 -> 4.1.0' for the packages whose version in the
    trial's config.json differs from `running` (default: this process's); '' when none does or
    nothing is recorded (D-REPRO-4)."""
    try:
        with open(os.path.join(path, CONFIG_FILE)) as f:
            recorded = json.load(f).get("versions") or {}
    except (OSError, ValueError):
        return ""
    return compare_versions(recorded, running or package_versions())


def compare_versions(recorded: dict[str, Any], running: dict[str, Any]) -> str:
    pairs = [f"{k} {recorded[k]} -> {running.get(k)}" for k in sorted(recorded)
             if k in running and recorded[k] != running.get(k)]
    return ", ".join(pairs)


def tuples(value: Any) -> Any:
    """JSON lists back to the tuples the config declares (ml-collections overrides want tuples)."""
    if isinstance(value, dict):
        return {k: tuples(v) for k, v in value.items()}
    if isinstance(value, list):
        return tuple(tuples(v) for v in value)
    return value


def load_trial_config(run: str) -> ml_collections.ConfigDict:
    """The resolved config of a trial directory, from its config.json (post-hoc tools, S29-S30)."""
    path = os.path.join(run, CONFIG_FILE)
    if not os.path.isfile(path):
        raise LaunchError(f"--run={run}: no {CONFIG_FILE} there (not a trial directory)")
    try:
        with open(path) as f:
            record = json.load(f)
        config = ml_collections.ConfigDict(tuples(record["config"]))
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise LaunchError(f"{path}: unreadable run record ({e})") from None
    stored = record.get("config_hash")
    if stored is not None and stored != config_hash(config):
        raise LaunchError(f"{path}: config_hash does not match its config (edited by hand?)")
    return config


def trial_state(path: str, config: ml_collections.ConfigDict) -> str:
    """'new', 'done' or 'resume'; raises LaunchError if the directory holds another config (S36)."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise LaunchError(f"{path}: is a file where the trial directory belongs; move it away")
    if not os.path.isdir(path):
        return "new"
    record_path = os.path.join(path, CONFIG_FILE)
    if os.path.isfile(record_path):
        try:
            with open(record_path) as f:
                record = json.load(f)
            # A record without a hash (written by run_trial itself, without the launcher): hash
            # its config the same way.
            stored = record.get("config_hash") or config_hash(tuples(record["config"]))
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise LaunchError(
                f"{record_path}: unreadable ({e}); move the trial directory away"
            ) from e
        expected = config_hash(config)
        if stored != expected:
            raise LaunchError(
                f"{path} holds a different config (hash {str(stored)[:12]} != {expected[:12]}); "
                "use another --workdir or config.name, or delete that trial directory"
            )
    if os.path.exists(os.path.join(path, DONE_FILE)):
        # A Recovery RL trial is finished with its probe (S30): without probe.csv it resumes to
        # write it (D-REL-5).
        probe = (config.agent.algorithm == "recovery_rl"
                 and int(config.protocol.probe_actions) > 0)
        return "resume" if probe and not os.path.exists(os.path.join(path, "probe.csv")) else "done"
    return "resume"


def prepare_trial(config: ml_collections.ConfigDict, path: str) -> None:
    """Creates the trial directory and its config.json (once; a resumed trial keeps its record)."""
    run_record.write_once(config, path)


def load_trial(run: str, finished: bool = True):
    """(config, agents of the final checkpoint) of a finished trial directory; with
    `finished=False` also of a running or stopped one (its newest checkpoint)."""
    from srlvic.core import checkpoints, train_state

    config = load_trial_config(run)
    if finished and not os.path.exists(os.path.join(run, DONE_FILE)):
        raise LaunchError(
            f"--run={run}: the trial has not finished (no {DONE_FILE}); relaunch it first"
        )
    try:
        return config, train_state.load_trained_agents(config, run)
    except checkpoints.CheckpointError as e:
        raise LaunchError(str(e)) from None
