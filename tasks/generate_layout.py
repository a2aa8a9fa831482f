"""Procedural maze layouts (S3, S34 generalisation; docs/decisions.md D-GEN-1..D-GEN-4).

    python -m tasks.generate_layout --seed=N [--turns=K] [--length=L] [--name=NAME] --out=F.json

A generated layout is an ordinary layout (tasks/layouts.py format): from the entrance at the origin,
heading +y, straights alternate with left/right 90-degree turns (the chamfered 'curves' and the
channel come from the task config, as for the named layouts). The seed alone fixes the layout:
`generate_spec(seed)` draws straight lengths and turn directions from RandomState(seed) and rejects
a draw until it
- keeps every centreline vertex inside WORKSPACE (the region where the start IK reaches the working
  height with the peg vertical, measured for the default task.maze_origin; D-GEN-2);
- never comes back across itself: the centrelines of non-adjacent straights stay GAP apart, so
  their wall bands (channel half-width + wall thickness on each side) cannot overlap;
- stays in front of the entrance (every vertex after the first at y >= GAP).
The ball row sits in the middle third of the path, its front ball `ROW_TURN_GAP` before the last
turn there (`layout_geometry.middle_row_start`, as on shape_1; D-CAL-7; a draw where no turn
allows it is drawn again), and the `num_points` offline points (S21) sit before each turn,
behind the ball row and then spread along the rest of the centreline, never on the balls
(D-GEN-3).

`gen:<seed>` is such a layout as a layout name (generator defaults, built in memory; tasks.layouts
resolves it); `gen:*` a new one every episode from the environment's seeded stream (D-GEN-4).
"""

from __future__ import annotations

import json
import os
import pathlib
import re

import numpy as np

from tasks import layouts
from tasks.layout_geometry import closest_non_adjacent, middle_row_start
from tasks.layouts import Layout, LayoutError, check_layout

# Generator defaults: part of what the name gen:<seed> means, so they live here and not in an
# experiment file (a changed config default would silently change every gen:<seed>; D-GEN-1).
DEFAULT_TURNS = 2
DEFAULT_LENGTH = 0.70  # m of centreline, as shape_1 (0.7035)
DEFAULT_POINTS = 6  # S21 offline points (offline.num_points of the experiments)
MIN_STRAIGHT = 0.10  # m; a straight between two turns needs > channel width for its inner face
MIN_FIRST = 0.12  # m; the entrance straight (start 2 cm inside plus room before the first turn)
MIN_BALL_STRAIGHT = 0.22  # m; the last straight: the ball row and room to push it (shape_1: 0.28)
GAP = 0.10  # m between centrelines of non-adjacent straights (> 5 cm channel + 2 x 1 cm walls)
BALL_ROW = 0.084  # m from the first to the last ball centre (3 balls, 4.2 cm apart; S4 defaults)
BALL_CLEAR = 0.045  # m of centreline between a ball centre and an offline point (2 cm + 1.5 cm peg)
TURN_POINT = 0.035  # m before a turn: the offline point "at the turn" (shape_1: 0.24 vs 0.2735)
END_MARGIN = 0.04  # m: no offline point closer than this to the entrance or the goal
MAX_ATTEMPTS = 2000
# Reachable region of the centreline in the maze frame (D-GEN-2), 3-8 cm inside where the start IK
# reaches (measured on a 2.5 cm grid for the default task.maze_origin): x in WORKSPACE_X and
# 0 <= y <= Y_TOP - Y_SLOPE * max(x, 0) (a convex region: a straight between two vertices inside
# it stays inside).
WORKSPACE_X = (-0.12, 0.25)
Y_TOP = 0.70
Y_SLOPE = 0.6
GEN_PATTERN = re.compile(r"^gen:(\d+)$")
FAMILY = "gen:*"
# The layout a gen:* task is built with before its first episode draws one.
FIRST_OF_FAMILY = "gen:0"


class GenerationError(ValueError):
    """No valid layout for these parameters; str() is the one-line message for the user."""


def is_generated(name: object) -> bool:
    """True for the layout names the generator answers: gen:<seed> and the family gen:*."""
    return isinstance(name, str) and (name == FAMILY or GEN_PATTERN.match(name) is not None)


