"""Checkpoints of a trial: written atomically, the last two kept, a damaged one skipped (S37).

`checkpoints/latest.pt` holds the newest state and `checkpoints/previous.pt` the one before. `save`
writes the new state into a temp file beside them and fsyncs it, and only then renames latest ->
previous and the temp file -> latest, so at every instant at least one complete checkpoint is on
disk (a crash between the two renames leaves previous.pt alone, which `restore` finds).

`restore` tries latest, then previous; a damaged file (empty, truncated, garbage, another format
version, a state that does not fit) is named in one warning line and skipped, and a damaged latest
is moved aside (`latest.pt.damaged`) so the next save cannot rotate it over the good previous.pt.
If checkpoints exist but none is usable, `CheckpointError` says what to do.

Loading uses `torch.load(weights_only=True)` with no allow-list: a checkpoint holds only tensors,
plain containers, strings and numbers, so no callable can run while it unpickles. State that lives
in numpy (the replay buffers, the numpy RNG states) is written as tensors (`to_tensors`: same dtype,
shape and values, bool and integer arrays included) and turned back by its owner (`to_arrays`).
A checkpoint of the older format (numpy arrays pickled inside, before D-REL-11) is damaged as
"another format version": it cannot resume, the trial is rerun.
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
# The reason for a checkpoint of the format before D-REL-11: numpy arrays pickled inside.
OLD_FORMAT = ("another format version (numpy arrays inside), written by an older srlvic: "
              "rerun the trial")


class CheckpointError(RuntimeError):
    """No usable checkpoint although the trial has some; str() is the one-line message."""


class DamagedCheckpoint(ValueError):
    """One checkpoint file cannot be used; str() is the short reason."""


def previous_path(latest: str | os.PathLike) -> Path:
    return Path(latest).with_name(PREVIOUS)


def to_tensors(tree: Any) -> Any:
    """`tree` with each numpy array a torch tensor of its dtype, shape and values (a numpy scalar
    a Python number); dicts, lists and tuples are walked, anything else is kept."""
    if isinstance(tree, np.ndarray):
        return torch.from_numpy(np.require(tree, requirements="CW"))  # copies only if it must
    if isinstance(tree, np.generic):
        return tree.item()
    if isinstance(tree, dict):
        return {k: to_tensors(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(to_tensors(v) for v in tree)
    return tree


def to_arrays(tree: Any) -> Any:
    """The inverse of `to_tensors` for state that lives in numpy: each tensor a numpy array."""
    if isinstance(tree, torch.Tensor):
        return tree.detach().cpu().numpy()
    if isinstance(tree, dict):
        return {k: to_arrays(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(to_arrays(v) for v in tree)
    return tree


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
        return OLD_FORMAT if _numpy_pickled(path, text) else (
            "not a plain checkpoint (it asks to run code when loaded)")
    return f"{type(err).__name__}: {text[:160]}"


def _numpy_pickled(path: Path, text: str) -> bool:
    """Whether the globals the file asks for are numpy's alone (a checkpoint of the old format)."""
    try:
        names = torch.serialization.get_unsafe_globals_in_checkpoint(path)  # torch >= 2.5
    except Exception:  # an older torch: the error names the first global refused
        return "GLOBAL numpy." in text
    numpy = [name for name in names if name.split(".")[0] == "numpy"]
    # An empty array pickles its data as bytes.
    return bool(numpy) and all(name in numpy or name == "builtins.bytes" for name in names)


def read(path: str | os.PathLike) -> dict:
    """The state dict of one checkpoint file; DamagedCheckpoint (with the reason) if unusable."""
    path = Path(path)
    try:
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
