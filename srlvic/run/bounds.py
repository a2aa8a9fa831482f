"""Bounds of a run checked before any work (S38; D-REL-6, D-REL-9): how many seeds one launch
takes, whether the maze lies in the arm's reach, and whether the constraint buffer holds the
offline data. `srlvic.run.config_checks` calls these; each returns None or (config path, value, what
is allowed).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

# Seeds in one launch or study (--seeds, a study's `seeds`): a range is counted before it is
# expanded, so a typo such as 0-100000 is refused at once instead of planning 100001 trials.
MAX_SEEDS = 1000
# The start-IK reach of the arm around the generator's workspace (tasks.generate_layout, D-GEN-2):
# that region lies 3-8 cm inside where the IK reaches, so grown by REACH_MARGIN it is still
# reachable everywhere. It was measured for this task.maze_origin (x, y); another origin shifts it.
REACH_MARGIN = 0.03
MEASURED_ORIGIN = (0.40, -0.10)


def in_reach(xy, origin) -> bool:
    """True if the maze-frame point `xy` of a maze at `origin` lies in the arm's reach."""
    from tasks import generate_layout as g

    x = float(xy[0]) + float(origin[0]) - MEASURED_ORIGIN[0]
    y = float(xy[1]) + float(origin[1]) - MEASURED_ORIGIN[1]
    lo, hi = g.WORKSPACE_X
    return (lo - REACH_MARGIN <= x <= hi + REACH_MARGIN
            and -REACH_MARGIN <= y <= g.Y_TOP + REACH_MARGIN - g.Y_SLOPE * max(x, 0.0))


def _layout_points(flat: dict[str, Any]):
    """(vertices and goal, what) of the config's layout in the maze frame; None if unknown."""
    import numpy as np

    from tasks import generate_layout as g
    from tasks import layouts

    name = flat.get("task.layout")
    if name == g.FAMILY:  # every generated maze lies in the generator's region: its corners
        lo, hi = g.WORKSPACE_X
        top = g.Y_TOP - g.Y_SLOPE * hi
        return np.array([(lo, 0), (hi, 0), (hi, top), (0, g.Y_TOP), (lo, g.Y_TOP)]), "region"
    try:
        spec = g.spec_for(name) if g.is_generated(name) else layouts.read_layout_file(
            layouts.layout_file(name))
        lay = layouts.Layout(spec, flat["task.channel_width"], flat["task.wall_thickness"],
                             flat["task.corner_chamfer"])
    except Exception:  # the layout rules have said what is wrong with it
        return None
    return np.vstack([lay.centreline, lay.goal[None]]), "centreline"


def reach(flat: dict[str, Any]) -> tuple[str, Any, str] | None:
    """The layout's goal and every centreline vertex in reach (the region is convex, so the
    straights between them are too; D-REL-6); the layout is found on its search path (D-LAY-1)."""
    origin = flat.get("task.maze_origin")
    found = _layout_points(flat)
    if found is None or origin is None:
        return None
    points, what = found
    for p in points:
        if not in_reach(p, origin):
            where = "generated mazes' region" if what == "region" else "centreline or goal"
            return ("task.layout", flat.get("task.layout"),
                    f"its {where} reaches ({p[0]:.3f}, {p[1]:.3f}) m (maze frame, "
                    f"task.maze_origin={tuple(origin)}), outside the arm's reach (the start-IK "
                    "workspace of tasks.generate_layout, D-GEN-2); shorten the layout or move "
                    "the maze")
    return None


def constraint_capacity(flat: dict[str, Any]) -> tuple[str, Any, str] | None:
    """The constraint buffer must hold the whole offline dataset (D-REL-9): else the offline
    violations, stored first, are the first transitions it drops."""
    if flat.get("agent.algorithm") != "recovery_rl":
        return None
    own, task = flat.get("agent.constraint_capacity", 0), flat.get("agent.replay_capacity")
    transitions = flat.get("offline.transitions")
    capacity = own or task
    if not all(isinstance(v, int) for v in (capacity, transitions)) or capacity >= transitions:
        return None
    path = "agent.constraint_capacity" if own else "agent.replay_capacity"
    which = "" if own else " (agent.constraint_capacity=0: the constraint buffer has this size)"
    return (path, capacity,
            f"must be >= offline.transitions={transitions}{which}: the constraint buffer would "
            "drop offline transitions, violations first (S16, S21); raise it or set "
            f"agent.constraint_capacity >= {transitions}")


def check(flat: dict[str, Any], fail: Callable[[str, Any, str], None]) -> None:
    """`fail(path, value, allowed)` for the first bound a flat config breaks."""
    for problem in (reach(flat), constraint_capacity(flat)):
        if problem is not None:
            fail(*problem)