def seed_of(name: str) -> int:
    m = GEN_PATTERN.match(name)
    if m is None:
        raise ValueError(f"layout {name!r} is not gen:<seed>")
    return int(m.group(1))


def _rot(d: np.ndarray, turn: str) -> np.ndarray:
    return np.array([-d[1], d[0]]) if turn == "left" else np.array([d[1], -d[0]])


def centreline(straights: list[float], turns: list[str]) -> np.ndarray:
    """(n+1, 2) vertices from the entrance (origin, heading +y)."""
    pts, d = [np.zeros(2)], np.array([0.0, 1.0])
    for i, length in enumerate(straights):
        pts.append(pts[-1] + length * d)
        if i < len(turns):
            d = _rot(d, turns[i])
    return np.array(pts)


def in_workspace(p) -> bool:
    x, y = float(p[0]), float(p[1])
    return (WORKSPACE_X[0] <= x <= WORKSPACE_X[1]
            and 0.0 <= y <= Y_TOP - Y_SLOPE * max(x, 0.0) + 1e-9)


def _acceptable(verts: np.ndarray) -> bool:
    return (all(in_workspace(v) for v in verts) and all(v[1] >= GAP for v in verts[1:])
            and closest_non_adjacent(verts)[0] >= GAP)


def _draw_straights(rng: np.random.RandomState, turns: int, length: float) -> list[float]:
    mins = np.full(turns + 1, MIN_STRAIGHT)
    mins[0] = MIN_FIRST
    if turns >= 1:
        mins[-1] = MIN_BALL_STRAIGHT
    spare = length - mins.sum()
    return (mins + spare * rng.dirichlet(np.ones(turns + 1))).tolist()


def offline_points(straights: list[float], ball_start: float, n: int) -> list[float]:
    """The S21 offline points (arc lengths, mm-rounded, sorted): before each turn, behind the ball
    row, then farthest-point spread along the rest, never on the balls (D-GEN-3)."""
    length = float(sum(straights))
    turn_s = np.cumsum(straights)[:-1]
    lo, hi = ball_start - BALL_CLEAR, ball_start + BALL_ROW + BALL_CLEAR

    def allowed(s: float) -> bool:
        return END_MARGIN <= s <= length - END_MARGIN and not lo < s < hi

    wanted = [s - TURN_POINT for s in turn_s] + [hi + 0.01]
    chosen: list[float] = []
    for s in wanted:
        if len(chosen) < n and allowed(s) and all(abs(s - c) >= 0.03 for c in chosen):
            chosen.append(float(s))
    grid = [s for s in np.arange(END_MARGIN, length - END_MARGIN + 1e-9, 0.005) if allowed(s)]
    while len(chosen) < n:
        anchors = np.array(chosen + [0.0, length])
        far = [float(np.min(np.abs(anchors - s))) for s in grid]
        chosen.append(float(grid[int(np.argmax(far))]))
    return sorted(round(s, 3) for s in chosen)


