"""Scripted offline moves (S21): the random single moves the offline dataset is made of.

For each of the layout's offline points in turn the peg is reset there (plus uniform coordinate
noise), then makes `moves_per_reset` moves, each in a uniformly random direction with a uniformly
random size in the action range and a random stiffness. Environment knowledge only, like
`tasks.follow`: the offline dataset (S21) and the critic probe (S30) are made of these moves, and
`tasks.calibrate` measures their violation rate.

Contact starts (D-SAFE-4): `contact_sites(env)` lists where the peg can be pressed into a contact
on the current layout (each straight wall side, away from turns, ends and the ball row, and the
first ball); `press(env, direction, force)` reaches a contact force by commanding impedance pushes
in the simulator. The offline data can start a share of its moves pressed into those sites
(`offline.contact_starts`) or right in front of the balls (`offline.ball_starts`), and the safety
audit (srlvic.safety_audit) presses the peg into each wall orientation and the ball row.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

DATASET_FIELDS = ("obs", "action", "cost", "next_obs", "mask")
# The press of `press` (D-SAFE-4): normalised stiffness of the pushes once in contact (1 = k_max:
# the target force with the smallest move), at most PRESS_ACTIONS pushes, accepted within
# PRESS_REL_TOL relative error (and at least PRESS_ABS_TOL newtons) of the target.
PRESS_STIFFNESS = 1.0
PRESS_ACTIONS = 12
# Approach pushes before the first touch: at k_min, a move of this normalised size (1.5 cm).
APPROACH_SIZE = 0.5
PRESS_REL_TOL = 0.1
PRESS_ABS_TOL = 0.5
# A peg start must clear the first ball by this much (m) beyond touching (ball sites, ball starts).
BALL_GAP = 0.004


def split_counts(total: int, parts: int) -> list[int]:
    """`total` split as equally as possible into `parts` (the first ones get the remainder)."""
    base, extra = divmod(int(total), int(parts))
    return [base + (1 if i < extra else 0) for i in range(parts)]


def random_move(rng: np.random.Generator) -> np.ndarray:
    """One scripted action, normalised [Kx, Ky, dPx, dPy] (S21).

    Direction uniform in [0, 360) degrees, move size uniform in [0, dp_max] (normalised [0, 1], so
    the move stays inside the box), each stiffness uniform in its range; with the environment's
    constant-stiffness option the stiffness entries are ignored by the environment.
    """
    angle = rng.uniform(0.0, 2.0 * np.pi)
    size = rng.uniform(0.0, 1.0)
    k = rng.uniform(-1.0, 1.0, size=2)
    return np.array([k[0], k[1], size * np.cos(angle), size * np.sin(angle)], dtype=np.float64)


def start_counts(offline_cfg, total: int) -> tuple[int, int]:
    """(ball starts, contact starts) among `total` transitions: the shares offline.ball_starts and
    offline.contact_starts (D-SAFE-4; 0 in configs written before they existed)."""
    ball = int(round(float(offline_cfg.get("ball_starts", 0.0)) * total))
    contact = int(round(float(offline_cfg.get("contact_starts", 0.0)) * total))
    return ball, contact


class Recorder:
    """The transitions of a collection (DATASET_FIELDS plus the point index of each), with the
    console progress of `collect`; `tasks.demonstrations` records through it too."""

    def __init__(self, env, rng, total: int, on_progress):
        self.env, self.rng, self.total, self.on_progress = env, rng, total, on_progress
        self.out: dict[str, list] = {k: [] for k in DATASET_FIELDS}
        self.point: list[int] = []
        self.every = max(total // 50, 1)

    def step(self, obs: np.ndarray, action: np.ndarray, index: int) -> tuple[np.ndarray, bool]:
        """Executes `action` from `obs` and records it; -> (next_obs, the episode ended)."""
        next_obs, _, terminated, truncated, info = self.env.step(action)
        out = self.out
        out["obs"].append(obs)
        out["action"].append(action)
        out["cost"].append(float(bool(info["violation"])))
        out["next_obs"].append(next_obs)
        out["mask"].append(0.0 if terminated else 1.0)
        self.point.append(index)
        if self.on_progress is not None and len(self.point) % self.every == 0:
            self.on_progress(len(self.point), self.total)
        return next_obs, terminated or truncated

    def moves(self, obs: np.ndarray, n: int, index: int) -> int:
        """Up to `n` random moves from `obs` (to the episode's end); returns how many."""
        for k in range(n):
            obs, ended = self.step(obs, random_move(self.rng), index)
            if ended:
                return k + 1
        return n

    def data(self) -> dict[str, np.ndarray]:
        if self.on_progress is not None and len(self.point) % self.every != 0:
            self.on_progress(len(self.point), self.total)
        data = {k: np.asarray(v, dtype=np.float32) for k, v in self.out.items()}
        data["point"] = np.asarray(self.point, dtype=np.int16)
        return data


def collect(
    env, offline_cfg, rng: np.random.Generator,
    on_progress: Callable[[int, int], None] | None = None,
    counts: list[int] | None = None,
) -> dict[str, np.ndarray]:
    """Runs the scripted collection of S21 on `env` and returns the transition arrays.

    `counts` (one per offline point) overrides the equal split of `offline_cfg.transitions`.
    Shares offline.ball_starts and offline.contact_starts of the transitions (D-SAFE-4) start
    instead right in front of the first ball (point index num_points) or pressed into a contact
    site (index num_points + 1, `_contact_starts`); the rest is split between the offline points
    as before. With both shares 0 the collection is exactly the one of S21.

    `mask` = 1 - terminated (violation, goal or entrance); a move that ends the episode (or hits
    the horizon) is followed by the next reset. `on_progress(done, total)` is called about every
    2 % of the transitions and at the end (console progress only; it draws no random numbers).
    """
    n_points = int(offline_cfg.num_points)
    points = np.asarray(env.layout.offline_points(n_points), dtype=np.float64)
    total = int(offline_cfg.transitions) if counts is None else int(sum(counts))
    n_ball, n_contact = start_counts(offline_cfg, total)
    if counts is not None and len(counts) != len(points):
        raise ValueError(f"counts: {len(counts)} values for {len(points)} offline points")
    if counts is None or n_ball or n_contact:
        counts = split_counts(total - n_ball - n_contact, len(points))
    per_reset = int(offline_cfg.moves_per_reset)
    noise = float(offline_cfg.point_noise)
    rec = Recorder(env, rng, total, on_progress)
    for i, count in enumerate(counts):
        done = 0
        while done < count:
            # Point i of the episode's own layout (one maze, or a new one per episode for gen:*).
            jitter = rng.uniform(-noise, noise, size=2)
            obs = env.reset(start_xy=lambda lay, i=i, j=jitter: lay.offline_points(n_points)[i] + j)
            done += rec.moves(obs, min(per_reset, count - done), i)
    done = 0
    while done < n_ball:
        jitter = rng.uniform(-noise, noise, size=2)
        obs = env.reset(start_xy=lambda lay, j=jitter: _ball_site(env).jittered(lay, 0.0, j))
        done += rec.moves(obs, min(per_reset, n_ball - done), n_points)
    _contact_starts(rec, offline_cfg, n_contact, n_points + 1)
    return rec.data()


def _contact_starts(rec: Recorder, offline_cfg, n: int, index: int) -> None:
    """`n` transitions whose moves start pressed into a contact site: a site drawn uniformly from
    `contact_sites` of the episode's layout, a start point uniformly along it (plus the point
    noise), a force uniformly from offline.contact_forces reached by `press`. A press that ends
    its episode or leaves the peg out of contact (a ball row that gave way) draws another
    start."""
    env, rng = rec.env, rec.rng
    noise, per_reset = float(offline_cfg.point_noise), int(offline_cfg.moves_per_reset)
    forces = [float(f) for f in offline_cfg.get("contact_forces", ())]
    done, failed = 0, 0
    while done < n:
        u_site, u_along = rng.uniform(size=2)
        jitter = rng.uniform(-noise, noise, size=2)
        force = forces[int(rng.integers(len(forces)))]
        chosen: list[ContactSite] = []

        def start(lay, u_site=u_site, u_along=u_along, jitter=jitter, chosen=chosen):
            sites = contact_sites(env)  # on this episode's layout
            chosen.append(sites[min(int(u_site * len(sites)), len(sites) - 1)])
            return chosen[-1].jittered(lay, u_along, jitter)

        env.reset(start_xy=start)
        obs, f, _ = press(env, chosen[-1].direction, force)
        if obs is None or f < 1.0:  # the press ended the episode, or lost the contact
            failed += 1
            if failed > 10 * n + 10:
                raise RuntimeError(f"contact starts: {failed} presses ended their episode")
            continue
        done += rec.moves(obs, min(per_reset, n - done), index)


def _ball_site(env) -> ContactSite:
    sites = [s for s in contact_sites(env) if s.name == "balls"]
    if not sites:
        raise ValueError("offline.ball_starts > 0 needs balls (task.ball_count > 0)")
    return sites[0]


# -- contact starts (D-SAFE-4) -------------------------------------------------------------------
@dataclass(frozen=True)
class ContactSite:
    """Where the peg can be pressed into a contact: start points on the centreline at arc lengths
    in `intervals`, pushed along `direction` (unit, maze frame) into a wall or the first ball."""

    name: str  # 'wall+x', 'wall-y', ... (the push direction) or 'balls'
    direction: tuple[float, float]
    intervals: tuple[tuple[float, float], ...]

    def point(self, layout, u: float) -> np.ndarray:
        """The start point at fraction u in [0, 1] of the intervals' total length."""
        lengths = np.array([hi - lo for lo, hi in self.intervals])
        target = float(u) * float(lengths.sum())
        for (lo, hi), length in zip(self.intervals, lengths, strict=True):
            if target <= length or (lo, hi) == self.intervals[-1]:
                return layout.point_at(lo + min(target, length))
            target -= length
        raise AssertionError("unreachable")

    def jittered(self, layout, u: float, jitter: np.ndarray) -> np.ndarray:
        """`point` plus the uniform point noise `jitter` (2,). At the ball the start only backs
        away along the centreline by |jitter[0]| (the peg there sits close to the ball and to the
        turn's chamfer, so a sideways or forward jitter would start it in collision)."""
        if self.name != "balls":
            return self.point(layout, u) + jitter
        return layout.point_at(self.intervals[0][0] - abs(float(jitter[0])))


def wall_clearance(layout, xy, radius: float) -> float:
    """The gap (m) between a disc of `radius` at `xy` and the nearest wall box of `layout`."""
    gaps = []
    for w in layout.walls:
        c, s = np.cos(w.yaw), np.sin(w.yaw)
        rel = np.asarray(xy, dtype=float) - np.asarray(w.center)
        local = np.abs([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1]])
        q = local - (w.half_length, w.half_thickness)
        gaps.append(float(np.linalg.norm(np.maximum(q, 0.0)) + min(max(q[0], q[1]), 0.0)))
    return min(gaps) - float(radius)


