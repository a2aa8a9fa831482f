"""Run records of one trial, written atomically (S37).

Every file goes through a temporary file in the target's own directory, is fsync'ed and then moved
over the target with `os.replace`, so a reader (or a crash) never sees a half-written CSV, JSON or
checkpoint. `TrialRecords` keeps the per-episode, per-evaluation and per-step rows in memory and
rewrites each CSV whole after every change: at <= 1500 rows per trial that is cheap, and it makes a
resume a plain "reload, truncate to the checkpoint's episode, carry on".
"""

from __future__ import annotations

import csv
import errno
import io
import json
import math
import os
import re
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from analysis.writable import disk_full_line, free_bytes, no_space

# S37: column orders, exactly as the spec lists them, then `layout`: the name of the episode's maze
# (gen:<n> under the gen:* family, which draws a new one every episode; D-GEN-4), `start_m`: the
# progress of the episode's start (exploring starts, D-START-1) and `lead_in`: the scripted actions
# before its first RL action (demonstration starts, D-START-2; 0 = a start at the entrance).
EPISODE_COLUMNS: tuple[str, ...] = (
    "seed", "episode", "steps", "return", "success", "violation", "left_entrance",
    "recovery_steps", "progress_m", "sim_time_s", "wall_time_s", "layout", "start_m", "lead_in",
)
EVAL_COLUMNS: tuple[str, ...] = EPISODE_COLUMNS + ("train_episode",)
EVALUATION_COLUMNS: tuple[str, ...] = EPISODE_COLUMNS
STEP_COLUMNS: tuple[str, ...] = (
    "episode", "step", "px", "py", "pz", "fx", "fy", "fz", "tx", "ty", "tz",
    "kx_star", "ky_star", "dpx", "dpy", "risk", "recovery", "reward",
)
PRETRAIN_COLUMNS: tuple[str, ...] = ("update", "q_risk_loss", "recovery_loss")
# steps.csv appends the ball centres after the S37 columns: ball0_x, ball0_y, ball1_x, ... (maze
# frame, m, after the action), as many pairs as the task has balls.
_BALL_COLUMN = re.compile(r"^ball(\d+)_([xy])$")


def ball_columns(balls_xy: Iterable[Sequence[float]]) -> dict[str, float]:
    """The steps.csv ball cells of one row: {'ball0_x': x0, 'ball0_y': y0, ...}."""
    out: dict[str, float] = {}
    for i, (x, y) in enumerate(balls_xy):
        out[f"ball{i}_x"], out[f"ball{i}_y"] = float(x), float(y)
    return out


def step_columns(rows: Sequence[Mapping[str, Any]]) -> tuple[str, ...]:
    """STEP_COLUMNS plus the ball columns the rows carry (taken from the first row)."""
    if not rows:
        return STEP_COLUMNS
    balls = sorted((int(m.group(1)), m.group(2)) for k in rows[0]
                   if (m := _BALL_COLUMN.match(k)))
    return STEP_COLUMNS + tuple(f"ball{i}_{c}" for i, c in balls)

EPISODES_CSV = "episodes.csv"
EVALS_CSV = "evals.csv"
EVALUATION_CSV = "evaluation.csv"
EVALUATION_STOCHASTIC_CSV = "evaluation_stochastic.csv"  # the stochastic final test (D-LEARN-4)
STEPS_CSV = "steps.csv"
PRETRAIN_CSV = "pretrain.csv"


def _file_mode() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


_FILE_MODE = _file_mode()
FILE_MODE = _FILE_MODE  # for writers of other kinds (srlvic.video)


