"""What a launch and a study share before any work (S36): the seeds of a command line, the task
scenario written into a config, one config per seed, the ways trials can run. `srlvic.run.launch`
(`python -m srlvic.launch`) and `srlvic.run.study` (`python -m srlvic.study`) both build their
plan from these; neither imports the other (D-ARCH-8).
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from typing import Any

import ml_collections

from srlvic.run.bounds import MAX_SEEDS
from srlvic.run.cli import LaunchError

LAUNCHERS = ("local", "slurm", "submitit_local")


def parse_seeds(text: str) -> list[int]:
    """'0,1,2', '0-2' or a mix ('0-2,5'); each seed a non-negative integer, no duplicates, at
    most bounds.MAX_SEEDS of them (counted before a range is expanded; D-REL-6)."""
    seeds: list[int] = []
    most = MAX_SEEDS
    too_many = LaunchError(f"--seeds={text!r}: {most} seeds at most in one launch or study "
                           f"(srlvic.run.bounds.MAX_SEEDS); split the range into batches")
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if lo > hi:
                    raise ValueError
                if len(seeds) + hi - lo + 1 > most:
                    raise too_many
                seeds.extend(range(lo, hi + 1))
            else:
                seeds.append(int(part))
    except ValueError:
        raise LaunchError(f"--seeds={text!r}: must be seeds like 0,1,2 or 0-2") from None
    if len(seeds) > most:
        raise too_many
    if any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds) or not seeds:
        raise LaunchError(
            f"--seeds={text!r}: must be distinct non-negative integers like 0,1,2 or 0-2"
        )
    return seeds


def resolve_scenario(config: ml_collections.ConfigDict, overrides: Mapping[str, Any]) -> None:
    """Writes the task scenario's layout and obstacles into `config` (tasks/scenarios); keys
    given on the command line (`overrides`, absl's override_values) win."""
    from tasks.scenarios import apply_scenario

    with config.unlocked():
        apply_scenario(config.task, [k for k in overrides if k.startswith("task.")])


def with_seed(config: ml_collections.ConfigDict, seed: int) -> ml_collections.ConfigDict:
    config = copy.deepcopy(config)
    config.seed = seed
    return config
