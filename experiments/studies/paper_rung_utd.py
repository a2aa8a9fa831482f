"""The `paper` rung at 20,000 steps with 10 updates per step (D-LEARN-11; docs/ladder.md, "Ten
updates per step"): the set of `paper_rung.py` (Std_RL-VIC against SRL-VIC with the retreat,
c_progress = 3000, the sample-efficiency levers, a 20-episode final test) with the paper's update
rate of 10 SAC (and Q_risk + recovery) updates per environment step instead of `quick`'s 4.

    python -m srlvic.study --study=experiments/studies/paper_rung_utd.py[:smoke] --workdir=DIR
    python -m analysis.ladder --runs=DIR
"""

from __future__ import annotations

from experiments.studies import paper_rung

UTD = {"agent.updates_per_step": 10}


def get_study(variant: str | None = None) -> dict:
    study = paper_rung.get_study(variant)
    study["name"] = study["name"].replace("paper_rung", "paper_rung_utd", 1)
    study["overrides"] = {**study["overrides"], **UTD}
    return study
