"""The paper's study (S26): four experiments x 3 seeds x 1500 episodes, horizon 500, 10 updates
per step, width 256. Meant for a cluster:

    python -m srlvic.study --study=experiments/studies/paper.py --workdir=DIR --launcher=slurm \\
        --slurm_partition=P --slurm_time_min=3600 --slurm_cpus=1 --slurm_mem_gb=4

(a trial takes at most about 51 h on one core of the machine it was measured on: docs/cluster.md).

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
