"""The paper's four experiments on the `paper` rung with the learner set of D-LEARN-11: the
`quick` protocol with the sample-efficiency levers (D-LEARN-1..3, D-START-1, D-SAFE-4), the
progress reward at c_progress = 3000, 10 updates per step, 20,000 environment steps and a
20-episode deterministic final test, the same for every experiment; the three Recovery RL
experiments share the safety layer's executed-action loss, re-check and retreat (D-SAFE-1, -3,
-9). The SRL-VIC and Std_RL-VIC trials are those of `paper_rung_utd.py` under their plain names.

    python -m srlvic.study --study=experiments/studies/quick_utd.py[:smoke] --workdir=DIR
    python -m srlvic.evaluate --run=DIR/srl_vic-quick/seed_<n> --episodes=100   # F5's test
    python -m analysis.findings --runs=DIR
"""

from __future__ import annotations

from experiments.studies.paper_rung import OVERRIDES, RETREAT
from experiments.studies.paper_rung_utd import UTD
from experiments.studies.safety_layer import LEVERS

EXPERIMENTS = ("srl_vic", "std_rl_vic", "srl_k300", "srl_k1000")


def get_study(variant: str | None = None) -> dict:
    cohorts = tuple(stem if stem == "std_rl_vic" else {"experiment": stem, "overrides": RETREAT}
                    for stem in EXPERIMENTS)
    study = {
        "name": "quick_utd",
        "experiments": cohorts,
        "variant": "quick",
        "seeds": "0-2",
        "overrides": {**OVERRIDES, **UTD},
        "grid": {},
    }
    if variant == "smoke":
        study.update(name="quick_utd-smoke", variant="smoke", seeds="0",
                     overrides={**LEVERS, "protocol.final_test_episodes": 2})
    elif variant not in (None, "", "quick"):
        raise ValueError(f"unknown study variant {variant!r} (allowed: quick, smoke)")
    return study
