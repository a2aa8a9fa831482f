"""The layout rules of the project (docs/decisions.md D-ARCH-*), read from the source with `ast`.

- One direction of dependency: `tasks/` imports nothing from `srlvic/`, `analysis/` or
  `experiments/`; `analysis/` imports nothing from `srlvic/`, `tasks/` or `experiments/`;
  `srlvic/` nothing from `experiments/`. Relative imports and modules loaded by file path count
  (DECLARED lists the edges the rules allow by name, D-ARCH-7).
- The rooms of `srlvic/` by layer (LAYERS, D-ARCH-8): `tools -> run -> core -> agents`, a room
  imports its own and the rooms below, never one above; imports inside functions and relative
  imports count. The modules directly in `srlvic/` are the commands' entry points (`python -m
  srlvic.launch`): each imports its own target `srlvic.<room>.<name>` and nothing else, and no
  room imports one.
- No import circle between the project's modules (imports inside functions count too: they
  still tie two modules to each other).
- No module over MAX_MODULE_LINES lines, no function over MAX_FUNCTION_LINES (config builders
  declared in SIZE_EXEMPT excepted).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("srlvic", "tasks", "analysis", "experiments")
SOURCE_DIRS = (*PACKAGES, "benchmarks", "scripts")
# What each package may not import (the rest of its imports is free).
FORBIDDEN = {
    "tasks": {"srlvic", "analysis", "experiments"},
    "analysis": {"srlvic", "tasks", "experiments"},
    "srlvic": {"experiments"},  # experiments -> srlvic: the framework never reads a declaration
}
# Declared edges against the rule (D-ARCH-7): the tasks tools' default --config is the
# experiments' base file, read by config_flags as the config to run, never imported as code.
DECLARED = {("tasks/cli.py", "experiments.base")}
# The rooms of srlvic/, bottom to top (D-ARCH-8): each may import its own room and those below.
LAYERS = ("agents", "core", "run", "tools")
SHIM = "entry point"  # the room of a module directly in srlvic/ (a command's `python -m` name)
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80
# Declared config builders: data written as code, one field per line, read top to bottom.
SIZE_EXEMPT = {("experiments/base.py", f"{section}_config")
               for section in ("task", "controller", "agent", "offline", "protocol", "get")}
# Functions over the limit with a fix pending: none (the report's builder is split into sections).
SIZE_DUE: set[tuple[str, str]] = set()


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def source_files(*dirs: str, root: Path = ROOT) -> list[Path]:
    return sorted(p for d in dirs for p in (root / d).rglob("*.py"))


def _absolute(node: ast.ImportFrom, path: Path, root: Path) -> str | None:
    """The absolute module of `from .x import y` in `path` (None if it climbs above `root`)."""
    if node.level == 0:
        return node.module
    package = path.relative_to(root).parent.parts
    if node.level - 1 > len(package):
        return None
    base = package[: len(package) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])]) or None


def _path_loads(tree: ast.AST, root: Path) -> set[str]:
    """Modules loaded by file path: a `/`-joined chain of string constants (`ROOT / "experiments"
    / "base.py"`) or one string ("experiments/base.py") that names a project .py file."""
    names: set[str] = set()
    for node in ast.walk(tree):
        parts: list[str] = []
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Div):
            stack: list[ast.AST] = [node]
            while stack:
                n = stack.pop()
                if isinstance(n, ast.BinOp) and isinstance(n.op, ast.Div):
                    stack.extend([n.right, n.left])
                elif isinstance(n, ast.Constant) and isinstance(n.value, str):
                    parts.append(n.value)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            parts = [node.value]
        rel = "/".join(parts)
        if rel.endswith(".py") and rel.split("/")[0] in PACKAGES and (root / rel).is_file():
            names.add(rel[:-3].replace("/", ".").removesuffix(".__init__"))
    return names


def imported_names(path: Path, root: Path = ROOT) -> set[str]:
    """Every module name `path` imports, at the top or inside a function, relative imports made
    absolute; for `from a.b import c` both `a.b` and `a.b.c` (c may be a submodule); and every
    project module it loads by file path."""
    names: set[str] = set()
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and (module := _absolute(node, path, root)):
            names.add(module)
            names.update(f"{module}.{a.name}" for a in node.names)
    return names | _path_loads(tree, root)


def project_graph() -> dict[str, set[str]]:
    """module -> the project modules it imports (names that are no module of ours are dropped)."""
    files = {module_name(p): p for p in source_files(*PACKAGES)}
    return {mod: {n for n in imported_names(p) if n in files and n != mod}
            for mod, p in files.items()}


def room(name: str) -> str | None:
    """The room of an srlvic module (or of a name in it): 'agents', 'core', 'run', 'tools', SHIM
    for a module directly in srlvic/, None for the package itself and for other packages."""
    parts = name.split(".")
    if parts[0] != "srlvic" or len(parts) < 2:
        return None
    return parts[1] if parts[1] in LAYERS else SHIM


def _shim_problems(rel: str, module: str, names: set[str], root: Path) -> list[str]:
    """An entry point imports its own target, srlvic.<room>.<its name>, and nothing else."""
    stem = module.split(".")[1]
    targets = [f"srlvic.{r}.{stem}" for r in LAYERS
               if (root / "srlvic" / r / f"{stem}.py").is_file()]
    target = next((t for t in targets if t in names), None)
    if target is None:
        return [f"{rel}: imports no srlvic.<room>.{stem} (an entry point runs its own command)"]
    return [f"{rel}: {name} (an entry point imports only {target})" for name in sorted(names)
            if name != target and not name.startswith(f"{target}.")]


def layer_violations(root: Path = ROOT) -> list[str]:
    """'path: name (why)' for each import of srlvic/ against LAYERS: an import of a room above the
    importer's, a room importing an entry point, an entry point importing anything but its own
    target. Every import counts: top level, inside functions, relative."""
    rank = {r: i for i, r in enumerate(LAYERS)}
    found = []
    for path in source_files("srlvic", root=root):
        rel, module = str(path.relative_to(root)), module_name(path, root)
        names = imported_names(path, root)
        if room(module) == SHIM:
            found += _shim_problems(rel, module, names, root)
            continue
        if room(module) is None:  # srlvic/__init__.py: the map of the rooms, imports nothing
            found += [f"{rel}: {name} (the package's __init__ imports nothing)"
                      for name in sorted(names) if name.startswith("srlvic")]
            continue
        for name in sorted(names):
            to = room(name)
            if to == SHIM:
                found.append(f"{rel}: {name} (an entry point; import its srlvic.<room> module)")
            elif to is not None and rank[to] > rank[room(module)]:
                found.append(f"{rel}: {name} ({room(module)} may import "
                             f"{', '.join(LAYERS[:rank[room(module)] + 1][::-1])})")
    return found


def test_srlvic_rooms_by_layer():
    assert layer_violations() == []


def test_the_layer_check_can_fail(tmp_path):
    files = {
        "srlvic/__init__.py": "",
        "srlvic/agents/__init__.py": "import srlvic.run.c\n",  # up two rooms
        "srlvic/core/__init__.py": "",
        "srlvic/core/a.py": "def f():\n    from ..tools import b\n",  # in a function, relative
        "srlvic/core/ok.py": "from srlvic.agents import x\nfrom . import a\n",
        "srlvic/run/c.py": "from srlvic import launch\n",  # a room importing an entry point
        "srlvic/tools/b.py": "from srlvic.run import c\nfrom srlvic.core import a\n",
        "srlvic/tools/probe.py": "def run():\n    pass\n",
        "srlvic/probe.py": "from srlvic.tools.probe import run\n",  # a good entry point
        "srlvic/launch.py": "import os\nfrom srlvic.run.c import run\n",  # not its own target
        "srlvic/study.py": "from srlvic.tools.probe import run\n",  # no srlvic.<room>.study
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    assert layer_violations(tmp_path) == [
        "srlvic/agents/__init__.py: srlvic.run.c (agents may import agents)",
        "srlvic/core/a.py: srlvic.tools (core may import core, agents)",
        "srlvic/core/a.py: srlvic.tools.b (core may import core, agents)",
        "srlvic/launch.py: imports no srlvic.<room>.launch (an entry point runs its own command)",
        "srlvic/run/c.py: srlvic.launch (an entry point; import its srlvic.<room> module)",
        "srlvic/study.py: imports no srlvic.<room>.study (an entry point runs its own command)",
    ]
    (tmp_path / "srlvic/run/launch.py").write_text("")
    (tmp_path / "srlvic/launch.py").write_text("import os\nfrom srlvic.run.launch import run\n")
    (tmp_path / "srlvic/__init__.py").write_text("from srlvic.core import a\n")
    found = layer_violations(tmp_path)
    assert "srlvic/launch.py: os (an entry point imports only srlvic.run.launch)" in found
    assert "srlvic/__init__.py: srlvic.core.a (the package's __init__ imports nothing)" in found


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_dependency_direction(package):
    bad = [(str(p.relative_to(ROOT)), name) for p in source_files(package)
           for name in sorted(imported_names(p)) if name.split(".")[0] in FORBIDDEN[package]
           and (str(p.relative_to(ROOT)), name) not in DECLARED]
    assert not bad, f"{package}/ must not import {sorted(FORBIDDEN[package])}: {bad}"


def test_the_import_reader_sees_relative_imports_and_path_loads(tmp_path):
    (tmp_path / "experiments").mkdir()
    (tmp_path / "experiments" / "base.py").write_text("")
    pkg = tmp_path / "tasks" / "sub"
    pkg.mkdir(parents=True)
    (pkg / "m.py").write_text(
        "from . import x\nfrom ..y import z\nimport pathlib\n"
        "BASE = pathlib.Path(__file__).parents[2] / 'experiments' / 'base.py'\n"
        "OTHER = 'experiments/base.py'\nNOT = 'experiments/none.py'\n")
    names = imported_names(pkg / "m.py", tmp_path)
    assert {"tasks.sub", "tasks.sub.x", "tasks.y", "tasks.y.z", "experiments.base"} <= names
    assert "experiments.none" not in names


def test_declared_edges_still_exist():
    """A declared exception that the code no longer has must leave DECLARED."""
    assert all(name in imported_names(ROOT / path) for path, name in DECLARED)


def test_no_import_circle():
    assert import_cycles(project_graph()) == []


def test_the_cycle_check_can_fail():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert import_cycles(graph) == [["a", "b", "c"]]


def oversized(paths: list[Path], root: Path = ROOT) -> list[str]:
    """'path: N lines' per module over the limit, 'path:line name(): N lines' per function."""
    found = []
    for path in paths:
        rel = str(path.relative_to(root))
        text = path.read_text()
        if len(text.splitlines()) > MAX_MODULE_LINES:
            found.append(f"{rel}: {len(text.splitlines())} lines")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES and (rel, node.name) not in SIZE_EXEMPT | SIZE_DUE:
                    found.append(f"{rel}:{node.lineno} {node.name}(): {n} lines")
    return found


def test_module_and_function_sizes():
    assert oversized(source_files(*SOURCE_DIRS)) == []


def test_the_size_check_can_fail(tmp_path):
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "big.py").write_text(f"def f():\n{body}\n")
    (tmp_path / "long.py").write_text("x = 1\n" * (MAX_MODULE_LINES + 1))
    assert oversized([tmp_path / "big.py", tmp_path / "long.py"], tmp_path) == [
        f"big.py:1 f(): {MAX_FUNCTION_LINES + 1} lines", f"long.py: {MAX_MODULE_LINES + 1} lines"]


# ------------------------------------------------------------------ docs that stand on their own
TEXT_SUFFIXES = {".py", ".md", ".json", ".toml"}
# A cited ID and the start of the entry that defines it: a row of docs/design.md's requirement
# tables (S*), a bold entry of docs/design.md (B-*) or of docs/decisions.md (D-*).
ID_PATTERNS = {
    r"\bS(\d{1,2})\b": lambda m: rf"\| S{m.group(1)} \|",
    r"\b(B-[A-Z]+)\b": lambda m: rf"\*\*{m.group(1)}\b",
    r"\b(D-[A-Z]+-\d+)\b": lambda m: rf"\*\*{m.group(1)}\b",
}
# Names of files that live outside the repository, which no text may point to.
OUTSIDE = ("SPEC.md", "shared/", "_notes.md", "task_audit.md", "peers.md")


def project_texts() -> list[Path]:
    skip = {".git", ".venv", "__pycache__", ".ruff_cache", ".pytest_cache"}
    return sorted(p for p in ROOT.rglob("*") if p.suffix in TEXT_SUFFIXES and p.is_file()
                  and not skip & set(p.relative_to(ROOT).parts))


def unresolved_ids(texts: list[Path], design: str, decisions: str,
                   root: Path = ROOT) -> list[str]:
    """'path: ID' for each cited ID without its entry in `design` / `decisions`."""
    import re

    found = []
    for path in texts:
        text = path.read_text(errors="replace")
        for pattern, entry in ID_PATTERNS.items():
            for m in re.finditer(pattern, text):
                target = decisions if m.group(0).startswith("D-") else design
                if not re.search(entry(m), target):
                    found.append(f"{path.relative_to(root)}: {m.group(0)}")
    return sorted(set(found))


def test_every_cited_id_resolves():
    design = (ROOT / "docs" / "design.md").read_text()
    decisions = (ROOT / "docs" / "decisions.md").read_text()
    this = Path(__file__).resolve()  # its own examples below are made up
    texts = [p for p in project_texts() if p != this]
    assert unresolved_ids(texts, design, decisions) == []


def test_the_id_check_can_fail(tmp_path):
    (tmp_path / "x.md").write_text("cites S12, S99, B-CTRL, B-NONE and D-CAL-1, D-CAL-9")
    design, decisions = "| S12 | ...\n- **B-CTRL (controller).**", "- **D-CAL-1, S10**"
    got = unresolved_ids([tmp_path / "x.md"], design, decisions, tmp_path)
    assert [g.split(": ")[1] for g in got] == ["B-NONE", "D-CAL-9", "S99"]


def test_nothing_points_outside_the_repository():
    this = Path(__file__).resolve()
    bad = [f"{p.relative_to(ROOT)}: {name}" for p in project_texts() if p != this
           for name in OUTSIDE if name in p.read_text(errors="replace")]
    assert bad == []


def percent_conversions(paths: list[Path], root: Path = ROOT) -> list[str]:
    """'path: text' for each %-conversion in the docstring of a module that runs absl's app:
    absl formats that docstring as the --help text, so '80 % success' prints a file path."""
    import re

    found = []
    for path in paths:
        text = path.read_text()
        if "app.run" not in text and "run_app" not in text:
            continue
        doc = ast.get_docstring(ast.parse(text), clean=False) or ""
        found += [f"{path.relative_to(root)}: {m.group(0)!r}"
                  for m in re.finditer(r"%[ #0+-]*[diouxXeEfFgGcrsa]", doc)]
    return found


def test_help_texts_have_no_percent_conversion():
    assert percent_conversions(source_files(*SOURCE_DIRS)) == []


def test_the_percent_check_can_fail(tmp_path):
    (tmp_path / "cli.py").write_text('"""Reaches 80 % success."""\nfrom absl import app\napp.run\n')
    assert percent_conversions([tmp_path / "cli.py"], tmp_path) == ["cli.py: '% s'"]
