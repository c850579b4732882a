"""The guidance core imports numpy and the standard library only (no sockets, no pymavlink,
no jsbsim, no asyncio), and nothing outside cpf_guidance.core."""

import ast
import pathlib
import sys

CORE = pathlib.Path(__file__).resolve().parents[2] / "cpf_guidance" / "core"
FORBIDDEN = {"socket", "asyncio", "selectors", "pymavlink", "jsbsim", "threading", "time",
             "subprocess", "multiprocessing", "random"}


def imported_modules(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module


def test_core_imports_only_numpy_and_the_standard_library():
    files = sorted(CORE.glob("*.py"))
    assert len(files) >= 6
    bad = []
    for f in files:
        for mod in imported_modules(f):
            top = mod.split(".")[0]
            if top in FORBIDDEN:
                bad.append(f"{f.name}: {mod}")
            elif top == "cpf_guidance":
                if not mod.startswith("cpf_guidance.core"):
                    bad.append(f"{f.name}: {mod} (outside the core)")
            elif top not in sys.stdlib_module_names and top != "numpy":
                bad.append(f"{f.name}: {mod} (third party)")
    assert bad == []


def test_the_check_itself_catches_a_socket_import(tmp_path):
    f = tmp_path / "x.py"
    f.write_text("import socket\nfrom pymavlink import mavutil\n")
    assert list(imported_modules(f)) == ["socket", "pymavlink"]
