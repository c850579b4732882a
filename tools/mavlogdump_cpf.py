#!/usr/bin/env python3
"""pymavlink's mavlogdump with the project's dialect (CPF_* messages decoded by name).

mavlogdump takes ``--dialect NAME`` and imports ``pymavlink.dialects.v20.NAME``; when that
module does not exist, pymavlink generates it *into its own package*. This wrapper instead
registers the committed codec ``cpf_guidance.wire.cpfmav`` under that name for this process
only, then runs mavlogdump unchanged with ``--dialect cpfmav``. Every other option is
mavlogdump's own::

    python tools/mavlogdump_cpf.py run/link1.tlog
    python tools/mavlogdump_cpf.py --types CPF_EVENT --format csv run/coord.tlog
"""

from __future__ import annotations

import os
import runpy
import sys
from pathlib import Path


def main(argv: list[str] | None = None) -> None:
    args = list(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("MAVLINK20", "1")
    try:
        from cpf_guidance.wire import cpfmav
    except ImportError:  # run from a checkout without installing
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
        from cpf_guidance.wire import cpfmav
    import pymavlink.dialects.v20 as v20

    sys.modules["pymavlink.dialects.v20.cpfmav"] = cpfmav
    v20.cpfmav = cpfmav
    if "--dialect" not in args:
        args = ["--dialect", "cpfmav", *args]
    sys.argv = ["mavlogdump.py", *args]
    runpy.run_module("pymavlink.tools.mavlogdump", run_name="__main__")


if __name__ == "__main__":
    main()
