"""Rerun a recorded trial as its record says (S37): the config comes from its config.json.

    python -m srlvic.launch --config=experiments/from_record.py:RUN --workdir=DIR
    python scripts/compare_records.py RUN DIR/<config.name>/seed_<n>

RUN is a trial directory (`DIR/<config.name>/seed_<n>/`, e.g. a committed one under `results/`).
Its `config.json` holds the whole resolved config, seed and name included. Keys added to the
project after the record was made are filled in with the value that behaves as the code did
before the key existed (`AS_BEFORE`, else the key's default, which for every other key is
"off"). The rerun is a new trial (the filled keys enter its identity hash). `--config.x=y`
overrides still apply, for example `--config.agent.reproducible=True` (D-REPRO-1).
"""

from __future__ import annotations

import ml_collections

from experiments import base
from srlvic.run.identity import load_trial_config

# Keys whose default changed what a trial does when they were added: the value that reproduces
# the code before them (D-CAL-7: MuJoCo's default floor; D-LEARN-4: no stochastic final test;
# D-GEN-9: 0 = a new layout per offline reset).
AS_BEFORE = {
    "task.floor_friction": (1.0, 0.005, 0.0001),
    "task.floor_condim": 3,
    "task.floor_priority": 0,
    "protocol.final_test_stochastic_episodes": 0,
    "offline.family_layouts": 0,
}


def _fill(config: ml_collections.ConfigDict, defaults: ml_collections.ConfigDict,
          prefix: str = "") -> None:
    for key, value in defaults.items():
        path = f"{prefix}{key}"
        if isinstance(value, ml_collections.ConfigDict):
            if key not in config:
                config[key] = ml_collections.ConfigDict()
            _fill(config[key], value, f"{path}.")
        elif key not in config:
            config[key] = AS_BEFORE.get(path, value)


def get_config(run: str | None = None) -> ml_collections.ConfigDict:
    if not run:
        raise ValueError("name the recorded trial: --config=experiments/from_record.py:RUN")
    config = load_trial_config(run)
    _fill(config, base.get_config())
    return config
