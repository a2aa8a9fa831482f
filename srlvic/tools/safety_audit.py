"""Safety-layer audit (D-SAFE-5): `python -m srlvic.safety_audit --run=TRIAL` (`--help`: the flags)
on a Recovery RL trial with a checkpoint (finished, or stopped or still running: the newest one).

States, each a full simulator state (tasks.snapshot):
- `records`: N states of the trial's own training episodes in steps.csv (complete episodes only),
  half of them in contact (|F| >= 1 N) where there are enough. They are reached by replaying the
  episode: the training env reseeded as the trainer did (same start), then the recorded actions
  (K* inverted through the projection of S12, dP as recorded). `replay_error_m` is the largest
  distance between the replayed and the recorded peg position up to the state. A kinematic pose
  (task.pose) would lose the contact force and the velocities, so the replay is what is used.
- `contact`: the peg pressed against a wall of each orientation (wall+x, wall-x, wall+y, wall-y:
  the push direction) and against the first ball, at each of --forces, by impedance pushes in
  the simulator (tasks.scripted_moves.press); a site the layout lacks, a press that ends the
  episode or one that leaves the peg out of contact (a ball row that gave way) is listed in the
  summary as unreached.
From each state, restored before every action, the simulator executes: the task policy's
deterministic action (`task`), the recovery policy's mean (`recovery`), what the trial's gate
executes (`gate`, deterministic, with its re-check options), the recorded next action (`recorded`,
records only) and a grid (`grid`: dPx, dPy each on G values in [-1, 1], at k_min and at k_max).
Each row: the critic's risk of the executed action (max over the twins), then the violation and
|F| after it.

Outputs under --out (default TRIAL/safety_audit; an existing audit needs --overwrite):
audit_rows.csv (one row per state x action), audit_calibration.csv, audit_by_force.csv (in-contact
actions per kind and |F| bin), audit_summary.json (`flat`: the figures, also audit_summary.csv),
audit.png. The summary also holds the record figures of analysis.safety on steps.csv (`records_*`)
and on every online step of the checkpoint's buffers (`buffer_*`: the constraint buffer's executed
actions and costs, the task buffer's proposed actions, so recovery = the two differ), with Q_risk's
AUC on the online and the offline transitions.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis import safety
from srlvic.core import records
from srlvic.run.cli import (
    LaunchError,
    check_writable_dir,
    refuse_existing,
    require,
    run_app,
    run_tool,
)

ROWS_CSV, SUMMARY_CSV, CALIBRATION_CSV = "audit_rows.csv", "audit_summary.csv", \
    "audit_calibration.csv"
BY_FORCE_CSV = "audit_by_force.csv"  # in-contact actions per kind and |F| bin (safety.by_force)
ROW_COLUMNS = (
    "state", "source", "site", "force_target", "episode", "step", "replay_error_m", "px", "py",
    "f_before", "kind", "index", "a_kx", "a_ky", "a_dpx", "a_dpy", "risk", "above_eps",
    "gate_choice", "violation", "f_after", "relieves", "into_contact",
)
# The gate's keys in the summary (at their value before each key existed) and the audit's flags.
GATE_KEYS = {"gate_recheck": False, "gate_fallback": "least_risky", "gate_relieve": False,
             "gate_relieve_retreat": 0.0, "gate_relieve_tangential": 2.0,
             "gate_relieve_tangential_below": 0.0, "gate_soft": False}
GATE_ON_OFF = ("gate_recheck", "gate_soft")  # on/off flags; gate_fallback a choice; then numbers
GATE_NUMBERS = ("gate_relieve_tangential", "gate_relieve_tangential_below")  # D-SAFE-10, 13
ORIENTATIONS = ("wall+x", "wall-x", "wall+y", "wall-y", "balls")
_AUDIT = 31  # seed purpose of the audit (independent of the trainer's streams)


def grid_actions(g: int) -> np.ndarray:
    """(2 g^2, 4): dPx, dPy on g values in [-1, 1] (g = 1: 0 only), at k_min and at k_max."""
    values = np.linspace(-1.0, 1.0, g) if g > 1 else np.zeros(1)
    return np.array([[k, k, x, y] for k in (-1.0, 1.0) for x in values for y in values])


def recorded_action(row, t) -> np.ndarray:
    """The normalised action of a steps.csv row: dP / dp_max and the stiffness whose projection
    (S12: Kx* = |c| Kx + |s| Ky, Ky* = |s| Kx + |c| Ky) is the recorded K*; along a diagonal the
    system is singular and Kx = Ky is taken (any solution projects to the same K*)."""
    kx_s, ky_s, dpx, dpy = (float(row[k]) for k in ("kx_star", "ky_star", "dpx", "dpy"))
    n = float(np.hypot(dpx, dpy))
    if float(t.constant_stiffness) > 0:
        k = np.zeros(2)
    else:
        if n < 1e-9:
            kx, ky = kx_s, ky_s
        else:
            c, s = abs(dpx) / n, abs(dpy) / n
            det = c * c - s * s
            if abs(det) < 1e-9:
                kx = ky = kx_s / (c + s)
            else:
                kx, ky = (c * kx_s - s * ky_s) / det, (c * ky_s - s * kx_s) / det
        k = 2.0 * (np.array([kx, ky]) - float(t.k_min)) / (float(t.k_max) - float(t.k_min)) - 1
    return np.clip(np.concatenate([k, np.array([dpx, dpy]) / float(t.dp_max)]), -1.0, 1.0)


class Auditor:
    """Executes the audit's actions from one state and builds its rows."""

    def __init__(self, config, agents, grid: np.ndarray):
        from srlvic.core.gate import gate_options, make_gate
        from srlvic.core.obs import ObsScaler

        a = config.agent
        self.agents, self.grid, self.eps = agents, grid, float(a.eps_risk)
        self.scaler = ObsScaler.from_agent(a)
        self.gate = make_gate(agents, self.eps, gate_options(a))
        self.rows: list[dict[str, Any]] = []
        self.states = 0
        # |F| after a replayed recorded action against the record's (records states, N).
        self.replay_force_error = 0.0

    def risks(self, wrench: np.ndarray, actions: np.ndarray) -> np.ndarray:
        import torch

        with torch.inference_mode():
            a = torch.as_tensor(actions, dtype=torch.float32)
            w = torch.as_tensor(wrench, dtype=torch.float32).unsqueeze(0).expand(len(a), -1)
            return self.agents.safety_critic.risk(w, a).numpy().astype(np.float64)

    def visit(self, env, obs: np.ndarray, state: dict[str, Any],
              recorded: np.ndarray | None = None) -> None:
        from tasks import snapshot

        snap = snapshot.take(env)
        obs_s = self.scaler(obs)
        wrench = obs_s[: self.agents.safety_critic.risk_dim]  # the critic's input (D-SAFE-11)
        a_task = np.clip(self.agents.task_policy.act(obs_s, True), -1.0, 1.0)
        a_gate, _, _ = self.gate.select(obs_s, a_task, True)
        a_rec = self.agents.recovery_policy.act(wrench, True)
        kinds = [("task", 0, a_task), ("recovery", 0, a_rec), ("gate", 0, a_gate)]
        if recorded is not None:
            kinds.append(("recorded", 0, recorded))
        kinds += [("grid", i, a) for i, a in enumerate(self.grid)]
        actions = np.stack([a for _, _, a in kinds])
        risks = self.risks(wrench, actions)
        fx, fy = float(obs[0]), float(obs[1])
        f_before = float(np.hypot(fx, fy))
        self.states += 1
        base = {"state": self.states - 1, **state,
                "px": float(obs[6]), "py": float(obs[7]), "f_before": f_before}
        for (kind, index, a), risk in zip(kinds, risks, strict=True):
            snapshot.restore(env, snap)
            after, _, _, _, info = env.step(a)
            f_after = float(np.hypot(after[0], after[1]))
            self.rows.append({
                **base, "kind": kind, "index": index, "a_kx": a[0], "a_ky": a[1],
                "a_dpx": a[2], "a_dpy": a[3], "risk": float(risk), "above_eps": risk > self.eps,
                "gate_choice": self.gate.last if kind == "gate" else "",
                "violation": bool(info["violation"]), "f_after": f_after,
                "relieves": f_after < f_before,
                "into_contact": f_before >= safety.IN_CONTACT_N
                and bool(safety.into_contact(a[2], a[3], fx, fy)),
            })
        snapshot.restore(env, snap)


