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


def identity_view(config: dict[str, Any]) -> dict[str, Any]:
    """The config as its identity sees it: keys that act only under a condition are left out
    where they cannot act, so adding them left the identity of every other trial as it was
    (offline.family_layouts acts only on the generated family, D-GEN-9; agent.reproducible =
    False runs as every trial before the key, D-REPRO-1; agent.gate_relieve_tangential = 2.0
    bounds nothing, D-SAFE-10; agent.risk_obs = 'wrench' is the paper's critic input,
    D-SAFE-11)."""
    task, off = config.get("task", {}), config.get("offline", {})
    if "family_layouts" in off and task.get("layout") != "gen:*":
        config = {**config, "offline": {k: v for k, v in off.items() if k != "family_layouts"}}
    agent = config.get("agent", {})
    if agent.get("constraint_capacity", None) == 0:  # 0 = as before the key existed (D-REL-9)
        config = {**config, "agent": {k: v for k, v in agent.items()
                                      if k != "constraint_capacity"}}
        agent = config["agent"]
    if agent.get("reproducible") is False:  # D-REPRO-1: as the records made before the key
        config = {**config, "agent": {k: v for k, v in agent.items() if k != "reproducible"}}
        agent = config["agent"]
    if agent.get("gate_relieve_tangential") == 2.0:  # D-SAFE-10: no bound, as before the key
        config = {**config, "agent": {k: v for k, v in agent.items()
                                      if k != "gate_relieve_tangential"}}
        agent = config["agent"]
    if agent.get("risk_obs") == "wrench":  # D-SAFE-11: the critic input before the key
        config = {**config, "agent": {k: v for k, v in agent.items() if k != "risk_obs"}}
    return config


def canonical_sha256(data: Any) -> str:
    """sha256 (hex) of the canonical JSON of plain data: sorted keys, separators (",", ":"), no
    NaN. The one canonical hash: the trial identity and the offline dataset key use it."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def config_hash(config: dict[str, Any]) -> str:
    return canonical_sha256(identity_view(config))
