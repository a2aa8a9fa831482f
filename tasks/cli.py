"""Shared absl/ml-collections plumbing of the tasks tools (S35, S38).

`--config` points by default at experiments/base.py (the tools run before an experiment is
chosen); a bad flag or config value exits with status 2 and one line naming the problem.
"""

from __future__ import annotations

import pathlib
import sys

from absl import flags
from ml_collections import config_flags

BASE_CONFIG = str(pathlib.Path(__file__).resolve().parents[1] / "experiments" / "base.py")


def define_config_flag() -> None:
    # ml_collections applies --config.x=y overrides while defining the flag: catch those too.
    try:
        config_flags.DEFINE_config_file("config", BASE_CONFIG, "Experiment config file[:variant].")
    except Exception as err:
        fail(f"bad --config override: {str(err).strip() or type(err).__name__}")


def fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


HELP_FLAGS = ("--help", "-help", "-h", "-?", "--helpshort", "--helpfull", "--helpxml")


def flags_parser(argv):
    """absl flags parser that turns every parsing error into one line and exit status 2; asked
    for, help is a success (absl's help flags exit 1; here 0)."""
    try:
        return flags.FLAGS(argv)
    except SystemExit as e:
        if e.code == 1 and any(arg in HELP_FLAGS for arg in argv[1:]):
            sys.exit(0)
        raise
    except Exception as err:  # absl and ml_collections raise several types
        fail(str(err).splitlines()[0] if str(err) else type(err).__name__)


def resolved_config():
    """The --config flag's value with its task scenario resolved (tasks/scenarios); keys given on
    the command line win. A bad scenario exits 2 with one line."""
    from tasks.scenarios import apply_scenario

    config = flags.FLAGS.config
    try:
        with config.unlocked():
            apply_scenario(config.task, [k for k in flags.FLAGS["config"].override_values
                                         if k.startswith("task.")])
    except ValueError as err:
        fail(str(err))
    return config
