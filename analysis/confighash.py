"""The canonical hash, and the trial identity hash (S36) of a config as plain JSON data, shared by
the launcher (`srlvic.run.identity.config_hash`, `srlvic.core.offline.collection_hash`) and the
analysis, which imports no training code.

sha256 of the JSON of the resolved config with sorted keys, separators (",", ":") and no NaN,
without the keys that cannot act on it (`identity_view`).
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

# Agent keys at the value every trial ran before the key existed: left out of the identity there.
AS_BEFORE = {
    "constraint_capacity": 0,  # 0 = agent.replay_capacity, as before the key (D-REL-9)
    "reproducible": False,  # D-REPRO-1
    "gate_relieve_tangential": 2.0,  # D-SAFE-10: no bound
    "gate_relieve_tangential_below": 0.0,  # D-SAFE-13: the bound in every contact
    "gate_soft": False,  # D-SAFE-12: the gate's actions keep the recovery's stiffness
    "risk_obs": "wrench",  # D-SAFE-11: the paper's critic input
    "critic": "target",  # D-LEARN-12: SAC's critic, its actor every step, Adam's beta1
    "policy_delay": 1,
    "adam_beta1": 0.9,
    "critic_heads": 2,  # D-LEARN-13: SAC's twins, the target's minimum over both
    "critic_target_heads": 2,
}


def identity_view(config: dict[str, Any]) -> dict[str, Any]:
    """The config as its identity sees it: keys that act only under a condition are left out
    where they cannot act, so adding them left the identity of every other trial as it was
    (offline.family_layouts acts only on the generated family, D-GEN-9; the agent keys of
    AS_BEFORE at the value that runs as every trial before the key)."""
    task, off = config.get("task", {}), config.get("offline", {})
    if "family_layouts" in off and task.get("layout") != "gen:*":
        config = {**config, "offline": {k: v for k, v in off.items() if k != "family_layouts"}}
    agent = config.get("agent", {})
    dropped = {k for k, v in AS_BEFORE.items() if k in agent and _same(agent[k], v)}
    if dropped:
        config = {**config, "agent": {k: v for k, v in agent.items() if k not in dropped}}
    return config


def _same(value: Any, before: Any) -> bool:
    """value == before, of its kind: a float key also at an equal int, the others at their type
    only (True is not 1)."""
    if isinstance(before, float):
        return isinstance(value, (int, float)) and not isinstance(value, bool) and value == before
    return type(value) is type(before) and value == before


def canonical_sha256(data: Any) -> str:
    """sha256 (hex) of the canonical JSON of plain data: sorted keys, separators (",", ":"), no
    NaN. The one canonical hash: the trial identity and the offline dataset key use it."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def config_hash(config: dict[str, Any]) -> str:
    return canonical_sha256(identity_view(config))
