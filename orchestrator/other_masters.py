"""Other masters, to check that the FMUs behave under plain fixed-step co-simulation.

:func:`run_jacobi`
    A constant step (default 0.5 s) in Jacobi order: at each communication
    point every FMU gets the outputs of the *previous* point (a snapshot taken
    before anyone steps) and all step from t_k to t_k + dt. So the plant flies
    each step with the alpha computed from the state one step earlier (a
    one-step delay), and nothing is aligned with staging or cut-off: the plant
    must handle both inside its steps. The run ends at the first point where
    the plant reports ``burning`` = false; it fails at ``stop_time_s``
    (default: the scenario's stopTime, else 600 s). Same recording and summary
    as the Gauss-Seidel master (``master`` = ``"jacobi"``; ``steps.stage1`` are
    the steps that end at or before staging, ``steps.stage2`` the others).

:func:`run_fmpy_ssp`
    fmpy's own ``fmpy.ssp.simulation.simulate_ssp`` on an ``.ssp`` archive,
    for reference: it is a fixed-step loop where every component steps and
    only then are connections applied (one-step delay, like Jacobi), it records
    only connector values, runs to a fixed stop time (no cut-off detection) and
    ignores the SSD's parameter bindings (fmpy 0.3.32 applies only the
    ``parameter_set`` argument), so the FMUs run on their start values.
"""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from orchestrator.master import MasterError, RunResult, Session, StepFailure, _run, _status_counts, finish_terminal
from orchestrator.ssp import MasterSettings, SystemStructure

#: Give-up time of the Jacobi master when the scenario has no stopTime, s.
DEFAULT_STOP_TIME_S = 600.0


def jacobi_times(t0_s: float, step_s: float, stop_s: float) -> list[float]:
    """Communication points t_1, t_2, ... = t0 + k step up to the first one >= ``stop_s``."""
    n = int(math.ceil((stop_s - t0_s) / step_s - 1e-12))
    return [t0_s + k * step_s for k in range(1, max(n, 0) + 1)]


def run_jacobi(structure: SystemStructure, model_descriptions: Mapping[str, Any], out_dir: Path, *,
               step_size_s: float = 0.5, stop_time_s: Optional[float] = None,
               settings: Optional[MasterSettings] = None,
               overrides: Mapping[str, Mapping[str, Any]] = {},  # noqa: B006
               plot: bool = True, limits=None) -> RunResult:
    """Run a scenario with a constant step in Jacobi order (module docstring).

    Parameters
    ----------
    structure, model_descriptions
        From :func:`orchestrator.ssp.read_scenario`.
    out_dir : Path
        Gets ``trajectory.csv``, ``summary.json`` and ``trajectories.png``.
    step_size_s : float, optional
        Constant communication step, s (> 0).
    stop_time_s : float, optional
        Fail if the engine still burns at this time, s.
    settings, overrides, plot
        As for :func:`orchestrator.master.run_gauss_seidel`.

    Returns
    -------
    RunResult
    """
    if not (math.isfinite(step_size_s) and step_size_s > 0.0):
        raise ValueError(f"step_size_s = {step_size_s!r}: expected > 0")
    if (settings or structure.master).events:
        raise MasterError(f"{structure.display}: scenario events (retargeting) are applied by the "
                          "Gauss-Seidel master only, not by the Jacobi master")
    stop = stop_time_s if stop_time_s is not None else (
        structure.stop_time_s if structure.stop_time_s is not None else DEFAULT_STOP_TIME_S)

    def loop(session: Session, result: RunResult, t0: float) -> None:
        plant = session.plant
        burning = session.settings.burning_output
        order = [session.components[c.name] for c in structure.components]
        counts: dict[str, int] = {}
        result.controller_status_counts = counts
        result.notes.append(f"Jacobi master: constant step {step_size_s!r} s, every FMU stepped with the "
                            "outputs of the previous communication point")
        t = t0
        for t_next in jacobi_times(t0, step_size_s, stop):
            snapshot = {n: dict(c.values) for n, c in session.components.items()}
            for comp in order:
                session.set_inputs(comp, snapshot, t)
            for comp in order:
                session.step_component(comp, t, t_next - t)
            _status_counts(session, counts)
            key = "stage1" if t_next <= result.staging_time_s else "stage2"
            result.steps[key] += 1
            session.record(t_next)
            if not plant.values[burning]:
                finish_terminal(result, session, snapshot[plant.name], t, t_next)
                result.message = (f"engine cut-off at t = {result.final_time_s:.6f} s after "
                                  f"{result.steps['stage1'] + result.steps['stage2']} Jacobi steps of "
                                  f"{step_size_s!r} s")
                return
            t = t_next
        raise StepFailure(plant.name, t, f"the engine still burns at the stop time t = {t!r} s (Jacobi master, "
                          f"step {step_size_s!r} s)", burning, kind="no-cutoff")

    return _run(structure, model_descriptions, out_dir, settings or structure.master, overrides, plot,
                "jacobi", loop, limits)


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

    from orchestrator.master import pin_fmus_package

    pin_fmus_package()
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
