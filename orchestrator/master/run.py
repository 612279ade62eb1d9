"""The masters: fixed-step Gauss-Seidel (staged-ascent schedule) and Jacobi, sharing one run loop frame.

Gauss-Seidel, one communication step from t_k to t_k+1 = t_k + dt_k
(dt_k from :class:`~orchestrator.master.schedules.StagedAscentSchedule`):

1. the plant's outputs at t_k are at hand (read after its last step);
2. each controller (every component but the plant, in SSD order) gets its
   connected inputs (SSP connections, unit-converted), does
   ``doStep(t_k, dt_k)`` -- its outputs hold over [t_k, t_k+1] -- and its
   outputs are read;
3. the plant gets its inputs from them and does ``doStep(t_k, dt_k)``;
4. the row of t_k+1 (time and all outputs of all FMUs) is recorded.

So the controller sees the state at t_k, with no one-step delay. In a row, a
controller's outputs are those held over the step that *ends* at that row's
time; the first row (t_0) holds their values after initialization.

Step sizes: the staged-ascent schedule with the plant's staging time (its
``t_stage_s`` parameter) and the controller's latest ``t_f_pred_s`` output
(computed in the previous step; at the first stage-2 step, the latest
available). The plant cuts its engine when V reaches its cut-off velocity; the
run ends at the first communication point where the plant reports
``burning`` = false.

Jacobi (:func:`run_jacobi`): a constant step (default 0.5 s); at each
communication point every FMU gets the outputs of the *previous* point (a
snapshot taken before anyone steps) and all step from t_k to t_k + dt. So the
plant flies each step with the alpha computed from the state one step earlier
(a one-step delay), and nothing is aligned with staging or cut-off: the plant
must handle both inside its steps. The run ends at the first point where the
plant reports ``burning`` = false; it fails at ``stop_time_s`` (default: the
scenario's stopTime, else 600 s). Same recording and summary as the
Gauss-Seidel master (``master`` = ``"jacobi"``; ``steps.stage1`` are the steps
that end at or before staging, ``steps.stage2`` the others).

Failures (an FMI call that returns discard/error/fatal, an exception, a NaN
output) stop the run cleanly: the rows so far stay on disk, the summary says
``failed`` with the component, the variable, the time and the FMU's last log
message. ``summary.json`` says ``running`` from the first moment (a previous
summary and plot are removed first) and is replaced atomically at the end.
Limits (:class:`~orchestrator.master.stopping.RunLimits`): a wall-time limit and a
per-doStep wall-clock limit (status ``timeout``; a hung doStep is abandoned,
no further FMI call is made), and a stop request (SIGTERM/SIGINT from the
command line) honoured between steps (status ``failed``, kind ``terminated`` /
``interrupted``). A result file that cannot be written (full disk) fails the
run with kind ``io``, naming the file. A staged run that reaches its cut-off is
judged: terminal errors against the tolerances (``missed_target`` if outside).

Terminal values are taken at the cut-off: time from the plant's
``cutoff_time_out_s``, weight, h, V, gamma from the plant's cut-off-state
outputs if it has them (role ``cutoff_state_outputs``, default
``*_at_cutoff_*``), else the plant's outputs at the end of the cut-off
step, which include a coast of ``coast_after_cutoff_s`` after the cut-off;
``terminal_state_source`` in the summary says which.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

from orchestrator.master import recorder as rec
from orchestrator.master.errors import MasterError, StepFailure
from orchestrator.master.result import (RunResult, _status_counts, finish_terminal, judge, plot_outputs, plot_run,
                                        provenance)
from orchestrator.master.schedules import FixedStepSchedule, ScheduleError, StagedAscentSchedule
from orchestrator.master.session import Session
from orchestrator.master.settings import MasterSettings, settings_of
from orchestrator.master.stopping import RunLimits
from orchestrator.master.verdict import not_judged
from orchestrator.ssp import SystemStructure

#: Give-up time of the Jacobi master when the scenario has no stopTime, s.
DEFAULT_STOP_TIME_S = 600.0


def run_gauss_seidel(structure: SystemStructure, model_descriptions: Mapping[str, Any], out_dir: Path, *,
                     settings: Optional[MasterSettings] = None,
                     overrides: Mapping[str, Mapping[str, Any]] = {},  # noqa: B006
                     plot: bool = True, limits: Optional[RunLimits] = None,
                     components: Optional[Mapping[str, Any]] = None, write_csv: bool = True) -> RunResult:
    """Run a scenario with the fixed-step Gauss-Seidel master (module docstring).

    Parameters
    ----------
    structure, model_descriptions
        From :func:`orchestrator.ssp.read_scenario`.
    out_dir : Path
        Gets ``trajectory.csv``, ``summary.json`` and ``trajectories.png``.
    settings : MasterSettings, optional
        Default: the scenario's (:func:`~orchestrator.master.settings.settings_of`).
    overrides : dict, optional
        ``component -> {variable: value}`` applied after the parameter bindings.
    plot : bool, optional
        Write the PNG.
    limits : RunLimits, optional
        Wall-time and per-step limits, an outside stop request (orchestrator/master/stopping.py).
    components : dict, optional
        ``name -> FmuComponent``: instances the caller made or reset (a campaign worker's reused
        ones, :class:`~orchestrator.master.session.Session`); left allocated at the end. Staged
        schedule only (a fixed-schedule scenario makes its own).
    write_csv : bool, optional
        False: no ``trajectory.csv`` (and no plot): the rows are counted, the peak dynamic pressure
        followed, nothing formatted or written but ``summary.json`` -- a run whose rows nobody keeps
        (a campaign's scratch run). Staged schedule only.

    Returns
    -------
    RunResult
        Also written to ``out_dir/summary.json`` (``running`` from the start, replaced at the
        end; any previous summary is removed first). Status ``ok``, ``missed_target``
        (terminal errors outside the tolerances, :func:`~orchestrator.master.result.judge`),
        ``timeout`` or ``failed``. Never raises for a failure
        during the run (status ``failed``); raises :class:`MasterError` or
        :class:`~orchestrator.ssp.SSPError` if the run cannot start.
    """
    settings = settings if settings is not None else settings_of(structure, model_descriptions)
    if settings.schedule == "fixed":
        from orchestrator.master.fixed import run_fixed

        return run_fixed(structure, model_descriptions, out_dir, settings=settings, overrides=overrides, plot=plot,
                         limits=limits)
    return _run(structure, model_descriptions, out_dir, settings, overrides, plot,
                "gauss-seidel", _gauss_seidel_loop, limits=limits, components=components, write_csv=write_csv)


#: Failure kinds that make the status ``timeout`` (rows kept).
TIMEOUT_KINDS = ("wall_timeout", "step_timeout")


def _begin(out_dir: Path, result: RunResult) -> Path:
    """Mark ``out_dir`` as holding a running run: the previous summary and plot removed, a ``running`` summary."""
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        for stale in ("summary.json", "trajectories.png"):
            (out_dir / stale).unlink(missing_ok=True)
    except OSError as exc:
        raise rec.OutputError(exc.errno, f"cannot use the output folder {out_dir}: {exc.strerror or exc}") from None
    result.status = "running"
    result.message = (f"running since {time.strftime('%Y-%m-%dT%H:%M:%SZ', time.gmtime(result.started_at_unix_s))} "
                      f"in process {result.pid}; a summary that stays 'running' belongs to a run that was killed")
    return rec.write_summary(out_dir / "summary.json", result.summary())


def _end(out_dir: Path, result: RunResult, wall0: float, failure: dict) -> None:
    """Replace the ``running`` summary of a run that could not start by a ``failed`` one (never raises)."""
    result.status, result.failure, result.message = "failed", failure, failure["message"]
    result.verdict = not_judged("not judged: the run could not start")
    result.wall_time_s = time.perf_counter() - wall0
    try:
        rec.write_summary(out_dir / "summary.json", result.summary())
    except rec.OutputError:
        _unlink(out_dir / "summary.json")


def _unlink(path: Path) -> None:
    try:
        path.unlink(missing_ok=True)
    except OSError:
        pass


def _run(structure, model_descriptions, out_dir, settings, overrides, plot, master_name, loop,
         fixed: Optional[Any] = None, limits: Optional[RunLimits] = None,
         components: Optional[Mapping[str, Any]] = None, write_csv: bool = True) -> RunResult:
    """The run frame shared by every schedule: session, recorder, initialization, the ``loop``,
    failures, timings, plot and summary.json. ``fixed``: the :class:`~orchestrator.master.fixed.FixedPlan`
    of a fixed-schedule run (no roles; inputs propagated at initialization), None for the staged ones."""
    wall0 = time.perf_counter()
    out_dir = Path(out_dir)
    limits = limits if limits is not None else RunLimits()
    result = RunResult(master=master_name)
    result.scenario, result.fmus, result.versions = provenance(structure, settings)
    result.files = {"csv": str(out_dir / "trajectory.csv"), "summary": str(out_dir / "summary.json")}
    if not write_csv:  # the rows counted only (run_gauss_seidel's write_csv)
        del result.files["csv"]
        plot = False
    _begin(out_dir, result)
    limits.start()
    start = structure.start_time_s if structure.start_time_s is not None else 0.0
    interrupted: Optional[BaseException] = None
    try:
        session_cm = Session(structure, model_descriptions, out_dir, settings, components=components)
    except BaseException as exc:  # cannot start (an FMU that does not instantiate): say so, re-raise
        _end(out_dir, result, wall0, {"component": None, "variable": None, "time_s": None, "kind": "configuration",
                                      "message": f"{type(exc).__name__}: {exc}"})
        raise
    with session_cm as session:
        session.limits = limits
        session.caller = limits.caller()
        if fixed is None:
            try:
                session.bind_roles()  # MasterError: the run cannot start
            except BaseException as exc:
                _end(out_dir, result, wall0, {"component": None, "variable": None, "time_s": None,
                                              "kind": "configuration", "message": f"{type(exc).__name__}: {exc}"})
                raise
        try:
            session.open_recorder(write_csv=write_csv)
            if fixed is None:
                session.initialize(start, overrides)
            else:
                result.scenario["step_order"] = list(fixed.order)
                session.initialize(start, overrides, order=fixed.order)
            result.scenario["parameters_applied"] = session.applied
            rec.write_summary(out_dir / "summary.json", result.summary())  # still running, with the parameters
            st = settings.start_time_parameter
            if fixed is not None:
                pass
            elif st in session.plant.variables:
                t0_plant = session.plant.get(st)
                if abs(t0_plant - start) > 1e-9:
                    raise StepFailure(session.plant.name, start, f"the experiment starts at {start!r} s but the "
                                      f"plant's {st} = {t0_plant!r} s", st, kind="configuration")
            if fixed is None:
                result.staging_time_s = session.plant.get(settings.stage_time_parameter)
            session.record(start)
            t_loop, c_loop = time.perf_counter(), time.process_time()
            result.setup_time_s = t_loop - wall0
            try:
                loop(session, result, start)
            finally:
                result.loop_time_s = time.perf_counter() - t_loop
                result.loop_cpu_time_s = time.process_time() - c_loop
            for ev in settings.events[session.events_done:]:
                result.notes.append(f"event at {ev.time_s!r} s not applied: the run ended before it "
                                    f"({ev.component}.{ev.variable} = {ev.value!r})")
            result.status = "ok"
            if fixed is None:
                judge(result, session)
            else:
                result.verdict = not_judged("not judged: the fixed schedule has no targets")
        except StepFailure as f:
            result.status = "timeout" if f.kind in TIMEOUT_KINDS else "failed"
            result.failure = {"component": f.component, "variable": f.variable, "time_s": f.time_s,
                              "kind": f.kind, "message": str(f)}
            result.message = str(f)
        except rec.OutputError as exc:
            result.status = "failed"
            result.failure = {"component": None, "variable": None, "time_s": None, "kind": "io",
                              "message": str(exc)}
            result.message = str(exc)
        except KeyboardInterrupt as exc:  # a SIGINT without (or past) the CLI's handler
            interrupted = exc
            result.status = "failed"
            result.failure = {"component": None, "variable": None, "time_s": None, "kind": "interrupted",
                              "message": "interrupted (KeyboardInterrupt)"}
            result.message = "interrupted (KeyboardInterrupt)"
        except Exception as exc:  # noqa: BLE001 -- keep what was done, report the rest
            result.status = "failed"
            result.failure = {"component": None, "variable": None, "time_s": None, "kind": "exception",
                              "message": f"{type(exc).__name__}: {exc}"}
            result.message = f"master failed: {type(exc).__name__}: {exc}"
        if result.verdict is None:
            result.verdict = not_judged(f"not judged: no cut-off (status {result.status})")
        result.rows = session.recorder.rows if session.recorder is not None else 0
        result.step_time_s = {n: c.step_time_s for n, c in session.components.items()}
        if session.plant is not None:
            result.guidance_time_s = sum(c.step_time_s for c in session.controllers)
            result.plant_time_s = session.plant.step_time_s
        if session.fatal:
            result.notes.append("an FMU returned fmi2Fatal: as FMI 2.0 prescribes, no further FMI function was "
                                "called on any instance (not even terminate/freeInstance); the instances are "
                                "left allocated (freeing a pythonfmu 0.7.0 instance after fmi2Fatal corrupts "
                                "the process's memory)")
        if session.abandoned:
            result.notes.append("a doStep did not return in time and was abandoned: no further FMI function was "
                                "called on any instance; the instances are left allocated and the call may still "
                                "run in its thread (a command-line run exits without waiting for it)")
        result.abandoned = session.abandoned
        if session.recorder is not None:
            session.recorder.close()
        if plot and result.rows >= 2 and (result.failure or {}).get("kind") != "io":
            try:
                png = plot_run(result, session, out_dir / "trajectories.png") if fixed is None else \
                    plot_outputs(result, session, out_dir / "trajectories.png")
                if png is not None:
                    result.files["plot"] = str(png)
            except Exception as exc:  # noqa: BLE001 -- a plot must not hide the run's outcome
                result.notes.append(f"plot failed: {type(exc).__name__}: {exc}")
    result.wall_time_s = time.perf_counter() - wall0
    try:
        rec.write_summary(out_dir / "summary.json", result.summary())
    except rec.OutputError:
        _unlink(out_dir / "summary.json")  # no 'running' summary may outlive the run
        raise
    if interrupted is not None:
        raise interrupted
    return result


@dataclass
class LoopPoint:
    """Where a paused Gauss-Seidel loop stands (to resume it, e.g. from a saved FMU state)."""

    t_s: float
    schedule: StagedAscentSchedule
    counts: dict


def _gauss_seidel_loop(session: Session, result: RunResult, t0: float, *, pause_at_s: Optional[float] = None,
                       resume: Optional[LoopPoint] = None) -> Optional[LoopPoint]:
    """The Gauss-Seidel loop from ``t0`` (or from ``resume``) to the cut-off.

    With ``pause_at_s``: stop at the first communication point at or after it
    (before stepping on) and return where the loop stands; None when the run
    reached the cut-off.
    """
    s = session.settings
    plant = session.plant
    ctrl = session.controller
    burning = s.burning_output
    if resume is None:
        counts: dict[str, int] = {}
        schedule = StagedAscentSchedule(t0, result.staging_time_s, s.steps_stage1, s.steps_stage2,
                                        s.max_extra_steps, prediction_label=f"{ctrl.name}.{s.tf_pred_output}",
                                        notes=result.notes)
        t = t0
    else:
        counts, schedule, t = resume.counts, resume.schedule, resume.t_s
        schedule.notes = result.notes
    result.controller_status_counts = counts
    result.steps = schedule.steps
    if not plant.values[burning]:
        raise StepFailure(plant.name, t, f"the plant reports {burning} = false at the start", burning,
                          kind="configuration")
    while True:
        if pause_at_s is not None and t >= pause_at_s - 1e-9:
            return LoopPoint(t, schedule, counts)
        try:
            step = schedule.next_step(t, ctrl.values[s.tf_pred_output])
        except ScheduleError as exc:
            who, var = (ctrl.name, s.tf_pred_output) if exc.role == "controller" else \
                (plant.name, burning if exc.kind == "no-cutoff" else None)
            raise StepFailure(who, t, str(exc), var, kind=exc.kind) from None
        session.apply_events(t, result)
        for comp in session.controllers:
            session.set_inputs(comp, t=t)
            session.step_component(comp, t, step.dt_s)
        _status_counts(session, counts)
        session.set_inputs(plant, t=t)
        prev_plant, prev_t = dict(plant.values), t
        session.step_component(plant, t, step.dt_s)
        t = step.t_next_s
        session.record(t)
        if not plant.values[burning]:
            break
    finish_terminal(result, session, prev_plant, prev_t, t)
    n = result.steps
    if step.phase == "stage1":
        result.message = f"engine cut-off at t = {result.final_time_s:.6f} s in stage 1"
    elif step.phase == "stage2":
        result.message = (f"engine cut-off at t = {result.final_time_s:.6f} s after "
                          f"{n['stage1']} + {n['stage2']} steps")
    else:
        result.notes.append(f"{n['extra']} extra step(s) of {step.dt_s!r} s after the planned ones "
                            "(the engine still burned)")
        result.message = (f"engine cut-off at t = {result.final_time_s:.6f} s after "
                          f"{n['stage1']} + {n['stage2']} + {n['extra']} (extra) steps")
    return None


def run_jacobi(structure: SystemStructure, model_descriptions: Mapping[str, Any], out_dir: Path, *,
               step_size_s: float = 0.5, stop_time_s: Optional[float] = None,
               settings: Optional[MasterSettings] = None,
               overrides: Mapping[str, Mapping[str, Any]] = {},  # noqa: B006
               plot: bool = True, limits: Optional[RunLimits] = None) -> RunResult:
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
        As for :func:`run_gauss_seidel`.

    Returns
    -------
    RunResult
    """
    settings = settings if settings is not None else settings_of(structure, model_descriptions)
    if not (math.isfinite(step_size_s) and step_size_s > 0.0):
        raise ValueError(f"step_size_s = {step_size_s!r}: expected > 0")
    if settings.events:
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
        schedule = FixedStepSchedule(t0, step_size_s, stop, clip_to_stop=False)
        while not schedule.done:
            t_next = schedule.next_step(t).t_next_s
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

    return _run(structure, model_descriptions, out_dir, settings, overrides, plot,
                "jacobi", loop, limits=limits)
