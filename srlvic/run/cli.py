"""What every command-line tool of srlvic shares (S38): one line + exit status 2 for every user
error, absl's parser made quiet, the writable-directory check, and the common body of the post-hoc
tools' main() (`srlvic.evaluate`, `srlvic.probe`, `srlvic.export`).

Imports nothing from srlvic, so every tool and the launcher can build on it without a circle.
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Callable, Sequence
from typing import Any

import ml_collections

from analysis.clihelp import existing_files, help_exits_zero, missing_file, nearest, plain
from analysis.writable import check_writable_dir as _check_writable_dir
from analysis.writable import disk_full_line, free_bytes, no_space

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


class LaunchError(Exception):
    """A problem with the command line or the run directory; str() is the one-line message."""


def fail(message: str) -> None:
    """One line on stderr, exit status 2, no traceback (S38); no requirement IDs (D-UX-3)."""
    print(f"error: {plain(message)}", file=sys.stderr)
    sys.exit(2)


def experiment_files() -> list[str]:
    """The experiment files a --config can name (experiments/*.py without base and variants)."""
    return [f for f in existing_files("experiments/*.py", REPO)
            if os.path.basename(f) not in ("base.py", "variants.py")]


def _config_path(argv: Sequence[str]) -> str | None:
    for arg in argv[1:]:
        if arg.startswith(("--config=", "-config=")):
            return arg.split("=", 1)[1].partition(":")[0]
    return None


def last_line(text: str) -> str:
    lines = [ln.strip() for ln in str(text).strip().splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def _unknown_override(argv: Sequence[str]) -> str | None:
    """Names the first --config.a.b override whose field the (un-overridden) config lacks."""
    import importlib.util

    path, variant, overrides = None, None, []
    for arg in argv[1:]:
        if arg.startswith("--config=") or arg.startswith("-config="):
            spec = arg.split("=", 1)[1]
            path, _, variant = spec.partition(":")
        elif arg.lstrip("-").startswith(("config.", "noconfig.")):
            overrides.append(arg.lstrip("-").split("=", 1)[0].removeprefix("no"))
    if not path or not os.path.isfile(path):
        return None
    try:
        spec = importlib.util.spec_from_file_location("_srlvic_config_probe", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        config = module.get_config(variant) if variant else module.get_config()
    except Exception:
        return None
    for name in overrides:
        node: Any = config
        parts = name.split(".")[1:]
        for depth, key in enumerate(parts):
            if not isinstance(node, ml_collections.ConfigDict) or key not in node:
                parent = ".".join(["config", *parts[:depth]])
                known = sorted(node.keys()) if isinstance(node, ml_collections.ConfigDict) else []
                hint = nearest(key, known) or (
                    f" ({parent} has: {', '.join(known)})" if known else "")
                return f"--{name}: unknown config field{hint}"
            node = node[key]
    return None


# absl writes "flag --NAME=VALUE: " (or "flags A=..., B=...: ") before a validator's message; the
# validators below write the tools' whole line themselves.
_ABSL_PREFIX = re.compile(r"^flags? .*?: (?=--\w)")
_ABSL_LINE = re.compile(r"^flags? \S+=")


def _flag_line(line: str) -> str:
    """absl's one-line flag error in the tools' style: a validator's own line as it is written
    ('--workdir: required (...)'), absl's own checks as '--workers=-1: -1 is not a non-negative
    integer'."""
    own = _ABSL_PREFIX.sub("", line, count=1)
    return own if own != line else line.removeprefix("flag ")


def _given(value: Any) -> bool:
    return value is not None and not (isinstance(value, str) and value == "")


def require(name: str, what: str) -> None:
    """--NAME must be given (an absl validator, so the parser's one line and exit 2). Not absl's
    mark_flag_as_required: it lets an empty --NAME= through, and --workdir= would then mean the
    current directory."""
    from absl import flags

    flags.register_validator(name, _given, message=f"--{name}: required ({what})")


def require_when(name: str, other: str, value: str) -> None:
    """--NAME must be given when --OTHER=VALUE (--slurm_partition with --launcher=slurm)."""
    from absl import flags

    flags.register_multi_flags_validator(
        [other, name], lambda given: given[other] != value or _given(given[name]),
        message=f"--{name}: required with --{other}={value}")


def parse_flags(argv: list[str]) -> list[str]:
    """absl's parser, with every flag or config error turned into one line and exit status 2."""
    from absl import flags

    path = _config_path(argv)
    if path is not None and not os.path.isfile(path):
        fail(missing_file("--config", path, "experiment files", experiment_files()))
    try:
        return flags.FLAGS(argv)
    except flags.Error as e:
        lines = [ln.strip() for ln in str(e).strip().splitlines() if ln.strip()]
        # Several failed validators are a line each, in the order they were defined: the first.
        if len(lines) > 1 and not all(_ABSL_LINE.match(ln) for ln in lines):
            # an experiment file's own traceback: the flag, then the final error
            fail(f"{lines[0].split(': ')[0]}: {lines[-1]}")
        fail(_flag_line(lines[0]) if lines else type(e).__name__)
    except (AttributeError, KeyError, TypeError, ValueError) as e:  # ml-collections override errors
        fail(_unknown_override(argv) or f"bad config override: {last_line(str(e))}")
    return []


def quiet_library_logs() -> None:
    """absl (dm_control, MuJoCo) INFO lines would land inside the progress bars: warnings only,
    unless the user asked for a verbosity (absl's --verbosity / -v)."""
    import logging

    from absl import flags
    from absl import logging as absl_logging

    try:
        asked = flags.FLAGS["verbosity"].present
    except KeyError:
        asked = False
    if not asked:
        absl_logging.set_verbosity(absl_logging.WARNING)
        logging.getLogger("absl").setLevel(logging.WARNING)


def run_app(define_flags, main) -> None:
    """Defines a tool's flags and runs its absl `main` with the one-line error parser (S38)."""
    from absl import app

    def quiet_main(argv: Sequence[str]) -> None:
        quiet_library_logs()
        try:
            main(argv)
        except Exception as e:  # a full disk anywhere: one line, exit 2 (D-REL-3)
            full = no_space(e)
            if full is None:
                raise
            fail(str(full) if hasattr(full, "needed") else disk_full_line(
                full.filename or "a file", None, free_bytes(full.filename or ".")))

    define_flags()
    _help_of(main.__module__)
    app.run(quiet_main, flags_parser=help_exits_zero(parse_flags))


def _help_of(module: str) -> None:
    """absl's --help is `__main__`'s docstring and key flags; a command's `__main__` is its entry
    point in srlvic/ (`python -m srlvic.launch`), its code the srlvic.<room> module `module`, so
    the help is that module's docstring and flags (D-ARCH-8)."""
    from absl import flags

    sys.modules["__main__"].__doc__ = sys.modules[module].__doc__
    for flag in flags.FLAGS.get_key_flags_for_module(module):
        flags.FLAGS.register_key_flag_for_module(sys.argv[0], flag)


def run_tool(argv: Sequence[str], work: Callable[[], str]) -> None:
    """The main() body of a post-hoc tool: no stray arguments (the flags' own checks are absl
    validators: `require`, `lower_bound=`), then `work()`, whose LaunchError is the one-line error
    and whose return value is the one line of its result (stderr)."""
    if len(argv) > 1:
        fail(f"unexpected arguments: {' '.join(argv[1:])}")
    try:
        line = work()
    except LaunchError as e:
        fail(str(e))
    print(line, file=sys.stderr)


def check_writable_dir(path: str, flag: str) -> None:
    """LaunchError unless `path` is a directory we can write in, or can be created as one
    (analysis.writable: probed with a real temp file, nothing left behind)."""
    try:
        _check_writable_dir(path, flag)
    except ValueError as e:
        raise LaunchError(str(e)) from None


def refuse_existing(path: str, overwrite: bool) -> None:
    """No tool silently replaces a record: an existing output needs --overwrite."""
    if os.path.exists(path) and not overwrite:
        raise LaunchError(f"{path} exists already; add --overwrite to replace it")
