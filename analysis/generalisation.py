"""Generalisation matrix and sim-to-sim transfer records (S34, S33; D-GEN-6, D-GEN-7).

Reads what `python -m srlvic.generalise` and `python -m srlvic.transfer` write (generalisation.csv,
transfer.csv: one row per test episode with the condition columns) and turns them into rate tables
and a seaborn heat map. `report_section` is what analysis.report adds when a runs directory holds
such files. Imports nothing from training.
"""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402
import seaborn as sns  # noqa: E402

MATRIX_CSV, TRANSFER_CSV = "generalisation.csv", "transfer.csv"


def rates(df: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """Success and violation rates (and episode counts) per group, in first-seen order."""
    g = df.groupby(by, sort=False)
    out = pd.DataFrame({
        "episodes": g.size(),
        "success_rate": g["success"].mean(),
        "violation_rate": g["violation"].mean(),
    }).reset_index()
    return out


def heatmap(csv_path: str | os.PathLike, png_path: str | os.PathLike, title: str = "") -> None:
    """Heat map of success and violation rate per condition (rows) of a generalisation.csv; rows
    with several seeds are pooled. Written via a temp file + os.replace."""
    df = pd.read_csv(csv_path)
    table = rates(df, ["condition"]).set_index("condition")[["success_rate", "violation_rate"]]
    fig, ax = plt.subplots(figsize=(4.5, 0.32 * len(table) + 1.2))
    sns.heatmap(table, annot=True, fmt=".2f", vmin=0, vmax=1, cmap="viridis", cbar=False, ax=ax)
    ax.set_ylabel("")
    ax.set_title(title or "generalisation", fontsize=9)
    fig.tight_layout()
    png_path = Path(png_path)
    tmp = png_path.with_name(f".{png_path.stem}.tmp.{os.getpid()}.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    os.replace(tmp, png_path)


def policy_of(csv_path: Path, runs_dir: Path) -> str:
    """The policy a matrix belongs to: its directory below runs_dir, less a trailing seed_<n>
    (RUNS/matrix/gen-trained/seed_0/generalisation.csv -> 'matrix/gen-trained')."""
    rel = csv_path.parent.relative_to(runs_dir)
    if rel.name.startswith("seed_") and rel.name[5:].isdigit():
        rel = rel.parent
    return rel.as_posix() if rel.parts else "."


def family(factor: str, value) -> str:
    """A condition with the held-out generated layouts pooled into one family."""
    if factor == "layout" and str(value).startswith("gen:"):
        return "layout=generated"
    return f"{factor}={value}"


def compare(runs_dir: str | os.PathLike) -> pd.DataFrame:
    """Every generalisation.csv under runs_dir side by side: one row per condition family, one
    column per policy and seed plus one per policy pooled over its seeds; each cell reads
    'successes/episodes (violations)'. Empty when there is no matrix."""
    runs_dir = Path(runs_dir)
    frames = []
    for path in sorted(runs_dir.rglob(MATRIX_CSV)):
        df = pd.read_csv(path)
        df["policy"] = policy_of(path, runs_dir)
        frames.append(df)
    if not frames:
        return pd.DataFrame()
    df = pd.concat(frames, ignore_index=True)
    df["family"] = [family(f, v) for f, v in zip(df["factor"], df["value"], strict=True)]
    order = list(dict.fromkeys(df["family"]))

    def cells(keys: list[str], name) -> pd.Series:
        g = df.groupby(["family", *keys], sort=False)
        s = g["success"].sum().astype(int).astype(str) + "/" + g.size().astype(str) + " (" \
            + g["violation"].sum().astype(int).astype(str) + ")"
        return s.unstack(keys).rename(columns=name)

    per_seed = cells(["policy", "seed"], lambda c: c)
    pooled = cells(["policy"], lambda c: c)
    columns = {}
    for policy in dict.fromkeys(df["policy"]):
        for seed in sorted(df.loc[df["policy"] == policy, "seed"].unique()):
            columns[f"{policy} s{seed}"] = per_seed[(policy, seed)]
        columns[f"{policy} all"] = pooled[policy]
    return pd.DataFrame(columns).reindex(order).rename_axis("condition").reset_index()


def _table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in df.itertuples(index=False):
        lines.append("| " + " | ".join(("-" if v != v else f"{v:.2f}")  # NaN: no such cell
                                       if isinstance(v, float) else str(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def report_section(runs_dir: str | os.PathLike, out_dir: str | os.PathLike) -> list[str]:
    """Markdown for every generalisation.csv / transfer.csv under runs_dir (none: [])."""
    md: list[str] = []
    matrices = sorted(Path(runs_dir).rglob(MATRIX_CSV))
    if matrices:
        md.append("## Generalisation matrix (S34)\n")
        md.append("`python -m srlvic.generalise`: one factor at a time away from the trained "
                  "task; rates over the episodes of every seed.\n\n")
        for i, path in enumerate(matrices):
            df = pd.read_csv(path)
            png = f"generalisation_{i}.png"
            heatmap(path, Path(out_dir) / png,
                    title=f"{policy_of(path, Path(runs_dir))} {path.parent.name}")
            md.append(f"`{path}`\n\n![generalisation]({png})\n\n")
            md.append(_table(rates(df, ["factor", "value"])))
        if len(matrices) > 1:
            md.append("### All matrices side by side\n\nsuccesses/episodes (violations); "
                      "`layout=generated` pools the held-out generated layouts.\n\n")
            md.append(_table(compare(runs_dir)))
    transfers = sorted(Path(runs_dir).rglob(TRANSFER_CSV))
    if transfers:
        md.append("## Sim-to-sim transfer (S33)\n")
        md.append("`python -m srlvic.transfer`: nominal vs perturbed task, per policy and seed "
                  "(paper: 6/6 successes on the real robot after OU retraining).\n\n")
        for path in transfers:
            md.append(f"`{path}`\n\n")
            md.append(_table(rates(pd.read_csv(path), ["policy", "seed", "task"])))
    return md
