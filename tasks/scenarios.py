"""Task scenarios as data: which layout and which obstacles a task uses (ladder rungs, S3, S4).

A scenario file `tasks/scenarios/<name>.json` holds a `task` mapping of task-config keys
(for example `layout` and `ball_count`), and optionally `name` and `description` (the JSON
Schema `tasks/schemas/scenario.schema.json`, D-LAY-2). `task.scenario` names one;
`apply_scenario` writes its values into a task config, except the keys given in `explicit` (set
on the command line), which win. The launcher and the tools resolve the scenario once, before
validation, so the resolved config (and with it `config.json` and the config hash) records both
the name and its values. The same scenario applies identically to every experiment.
"""

from __future__ import annotations

import json
import pathlib
from collections.abc import Iterable

from tasks import schemas

SCENARIO_DIR = pathlib.Path(__file__).parent / "scenarios"


def available_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.json"))


def load_scenario(name: str) -> dict:
    """The `task` mapping of scenario `name`; ValueError naming the choices if unknown/broken."""
    path = SCENARIO_DIR / f"{name}.json"
    if not path.is_file():
        raise ValueError(
            f"task.scenario={name!r}: unknown scenario (available: "
            f"{', '.join(available_scenarios())}; or add tasks/scenarios/{name}.json)"
        )
    try:
        spec = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"scenario file {path}: {err}; fix its JSON") from None
    problem = schemas.problem("scenario", spec)
    if problem:
        raise ValueError(f"scenario file {path}: {problem}; fix the file")
    return spec["task"]


def apply_scenario(task_cfg, explicit: Iterable[str] = ()) -> None:
    """Writes scenario `task_cfg.scenario`'s values into `task_cfg` (in place), skipping the keys
    in `explicit` (plain task keys such as 'layout', or 'task.layout')."""
    keep = {k.removeprefix("task.") for k in explicit}
    for key, value in load_scenario(task_cfg.scenario).items():
        if key == "scenario" or key not in task_cfg:
            raise ValueError(f"scenario {task_cfg.scenario!r}: {key!r} is not a task config key")
        if key not in keep:
            setattr(task_cfg, key, type(task_cfg[key])(value))
