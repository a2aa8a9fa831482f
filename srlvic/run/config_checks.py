"""Validation of a resolved experiment config before anything runs (S38).

Each rule names one field and what it allows; `validate(config)` raises `ConfigError` with a
one-line message for the first bad value, e.g. `config.agent.eps_risk=1.5: must be in (0, 1)`.
Fields without a rule of their own are still checked for being finite numbers. The allowed values
live here and not in `experiments/`: they are facts about the code (what it can run), not choices
of an experiment.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import re
from collections.abc import Mapping
from typing import Any

import ml_collections

from srlvic.run import config_learner, config_safety
from srlvic.run.checks import (  # noqa: F401  the rule builders, re-exported
    Check,
    _is_int,
    _is_number,
    boolean,
    closed_interval,
    negative,
    non_negative,
    non_negative_int,
    number_tuple,
    one_of,
    open_interval,
    positive,
    positive_int,
)
from tasks import choices

NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


class ConfigError(ValueError):
    """A config value outside what the code accepts; str() is the one-line message for the user."""


def layout_dir() -> str:
    """tasks/layouts/ of the installed `tasks` package (found without importing it)."""
    spec = importlib.util.find_spec("tasks")
    roots = list(spec.submodule_search_locations or []) if spec else []
    return os.path.join(roots[0], "layouts") if roots else ""


def layout_path(name: Any) -> str | None:
    """The file of layout `name` on the layout search path (D-LAY-1), or None."""
    from tasks import layouts

    found = layouts.layout_file(name) if isinstance(name, str) else None
    return None if found is None else str(found)


def available_layouts() -> list[str]:
    """Layout names as found on disk (the layout search path, D-LAY-1), sorted."""
    from tasks import layouts

    return layouts.available_layouts()


def _check_layout_file(flat: dict[str, Any]) -> None:
    """The layout file's schema (tasks.layouts.check_layout) with this config's channel geometry;
    a broken file fails here, before any run directory exists."""
    from tasks import generate_layout, layouts

    name = flat.get("task.layout")
    generated = generate_layout.is_generated(name)
    if not isinstance(name, str) or not (generated or name in available_layouts()):
        return  # the layout_name rule has already said what is allowed
    geometry = [flat.get(f"task.{k}") for k in ("channel_width", "wall_thickness",
                                                    "corner_chamfer")]
    if not all(_is_number(v) for v in geometry) or name == generate_layout.FAMILY:
        return  # the family's layouts are generated and checked per episode by the task
    try:
        if generated:
            spec = generate_layout.spec_for(name)
        else:
            spec = layouts.read_layout_file(layout_path(name))
        layouts.check_layout(spec, name, *geometry)
    except layouts.LayoutError as err:
        raise ConfigError(f"config.task.layout={name!r}: {err}") from None


def _listed_offline_points(layout: Any) -> int | None:
    """How many offline points (S21) the layout file lists, or None if it cannot be read."""
    from tasks import generate_layout

    if generate_layout.is_generated(layout):
        return generate_layout.DEFAULT_POINTS
    path = layout_path(layout)
    if path is None:
        return None
    try:
        with open(path) as f:
            return len(json.load(f).get("offline_points_s", []))
    except (OSError, ValueError, TypeError):
        return None


def layout_name(v: Any) -> str | None:
    from tasks import generate_layout

    names = available_layouts()
    if v in names or generate_layout.is_generated(v):
        return None
    return ("must be a layout in tasks/layouts/ or $SRLVIC_LAYOUT_PATH ("
            + (", ".join(names) or "none found")
            + "), gen:<seed> (a generated layout) or gen:* (a new generated one every episode)")


def scenario_name(v: Any) -> str | None:
    directory = os.path.join(os.path.dirname(layout_dir()), "scenarios")
    names = sorted(f[:-5] for f in os.listdir(directory) if f.endswith(".json")) if os.path.isdir(
        directory) else []
    if v in names:
        return None
    return "must be a scenario in tasks/scenarios/: " + (", ".join(names) or "(none found)")


def perturbation_name(v: Any) -> str | None:
    """'none' or a perturbation set whose file passes its schema (tasks/perturbations)."""
    from tasks import perturbations

    if not isinstance(v, str):
        return "must be 'none' or a name in tasks/perturbations/"
    try:
        perturbations.load(v)
    except ValueError as err:
        return f"unusable: {err}"
    return None


def run_name(v: Any) -> str | None:
    ok = isinstance(v, str) and NAME_PATTERN.match(v) and ".." not in v
    if ok:
        return None
    return "must be a directory name of letters, digits and _ . + - (e.g. srl_vic-quick)"


def non_empty_str(v: Any) -> str | None:
    return None if isinstance(v, str) and v.strip() else "must be a non-empty string"


RULES: dict[str, Check] = {
    "name": run_name,
    "seed": non_negative_int,
    # task (S1-S7, S13-S15, S33)
    "task.scenario": scenario_name,
    "task.layout": layout_name,
    "task.channel_width": positive,
    "task.wall_height": positive,
    "task.wall_thickness": positive,
    "task.corner_chamfer": non_negative,
    "task.maze_origin": number_tuple(3, lambda v: None if _is_number(v) else "must be finite"),
    "task.table_height": non_negative,
    "task.tip_height": positive,
    "task.peg_radius": positive,
    "task.peg_length": positive,
    "task.peg_mass": positive,
    "task.ball_count": non_negative_int,
    "task.obstacle": one_of(*choices.OBSTACLES),
    "task.perturbation": perturbation_name,
    "task.ball_mass": positive,
    "task.ball_radius": positive,
    "task.ball_friction": number_tuple(3, non_negative),
    "task.ball_condim": one_of(*choices.CONDIMS),
    "task.floor_friction": number_tuple(3, non_negative),
    "task.floor_condim": one_of(*choices.CONDIMS),
    "task.floor_priority": non_negative_int,
    "task.ball_priority": non_negative_int,
    "task.ball_start_s": non_negative,
    "task.ball_spacing": positive,
    "task.start_offset": non_negative,
    "task.start_noise": non_negative,
    "task.train_start_s": non_negative,
    "task.demo_start_fraction": closed_interval(0.0, 1.0),
    "task.train_ball_mass_from": non_negative,  # D-LEARN-10 (0 = off)
    "task.train_ball_mass_steps": non_negative_int,
    "task.demo_start_actions": positive_int,
    "task.demo_start_k": closed_interval(-1.0, 1.0),
    "task.demo_start_dp": positive,
    "task.goal_tolerance": positive,
    "task.horizon": positive_int,
    "task.force_threshold": positive,
    "task.violation_signal": one_of(*choices.VIOLATION_SIGNALS),
    "task.reward": one_of(*choices.REWARDS),
    "task.c_pos": non_negative,
    "task.c_progress": non_negative,
    "task.r_col": negative,
    "task.r_ent": negative,
    "task.r_goal": positive,
    "task.ft_cutoff_hz": non_negative,
    "task.peg_friction": positive,
    "task.friction_cone": one_of(*choices.FRICTION_CONES),
    "task.impratio": positive,
    "task.noslip_iterations": non_negative_int,
    "task.action_period": positive,
    "task.physics_timestep": positive,
    "task.k_min": positive,
    "task.k_max": positive,
    "task.dp_max": positive,
    "task.constant_stiffness": non_negative,
    "task.obs_noise.enabled": boolean,
    "task.obs_noise.theta": non_negative,
    "task.obs_noise.sigma_force": non_negative,
    "task.obs_noise.sigma_position": non_negative,
    # controller (S8-S13)
    "controller.kz": positive,
    "controller.rot_factor": non_negative,
    "controller.zeta": positive,
    "controller.damping": one_of(*choices.DAMPINGS),
    "controller.rz_damping": non_negative,
    "controller.nullspace_stiffness": non_negative,
    "controller.torque_limits": number_tuple(7, positive),
    "controller.torque_rate_limit": positive,
    "controller.joint_speed_limits": number_tuple(7, positive),
    "controller.armature": non_negative,
    "controller.implementation": one_of(*choices.IMPLEMENTATIONS),
    # agent (S15-S20)
    "agent.algorithm": one_of("recovery_rl", "sac"),  # srlvic.agents.ALGORITHMS (torch-free here)
    "agent.gamma": open_interval(0, 1),
    "agent.hidden": positive_int,
    "agent.batch_size": positive_int,
    "agent.lr": positive,
    "agent.tau": closed_interval(0, 1),
    "agent.alpha": non_negative,
    "agent.learn_alpha": boolean,
    "agent.warmup_steps": non_negative_int,
    "agent.replay_capacity": positive_int,
    "agent.constraint_capacity": non_negative_int,
    "agent.updates_per_step": positive_int,
    "agent.force_scale": positive,
    "agent.torque_scale": positive,
    "agent.position_scale": positive,
    "agent.gamma_risk": open_interval(0, 1),
    "agent.tau_risk": closed_interval(0, 1),
    "agent.pos_fraction": open_interval(0, 1),
    "agent.risk_hidden": positive_int,
    "agent.risk_lr": positive,
    "agent.recovery_lr": positive,
    "agent.recovery_init_std": positive,
    "agent.recovery_hidden": positive_int,
    "agent.eps_risk": open_interval(0, 1),
    "agent.torch_threads": positive_int,
    "agent.compile": boolean,
    "agent.compile_after": non_negative_int,
    "agent.offline_task_fraction": lambda v: None if v == 0 else open_interval(0, 1)(v),  # 0: off
    **config_learner.RULES,  # agent.*_layernorm, the noise, the entropy, the critic (D-LEARN-*)
    "agent.reproducible": boolean,  # D-REPRO-1
    **config_safety.RULES,  # agent.recovery_*, agent.gate_*, offline.*_starts (D-SAFE-1..4)
    # offline (S21, S22)
    "offline.transitions": positive_int,
    "offline.num_points": positive_int,
    "offline.point_noise": non_negative,
    "offline.moves_per_reset": positive_int,
    "offline.family_layouts": non_negative_int,
    "offline.pretrain_updates": non_negative_int,
    "offline.dataset_dir": non_empty_str,
    "offline.seed": non_negative_int,
    "offline.log_every": positive_int,
    # protocol (S26-S30, S37)
    "protocol.episodes": positive_int,
    "protocol.eval_every": non_negative_int,
    "protocol.eval_episodes": positive_int,
    "protocol.final_test_episodes": non_negative_int,
    "protocol.final_test_stochastic_episodes": non_negative_int,
    "protocol.probe_actions": non_negative_int,
    "protocol.probe_noise": non_negative,
    "protocol.checkpoint_every": positive_int,
    "protocol.steps_every": positive_int,
    "protocol.step_budget": non_negative_int,
    "protocol.tb_every": positive_int,
}


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in d.items():
        path = f"{prefix}{key}"
        if isinstance(value, Mapping):
            out.update(_flatten(value, path + "."))
        else:
            out[path] = value
    return out


def _fail(path: str, value: Any, allowed: str) -> None:
    raise ConfigError(f"config.{path}={value!r}: {allowed}")


def _cross_checks(flat: dict[str, Any]) -> None:
    """Rules that relate several fields."""
    k_min, k_max = flat.get("task.k_min"), flat.get("task.k_max")
    if k_min is not None and k_max is not None and not k_min < k_max:
        _fail("task.k_max", k_max, f"must be > task.k_min={k_min!r} (S14: 0 < k_min < k_max)")
    k_const = flat.get("task.constant_stiffness")
    if k_const and k_min is not None and k_max is not None and not k_min <= k_const <= k_max:
        _fail(
            "task.constant_stiffness", k_const,
            f"must be 0 (variable) or in [{k_min:g}, {k_max:g}] (S25)",
        )
    demo_dp, dp_max = flat.get("task.demo_start_dp"), flat.get("task.dp_max")
    if demo_dp is not None and dp_max is not None and demo_dp > dp_max:
        _fail("task.demo_start_dp", demo_dp, f"must be <= task.dp_max={dp_max!r} (D-START-2)")
    period, dt = flat.get("task.action_period"), flat.get("task.physics_timestep")
    if period is not None and dt is not None:
        ratio = period / dt
        if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
            _fail("task.action_period", period,
                  f"must be an integer multiple of task.physics_timestep={dt!r}")
    if flat.get("protocol.eval_every", 0) and flat.get("protocol.eval_every", 0) > flat.get(
        "protocol.episodes", math.inf
    ):
        _fail("protocol.eval_every", flat["protocol.eval_every"],
              "must be 0 (never) or <= protocol.episodes")
    batch, capacity = flat.get("agent.batch_size"), flat.get("agent.replay_capacity")
    if batch is not None and capacity is not None and batch > capacity:
        _fail("agent.batch_size", batch, f"must be <= agent.replay_capacity={capacity!r}")
    transitions, points = flat.get("offline.transitions"), flat.get("offline.num_points")
    if (batch is not None and transitions is not None and flat.get("agent.algorithm") ==
            "recovery_rl" and flat.get("offline.pretrain_updates", 0) > 0 and batch > transitions):
        _fail("agent.batch_size", batch,
              f"must be <= offline.transitions={transitions!r}: the offline dataset supplies the "
              "pre-training batches (S22); lower the batch or collect more")
    supply = _most_transitions(flat)
    if batch is not None and supply is not None and batch >= supply:
        _fail("agent.batch_size", batch,
              f"must be < {supply}, the most transitions training can put in the replay "
              "(protocol.episodes x task.horizon, or the step budget): updates start only once "
              "the replay holds more than a batch")
    if transitions is not None and points is not None and transitions < points:
        _fail("offline.transitions", transitions,
              f"must be >= offline.num_points={points!r} (S21 split)")
    if (mix := flat.get("agent.offline_task_fraction")) and flat.get("task.layout") == "gen:*":
        _fail("agent.offline_task_fraction", mix, "must be 0 on task.layout gen:* (D-LEARN-1)")
    config_safety.cross_checks(flat, _fail)
    config_learner.cross_checks(flat, _fail)
    _check_layout_file(flat)
    listed = _listed_offline_points(flat.get("task.layout"))
    if points is not None and listed is not None and points != listed:
        _fail("offline.num_points", points,
              f"must be {listed}: the offline points layout {flat['task.layout']!r} lists (S21)")
    from srlvic.run import bounds  # the arm's reach, the constraint buffer (D-REL-6, D-REL-9)
    bounds.check(flat, _fail)


def _most_transitions(flat: dict[str, Any]) -> int | None:
    """The most environment steps training can store: episodes x horizon, capped by the step
    budget (no episode starts at or past it, so the last may run a whole horizon beyond)."""
    episodes, horizon = flat.get("protocol.episodes"), flat.get("task.horizon")
    if not (_is_int(episodes) and _is_int(horizon)):
        return None
    most = episodes * horizon
    budget = flat.get("protocol.step_budget", 0)
    if _is_int(budget) and budget > 0:
        most = min(most, budget - 1 + horizon)
    return most


def validate_layout(config: ml_collections.ConfigDict | Mapping[str, Any]) -> None:
    """The layout checks alone (name and file schema): a post-hoc test on another layout
    (srlvic.evaluate) needs these and not the rest of a stored trial config."""
    d = config.to_dict() if isinstance(config, ml_collections.ConfigDict) else dict(config)
    flat = _flatten(d)
    problem = layout_name(flat.get("task.layout"))
    if problem:
        _fail("task.layout", flat.get("task.layout"), problem)
    _check_layout_file(flat)


def validate(config: ml_collections.ConfigDict | Mapping[str, Any]) -> None:
    """Raises ConfigError (one line: field, value, what is allowed) for the first bad value."""
    d = config.to_dict() if isinstance(config, ml_collections.ConfigDict) else dict(config)
    flat = _flatten(d)
    for path, check in RULES.items():
        if path in flat and (problem := check(flat[path])):
            _fail(path, flat[path], problem)
    for path, value in flat.items():
        if path not in RULES and isinstance(value, float) and not math.isfinite(value):
            _fail(path, value, "must be a finite number")
    _cross_checks(flat)
