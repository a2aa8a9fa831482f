"""SRL-VIC of the quick study with the gate's tangential bound (D-SAFE-10): in contact, the
relieved recovery move slides at most 9 mm along the touched surface
(`agent.gate_relieve_tangential=0.3`), the rest as `quick.py` declares it (the learner set of
D-LEARN-11 with the 9 mm retreat of D-SAFE-9, the progress reward, exploring starts). Its baseline
is `srl_vic-quick` of the quick study, seed for seed.

    python -m srlvic.study --study=experiments/studies/relief_tangential.py[:smoke] --workdir=DIR
    python -m srlvic.safety_audit --run=DIR/srl_vic-quick-tangential/seed_<n>   # per trial
"""

from __future__ import annotations

from experiments.studies import quick

TANGENTIAL = {"agent.gate_relieve_tangential": 0.3}


def get_study(variant: str | None = None) -> dict:
    return quick.srl_vic_beside(variant, "relief_tangential", "tangential", TANGENTIAL)
