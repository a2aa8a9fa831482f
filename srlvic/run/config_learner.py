"""The config rules of the learner options (D-LEARN-2, 8, 9, 12, 13), part of `config_checks.RULES`.

Kept in a module of their own, as `config_safety`, so that config_checks stays within the module
size limit, and built from the same checks (`srlvic.run.checks`); like config_checks it imports
no torch. `cross_checks(flat, fail)` relates them (`fail(path, value, allowed)` raises
config_checks.ConfigError).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from srlvic.run.checks import _is_number, boolean, non_negative, one_of, positive_int
from tasks.choices import CRITICS

RULES = {
    "agent.critic_layernorm": boolean,  # D-LEARN-2
    "agent.actor_layernorm": boolean,
    "agent.exploration_noise_beta": non_negative,  # D-LEARN-8
    "agent.target_entropy_per_dim":  # D-LEARN-9
        lambda v: None if _is_number(v) else "must be a finite number",
    # D-LEARN-12: the task critic, the actor's delay and SAC's Adam beta1
    "agent.critic": one_of(*CRITICS),
    "agent.policy_delay": positive_int,
    "agent.adam_beta1": lambda v: None if _is_number(v) and 0 <= v < 1 else "must be in [0, 1)",
    # D-LEARN-13: the task critic's heads and the target's random subset of them
    "agent.critic_heads": lambda v: None if positive_int(v) is None and v >= 2 else
        "must be an integer >= 2",
    "agent.critic_target_heads": positive_int,
}


def cross_checks(flat: dict[str, Any], fail: Callable[[str, Any, str], None]) -> None:
    if flat.get("agent.critic") == "crossq" and flat.get("agent.critic_layernorm"):
        fail("agent.critic_layernorm", True,
             "must be False with agent.critic='crossq' (its critic takes BatchNorm; D-LEARN-12)")
    heads, subset = flat.get("agent.critic_heads", 2), flat.get("agent.critic_target_heads", 2)
    if positive_int(heads) is None and positive_int(subset) is None and subset > heads:
        fail("agent.critic_target_heads", subset,
             f"must be at most agent.critic_heads = {heads} (D-LEARN-13)")