def pick_record_states(steps: pd.DataFrame, episodes: pd.DataFrame, n: int,
                       rng: np.random.Generator) -> dict[int, list[int]]:
    """episode -> sorted state indices t (the state after step t, 0 = the start, never the
    episode's last): n states of the complete episodes in steps.csv, half in contact."""
    lengths = dict(zip(episodes["episode"], episodes["steps"], strict=True))
    cands, contact = [], []
    for ep, g in steps.groupby("episode"):
        g = g.sort_values("step")
        if lengths.get(ep) != len(g) or list(g["step"]) != list(range(1, len(g) + 1)):
            continue
        f = np.hypot(g["fx"], g["fy"]).to_numpy()
        for t in range(len(g)):
            (contact if t > 0 and f[t - 1] >= safety.IN_CONTACT_N else cands).append((ep, t))
    take_c = min(len(contact), n // 2)
    chosen = [contact[i] for i in rng.choice(len(contact), take_c, replace=False)] if take_c else []
    rest = cands + [c for c in contact if c not in set(chosen)]
    k = min(len(rest), n - take_c)
    chosen += [rest[i] for i in rng.choice(len(rest), k, replace=False)] if k else []
    picks: dict[int, list[int]] = {}
    for ep, t in chosen:
        picks.setdefault(int(ep), []).append(int(t))
    return {ep: sorted(ts) for ep, ts in sorted(picks.items())}


def audit_records(config, auditor: Auditor, steps: pd.DataFrame,
                  picks: dict[int, list[int]]) -> None:
    """Replays each picked episode on the training env and visits its picked states."""
    from srlvic.core import rollout
    from srlvic.core.seeds import TRAIN_ENV, derived_seed

    seed = int(config.seed)
    env = rollout.make_env(config, derived_seed(seed, TRAIN_ENV), training=True)
    for ep, ts in picks.items():
        rows = steps[steps["episode"] == ep].sort_values("step").to_dict("records")
        env.seed(derived_seed(seed, TRAIN_ENV, ep))
        obs, error = env.reset(), 0.0
        for t in range(max(ts) + 1):
            action = recorded_action(rows[t], config.task)
            if t in ts:
                auditor.visit(env, obs, {"source": "records", "site": "", "force_target": np.nan,
                                         "episode": ep, "step": t, "replay_error_m": error},
                              recorded=action)
                replayed = next(r for r in reversed(auditor.rows) if r["kind"] == "recorded")
                auditor.replay_force_error = max(auditor.replay_force_error, abs(
                    replayed["f_after"] - float(np.hypot(rows[t]["fx"], rows[t]["fy"]))))
            obs, *_ = env.step(action)
            error = max(error, float(np.hypot(obs[6] - rows[t]["px"], obs[7] - rows[t]["py"])))


def audit_contacts(config, auditor: Auditor, forces: Sequence[float]) -> list[str]:
    """Visits the pressed states; returns the unreached ones ('site@force')."""
    from srlvic.core import rollout
    from srlvic.core.seeds import derived_seed
    from tasks import scripted_moves

    seed = int(config.seed)
    env = rollout.make_env(config, derived_seed(seed, _AUDIT))
    unreached = []
    for i, name in enumerate(ORIENTATIONS):
        for j, force in enumerate(forces):
            env.seed(derived_seed(seed, _AUDIT, i, j))
            site: list = []

            def start(lay, name=name, site=site):
                found = [s for s in scripted_moves.contact_sites(env) if s.name == name]
                site.append(max(found, key=lambda s: sum(b - a for a, b in s.intervals))
                            if found else None)
                return site[-1].point(lay, 0.5) if found else lay.point_at(0.1)

            env.reset(start_xy=start)
            obs, f = (None, 0.0) if site[-1] is None else scripted_moves.press(
                env, site[-1].direction, force)[:2]
            if obs is None or f < safety.IN_CONTACT_N:  # no site, a violation, or out of contact
                unreached.append(f"{name}@{force:g}")
                continue
            auditor.visit(env, obs, {"source": "contact", "site": name, "force_target": force,
                                     "episode": -1, "step": -1, "replay_error_m": 0.0})
    return unreached


def buffer_frame(config, run: Path, critic) -> tuple[pd.DataFrame | None, dict[str, Any]]:
    """The per-step frame of every online training step from the checkpoint's buffers (None when
    they do not line up with episodes.csv), and Q_risk's AUC on the online / offline data."""
    import torch

    from srlvic.core import checkpoints
    from srlvic.core.train_state import CHECKPOINT

    try:
        state = checkpoints.read(run / CHECKPOINT)
    except (checkpoints.CheckpointError, checkpoints.DamagedCheckpoint) as e:
        return None, {"buffer_note": f"checkpoint unreadable: {e}"}
    cb, tb = (checkpoints.to_arrays(state[k]) for k in ("constraint_buffer", "task_buffer"))
    off, size = int(state["counters"]["offline_transitions"]), int(cb["size"])
    lengths = pd.read_csv(run / records.EPISODES_CSV)["steps"].to_numpy()
    if int(cb["ptr"]) != size % int(cb["capacity"]) or size - off != int(lengths.sum()) \
            or int(tb["size"]) != size - off:
        return None, {"buffer_note": "buffers wrapped or do not match episodes.csv"}
    with torch.inference_mode():
        w = torch.as_tensor(cb["obs"][:, : critic.risk_dim], dtype=torch.float32)
        risk = critic.risk(w, torch.as_tensor(cb["act"], dtype=torch.float32)).numpy()
    cost = cb["cost"] > 0
    figures = {"auc_online": safety.roc_auc(risk[off:], cost[off:]),
               "auc_offline": safety.roc_auc(risk[:off], cost[:off]),
               "online_violations": int(cost[off:].sum())}
    fs = float(config.agent.force_scale)
    obs, nxt, act = cb["obs"][off:], cb["next_obs"][off:], cb["act"][off:]
    recovery = np.any(np.clip(tb["act"], -1, 1) != act, axis=1)
    episode = np.repeat(np.arange(len(lengths)), lengths)
    step = np.concatenate([np.arange(1, n + 1) for n in lengths]) if len(lengths) else []
    frame = pd.DataFrame({
        "episode": episode, "step": step, "fx_before": obs[:, 0] * fs, "fy_before": obs[:, 1] * fs,
        "f_after": np.hypot(nxt[:, 0], nxt[:, 1]) * fs, "dpx": act[:, 2], "dpy": act[:, 3],
        "recovery": recovery, "violation": cost[off:]})
    frame["f_before"] = np.hypot(frame["fx_before"], frame["fy_before"])
    return frame, figures


def _config_flat(config) -> dict[str, Any]:
    a, o = config.agent, config.offline
    return {"name": str(config.name), "seed": int(config.seed),
            "recovery_loss_action": a.get("recovery_loss_action", "raw"),
            "recovery_risk_reduce": a.get("recovery_risk_reduce", "max"),
            "recovery_relief": float(a.get("recovery_relief", 0.0)),
            "risk_obs": a.get("risk_obs", "wrench"),
            **{k: type(d)(a.get(k, d)) for k, d in GATE_KEYS.items()},
            "contact_starts": float(o.get("contact_starts", 0.0)),
            "ball_starts": float(o.get("ball_starts", 0.0)),
            "pretrain_updates": int(o.pretrain_updates)}


def audit_run(run: str, n_states: int, grid: int, forces: Sequence[float], out: str | None,
              overwrite: bool = False, gate: dict[str, Any] | None = None
              ) -> tuple[Path, dict[str, Any]]:
    """Audits a trial with a checkpoint (finished, or stopped: its newest checkpoint) and writes
    the outputs; returns (out dir, summary). `gate`
    overrides the trial's agent.gate_* keys for the audit's `gate` actions (what a re-check
    would have done with this trial's critic and recovery policy)."""
    from srlvic.core import seeds
    from srlvic.run.identity import load_trial

    run_dir = Path(run)
    out_dir = Path(out) if out else run_dir / safety.AUDIT_DIR
    check_writable_dir(str(out_dir), "--out")
    refuse_existing(str(out_dir / ROWS_CSV), overwrite)
    config, agents = load_trial(run, finished=False)
    with config.unlocked():
        config.agent.update(gate or {})
    if agents.safety_critic is None or agents.recovery_policy is None:
        raise LaunchError(f"--run={run}: config.agent.algorithm={config.agent.algorithm!r} has "
                          "no safety layer to audit")
    steps = pd.read_csv(run_dir / records.STEPS_CSV)
    episodes = pd.read_csv(run_dir / records.EPISODES_CSV)
    auditor = Auditor(config, agents, grid_actions(grid))
    rng = np.random.default_rng(seeds.derived_seed(int(config.seed), _AUDIT, 0))
    audit_records(config, auditor, steps, pick_record_states(steps, episodes, n_states, rng))
    unreached = audit_contacts(config, auditor, forces)
    rows = pd.DataFrame(auditor.rows, columns=list(ROW_COLUMNS))
    flat = {**_config_flat(config), **safety.audit_figures(rows, auditor.eps),
            "replay_force_error_max_n": auditor.replay_force_error}
    rec_frame = safety.steps_frame(steps, episodes)
    flat.update({f"records_{k}": v for k, v in safety.record_figures(rec_frame).items()})
    buf_frame, buf = buffer_frame(config, run_dir, agents.safety_critic)
    flat.update(buf)
    runs = {"steps.csv": safety.run_lengths(rec_frame)}
    if buf_frame is not None:
        flat.update({f"buffer_{k}": v for k, v in safety.record_figures(buf_frame).items()})
        runs["all online steps"] = safety.run_lengths(buf_frame)
    cal = safety.calibration(rows["risk"], rows["violation"])
    out_dir.mkdir(parents=True, exist_ok=True)
    records.write_csv_atomic(out_dir / ROWS_CSV, rows, ROW_COLUMNS)
    records.write_csv_atomic(out_dir / CALIBRATION_CSV, cal, list(cal.columns))
    force_table = safety.by_force(rows if buf_frame is None else pd.concat(
        [rows, safety.online_recovery_rows(buf_frame)], ignore_index=True))
    records.write_csv_atomic(out_dir / BY_FORCE_CSV, force_table, list(force_table.columns))
    records.write_csv_atomic(out_dir / SUMMARY_CSV, [flat], list(flat))
    summary = {"flat": flat, "unreached_contact_states": unreached, "states": n_states,
               "grid": grid, "forces": list(forces), "calibration": cal.to_dict("records"),
               "by_force": force_table.to_dict("records")}
    records.write_json_atomic(out_dir / safety.SUMMARY_JSON, summary)
    safety.audit_figure(rows, runs, out_dir / safety.FIGURE,
                        title=f"{config.name} seed {config.seed}: safety audit")
    return out_dir, summary


def parse_forces(text: str) -> list[float]:
    try:
        forces = [float(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        forces = []
    if not forces or any(not np.isfinite(f) or f <= 0 for f in forces):
        raise LaunchError(f"--forces={text}: must be a comma-separated list of forces > 0 (N)")
    return forces


def _define_flags() -> None:
    from absl import flags

    flags.DEFINE_string("run", None, "Trial directory (DIR/<config.name>/seed_<n>/).")
    flags.DEFINE_integer("states", 40, "States drawn from the trial's steps.csv (half in contact).",
                         lower_bound=1)
    flags.DEFINE_integer("grid", 3, "Grid actions: dPx, dPy on G values, at k_min and k_max.",
                         lower_bound=1)
    flags.DEFINE_string("forces", "5,10,15,20", "Contact forces (N) of the pressed states.")
    flags.DEFINE_string("out", None, f"Output directory (default TRIAL/{safety.AUDIT_DIR}).")
    flags.DEFINE_boolean("overwrite", False, "Replace an existing audit in --out.")
    for key in GATE_ON_OFF:
        flags.DEFINE_enum(key, None, ["on", "off"],
                          f"Audit the gate with agent.{key} on/off (default: the trial's).")
    flags.DEFINE_enum("gate_fallback", None, ["least_risky", "along_force"],
                      "Audit the gate with this agent.gate_fallback (default: the trial's).")
    for key in GATE_NUMBERS:
        flags.DEFINE_float(key, None,
                           f"Audit the gate with this agent.{key} (default: the trial's).")
    require("run", "a trial directory")


def main(argv: Sequence[str]) -> None:
    from absl import flags

    FLAGS = flags.FLAGS

    def work() -> str:
        forces = parse_forces(FLAGS.forces)
        gate = {k: v == "on" if k in GATE_ON_OFF else v for k in (
            *GATE_ON_OFF, "gate_fallback", *GATE_NUMBERS) if (v := getattr(FLAGS, k)) is not None}
        out, summary = audit_run(FLAGS.run, FLAGS.states, FLAGS.grid, forces, FLAGS.out,
                                 FLAGS.overwrite, gate)
        f = summary["flat"]
        return (f"{out}: {f['audit_actions']} actions from {f['states_records']} record and "
                f"{f['states_contact']} contact states; AUC {f['auc_audit']:.3f}; in-contact "
                f"recovery relieves {f['recovery_relieves']}, violates {f['recovery_violates']}")

    run_tool(argv, work)


def run() -> None:
    run_app(_define_flags, main)


if __name__ == "__main__":
    run()
