"""Checkpoints of a trial: written atomically, the last two kept, a damaged one skipped (S37).

`checkpoints/latest.pt` holds the newest state and `checkpoints/previous.pt` the one before. `save`
writes the new state into a temp file beside them and fsyncs it, and only then renames latest ->
previous and the temp file -> latest, so at every instant at least one complete checkpoint is on
disk (a crash between the two renames leaves previous.pt alone, which `restore` finds).

`restore` tries latest, then previous; a damaged file (empty, truncated, garbage, another format
version, a state that does not fit) is named in one warning line and skipped, and a damaged latest
is moved aside (`latest.pt.damaged`) so the next save cannot rotate it over the good previous.pt.
If checkpoints exist but none is usable, `CheckpointError` says what to do.

Loading uses `torch.load(weights_only=True)`: tensors, plain containers and numbers load as they
are, and the replay buffers' numpy arrays need numpy's array reconstruction and its plain numeric
dtypes, which are allow-listed here (`SAFE_GLOBALS`); no other callable can run while a checkpoint
unpickles.
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from srlvic.core import records

LATEST = "latest.pt"
PREVIOUS = "previous.pt"
DAMAGED_SUFFIX = ".damaged"
REQUIRED_KEYS = ("version", "agents", "counters")

try:  # numpy >= 2
    from numpy._core.multiarray import _reconstruct
except ImportError:  # numpy 1.x
    from numpy.core.multiarray import _reconstruct

# What a numpy array of plain numbers needs to unpickle (ndarray.__reduce__): nothing executable.
SAFE_GLOBALS = [
    _reconstruct, np.ndarray, np.dtype, bytes,
    *(getattr(np.dtypes, name) for name in (
        "Float16DType", "Float32DType", "Float64DType", "Int8DType", "Int16DType", "Int32DType",
        "Int64DType", "UInt8DType", "UInt16DType", "UInt32DType", "UInt64DType", "BoolDType",
    ) if hasattr(np, "dtypes") and hasattr(np.dtypes, name)),
]


class CheckpointError(RuntimeError):
    """No usable checkpoint although the trial has some; str() is the one-line message."""


class DamagedCheckpoint(ValueError):
    """One checkpoint file cannot be used; str() is the short reason."""


def previous_path(latest: str | os.PathLike) -> Path:
    return Path(latest).with_name(PREVIOUS)


def save(latest: str | os.PathLike, state_dict: dict) -> None:
    """Writes `state_dict` as the new latest checkpoint; the old latest becomes previous.pt."""
    latest = Path(latest)
    previous = previous_path(latest)

    def rotate() -> None:  # runs after the new file is complete and fsynced
        if latest.exists():
            os.replace(latest, previous)

    records.write_atomic(latest, lambda f: torch.save(state_dict, f), before_replace=rotate)


def _reason(path: Path, err: BaseException) -> str:
    try:
        if path.stat().st_size == 0:
            return "empty file"
        # torch.save writes a zip archive whose directory sits at the end: a cut-off file or
        # garbage has none.
        if not zipfile.is_zipfile(path):
            return "truncated or garbage (no complete torch archive)"
    except OSError:
        pass
    text = " ".join(str(err).split()) or type(err).__name__
    if "weights only" in text.lower() or "WeightsUnpickler" in text:
        return "not a plain checkpoint (it asks to run code when loaded)"
    return f"{type(err).__name__}: {text[:160]}"


def read(path: str | os.PathLike) -> dict:
    """The state dict of one checkpoint file; DamagedCheckpoint (with the reason) if unusable."""
    path = Path(path)
    try:
        with torch.serialization.safe_globals(SAFE_GLOBALS):
            state = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise DamagedCheckpoint("missing") from None
    except Exception as err:  # torch raises RuntimeError, UnpicklingError, EOFError, ...
        raise DamagedCheckpoint(_reason(path, err)) from None
    if not isinstance(state, dict) or any(k not in state for k in REQUIRED_KEYS):
        raise DamagedCheckpoint("not a trial checkpoint (keys missing)")
    return state


def existing(latest: str | os.PathLike) -> list[Path]:
    """latest.pt and previous.pt, newest first, those that exist."""
    latest = Path(latest)
    return [p for p in (latest, previous_path(latest)) if p.exists()]


def restore(
    latest: str | os.PathLike,
    apply: Callable[[dict], Any],
    warn: Callable[[str], None],
    accept: Callable[[dict], str | None] | None = None,
    what_to_do: str = "",
    set_aside: bool = True,
) -> tuple[Path, dict] | None:
    """Applies the newest usable checkpoint via `apply(state)` and returns (its path, state).

    Returns None when the trial has no checkpoint at all. `accept(state)` may refuse a readable
    checkpoint with a reason (e.g. not the final one). Each file skipped on the way to a usable
    one is named in one `warn` line; if files exist but none is usable, nothing is warned and
    CheckpointError (one line, ending in `what_to_do`) lists them all. With `set_aside` (a trial
    about to continue) a skipped latest.pt is renamed latest.pt.damaged.
    """
    latest = Path(latest)
    problems: list[str] = []
    for path in existing(latest):
        try:
            state = read(path)
            refused = accept(state) if accept is not None else None
            if refused:
                raise DamagedCheckpoint(refused)
            apply(state)
        except Exception as err:  # DamagedCheckpoint, or a state that does not fit (apply)
            reason = str(err) if isinstance(err, DamagedCheckpoint) else _reason(path, err)
            problems.append(f"{path.name}: {reason}")
            continue
        for problem in problems:
            name, reason = problem.split(": ", 1)
            warn(f"checkpoint {path.parent / name} is unusable ({reason}); using {path.name}")
        if set_aside and path != latest and latest.exists():
            # Keep the damaged file for inspection, but out of the rotation: the next save must
            # not turn it into previous.pt over the good one.
            os.replace(latest, latest.with_name(latest.name + DAMAGED_SUFFIX))
        return path, state
    if problems:
        raise _none_usable(latest, problems, what_to_do)
    return None


def _none_usable(latest: Path, problems: list[str], what_to_do: str) -> CheckpointError:
    trial = latest.parent.parent
    todo = what_to_do or f"delete the trial directory {trial} to restart the trial"
    return CheckpointError(f"{trial}: no usable checkpoint ({'; '.join(problems)}); {todo}")


def check(latest: str | os.PathLike) -> None:
    """Raises CheckpointError if checkpoints exist but none can be read (nothing is changed)."""
    latest = Path(latest)
    problems = []
    for path in existing(latest):
        try:
            read(path)
            return
        except DamagedCheckpoint as err:
            problems.append(f"{path.name}: {err}")
    if problems:
        raise _none_usable(latest, problems, "")
