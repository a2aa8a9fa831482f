"""The first run: SRL-VIC of the quick study at seeds 0 and 1, one trial per core of a 2-core
machine (D-STUDY-5). The trials are the quick study's own `srl_vic-quick` trials (the `quick`
protocol and learner set of D-LEARN-11 with the quick study's task choices: the progress reward
and exploring starts for training episodes), so a workdir that then runs the quick study skips
them, and on the machine that recorded `results/quick/progress` they give its seeds 0 and 1.

    python -m srlvic.study --study=demo --workdir=runs
    python -m srlvic.study --study=demo:smoke --workdir=runs/smoke   # every stage in minutes

Why not the paper's reward: under it, at gamma 0.9, an early violation is worth more than any
path to the goal, and no learner here has learned the maze with it (docs/ladder.md).
"""

from __future__ import annotations

from experiments.studies import quick


def get_study(variant: str | None = None) -> dict:
    if variant not in (None, "", "quick", "smoke"):
        raise ValueError(f"unknown study variant {variant!r} (allowed: quick, smoke)")
    study = quick.get_study(variant)
    study.update(name=study["name"].replace("quick", "demo", 1), experiments=("srl_vic",))
    if variant != "smoke":
        study["seeds"] = "0-1"
    return study