def generate_spec(seed: int, turns: int = DEFAULT_TURNS, length: float = DEFAULT_LENGTH,
                  name: str | None = None, num_points: int = DEFAULT_POINTS) -> dict:
    """The layout dict of `seed` (module docstring); GenerationError if none fits."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise GenerationError(f"--seed={seed!r}: must be an integer >= 0")
    if not 0 <= turns <= 8:
        raise GenerationError(f"--turns={turns}: must be in [0, 8]")
    least = MIN_FIRST + (MIN_BALL_STRAIGHT if turns else 0) + MIN_STRAIGHT * max(turns - 1, 0)
    if not least < length <= 1.5:
        raise GenerationError(f"--length={length}: must be in ({least:.2f}, 1.5] m for "
                              f"{turns} turns")
    rng = np.random.RandomState(int(seed))
    for _ in range(MAX_ATTEMPTS):
        straights = _draw_straights(rng, turns, length)
        dirs = [str(t) for t in rng.choice(["left", "right"], size=turns)]
        straights = [round(s, 4) for s in straights]
        ball_start = (middle_row_start(np.cumsum(straights)[:-1], sum(straights), BALL_ROW)
                      if turns else round(0.5 * (sum(straights) - BALL_ROW), 4))
        if ball_start is not None and _acceptable(centreline(straights, dirs)):
            break
    else:
        raise GenerationError(f"no layout with {turns} turns and {length} m fits the workspace "
                              f"in {MAX_ATTEMPTS} draws (seed {seed}); try fewer turns or a "
                              "shorter length")
    segments: list[dict] = []
    for i, s in enumerate(straights):
        segments.append({"straight": s})
        if i < turns:
            segments.append({"turn": dirs[i]})
    return {
        "name": name if name is not None else f"gen:{int(seed)}",
        "description": (f"generated: python -m tasks.generate_layout --seed={int(seed)} "
                        f"--turns={turns} --length={length:g}"),
        "heading": [0.0, 1.0],
        "segments": segments,
        "offline_points_s": offline_points(straights, ball_start, num_points),
        "ball_start_s": ball_start,
        "extra_walls": [],
    }


def spec_for(name: str) -> dict:
    """The layout dict of gen:<seed> (generator defaults)."""
    return generate_spec(seed_of(name))


def load_layout(
    name: str, channel_width: float, wall_thickness: float, corner_chamfer: float
) -> Layout:
    """Any layout name: a generated one, gen:<seed> (built in memory from the seed), else a named
    layout file (tasks.layouts.load_layout); the family gen:* is drawn per episode by the task."""
    if not name.startswith("gen:"):
        return layouts.load_layout(name, channel_width, wall_thickness, corner_chamfer)
    try:
        spec = spec_for(name)
    except ValueError as err:
        raise ValueError(f"layout {name!r}: {err} (use gen:<seed>, seed >= 0)") from None
    check_layout(spec, name, channel_width, wall_thickness, corner_chamfer)
    return Layout(spec, channel_width, wall_thickness, corner_chamfer)


def write_layout(spec: dict, out: str | os.PathLike) -> None:
    """Writes a layout file atomically (temp file + os.replace), in the layout files' style."""
    out = pathlib.Path(out)
    tmp = out.with_name(f".{out.name}.tmp.{os.getpid()}")
    tmp.write_text(json.dumps(spec, indent=2) + "\n")
    os.replace(tmp, out)


def main(argv):
    from absl import flags

    from tasks import cli

    F = flags.FLAGS
    if len(argv) > 1:
        cli.fail(f"unexpected arguments: {argv[1:]}")
    if F.seed is None or not F.out:
        cli.fail("--seed=N and --out=F.json are required")
    out = pathlib.Path(F.out)
    if out.suffix != ".json":
        cli.fail(f"--out={F.out}: must end in .json (a layout file)")
    if out.exists() and not F.overwrite:
        cli.fail(f"--out={F.out} exists already; add --overwrite to replace it")
    if not out.parent.is_dir():
        cli.fail(f"--out={F.out}: the directory {out.parent} does not exist")
    t = cli.resolved_config().task
    name = F.name or out.stem
    try:
        spec = generate_spec(F.seed, F.turns, F.length, name=name)
        check_layout(spec, name, t.channel_width, t.wall_thickness, t.corner_chamfer)
    except (GenerationError, LayoutError) as err:
        cli.fail(str(err))
    write_layout(spec, out)
    turns = "".join(s["turn"][0].upper() for s in spec["segments"] if "turn" in s) or "-"
    length = sum(s.get("straight", 0.0) for s in spec["segments"])
    print(f"{out}: layout {name!r}, turns {turns}, {length:.3f} m")


if __name__ == "__main__":
    from absl import app, flags

    from tasks import cli

    flags.DEFINE_integer("seed", None, "Generator seed (>= 0): one seed, one layout.")
    flags.DEFINE_integer("turns", DEFAULT_TURNS, "Number of 90-degree turns.")
    flags.DEFINE_float("length", DEFAULT_LENGTH, "Centreline length (m).")
    flags.DEFINE_string("name", None, "Layout name (default: the stem of --out).")
    flags.DEFINE_string("out", None, "Output layout file (.json).")
    flags.DEFINE_bool("overwrite", False, "Replace an existing --out.")
    cli.define_config_flag()
    app.run(main, flags_parser=cli.flags_parser)
