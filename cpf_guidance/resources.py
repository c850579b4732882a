"""Where the package's data files live.

Every lookup of a data file (JSBSim aircraft, systems, airframe metadata) goes through the
functions here, so that packaging the data differently (into a wheel, a zip) changes this
module only.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["aircraft_root"]


def aircraft_root() -> Path:
    """The project's ``aircraft/`` folder: JSBSim models, ``systems/`` and airframe metadata.

    Returns
    -------
    pathlib.Path
        Absolute path of the folder (in a repository checkout: ``<repo>/aircraft``).
    """
    return Path(__file__).resolve().parents[1] / "aircraft"