def _direction_name(v: np.ndarray) -> str:
    for axis, k in (("x", 0), ("y", 1)):
        if abs(v[k]) > 0.999:
            return f"wall{'+' if v[k] > 0 else '-'}{axis}"
    return f"wall{np.degrees(np.arctan2(v[1], v[0])) % 360:.0f}deg"


def _ball_span(env) -> tuple[float, float] | None:
    cfg, lay = env.task_cfg, env.layout
    if int(cfg.ball_count) == 0:
        return None
    s0 = lay.ball_start_s if lay.ball_start_s is not None else float(cfg.ball_start_s)
    clear = float(cfg.ball_radius) + float(cfg.peg_radius) + BALL_GAP
    return s0 - clear, s0 + (int(cfg.ball_count) - 1) * float(cfg.ball_spacing) + clear


def _minus(lo: float, hi: float, span: tuple[float, float] | None) -> list[tuple[float, float]]:
    if span is None or span[1] <= lo or span[0] >= hi:
        return [(lo, hi)]
    return [(a, b) for a, b in ((lo, span[0]), (span[1], hi)) if b > a]


def contact_sites(env) -> list[ContactSite]:
    """The contact sites of `env`'s current layout: both wall sides of every straight (start
    points at least channel_width / 2 + corner_chamfer + peg_radius from its ends, so the peg
    presses the straight part of the wall, and off the ball row), then the first ball ('balls':
    the last centreline point before it, in 1 mm steps, whose peg clears the ball by at least
    BALL_GAP and the walls by BALL_GAP / 2, pushed towards the ball's centre)."""
    cfg, lay = env.task_cfg, env.layout
    margin = float(cfg.channel_width) / 2 + float(cfg.corner_chamfer) + float(cfg.peg_radius)
    span = _ball_span(env)
    sites: list[ContactSite] = []
    vertices = lay.centreline
    s_at = 0.0
    for k in range(len(vertices) - 1):
        seg = vertices[k + 1] - vertices[k]
        length = float(np.linalg.norm(seg))
        d = seg / length
        lo, hi = s_at + margin, s_at + length - margin
        s_at += length
        if hi < lo:
            continue
        pieces = _minus(lo, hi, span)
        if not pieces:
            continue
        for normal in (np.array([-d[1], d[0]]), np.array([d[1], -d[0]])):
            sites.append(ContactSite(_direction_name(normal), (float(normal[0]),
                                                                float(normal[1])), tuple(pieces)))
    if span is not None:
        ball = np.asarray(env.task.ball_start_xy()[0], dtype=float)
        touch = float(cfg.ball_radius) + float(cfg.peg_radius)
        s = span[0] + BALL_GAP
        while s > 0 and (np.linalg.norm(lay.point_at(s) - ball) < touch + BALL_GAP
                         or wall_clearance(lay, lay.point_at(s), cfg.peg_radius) < BALL_GAP / 2):
            s -= 0.001
        d = (ball - lay.point_at(s)) / np.linalg.norm(ball - lay.point_at(s))
        sites.append(ContactSite("balls", (float(d[0]), float(d[1])), ((s, s),)))
    return sites


