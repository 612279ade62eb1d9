"""Where a campaign invocation spends its time: wall and CPU time per phase, in the parent process.

The campaign summary's ``this_invocation.phases`` lists, in order, each phase of the invocation
(``startup``: interpreter start and imports up to the command, ``checks``, ``store``, ``prefixes``,
``cluster``, ``runs``, ``close``, ``summary``, ``plots``) with its wall time and this process's CPU
time (the dask scheduler and client threads of an embedded cluster included), s. Workers report
their own time per run (``campaign_timing`` of each stored run).
"""
from __future__ import annotations

import os
import time
from typing import Optional


def process_age_s() -> float:
    """Seconds since this process started (Linux: its start in /proc/<pid>/stat, read by
    :func:`orchestrator.master.runtemp._start_ticks`, against /proc/uptime; else NaN)."""
    from orchestrator.master.runtemp import _start_ticks

    try:
        start_ticks = float(_start_ticks(os.getpid()) or "nan")
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        return max(uptime - start_ticks / os.sysconf("SC_CLK_TCK"), 0.0)
    except (OSError, ValueError, IndexError):
        return float("nan")


class PhaseClock:
    """Wall and CPU time of consecutive phases (``mark(name)`` ends the phase ``name``).

    Parameters
    ----------
    startup : bool
        Record the time from the process start to now as the first phase, ``startup``
        (the interpreter start and the imports, wall; CPU time of the process so far).
    """

    def __init__(self, startup: bool = False) -> None:
        self.phases: list[dict] = []
        self._wall = time.perf_counter()
        self._cpu = time.process_time()
        if startup:
            age = process_age_s()
            if age == age:  # not NaN
                self.phases.append({"phase": "startup", "wall_s": age, "cpu_s": self._cpu})

    def mark(self, name: str) -> float:
        """End the phase ``name`` (it started at the previous mark); return its wall time, s."""
        w, c = time.perf_counter(), time.process_time()
        wall = w - self._wall
        self.phases.append({"phase": name, "wall_s": wall, "cpu_s": c - self._cpu})
        self._wall, self._cpu = w, c
        return wall

    def total(self, key: str = "wall_s", names: Optional[set] = None) -> float:
        """Sum of ``key`` over the phases (or over those named in ``names``)."""
        return sum(p[key] for p in self.phases if names is None or p["phase"] in names)
