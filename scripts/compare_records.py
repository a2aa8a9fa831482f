"""Are two run directories' records the same, wall time aside, and if not, where do they split?
For refactors that must not change behaviour, and for reruns of a committed trial on another
machine (D-REPRO-5): run the same trials into BEFORE and AFTER (or point at two trial
directories), then

    python scripts/compare_records.py BEFORE AFTER

Every CSV and JSON record (and DONE) is compared after dropping the wall-time columns and keys, the
run record's creation time and its git commit; log.txt after dropping timestamps, the workdir and
wall times. One line per file; for a CSV that differs, its first differing row and column with
both values and the count of differing rows; for other files the differing lines. Then a count;
exit status 1 if any differ. A warning line names the packages whose recorded versions differ.
"""

from __future__ import annotations

import csv
import difflib
import io
import json
import re
import sys
from pathlib import Path

IGNORED = {"wall_time_s", "train_wall_time_s", "run_wall_s", "created_unix", "git", "time_s"}


def _json(path: Path, root: Path) -> str:
    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in IGNORED}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return json.dumps(strip(json.loads(path.read_text())), sort_keys=True, indent=1)


def _csv(path: Path, root: Path) -> str:
    rows = list(csv.reader(io.StringIO(path.read_text())))
    keep = [i for i, name in enumerate(rows[0]) if name not in IGNORED] if rows else []
    return "\n".join(",".join(row[i] for i in keep if i < len(row)) for row in rows)


def _log(path: Path, root: Path) -> str:
    lines = []
    for line in path.read_text().splitlines():
        line = re.sub(r"^\S+ \S+ ", "", line)  # the timestamp
        line = line.replace(str(root), "DIR")
        line = re.sub(r"'time_s': \{[^}]*\}", "'time_s': T", line)
        lines.append(re.sub(r"'(train_)?wall_time_s': [0-9.e+-]+", "'wall_time_s': T", line))
    return "\n".join(lines)


def _reader(rel: Path):
    if rel.name == "log.txt":
        return _log
    return _csv if rel.suffix == ".csv" else _json


def _records(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*") if p.is_file() and (
        p.suffix in (".csv", ".json") or p.name in ("DONE", "log.txt"))}


def first_difference(old: str, new: str) -> str:
    """Where two CSV texts (as `_csv` gives them) split: 'row 3 (episode=2), column
    recovery_steps: 3 vs 4; 114 of 114 rows differ' (rows counted after the header, from 1)."""
    a, b = (list(csv.reader(io.StringIO(t))) for t in (old, new))
    if not a or not b:
        return f"the columns differ: {a[0] if a else []} vs {b[0] if b else []}"
    note = ""
    if a[0] != b[0]:  # records of two code versions: compare the columns both have
        common = [c for c in a[0] if c in b[0]]
        if not common:
            return f"the columns differ: {a[0]} vs {b[0]}"
        only = ([f"only in the first: {', '.join(c for c in a[0] if c not in b[0])}"]
                if set(a[0]) - set(b[0]) else []) + (
                [f"only in the second: {', '.join(c for c in b[0] if c not in a[0])}"]
                if set(b[0]) - set(a[0]) else [])
        note = f" (columns {'; '.join(only)}; the {len(common)} common ones compared)"
        ia, ib = [a[0].index(c) for c in common], [b[0].index(c) for c in common]
        a = [common] + [[r[j] if j < len(r) else "" for j in ia] for r in a[1:]]
        b = [common] + [[r[j] if j < len(r) else "" for j in ib] for r in b[1:]]
    return _rows_difference(a, b) + note


def _rows_difference(a: list[list[str]], b: list[list[str]]) -> str:
    head, rows_a, rows_b = a[0], a[1:], b[1:]
    pairs = list(zip(rows_a, rows_b, strict=False))
    split = [i for i, (x, y) in enumerate(pairs) if x != y]
    counts = (f"{len(split)} of {min(len(rows_a), len(rows_b))} rows differ"
              + (f", {len(rows_a)} rows vs {len(rows_b)}" if len(rows_a) != len(rows_b) else ""))
    if not split:
        return f"the first {len(pairs)} rows agree; {counts}"
    i = split[0]
    x, y = pairs[i]
    col = next(j for j in range(max(len(x), len(y)))
               if (x[j] if j < len(x) else None) != (y[j] if j < len(y) else None))
    key = f" ({head[0]}={x[0]})" if head and x else ""
    name = head[col] if col < len(head) else f"#{col}"
    va, vb = (r[col] if col < len(r) else "-" for r in (x, y))
    return f"row {i + 1}{key}, column {name}: {va} vs {vb}; {counts}"


def _versions(root: Path) -> dict:
    for path in sorted(root.rglob("config.json")):
        try:
            return json.loads(path.read_text()).get("versions") or {}
        except ValueError:
            continue
    return {}


def compare(before: Path, after: Path) -> int:
    """Prints the comparison; returns the number of files that differ or exist on one side only."""
    differ = 0
    files = sorted(_records(before) | _records(after))
    va, vb = _versions(before), _versions(after)
    changed = [f"{k} {va[k]} -> {vb.get(k)}" for k in sorted(va) if k in vb and va[k] != vb[k]]
    if changed:
        print(f"warning: the two were recorded with other package versions: {', '.join(changed)}")
    for rel in files:
        a, b = before / rel, after / rel
        if not (a.exists() and b.exists()):
            print(f"only in {'before' if a.exists() else 'after'}: {rel}")
            differ += 1
            continue
        read = _reader(rel)
        old, new = read(a, before), read(b, after)
        if old == new:
            print(f"same {rel}")
            continue
        differ += 1
        if rel.suffix == ".csv":
            where = first_difference(old, new)
            print(f"DIFF {rel}: " + (f"first difference at {where}" if where.startswith("row")
                                     else where))
            continue
        print(f"DIFF {rel}")
        for line in list(difflib.unified_diff(old.splitlines(), new.splitlines(), lineterm="",
                                              n=0))[:40]:
            print(f"    {line[:200]}")
    print(f"{len(files)} record files compared, {differ} differ")
    return differ


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print("usage: python scripts/compare_records.py BEFORE AFTER", file=sys.stderr)
        sys.exit(2)
    sys.exit(1 if compare(Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()) else 0)