def push_action(direction, size: float, stiffness: float) -> np.ndarray:
    """A push of normalised size `size` along `direction` at normalised stiffness `stiffness`."""
    d = np.asarray(direction, dtype=float)
    return np.array([stiffness, stiffness, *(float(np.clip(size, 0.0, 1.0)) * d)])


def press(env, direction, force: float, max_actions: int = PRESS_ACTIONS):
    """Presses the peg along `direction` until |F| (= hypot(Fx, Fy) of the observation) is
    within PRESS_REL_TOL of `force`, from the env's current state, in the simulator: soft
    approach pushes (k_min, APPROACH_SIZE) until the peg touches (|F| >= 1 N), then stiff pushes
    (PRESS_STIFFNESS) whose size is set from the measured gain |F| / size (against a wall |F| ~
    K* |dP|), aiming at most at twice the current force per push, so that no push lands as an
    impact.

    Returns (obs, |F|, pushes). obs is None if a push ended the episode (a violation, the
    entrance or the goal). If no push reaches the tolerance (a ball row that gives way) the env
    is put back (tasks.snapshot) into the state after the push whose |F| came closest to `force`
    among those in contact, or left after the last push if none was; the caller reads |F|."""
    from tasks import snapshot

    cfg = env.task_cfg
    k = float(cfg.constant_stiffness) or float(cfg.k_max)
    gain = k * float(cfg.dp_max)  # N per unit of normalised move, until measured
    f, touching, best = 0.0, False, None
    for i in range(int(max_actions)):
        if touching:
            size = min(float(force), 2.0 * f) / gain
            action = push_action(direction, size, PRESS_STIFFNESS)
        else:
            action = push_action(direction, APPROACH_SIZE, -1.0)
        obs, _, terminated, truncated, _ = env.step(action)
        f = float(np.hypot(obs[0], obs[1]))
        if terminated or truncated:
            return None, f, i + 1
        if touching and f >= 1.0 and action[2:].any():
            gain = f / float(np.linalg.norm(action[2:]))
        touching = touching or f >= 1.0
        if touching and abs(f - force) <= max(PRESS_REL_TOL * force, PRESS_ABS_TOL):
            return obs, f, i + 1
        if f >= 1.0 and (best is None or abs(f - force) < abs(best[1] - force)):
            best = (obs.copy(), f, i + 1, snapshot.take(env))
    if best is None:
        return obs, f, int(max_actions)
    snapshot.restore(env, best[3])
    return best[0], best[1], best[2]
