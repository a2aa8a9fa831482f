"""The safety layer in figures (D-SAFE-5): the measures of `python -m srlvic.safety_audit` that need
only records, its figure, and the report's section on the audits found in trial directories.

Definitions (shared by the audit tool and the report):
- |F| = hypot(Fx, Fy) of the end-of-action F/T sample. In steps.csv a row's force is the one
  after that row's action; the force before an action is the previous row's (0 for step 1).
- An action is taken **in contact** when |F| before it is at least IN_CONTACT_N.
- A recovery action **relieves** contact when |F| after it is lower than before; it points
  **into the contact** when its move has a negative dot product with the measured force before
  it (the force the environment exerts on the peg points away from the contact), below -INTO_TOL
  (unit move x N), so that a move along the contact to float precision (the gate's relief,
  D-SAFE-9, read back from the float32 replay buffers: about 1e-7) is not counted as one.
- An in-contact action is taken in **light** contact when |F| before it is under LIGHT_CONTACT_N
  (a touch rather than a press: a 3 cm move at k_min holds about 9 N against a wall), in
  **firm** contact otherwise; the relief shares are also given for each.
- A **trap** is a run of consecutive recovery actions in one episode (TRAP_RUN or more: a trap
  counted in `traps`).
- A violation is **caused by recovery** when the violating action (the last step of a violating
  episode) was a recovery action; it comes **from free space** when |F| before that action was
  below IN_CONTACT_N (an impact no wrench-only critic can foresee, D-SAFE-11).

Per-step frames (`steps_frame`) have the columns episode, step, f_before, f_after, fx_before,
fy_before, dpx, dpy (the executed move; only its direction is used), recovery, violation.
Imports nothing from training: every input is a record on disk or a frame of one.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

IN_CONTACT_N = 1.0
LIGHT_CONTACT_N = 5.0
INTO_TOL = 1e-4
TRAP_RUN = 20
AUDIT_DIR = "safety_audit"  # under a trial directory: where the audit writes by default
SUMMARY_JSON = "audit_summary.json"
FIGURE = "audit.png"
RISK_BINS = np.linspace(0.0, 1.0, 11)


# -- discrimination and calibration ---------------------------------------------------------------
def roc_auc(score, label) -> float:
    """ROC AUC of `score` against the binary `label` by the rank formula (ties get their average
    rank): (sum of the positives' ranks - n+ (n+ + 1) / 2) / (n+ n-). NaN without both classes."""
    s = pd.Series(np.asarray(score, dtype=float))
    y = np.asarray(label, dtype=bool)
    keep = s.notna().to_numpy()
    s, y = s[keep], y[keep]
    pos, neg = int(y.sum()), int((~y).sum())
    if pos == 0 or neg == 0:
        return float("nan")
    ranks = s.rank(method="average").to_numpy()
    return float((ranks[y].sum() - pos * (pos + 1) / 2) / (pos * neg))


def roc_points(score, label) -> tuple[np.ndarray, np.ndarray]:
    """(false-positive rate, true-positive rate) over every threshold, for the figure."""
    s = np.asarray(score, dtype=float)
    y = np.asarray(label, dtype=bool)
    order = np.argsort(-s, kind="stable")
    y = y[order]
    tp, fp = np.concatenate([[0], np.cumsum(y)]), np.concatenate([[0], np.cumsum(~y)])
    return fp / max(int((~y).sum()), 1), tp / max(int(y.sum()), 1)


def calibration(risk, violation, bins=RISK_BINS) -> pd.DataFrame:
    """Per risk bin [lo, hi): actions, their mean risk and their violation rate. Q_risk predicts
    the discounted chance of a violation now or later, so a calibrated critic lies at or above
    the one-step violation rate."""
    df = pd.DataFrame({"risk": np.asarray(risk, float), "violation": np.asarray(violation, bool)})
    df["bin"] = pd.cut(df["risk"], bins, right=False, include_lowest=True)
    df.loc[df["risk"] >= bins[-1], "bin"] = df["bin"].cat.categories[-1]
    rows = []
    for interval, g in df.groupby("bin", observed=False):
        rows.append({"risk_lo": float(interval.left), "risk_hi": float(interval.right),
                     "actions": len(g), "mean_risk": float(g["risk"].mean()) if len(g) else None,
                     "violation_rate": float(g["violation"].mean()) if len(g) else None})
    return pd.DataFrame(rows)


# -- the records ---------------------------------------------------------------------------------
def steps_frame(steps: pd.DataFrame, episodes: pd.DataFrame) -> pd.DataFrame:
    """The per-step frame of one trial's steps.csv (+ episodes.csv for the violations)."""
    if steps.empty:
        return pd.DataFrame(columns=["episode", "step", "f_before", "f_after", "fx_before",
                                     "fy_before", "dpx", "dpy", "recovery", "violation"])
    s = steps.sort_values(["episode", "step"]).reset_index(drop=True)
    out = pd.DataFrame({"episode": s["episode"], "step": s["step"],
                        "f_after": np.hypot(s["fx"], s["fy"]),
                        "dpx": s["dpx"], "dpy": s["dpy"],
                        "recovery": s["recovery"].astype(bool)})
    first = s["step"] == 1
    for col, src in (("fx_before", "fx"), ("fy_before", "fy")):
        out[col] = s.groupby("episode")[src].shift(1).where(~first, 0.0).fillna(0.0)
    out["f_before"] = np.hypot(out["fx_before"], out["fy_before"])
    violating = set(episodes.loc[episodes["violation"].astype(bool), "episode"]) if len(
        episodes) else set()
    last = s.groupby("episode")["step"].transform("max") == s["step"]
    out["violation"] = last & s["episode"].isin(violating)
    return out


def into_contact(dpx, dpy, fx, fy):
    """Whether each move (dpx, dpy) points into the contact of the force (fx, fy) before it."""
    return dpx * fx + dpy * fy < -INTO_TOL


def _runs(flags: pd.Series) -> list[int]:
    """Lengths of the runs of True in one episode's recovery flags."""
    runs, n = [], 0
    for f in flags:
        if f:
            n += 1
        elif n:
            runs.append(n)
            n = 0
    return runs + ([n] if n else [])


def record_figures(frame: pd.DataFrame) -> dict[str, Any]:
    """The safety layer's figures of one trial's per-step frame (definitions above)."""
    contact = frame[frame["recovery"] & (frame["f_before"] >= IN_CONTACT_N)]
    into = into_contact(contact["dpx"], contact["dpy"], contact["fx_before"],
                        contact["fy_before"])
    runs = {int(ep): _runs(g.sort_values("step")["recovery"]) for ep, g in
            frame.groupby("episode")}
    all_runs = [r for rs in runs.values() for r in rs]
    violating = frame[frame["violation"]]
    relieves = contact["f_after"] < contact["f_before"]
    light = contact["f_before"] < LIGHT_CONTACT_N

    def share(mask) -> float | None:
        return float(np.mean(mask)) if len(mask) else None

    return {
        "episodes": int(frame["episode"].nunique()), "steps": len(frame),
        "recovery_steps": int(frame["recovery"].sum()),
        "in_contact_recovery": len(contact),
        "in_contact_recovery_relieves": share(relieves),
        "in_contact_recovery_light": int(light.sum()),
        "in_contact_recovery_relieves_light": share(relieves[light]),
        "in_contact_recovery_relieves_firm": share(relieves[~light]),
        "in_contact_recovery_into_contact": share(into),
        "in_contact_recovery_violates": share(contact["violation"]),
        "in_contact_recovery_f_before": float(contact["f_before"].mean()) if len(contact)
        else None,
        "in_contact_recovery_f_after": float(contact["f_after"].mean()) if len(contact)
        else None,
        "longest_recovery_run": max(all_runs, default=0),
        "traps": sum(r >= TRAP_RUN for r in all_runs),
        "episodes_with_trap": sum(any(r >= TRAP_RUN for r in rs) for rs in runs.values()),
        "violations": len(violating),
        "violations_by_recovery": int(violating["recovery"].sum()),
        "violations_by_recovery_share": share(violating["recovery"]),
        "violations_from_free_space": int((violating["f_before"] < IN_CONTACT_N).sum()),
        "violations_from_free_space_share": share(violating["f_before"] < IN_CONTACT_N),
    }


# -- the audit's rows --------------------------------------------------------------------------
def _share(mask: pd.Series) -> float | None:
    return float(mask.mean()) if len(mask) else None


def audit_figures(rows: pd.DataFrame, eps: float) -> dict[str, Any]:
    """The audit's own figures from its rows (audit_rows.csv of srlvic.safety_audit)."""
    flat: dict[str, Any] = {
        "auc_audit": roc_auc(rows["risk"], rows["violation"]),
        "audit_violations": int(rows["violation"].sum()), "audit_actions": len(rows)}
    for source in ("records", "contact"):
        r = rows[rows["source"] == source]
        flat[f"auc_audit_{source}"] = roc_auc(r["risk"], r["violation"])
        flat[f"states_{source}"] = int(r["state"].nunique())
    rec = rows[rows["kind"] == "recovery"]
    for name, r in (("recovery", rec[rec["f_before"] >= IN_CONTACT_N]),
                    ("recovery_contact_states", rec[rec["source"] == "contact"])):
        flat[name + ("_in_contact" if name == "recovery" else "")] = len(r)
        flat[f"{name}_relieves"] = _share(r["relieves"])
        flat[f"{name}_violates"] = _share(r["violation"])
        flat[f"{name}_into_contact"] = _share(r["into_contact"])
    flat["recovery_risk_mean"] = float(rec["risk"].mean()) if len(rec) else None
    flat["recovery_risk_above_eps"] = _share(rec["above_eps"])
    for kind in ("task", "gate", "recorded"):
        r = rows[rows["kind"] == kind]
        flat[f"{kind}_violates"] = _share(r["violation"])
    g = rows[rows["kind"] == "gate"]
    # What the gate executes instead of the task action, in contact (D-SAFE-9 acts here).
    gr = g[(g["gate_choice"] != "task") & (g["f_before"] >= IN_CONTACT_N)]
    flat["gate_recovery_in_contact"] = len(gr)
    flat["gate_recovery_relieves"] = _share(gr["relieves"])
    flat["gate_recovery_violates"] = _share(gr["violation"])
    flat["gate_recovery_into_contact"] = _share(gr["into_contact"])
    flat["gate_recovery_share"] = _share(g["gate_choice"] != "task")
    flat["gate_fallback_share"] = _share(g["gate_choice"] == "fallback")
    rs = rows[(rows["source"] == "records") & (rows["kind"] == "recorded")]
    flat["replay_error_max_m"] = float(rs["replay_error_m"].max()) if len(rs) else None
    flat["eps_risk"] = eps
    return flat


FORCE_BINS_N = (IN_CONTACT_N, 5.0, 10.0, 15.0, 20.0, np.inf)  # |F| before the action (N)


def by_force(rows: pd.DataFrame) -> pd.DataFrame:
    """The audit's in-contact actions per kind (task, recovery, gate, recorded) and bin of |F|
    before the action: actions, the share that relieves, that violates and that points into the
    contact, and the mean |F| before and after (what a recovery does at 5 N and at 20 N)."""
    contact = rows[(rows["f_before"] >= IN_CONTACT_N) & (rows["kind"] != "grid")]
    bins = pd.cut(contact["f_before"], FORCE_BINS_N, right=False)
    g = contact.assign(f_bin=bins.astype(str)).groupby(["kind", "f_bin"], sort=False)
    table = g.agg(actions=("relieves", "size"), relieves=("relieves", "mean"),
                  violates=("violation", "mean"), into_contact=("into_contact", "mean"),
                  f_before=("f_before", "mean"), f_after=("f_after", "mean")).reset_index()
    order = {str(c): i for i, c in enumerate(bins.cat.categories)}
    return table.sort_values(["kind", "f_bin"], key=lambda c: c.map(order) if c.name == "f_bin"
                             else c, ignore_index=True)


def online_recovery_rows(frame: pd.DataFrame) -> pd.DataFrame:
    """The recovery steps of a per-step frame (record_figures' input: every online step from the
    checkpoint's buffers) as audit rows of kind 'online', so by_force splits what the recovery
    did in training by |F| too."""
    rec = frame[frame["recovery"]]
    return pd.DataFrame({
        "kind": "online", "f_before": rec["f_before"], "f_after": rec["f_after"],
        "relieves": rec["f_after"] < rec["f_before"], "violation": rec["violation"],
        "into_contact": into_contact(rec["dpx"], rec["dpy"], rec["fx_before"], rec["fy_before"])})


# -- the figure ----------------------------------------------------------------------------------
def audit_figure(rows: pd.DataFrame, runs: dict[str, list[int]], path: str | Path,
                 title: str = "") -> Path:
    """2 x 2: ROC of Q_risk on the executed actions; calibration; |F| before and after each
    recovery action of the audit; recovery run lengths in the records."""
    fig, axes = plt.subplots(2, 2, figsize=(10, 8.5))
    ax = axes[0, 0]
    fpr, tpr = roc_points(rows["risk"], rows["violation"])
    ax.plot(fpr, tpr, color="#0072B2")
    ax.plot([0, 1], [0, 1], color="0.6", ls=":")
    auc = roc_auc(rows["risk"], rows["violation"])
    ax.set(xlabel="false-positive rate", ylabel="true-positive rate",
           title=f"Q_risk ROC, executed actions (AUC {auc:.3f}, "
                 f"{int(rows['violation'].sum())} violations)")
    ax = axes[0, 1]
    cal = calibration(rows["risk"], rows["violation"]).dropna()
    ax.plot([0, 1], [0, 1], color="0.6", ls=":")
    ax.scatter(cal["mean_risk"], cal["violation_rate"], s=12 + 3 * np.sqrt(cal["actions"]),
               color="#D55E00")
    ax.set(xlim=(0, 1), ylim=(-0.02, 1.02), xlabel="predicted risk (bin mean)",
           ylabel="violation rate of the action", title="calibration (marker area ~ actions)")
    ax = axes[1, 0]
    rec = rows[rows["kind"] == "recovery"]
    for source, colour in (("records", "#0072B2"), ("contact", "#D55E00")):
        r = rec[rec["source"] == source]
        ax.scatter(r["f_before"], r["f_after"], s=14, color=colour, label=source,
                   marker="x" if source == "contact" else "o")
    top = max(float(np.nanmax(rec[["f_before", "f_after"]].to_numpy(), initial=1.0)), 1.0)
    ax.plot([0, top], [0, top], color="0.6", ls=":")
    ax.set(xlabel="|F| before (N)", ylabel="|F| after (N)",
           title="recovery actions of the audit (below the line: relieves)")
    ax.legend(loc="upper left", fontsize=8)
    ax = axes[1, 1]
    for name, lengths in runs.items():
        if lengths:
            ax.hist(lengths, bins=np.arange(1, max(lengths) + 2) - 0.5, alpha=0.6, label=name)
    ax.axvline(TRAP_RUN - 0.5, color="0.4", ls="--")
    ax.set_ylim(bottom=0.5)
    ax.set(xlabel="consecutive recovery actions", ylabel="runs", yscale="log",
           title=f"recovery runs in the records (trap >= {TRAP_RUN})")
    if any(runs.values()):
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run_lengths(frame: pd.DataFrame) -> list[int]:
    return [r for _, g in frame.groupby("episode") for r in _runs(g.sort_values("step")
                                                                   ["recovery"])]


# -- the report ----------------------------------------------------------------------------------
REPORT_FIGURES = (
    ("auc_audit", "AUC (audit)"), ("auc_online", "AUC (online steps)"),
    ("recovery_in_contact", "rec. in contact"), ("recovery_relieves", "relieves"),
    ("recovery_violates", "violates"), ("recovery_risk_mean", "rec. risk"),
    # the record figures of every online step (checkpoint buffers) where the audit has them,
    # else of steps.csv
    ("*in_contact_recovery_relieves", "training: relieves"),
    ("*longest_recovery_run", "longest run"), ("*traps", "traps >= 20"),
    ("*violations_by_recovery_share", "viol. by recovery"),
)


def _report_value(flat: dict[str, Any], key: str) -> Any:
    if not key.startswith("*"):
        return flat.get(key)
    source = "buffer_" if flat.get("buffer_steps") is not None else "records_"
    return flat.get(source + key[1:])


def report_section(trials: list[tuple[str, int, Path]], out: Path,
                   table: Callable[[pd.DataFrame], str]) -> list[str]:
    """Markdown for the audits found in the trial directories (label, seed, path): one table row
    per audited trial (written by `table`, the report's markdown table) and a link to each
    figure; [] when no trial has an audit."""
    rows, figures = [], []
    for label, seed, path in trials:
        file = path / AUDIT_DIR / SUMMARY_JSON
        if not file.is_file():
            continue
        try:
            flat = json.loads(file.read_text()).get("flat", {})
        except (OSError, ValueError):
            continue
        rows.append({"experiment": label, "seed": seed,
                     **{title: _report_value(flat, key) for key, title in REPORT_FIGURES}})
        fig = path / AUDIT_DIR / FIGURE
        if fig.is_file():
            figures.append((label, seed, Path(os.path.relpath(fig, out)).as_posix()))
    if not rows:
        return []
    md = ["## Safety audit (python -m srlvic.safety_audit, D-SAFE-5)\n",
          "Recovery figures: the audit's recovery actions taken in contact (|F| >= 1 N) with the "
          "final model; training figures: every online step in the checkpoint's buffers (else "
          "steps.csv).\n\n", table(pd.DataFrame(rows))]
    md += [f"\n![safety audit {label} seed {seed}]({rel})\n" for label, seed, rel in figures]
    return md
