"""The config rules of the learner options (D-LEARN-2, 8, 9, 12), part of `config_checks.RULES`.

Kept in a module of their own, as `config_safety`, so that config_checks stays within the module
size limit; like config_checks it imports no torch. `cross_checks(flat, fail)` relates them
(`fail(path, value, allowed)` raises config_checks.ConfigError).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

# srlvic.agents.sac.CRITICS, written out here so that validation imports no torch.
CRITICS = ("target", "crossq")


def _boolean(v: Any) -> str | None:
    return None if isinstance(v, bool) else "must be True or False"


def _finite(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


RULES = {
    "agent.critic_layernorm": _boolean,  # D-LEARN-2
    "agent.actor_layernorm": _boolean,
    "agent.exploration_noise_beta": lambda v: None if _finite(v) and v >= 0  # D-LEARN-8
    else "must be a number >= 0 (0 = white noise)",
    "agent.target_entropy_per_dim": lambda v: None if _finite(v)  # D-LEARN-9
    else "must be a finite number",
    # D-LEARN-12: the task critic, the actor's delay and SAC's Adam beta1
    "agent.critic": lambda v: None if v in CRITICS
    else "must be one of " + ", ".join(map(repr, CRITICS)),
    "agent.policy_delay": lambda v: None if isinstance(v, int) and not isinstance(v, bool)
    and v >= 1 else "must be an integer >= 1 (1 = the actor steps with every critic step)",
    "agent.adam_beta1": lambda v: None if _finite(v) and 0 <= v < 1 else "must be in [0, 1)",
}


def cross_checks(flat: dict[str, Any], fail: Callable[[str, Any, str], None]) -> None:
    if flat.get("agent.critic") == "crossq" and flat.get("agent.critic_layernorm"):
        fail("agent.critic_layernorm", True,
             "must be False with agent.critic='crossq' (its critic takes BatchNorm; D-LEARN-12)")
