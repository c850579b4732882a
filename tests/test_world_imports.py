"""The stand-in world and the companion core are sans-IO: no module they import, directly or
through other cpf_guidance modules (any import statement, function-level ones included),
imports socket, select, selectors, time, threading, subprocess or asyncio.

One exception, checked to stay what it is: the generated MAVLink dialect
(``cpf_guidance.wire.cpfmav``, pymavlink's generator output) imports ``time`` for one
statistic, ``MAVLink.startup_time = time.time()``, which nothing in cpf_guidance reads.
"""

import ast
import functools
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
FORBIDDEN = {"socket", "select", "selectors", "time", "threading", "subprocess", "asyncio"}
#: module → the forbidden imports allowed there (see the module docstring)
EXEMPT = {"cpf_guidance.wire.cpfmav": {"time"}}


def _module_file(name: str) -> pathlib.Path | None:
    """The source file of a cpf_guidance module (None: not a module, e.g. a class name)."""
    base = ROOT.joinpath(*name.split("."))
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    return None


@functools.cache
def _tree(path: pathlib.Path) -> ast.Module:
    """The parsed source of ``path``, once per test process (the dialect alone is 2.3 MB,
    about a second to parse)."""
    return ast.parse(path.read_text(encoding="utf-8"))


@functools.cache
def _imports(name: str, path: pathlib.Path) -> tuple[str, ...]:
    """Every module name an import statement of ``path`` (module ``name``) names, with
    ``from X import y`` also giving X.y (y may be a submodule)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Import):
            out.extend(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1])
                mod = f"{base}.{node.module}" if node.module else base
            else:
                mod = node.module or ""
            out.append(mod)
            out.extend(f"{mod}.{a.name}" for a in node.names)
    return tuple(out)


def forbidden_imports(root: str) -> dict[str, list[str]]:
    """cpf_guidance module → the forbidden modules it imports, over everything ``root``
    reaches through cpf_guidance modules."""
    seen, todo, bad = set(), [root], {}
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        path = _module_file(name)
        if path is None:
            continue
        for mod in _imports(name, path):
            top = mod.split(".")[0]
            if top in FORBIDDEN and mod not in EXEMPT.get(name, ()):
                bad.setdefault(name, []).append(mod)
            elif top == "cpf_guidance":
                parts = mod.split(".")
                todo.extend(".".join(parts[:i]) for i in range(2, len(parts) + 1))
    return bad


@pytest.mark.parametrize("module", ["cpf_guidance.standin.world", "cpf_guidance.companion.core"])
def test_sans_io_modules_reach_no_socket_select_time_threading_subprocess(module):
    assert _module_file(module) is not None
    assert forbidden_imports(module) == {}


def test_the_dialect_reads_the_clock_only_for_its_startup_statistic():
    tree = _tree(_module_file("cpf_guidance.wire.cpfmav"))
    uses = [node for node in ast.walk(tree) if isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name) and node.value.id == "time"]
    assert [ast.unparse(u) for u in uses] == ["time.time"]
    assigned = [node for node in ast.walk(tree) if isinstance(node, ast.Assign)
                and ast.unparse(node.value) == "time.time()"]
    assert [ast.unparse(a.targets[0]) for a in assigned] == ["self.startup_time"]
    src = "\n".join(p.read_text(encoding="utf-8") for p in (ROOT / "cpf_guidance").rglob("*.py")
                    if p.name != "cpfmav.py")
    assert "startup_time" not in src


def test_the_walk_finds_what_it_should():
    # the process modules do use sockets and clocks: the walk must see it
    assert "time" in forbidden_imports("cpf_guidance.standin.process").get(
        "cpf_guidance.standin.process", [])
    # and it follows cpf_guidance imports: the companion process reaches select through
    # itself, the stand-in world reaches the endpoint
    assert "cpf_guidance.companion.process" in forbidden_imports(
        "cpf_guidance.companion.process")
    reached = set()
    name = "cpf_guidance.standin.world"
    for mod in _imports(name, _module_file(name)):
        reached.add(mod)
    assert "cpf_guidance.standin.endpoint" in reached
