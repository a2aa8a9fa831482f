"""The `paper` rung at 20,000 steps with a larger progress reward (docs/ladder.md, "The paper
rung at 20,000 steps"): SRL-VIC with the safety layer's retreat (D-SAFE-9) against Std_RL-VIC, the
same task, budget and levers for both:

- the progress reward at c_progress = 3000 per metre (three times the default: a push that moves
  the ball row by 6 mm earns 18, where one violation costs 250);
- the sample-efficiency levers of the safety-layer study (D-LEARN-1..3, D-START-1, D-SAFE-4);
- 20,000 environment steps (the budget's ceiling) or 500 episodes;
- a 20-episode deterministic final test.

    python -m srlvic.study --study=experiments/studies/paper_rung.py[:smoke] --workdir=DIR
    python -m analysis.ladder --runs=DIR
"""

from __future__ import annotations

from experiments.studies.safety_layer import GATE, LEVERS
from experiments.variants import EARLIER_QUICK

RETREAT = {**GATE, "agent.gate_relieve": True, "agent.gate_relieve_retreat": 0.3}
REWARD = {"task.c_progress": 3000.0}

COHORTS = (
    "std_rl_vic",
    {"experiment": "srl_vic", "suffix": "retreat", "overrides": RETREAT},
)

OVERRIDES = {
    **EARLIER_QUICK,
    **LEVERS,
    **REWARD,
    "protocol.step_budget": 20_000,
    "protocol.episodes": 500,
}


def get_study(variant: str | None = None) -> dict:
    study = {
        "name": "paper_rung",
        "experiments": COHORTS,
        "variant": "quick",
        "seeds": "0-2",
        "overrides": dict(OVERRIDES),
        "grid": {},
    }
    if variant == "smoke":
        study.update(name="paper_rung-smoke", variant="smoke", seeds="0",
                     overrides={**LEVERS, **REWARD, "protocol.final_test_episodes": 2})
    elif variant not in (None, "", "quick"):
        raise ValueError(f"unknown study variant {variant!r} (allowed: quick, smoke)")
    return study
