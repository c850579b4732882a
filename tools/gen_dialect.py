#!/usr/bin/env python3
"""Generate the project's MAVLink codec ``cpf_guidance/link/cpfmav.py`` from ``cpf.xml``.

mavgen resolves ``<include>`` relative to the including XML file, so this tool copies
``cpf.xml`` into a temporary directory together with every XML it includes, transitively
(ardupilotmega.xml, common.xml, standard.xml, minimal.xml and the vendor files
ardupilotmega.xml includes), taken from the *installed* pymavlink, and runs mavgen there
(Python3, wire protocol 2.0). It never calls ``mavutil.set_dialect`` and writes nothing
into the pymavlink package.

The generated file starts with one line recording the sha256 of cpf.xml and the pymavlink
version used, so a test can tell "cpf.xml changed, regenerate" from "pymavlink changed".

Usage::

    python tools/gen_dialect.py            # (re)write cpf_guidance/link/cpfmav.py
    python tools/gen_dialect.py --check    # exit 1 if the committed codec is out of date
    python tools/gen_dialect.py --output X.py
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DIALECT_XML = ROOT / "cpf_guidance" / "link" / "dialect" / "cpf.xml"
OUTPUT_PY = ROOT / "cpf_guidance" / "link" / "cpfmav.py"
HEADER_PREFIX = "# cpf-guidance generated codec:"
HEADER_RE = re.compile(
    r"^# cpf-guidance generated codec: cpf\.xml sha256=(?P<sha>[0-9a-f]{64}) "
    r"pymavlink=(?P<version>\S+)$"
)


def installed_definitions_dir() -> Path:
    """Directory of the installed pymavlink's MAVLink 2 XML definitions."""
    import pymavlink.dialects.v20 as v20

    return Path(v20.__file__).resolve().parent


def pymavlink_version() -> str:
    import pymavlink

    return pymavlink.__version__


def xml_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _includes(path: Path) -> list[str]:
    root = ET.parse(path).getroot()
    return [el.text.strip() for el in root.findall("include") if el.text]


def copy_with_includes(xml: Path, definitions: Path, dest: Path) -> None:
    """Copy ``xml`` into ``dest`` and every file it includes (transitively) from ``definitions``."""
    shutil.copyfile(xml, dest / xml.name)
    pending = list(_includes(xml))
    seen: set[str] = set()
    while pending:
        name = pending.pop()
        if name in seen:
            continue
        seen.add(name)
        src = definitions / name
        if not src.is_file():
            raise FileNotFoundError(f"{xml.name} includes {name}, not found in {definitions}")
        shutil.copyfile(src, dest / name)
        pending.extend(_includes(src))


def generate_source(xml: Path = DIALECT_XML) -> str:
    """Return the text of the generated codec for ``xml`` (nothing is written in the project)."""
    from pymavlink.generator import mavgen

    with tempfile.TemporaryDirectory(prefix="cpf_gen_") as tmp:
        tmpdir = Path(tmp)
        copy_with_includes(xml, installed_definitions_dir(), tmpdir)
        out = tmpdir / "cpfmav.py"
        opts = mavgen.Opts(str(out), wire_protocol="2.0", language="Python3", validate=True)
        # mavgen prints progress on stdout; keep the tool's own output readable.
        saved = sys.stdout
        sys.stdout = open(os.devnull, "w")
        try:
            ok = mavgen.mavgen(opts, [str(tmpdir / xml.name)])
        finally:
            sys.stdout.close()
            sys.stdout = saved
        if ok is False:
            raise RuntimeError("mavgen failed")
        body = out.read_text()
    header = f"{HEADER_PREFIX} cpf.xml sha256={xml_sha256(xml)} pymavlink={pymavlink_version()}\n"
    return header + body


def parse_header(source: str) -> tuple[str, str] | None:
    """(cpf.xml sha256, pymavlink version) recorded on the first line, or None."""
    m = HEADER_RE.match(source.split("\n", 1)[0])
    return (m["sha"], m["version"]) if m else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--output", type=Path, default=OUTPUT_PY)
    ap.add_argument("--xml", type=Path, default=DIALECT_XML)
    ap.add_argument("--check", action="store_true", help="compare, write nothing")
    args = ap.parse_args(argv)
    source = generate_source(args.xml)
    if args.check:
        current = args.output.read_text() if args.output.exists() else ""
        if current != source:
            print(f"{args.output} is out of date: run tools/gen_dialect.py", file=sys.stderr)
            return 1
        print(f"{args.output} is up to date")
        return 0
    args.output.write_text(source)
    print(f"wrote {args.output} ({len(source)} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
