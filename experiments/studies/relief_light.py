"""SRL-VIC of the quick study with the gate's tangential bound in light contact only (D-SAFE-13):
where |F_xy| is under 5 N, the relieved recovery move slides at most 9 mm along the touched surface
(`agent.gate_relieve_tangential=0.3`, `agent.gate_relieve_tangential_below=5.0`); a firm press
keeps the full slide of D-SAFE-9. The rest as `quick.py` declares it (the learner set of
D-LEARN-11 with the 9 mm retreat of D-SAFE-9, the progress reward, exploring starts). Its baseline
is `srl_vic-quick` of the quick study, seed for seed.

    python -m srlvic.study --study=experiments/studies/relief_light.py[:smoke] --workdir=DIR
    python -m srlvic.safety_audit --run=DIR/srl_vic-quick-light/seed_<n>   # per trial
"""

from __future__ import annotations

from experiments.studies import quick

LIGHT = {"agent.gate_relieve_tangential": 0.3, "agent.gate_relieve_tangential_below": 5.0}


def get_study(variant: str | None = None) -> dict:
    return quick.srl_vic_beside(variant, "relief_light", "light", LIGHT)
