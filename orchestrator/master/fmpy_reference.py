"""fmpy's own ``simulate_ssp`` on an ``.ssp`` archive, for reference.

It is a fixed-step loop where every component steps and only then are
connections applied (one-step delay, like Jacobi), it records only connector
values, runs to a fixed stop time (no cut-off detection) and ignores the SSD's
parameter bindings (fmpy 0.3.32 applies only the ``parameter_set`` argument),
so the FMUs run on their start values.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np


def run_fmpy_ssp(ssp_file: Path, start_time_s: float, stop_time_s: float, step_size_s: float = 0.5) -> dict:
    """fmpy's ``simulate_ssp`` on an archive; the last row's connector values and the wall time.

    Returns
    -------
    dict
        ``status`` ("ok"/"failed"), ``message``, ``columns``, ``last`` (name ->
        value at the last point), ``rows``, ``wall_time_s``. fmpy raises on any
        FMU error; that becomes ``failed`` with the message.
    """
    from fmpy.ssp.simulation import simulate_ssp

    t0 = time.perf_counter()
    try:
        res = simulate_ssp(str(ssp_file), start_time=start_time_s, stop_time=stop_time_s, step_size=step_size_s)
    except Exception as exc:  # noqa: BLE001 -- fmpy raises plain Exceptions
        return {"status": "failed", "message": f"{type(exc).__name__}: {exc}", "columns": [], "last": {},
                "rows": 0, "wall_time_s": time.perf_counter() - t0}
    names = list(res.dtype.names)
    last = {n: (float(res[n][-1]) if np.issubdtype(res[n].dtype, np.number) else res[n][-1]) for n in names}
    return {"status": "ok", "message": f"{len(res)} rows to t = {last['time']!r} s", "columns": names,
            "last": last, "rows": int(len(res)), "wall_time_s": time.perf_counter() - t0}
