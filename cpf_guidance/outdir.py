"""Output folders named on the command line (``--out``, ``--log-dir``, ``--tlog-dir``).

Checked before anything runs, so that a bad folder is a one-line error (exit 2) and never a
traceback after minutes of simulation:

- the path must not be a file, nor lie under one;
- the folder must be creatable and writable (tried for real: a temporary folder is made
  and removed, since permission bits do not tell for root or a read-only mount);
- a run folder given again (``cpf simulate`` / ``cpf sitl``) is reused: the files a run
  writes (:data:`RUN_FOLDER_FILES`, and in ``plots/``, ``logs/`` and ``tlogs/`` the kinds of
  file the run puts there) are deleted first, so no file of an earlier run ever sits beside
  new results; anything else in it is kept. A non-empty folder that is not a run folder (no
  ``summary.json``, and files a run does not write) is refused: nothing of the user's is
  ever deleted or mixed with a run's files.
"""

from __future__ import annotations

import errno
import os
import tempfile
from pathlib import Path

from cpf_guidance.errors import InputError

__all__ = ["RUN_FOLDER_FILES", "check_writable_folder", "prepare_run_folder",
           "refuse_foreign_campaign_folder"]

#: The files a run writes at the top of its folder (session/runfolder.py, session/sitl.py).
RUN_FOLDER_FILES = frozenset({"summary.json", "mission.yaml", "timeseries.csv", "events.csv",
                              "session_mission.yaml", "session.key"})
#: The sub-folders a run writes, and the kinds of file it puts in each.
RUN_FOLDER_DIRS = {"plots": ("*.png",), "logs": ("*.rec", "*.json", "*.stderr", "*.tmp"),
                   "tlogs": ("*.tlog",)}


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_writable_folder(path: str | os.PathLike[str], option: str = "--out", *,
                          create: bool = True) -> Path:
    """``path`` as a folder this process can write: created (with its parents) when
    ``create``, else only checked (nothing is left behind). Raises :class:`InputError`
    naming ``option`` and the path."""
    p = Path(path).expanduser()
    label = f"{option} {path}"
    if p.exists() and not p.is_dir():
        raise InputError(f"{label}: exists and is not a folder")
    existing = p
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise InputError(f"{label}: {existing} is a file, not a folder")
    try:
        if create:
            p.mkdir(parents=True, exist_ok=True)
        os.rmdir(tempfile.mkdtemp(prefix=".cpf-write-test-", dir=p if create else existing))
    except OSError as exc:
        raise InputError(f"{label}: cannot write there: {_why(exc)}") from None
    return p


def _listed(names: list[str]) -> str:
    """The first names of a folder's entries, for a message ("a, b, c, ...")."""
    return ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")


def refuse_foreign_campaign_folder(path: str | os.PathLike[str], option: str = "--out") -> None:
    """A campaign writes into a new or empty folder, or resumes in its own (it holds
    ``campaign.json``); a folder of other files is refused (:class:`InputError` naming what
    it holds), never written."""
    p = Path(path).expanduser()
    if not p.is_dir() or (p / "campaign.json").exists():
        return
    held = sorted(e.name for e in p.iterdir())
    if held:
        raise InputError(f"{option} {path}: not empty and not a campaign folder (no "
                         f"campaign.json; it holds {_listed(held)}): give a new or empty "
                         f"folder, or this campaign's own to resume it")


def prepare_run_folder(path: str | os.PathLike[str], option: str = "--out") -> Path:
    """A run folder ready for a new run's files (see the module): checked, created, and
    cleared of an earlier run's files. Raises :class:`InputError`."""
    p = check_writable_folder(path, option, create=True)
    entries = {e.name for e in p.iterdir()}
    ours = {n for n in entries if n in RUN_FOLDER_FILES or n in RUN_FOLDER_DIRS}
    foreign = sorted(entries - ours)
    if foreign and "summary.json" not in entries:
        raise InputError(f"{option} {path}: the folder is not empty and is not a run folder "
                         f"(it holds {_listed(foreign)}); give a new or empty folder")
    try:
        for name in ours:
            entry = p / name
            if name in RUN_FOLDER_DIRS and entry.is_dir():
                for pattern in RUN_FOLDER_DIRS[name]:
                    for f in entry.glob(pattern):
                        if f.is_file() or f.is_symlink():
                            f.unlink()
                try:
                    entry.rmdir()  # gone if nothing else was in it
                except OSError as exc:
                    if exc.errno not in (errno.ENOTEMPTY, errno.EEXIST):
                        raise
            elif entry.is_file() or entry.is_symlink():
                entry.unlink()
    except OSError as exc:
        raise InputError(f"{option} {path}: cannot clear the earlier run's files: "
                         f"{_why(exc)}") from None
    return p