def write_atomic(
    path: str | os.PathLike, write: Callable[[IO[bytes]], None],
    before_replace: Callable[[], None] | None = None, exclusive: bool = False,
) -> None:
    """Calls `write(file)` on a temp file beside `path`, fsyncs it and renames it onto `path`.

    Two processes writing the same path each use their own temp file; the last rename wins and
    neither can leave a partial file behind. `before_replace()` runs once the temp file is complete
    (the checkpoint rotation latest -> previous, srlvic.core.checkpoints). `exclusive`: the temp
    file is hard-linked to `path` instead, which fails with FileExistsError (and leaves the file
    there as it was) when another process wrote `path` meanwhile.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, _FILE_MODE)  # mkstemp makes 0600; records are meant to be shared
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        if before_replace is not None:
            before_replace()
        if exclusive:
            os.link(tmp, path)
            os.unlink(tmp)
        else:
            os.replace(tmp, path)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if not isinstance(e, DiskFull) and no_space(e) is not None:
            raise DiskFull(path, _size_of(write), free_bytes(path.parent)) from e
        raise


class DiskFull(OSError):
    """ENOSPC while writing a record (D-REL-3): str() is the one line naming the file and the
    space it needs; the records stay as they were before the write (temp file removed)."""

    def __init__(self, path: str | os.PathLike, needed: int | None, free: int | None):
        super().__init__(errno.ENOSPC, "no space left on device", str(path))
        self.path, self.needed, self.free = str(path), needed, free

    def __reduce__(self):  # pool workers send it to the launcher
        return DiskFull, (self.path, self.needed, self.free)

    def __str__(self) -> str:
        return disk_full_line(self.path, self.needed, self.free)


class _Counter(io.RawIOBase):
    """A sink that only counts the bytes written to it."""

    def __init__(self) -> None:
        self.count = 0

    def writable(self) -> bool:
        return True

    def write(self, b) -> int:
        self.count += len(b)
        return len(b)


def _size_of(write: Callable[[IO[bytes]], None]) -> int | None:
    """The bytes `write` produces, measured by writing them to nowhere (after a full disk)."""
    sink = _Counter()
    try:
        write(sink)
    except Exception:
        return None
    return sink.count


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    write_atomic(path, lambda f: f.write(text.encode("utf-8")))


def _json_default(obj: Any) -> Any:
    # numpy scalars / arrays and paths, without importing numpy here.
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


def write_json_atomic(path: str | os.PathLike, obj: Any) -> None:
    """JSON with sorted keys and a trailing newline, written atomically."""
    text = json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n"
    write_text_atomic(path, text)


def _cell(value: Any) -> Any:
    """Booleans as 0/1 (pandas reads them as ints); floats via repr so they round-trip exactly."""
    if isinstance(value, bool):
        return int(value)
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()  # numpy scalar
        if isinstance(value, bool):
            return int(value)
    if isinstance(value, float) and math.isnan(value):
        return ""
    return value


def write_csv_atomic(
    path: str | os.PathLike, rows: Iterable[Mapping[str, Any]] | Any, columns: Sequence[str],
    exclusive: bool = False,
) -> None:
    """Writes `rows` (dicts or a DataFrame) as CSV with exactly `columns`, in that order
    (`exclusive`: never onto an existing file, write_atomic).

    A row missing a column is an error (records must be complete); extra keys are ignored.
    """
    if hasattr(rows, "to_dict") and hasattr(rows, "columns"):  # pandas DataFrame
        rows = rows.to_dict(orient="records")
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for i, row in enumerate(rows):
        missing = [c for c in columns if c not in row]
        if missing:
            raise KeyError(f"{Path(path).name}: row {i} lacks columns {missing}")
        writer.writerow([_cell(row[c]) for c in columns])
    text = buf.getvalue()
    write_atomic(path, lambda f: f.write(text.encode("utf-8")), exclusive=exclusive)


def read_csv_rows(path: str | os.PathLike) -> list[dict[str, str]]:
    """Rows of a CSV written by `write_csv_atomic`, cells kept as their exact text."""
    path = Path(path)
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


class TrialRecords:
    """In-memory rows of one trial plus the writers of episodes.csv, evals.csv and steps.csv (S37).

    Episode indices are 0-based. Reloaded rows keep the exact text of each cell, so a resumed trial
    rewrites the earlier rows byte for byte.
    """

    def __init__(self, trial_dir: str | os.PathLike):
        self.trial_dir = Path(trial_dir)
        self.episodes: list[dict[str, Any]] = []
        self.evals: list[dict[str, Any]] = []
        self.steps: list[dict[str, Any]] = []

    # -- appending -------------------------------------------------------------------------------
    def add_episode(self, row: Mapping[str, Any]) -> None:
        self.episodes.append(dict(row))
        write_csv_atomic(self.trial_dir / EPISODES_CSV, self.episodes, EPISODE_COLUMNS)

    def add_evals(self, rows: Iterable[Mapping[str, Any]]) -> None:
        self.evals.extend(dict(r) for r in rows)
        write_csv_atomic(self.trial_dir / EVALS_CSV, self.evals, EVAL_COLUMNS)

    def add_steps(self, rows: Iterable[Mapping[str, Any]]) -> None:
        self.steps.extend(dict(r) for r in rows)
        write_csv_atomic(self.trial_dir / STEPS_CSV, self.steps, step_columns(self.steps))

    def write_all(self) -> None:
        """(Re)writes all three files, also the empty ones (header only)."""
        write_csv_atomic(self.trial_dir / EPISODES_CSV, self.episodes, EPISODE_COLUMNS)
        write_csv_atomic(self.trial_dir / EVALS_CSV, self.evals, EVAL_COLUMNS)
        write_csv_atomic(self.trial_dir / STEPS_CSV, self.steps, step_columns(self.steps))

    # -- resume ----------------------------------------------------------------------------------
    def load(self) -> TrialRecords:
        self.episodes = read_csv_rows(self.trial_dir / EPISODES_CSV)
        self.evals = read_csv_rows(self.trial_dir / EVALS_CSV)
        self.steps = read_csv_rows(self.trial_dir / STEPS_CSV)
        for row in self.episodes + self.evals:  # written before these columns: unknown
            for column in ("layout", "start_m", "lead_in"):
                row.setdefault(column, "")
        return self

    def truncate(self, num_episodes: int) -> None:
        """Keeps the records of training episodes 0..num_episodes-1 (and the evaluations that
        followed them), drops the rest, and rewrites the files."""
        self.episodes = [r for r in self.episodes if int(r["episode"]) < num_episodes]
        self.evals = [r for r in self.evals if int(r["train_episode"]) < num_episodes]
        self.steps = [r for r in self.steps if int(r["episode"]) < num_episodes]
        self.write_all()


class ScalarLog:
    """TensorBoard scalars under trial_dir/tb, created lazily.

    On resume, `purge_step` drops events the interrupted run wrote after its last checkpoint.
    """

    def __init__(self, log_dir: str | os.PathLike, purge_step: int | None = None):
        self.log_dir = Path(log_dir)
        self.purge_step = purge_step
        self._writer = None

    def _get(self):
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(str(self.log_dir), purge_step=self.purge_step)
        return self._writer

    def scalars(self, values: Mapping[str, float], step: int) -> None:
        w = self._get()
        for tag, value in values.items():
            w.add_scalar(tag, float(value), step)

    def flush(self) -> None:
        if self._writer is not None:
            self._writer.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
