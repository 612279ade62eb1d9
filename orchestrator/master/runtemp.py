"""Temporary folders of runs that a later start can sweep when their process died.

A run's scratch folders (unpacked archives and FMUs) are removed when the run ends, also
on a failure, SIGINT or SIGTERM. A process killed with SIGKILL (or by a power cut) cannot
clean up; so every folder made here carries an owner file (process id and its start time)
and :func:`sweep_dead` -- called at the start of every run and campaign -- removes the
folders of our prefixes whose owner process no longer exists. Folders without an owner
file, or of a live process, are never touched.
"""
from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
from pathlib import Path
from typing import Optional

#: Prefixes of the folders made by the orchestrator (runs, sessions, campaign runs).
PREFIXES = ("orchestrator_", "campaign_run_")
#: The owner file inside each folder.
OWNER_FILE = ".orchestrator-owner.json"


def _start_ticks(pid: int) -> Optional[str]:
    """The start time of process ``pid`` (Linux: /proc/<pid>/stat field 22); '' if unknown; None if gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return None
    except OSError:
        stat = ""
    if stat:
        return stat.rpartition(")")[2].split()[19]
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except PermissionError:
        pass
    return ""


def make_temp_dir(prefix: str = "orchestrator_", root: Optional[Path] = None) -> Path:
    """A new temporary folder (``tempfile.mkdtemp``) with this process as its recorded owner."""
    path = Path(tempfile.mkdtemp(prefix=prefix, dir=root))
    owner = {"pid": os.getpid(), "start": _start_ticks(os.getpid()) or "", "host": socket.gethostname()}
    (path / OWNER_FILE).write_text(json.dumps(owner), encoding="utf-8")
    return path


def owner_alive(folder: Path) -> Optional[bool]:
    """Whether the folder's owner process runs (None: no readable owner file, or another host)."""
    try:
        owner = json.loads((Path(folder) / OWNER_FILE).read_text(encoding="utf-8"))
        pid, start, host = int(owner["pid"]), str(owner["start"]), str(owner["host"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if host != socket.gethostname():
        return None
    now = _start_ticks(pid)
    if now is None:
        return False
    return not (start and now and now != start)  # a reused pid has another start time


def sweep_dead(root: Optional[Path] = None) -> list[Path]:
    """Remove our prefixes' folders in ``root`` (default: the temp folder) whose owner died; return them."""
    root = Path(root or tempfile.gettempdir())
    removed = []
    try:
        entries = list(root.iterdir())
    except OSError:
        return removed
    for p in entries:
        if not p.name.startswith(PREFIXES) or not p.is_dir() or p.is_symlink():
            continue
        if owner_alive(p) is False:
            shutil.rmtree(p, ignore_errors=True)
            if not p.exists():
                removed.append(p)
    return removed
