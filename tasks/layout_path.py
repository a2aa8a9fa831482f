"""Where layout files are found (D-LAY-1): $SRLVIC_LAYOUT_PATH, then tasks/layouts/."""

from __future__ import annotations

import os
import pathlib

LAYOUT_DIR = pathlib.Path(__file__).parent / "layouts"
# D-LAY-1: more layout directories, searched before tasks/layouts/ (os.pathsep-separated), so a
# user's own mazes need no write into the installed package.
LAYOUT_PATH_ENV = "SRLVIC_LAYOUT_PATH"


def layout_dirs() -> list[pathlib.Path]:
    """The directories searched for `<name>.json`, first match wins: $SRLVIC_LAYOUT_PATH's, then
    tasks/layouts/."""
    extra = [pathlib.Path(d) for d in os.environ.get(LAYOUT_PATH_ENV, "").split(os.pathsep) if d]
    return [*extra, LAYOUT_DIR]


def layout_file(name: str) -> pathlib.Path | None:
    """The file of layout `name` on the search path, or None."""
    for directory in layout_dirs():
        path = directory / f"{name}.json"
        if path.is_file():
            return path
    return None


def available_layouts() -> list[str]:
    return sorted({p.stem for d in layout_dirs() if d.is_dir() for p in d.glob("*.json")})
