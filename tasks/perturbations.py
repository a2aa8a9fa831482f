"""Named perturbation sets: the task as deployed differs from the one trained on (S33; D-GEN-7).

A file `tasks/perturbations/<name>.json` declares, all keys optional:
- `task`: task-config values that change (PERTURBABLE_KEYS: friction, ball mass, ...);
- `wall_solref`, `wall_solimp`, `ball_solref`, `ball_solimp`: MuJoCo contact softness of the walls
  and of the obstacles (2 and 5 numbers, set on the compiled model);
- `ft_bias` (6, N / Nm), `ft_noise` (6, standard deviation per end-of-action sample, drawn from the
  episode's seeded stream), `ft_delay_steps` (0-5 physics steps the end-of-action F/T sample lags
  behind the physics): the sensor the agent reads and the constraint judges (S2, S6);
- `base_offset` ([dx, dy], m): the maze sits this far from where the robot believes it is (the
  observation stays in the believed frame, success and progress are judged in the real one);
- `description`.
`task.perturbation` names one ('none' = the training task). `load` validates the file (the JSON
Schema `tasks/schemas/perturbation.schema.json` states the keys, lengths and ranges; D-LAY-2) and
raises ValueError with one line; MazeTask applies it (`configure` before the build, `apply_model`
after each compile, `sense` on each end-of-action sample).
"""

from __future__ import annotations

import copy
import json
import pathlib
from dataclasses import dataclass, field

import numpy as np

from tasks import schemas

PERTURBATION_DIR = pathlib.Path(__file__).parent / "perturbations"
NONE = "none"
# The task keys a set may change: the schema's one list.
PERTURBABLE_KEYS = tuple(
    schemas.schema("perturbation")["properties"]["task"]["propertyNames"]["enum"])


def available() -> list[str]:
    return sorted(p.stem for p in PERTURBATION_DIR.glob("*.json"))


@dataclass(frozen=True)
class Perturbation:
    name: str = NONE
    task: dict = field(default_factory=dict)
    wall_solref: tuple | None = None
    wall_solimp: tuple | None = None
    ball_solref: tuple | None = None
    ball_solimp: tuple | None = None
    ft_bias: tuple | None = None
    ft_noise: tuple | None = None
    ft_delay_steps: int = 0
    base_offset: tuple = (0.0, 0.0)

    @property
    def changes_sensing(self) -> bool:
        return self.ft_bias is not None or self.ft_noise is not None

    def configure(self, task_cfg):
        """A copy of task_cfg with this set's task values."""
        if not self.task:
            return task_cfg
        cfg = copy.deepcopy(task_cfg)
        with cfg.unlocked():
            for key, value in self.task.items():
                cfg[key] = tuple(value) if isinstance(value, list) else type(cfg[key])(value)
        return cfg

    def apply_model(self, physics, walls, obstacle_entities) -> None:
        """Contact softness of walls and obstacles on the compiled model."""
        geoms = [g for e in obstacle_entities for g in e.mjcf_model.find_all("geom")]
        for group, ref, imp in ((walls, self.wall_solref, self.wall_solimp),
                                (geoms, self.ball_solref, self.ball_solimp)):
            if not group:
                continue
            bound = physics.bind(group)
            if ref is not None:
                bound.solref = np.tile(ref, (len(group), 1))
            if imp is not None:
                bound.solimp = np.tile(imp, (len(group), 1))

    def sense(self, wrench: np.ndarray, random_state) -> np.ndarray:
        """The end-of-action F/T sample with bias and noise (in place)."""
        if self.ft_bias is not None:
            wrench += np.asarray(self.ft_bias)
        if self.ft_noise is not None:
            wrench += np.asarray(self.ft_noise) * random_state.standard_normal(6)
        return wrench


def check(spec, name: str, task_keys) -> None:
    """The schema of a perturbation file; ValueError with one line for the first problem."""
    where = f"perturbation {name!r} (tasks/perturbations/{name}.json)"

    def bad(problem: str) -> None:
        raise ValueError(f"{where}: {problem}; fix the file")

    problem = schemas.problem("perturbation", spec)
    if problem:
        bad(problem)
    for key in spec.get("task", {}):
        if key not in task_keys:
            bad(f"task.{key} is not a key of this task config")
    # The schema bounds dmin and dmax to (0, 1) each; their order is a relation between two items.
    for key in ("wall_solimp", "ball_solimp"):
        if key in spec and not spec[key][0] <= spec[key][1]:
            bad(f"{key}={spec[key]!r}: need 0 < dmin <= dmax < 1")


def load(name: str, task_keys=()) -> Perturbation:
    """The perturbation set `name` ('none': no change); ValueError with one line if unusable."""
    if name == NONE:
        return Perturbation()
    path = PERTURBATION_DIR / f"{name}.json"
    if not path.is_file():
        raise ValueError(f"task.perturbation={name!r}: unknown (available: "
                         f"{', '.join([NONE, *available()])}; or add tasks/perturbations/"
                         f"{name}.json)")
    try:
        spec = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise ValueError(f"perturbation file {path}: {err}; fix its JSON") from None
    check(spec, name, task_keys or PERTURBABLE_KEYS)
    # Every list in a valid file is a vector of numbers (the schema).
    vec = {k: tuple(float(x) for x in v) for k, v in spec.items() if isinstance(v, list)}
    return Perturbation(name=name, task=dict(spec.get("task", {})),
                        ft_delay_steps=int(spec.get("ft_delay_steps", 0)), **vec)
