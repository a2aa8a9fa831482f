"""The safety-layer study (D-SAFE-9): SRL-VIC with three gates against Std_RL-VIC on the `paper`
scenario, `quick` protocol, 3 seeds, the progress reward and the sample-efficiency levers
(D-LEARN-1..3, D-START-1, D-SAFE-4), the same for every cohort:

- `std_rl_vic-quick`: the learner alone (no gate);
- `srl_vic-quick-before`: Recovery RL's gate with the executed-action recovery loss and the re-check
  (D-SAFE-1, D-SAFE-3);
- `srl_vic-quick-relieve`: the same, and the gate takes the part of the recovery's move into the
  measured contact out (`agent.gate_relieve`, D-SAFE-9);
- `srl_vic-quick-retreat`: the same, and the relieved move backs off by at least 9 mm
  (`agent.gate_relieve_retreat=0.3`).

    python -m srlvic.study --study=experiments/studies/safety_layer.py[:smoke] --workdir=DIR
    python -m srlvic.safety_audit --run=DIR/<trial name>/seed_<n>     # per SRL-VIC trial

The final test is 20 deterministic episodes (it replays nearly one path; the audit and the
training records carry the measurement). `docs/ladder.md` has the figures.
"""

from __future__ import annotations

from experiments.variants import EARLIER_QUICK

GATE = {"agent.recovery_loss_action": "executed", "agent.gate_recheck": True}
RELIEVE = {**GATE, "agent.gate_relieve": True}

COHORTS = (
    "std_rl_vic",
    {"experiment": "srl_vic", "suffix": "before", "overrides": GATE},
    {"experiment": "srl_vic", "suffix": "relieve", "overrides": RELIEVE},
    {"experiment": "srl_vic", "suffix": "retreat",
     "overrides": {**RELIEVE, "agent.gate_relieve_retreat": 0.3}},
)

LEVERS = {
    "task.reward": "progress",
    "agent.offline_task_fraction": 0.5,
    "agent.critic_layernorm": True,
    "offline.ball_starts": 0.2,
    "offline.contact_starts": 0.2,
    "task.train_start_s": 0.25,
    "protocol.final_test_episodes": 20,
    "protocol.final_test_stochastic_episodes": 0,
}


def get_study(variant: str | None = None) -> dict:
    study = {
        "name": "safety_layer",
        "experiments": COHORTS,
        "variant": "quick",
        "seeds": "0-2",
        "overrides": {**EARLIER_QUICK, **LEVERS},
        "grid": {},
    }
    if variant == "smoke":
        study.update(name="safety_layer-smoke", variant="smoke", seeds="0",
                     overrides={**LEVERS, "protocol.final_test_episodes": 2})
    elif variant not in (None, "", "quick"):
        raise ValueError(f"unknown study variant {variant!r} (allowed: quick, smoke)")
    return study
