"""The config rules of the safety-layer options (D-SAFE-1..4, 8-13), part of `config_checks.RULES`.

Kept in a module of their own so that config_checks stays within the module size limit; like
config_checks it imports nothing from srlvic. `cross_checks(flat, fail)` relates them to the task
(`fail(path, value, allowed)` raises config_checks.ConfigError).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from tasks.choices import RISK_OBS


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _share(v: Any) -> str | None:
    return None if _number(v) and 0 <= v <= 1 else "must be in [0, 1]"


def _choice(*allowed: str) -> Callable[[Any], str | None]:
    return lambda v: None if v in allowed else "must be one of " + ", ".join(map(repr, allowed))


def _forces(v: Any) -> str | None:
    ok = isinstance(v, (tuple, list)) and v and all(_number(x) and x > 0 for x in v)
    return None if ok else "must be a non-empty tuple of forces > 0 (N)"


RULES = {
    "agent.recovery_loss_action": _choice("raw", "executed"),
    "agent.recovery_risk_reduce": _choice("max", "mean", "min"),
    "agent.recovery_relief": lambda v: None if _number(v) and v >= 0
    else "must be a number >= 0 (0 = Recovery RL's loss, no relief term)",
    "agent.risk_obs": _choice(*RISK_OBS),
    "agent.gate_recheck": lambda v: None if isinstance(v, bool) else "must be True or False",
    "agent.gate_relieve": lambda v: None if isinstance(v, bool) else "must be True or False",
    "agent.gate_relieve_retreat": _share,
    "agent.gate_soft": lambda v: None if isinstance(v, bool) else "must be True or False",
    "agent.gate_relieve_tangential": lambda v: None if _number(v) and v >= 0
    else "must be a number >= 0 (normalised; 2.0 or more = no bound)",
    "agent.gate_relieve_tangential_below": lambda v: None if _number(v) and v >= 0
    else "must be a force >= 0 (N; 0 = the bound in every contact)",
    "agent.gate_fallback": _choice("least_risky", "along_force"),
    "agent.gate_candidates": lambda v: None if isinstance(v, int) and not isinstance(v, bool)
    and v >= 2 else "must be an integer >= 2 (the recovery and the task action at least)",
    "agent.gate_fallback_step": _share,
    "offline.ball_starts": _share,
    "offline.contact_starts": _share,
    "offline.contact_forces": _forces,
    # D-LEARN-5: follower demonstrations
    "offline.demo_episodes": lambda v: None if isinstance(v, int) and not isinstance(v, bool)
    and v >= 0 else "must be an integer >= 0 (0 = no demonstrations)",
    "offline.demo_dp": lambda v: None if isinstance(v, (tuple, list)) and len(v) == 2
    and all(_number(x) and x > 0 for x in v) and v[0] <= v[1]
    else "must be (low, high) move sizes in m, 0 < low <= high",
    "offline.demo_stiffness": lambda v: None if _number(v) and -1 <= v <= 1
    else "must be in [-1, 1] (normalised stiffness; 1 = k_max)",
}


def cross_checks(flat: dict[str, Any], fail: Callable[[str, Any, str], None]) -> None:
    ball, contact = flat.get("offline.ball_starts", 0.0), flat.get("offline.contact_starts", 0.0)
    if _number(ball) and _number(contact) and ball + contact > 1:
        fail("offline.contact_starts", contact,
             f"must be <= 1 - offline.ball_starts={ball!r} (shares of offline.transitions)")
    if _number(ball) and ball > 0 and flat.get("task.ball_count") == 0:
        fail("offline.ball_starts", ball, "must be 0 without balls (task.ball_count = 0)")
    dp, dp_max = flat.get("offline.demo_dp"), flat.get("task.dp_max")
    if (flat.get("offline.demo_episodes") and isinstance(dp, (tuple, list)) and dp
            and _number(dp_max) and _number(dp[-1]) and dp[-1] > dp_max):
        fail("offline.demo_dp", dp, f"must stay <= task.dp_max={dp_max!r} (one action's move)")
    forces, threshold = flat.get("offline.contact_forces"), flat.get("task.force_threshold")
    if (_number(contact) and contact > 0 and _forces(forces) is None and _number(threshold)
            and max(forces) >= threshold):
        fail("offline.contact_forces", forces,
             f"must stay below task.force_threshold={threshold!r}: a press at the threshold is "
             "a violation, not a start")
