"""SRL-VIC of the quick study with the soft gate (D-SAFE-12): every action the gate hands out
instead of the task's is at k_min in both axes (`agent.gate_soft=True`), the rest as `quick.py`
declares it (the learner set of D-LEARN-11 with the relief and 9 mm retreat of D-SAFE-9, the
progress reward, exploring starts). Its baseline is `srl_vic-quick` of the quick study, seed for
seed.

    python -m srlvic.study --study=experiments/studies/gate_soft.py[:smoke] --workdir=DIR
    python -m srlvic.safety_audit --run=DIR/srl_vic-quick-soft/seed_<n>   # per trial
"""

from __future__ import annotations

from experiments.studies import quick

SOFT = {"agent.gate_soft": True}


def get_study(variant: str | None = None) -> dict:
    return quick.srl_vic_beside(variant, "gate_soft", "soft", SOFT)
