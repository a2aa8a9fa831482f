"""The paper's study (S26): four experiments x 3 seeds x 1500 episodes, horizon 500, 10 updates
per step, width 256. Meant for a cluster:

    python -m srlvic.study --study=experiments/studies/paper.py --workdir=DIR --launcher=slurm \\
        --slurm_partition=P --slurm_time_min=4320

`:smoke` runs the same experiments at smoke scale (one seed) to check a set-up first.
"""

from __future__ import annotations

from experiments.studies.quick import EXPERIMENTS


def get_study(variant: str | None = None) -> dict:
    study = {
        "name": "paper",
        "experiments": EXPERIMENTS,
        "variant": "paper",
        "seeds": "0-2",
        "overrides": {"task.reward": "paper"},
        "grid": {},
    }
    if variant == "smoke":
        study.update(name="paper-smoke", variant="smoke", seeds="0")
    elif variant not in (None, "", "paper"):
        raise ValueError(f"unknown study variant {variant!r} (allowed: paper, smoke)")
    return study
