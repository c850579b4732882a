"""Where the package's data files live.

Every lookup of a data file (JSBSim aircraft, systems, airframe metadata, the shipped
missions and campaigns) goes through the functions here. In a repository checkout (and an
editable install) they are the top-level folders; a wheel carries copies in
``cpf_guidance/_data/`` (see setup.py), which are looked at first.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["aircraft_root", "mission_configs_root", "campaigns_root", "data_root"]

_PACKAGE = Path(__file__).resolve().parent


def data_root(name: str) -> Path:
    """The folder ``name`` (aircraft, mission_configs, campaigns) of the installed data."""
    shipped = _PACKAGE / "_data" / name
    if shipped.is_dir():
        return shipped
    return _PACKAGE.parent / name


def aircraft_root() -> Path:
    """The project's ``aircraft/`` folder: JSBSim models, ``systems/`` and airframe metadata."""
    return data_root("aircraft")


def mission_configs_root() -> Path:
    """The shipped missions (``mission_configs/``), ``default.yaml`` among them."""
    return data_root("mission_configs")


def campaigns_root() -> Path:
    """The shipped campaign files (``campaigns/``)."""
    return data_root("campaigns")
