"""What every command-line tool shares about help and names (D-UX-6): `--help` exits 0, an unknown
name gets the nearest known ones, a missing file gets the list of those that exist.

Lives in the package that imports nothing of the others, so that the analysis tools and the
`srlvic` tools (`srlvic.run.cli`) share one definition (like `analysis.writable`, D-ARCH-4).
"""

from __future__ import annotations

import difflib
import glob
import os
import re
import sys
from collections.abc import Callable, Iterable, Sequence

HELP_FLAGS = ("--help", "-help", "-h", "-?", "--helpshort", "-helpshort", "--helpfull",
              "-helpfull", "--helpxml", "-helpxml")

# Requirement and decision IDs stay in the code and the docs; the console shows none (D-UX-3).
_ID = r"(?:S\d{1,2}|[BD]-[A-Z]+(?:-\d+)?)"
_ID_PATTERNS = (re.compile(rf"\s*\({_ID}(?:[,/ ]+{_ID})*\)"), re.compile(rf",\s*{_ID}(?=\))"),
                re.compile(rf"(?<=\(){_ID}(?:[,/ ]+{_ID})*[,:]\s*"))


def plain(text: str) -> str:
    """`text` without requirement IDs: 'collecting (S21)' -> 'collecting'."""
    for pattern in _ID_PATTERNS:
        text = pattern.sub("", text)
    return text


def help_exits_zero(parser: Callable[[list[str]], list[str]]) -> Callable[[list[str]], list[str]]:
    """absl's help flags print the help and exit 1; asked for, help is a success (exit 0)."""
    def parse(argv: list[str]) -> list[str]:
        try:
            return parser(argv)
        except SystemExit as e:
            if e.code == 1 and any(arg in HELP_FLAGS for arg in argv[1:]):
                sys.exit(0)
            raise

    return parse


def nearest(name: str, known: Iterable[str], n: int = 3) -> str:
    """' (did you mean eps_risk?)' for the closest known names, or '' when none is close."""
    close = difflib.get_close_matches(name, list(known), n=n, cutoff=0.6)
    return f" (did you mean {' or '.join(close)}?)" if close else ""


def existing_files(pattern: str, root: str) -> list[str]:
    """The files matching `pattern` under `root`, as paths relative to `root`, sorted."""
    return sorted(os.path.relpath(p, root) for p in glob.glob(os.path.join(root, pattern))
                  if not os.path.basename(p).startswith("_"))


def missing_file(flag: str, path: str, what: str, choices: Sequence[str]) -> str:
    """One line for a file that is not there: the flag, and the files that are."""
    listed = ", ".join(choices) if choices else "none found"
    return f"{flag}: {path} is not a file; the {what} are: {listed}"
