"""The package's layers: each part imports only the parts below it (every import statement,
function-level ones included), so a companion computer's install never reaches the
simulator, and no import is placed inside a function to dodge a cycle."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "cpf_guidance"

#: shared plumbing at the top of the package, importable by every part
SHARED = {"errors", "problems", "resources", "seeding", "runtime", "results", "records",
          "process_results"}
#: part → the parts it may import (besides itself and SHARED)
ALLOWED = {
    "core": set(),
    "wire": {"core"},
    "mission": {"core", "wire"},
    "vehicles": {"core", "wire", "mission"},
    "companion": {"core", "wire", "mission"},
    "standin": {"core", "wire", "mission", "vehicles"},
    "session": {"core", "wire", "mission", "vehicles", "companion", "standin"},
    "campaign": {"core", "wire", "mission", "vehicles", "session", "argtypes", "outdir"},
}
#: shared modules may import only these parts
SHARED_ALLOWED = {"core"}
#: imports kept inside a function on purpose, each for a dependency's weight, never a cycle
LAZY_ON_PURPOSE = {
    ("vehicles/teams.py", "cpf_guidance.vehicles.jsbsim_team"),  # jsbsim: the [sim] extra
    ("session/runfolder.py", "cpf_guidance.session.report"),  # matplotlib, only for plots
}


def _part(module: str) -> str:
    return module.split(".")[1]


@functools.cache
def _imports(path: Path) -> tuple[tuple[str, bool], ...]:
    """(module imported, inside a function?) for every cpf_guidance import in ``path``
    (read once per test process: the three tests below walk the same files)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = []
    nested: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            nested.update(id(n) for n in ast.walk(node) if n is not node)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] if node.module != "cpf_guidance" else [
                f"cpf_guidance.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out.extend((name, id(node) in nested) for name in names
                   if name.startswith("cpf_guidance."))
    return tuple(out)


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.name == "cpfmav.py":
            continue
        yield rel, path


def test_every_part_imports_only_the_parts_below_it():
    wrong = []
    for rel, path in _modules():
        own = rel.parts[0] if len(rel.parts) > 1 else rel.stem
        if own in ALLOWED:
            allowed = ALLOWED[own] | SHARED | {own}
        elif own in SHARED:
            allowed = SHARED_ALLOWED | SHARED
        else:  # the command line and its helpers sit on top
            continue
        for name, _ in _imports(path):
            if _part(name) not in allowed:
                wrong.append(f"{rel} imports {name}")
    assert not wrong, "\n".join(wrong)


def test_no_import_inside_a_function_but_the_ones_kept_lazy_on_purpose():
    nested = []
    for rel, path in _modules():
        if rel.as_posix() in ("cli.py", "campaign/cli.py"):  # a command loads what it runs
            continue
        for name, inside in _imports(path):
            if inside and (rel.as_posix(), name) not in LAZY_ON_PURPOSE:
                nested.append(f"{rel}: {name}")
    assert not nested, "\n".join(nested)


def test_the_walk_sees_imports():
    """The two checks above read real import statements (a walk that found none would pass
    them vacuously)."""
    found = {name for _, path in _modules() for name, _ in _imports(path)}
    assert "cpf_guidance.core.agent" in found and "cpf_guidance.wire.codec" in found
    lazy = {(rel.as_posix(), n) for rel, path in _modules() for n, inside in _imports(path)
            if inside}
    assert LAZY_ON_PURPOSE <= lazy
