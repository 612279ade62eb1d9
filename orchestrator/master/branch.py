"""What-if branches from one flight: fly to T once, save every FMU's state, fly each branch from there.

``python -m orchestrator run SCENARIO --branch-at T --branch 'guidance.h_f_ft=496080' --branch ...``
(report chapter 9: retargeting and abort studies). The Gauss-Seidel master
flies the scenario to the first communication point at or after ``T``
(``prefix/trajectory.csv``), takes every FMU's state (``fmi2GetFMUstate``: the
FMUs declare ``canGetAndSetFMUstate``) and the master's own (time, schedule,
counters, events applied), and then, for each branch, restores all of it,
sets the branch's values and flies on to the cut-off: ``branch_<i>/`` gets the
rows from T on (``trajectory.csv``) and its ``summary.json`` (with the branch's
changes and the branch time). A branch may change inputs and tunable
parameters only (FMI 2.0 forbids setting a fixed parameter after
initialization); anything else is refused before the flight starts, naming
the variable and its variability. ``branches.json`` lists every branch with
its outcome.
"""
from __future__ import annotations

import copy
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from orchestrator.master import recorder as rec
from orchestrator.master.errors import MasterError, StepFailure
from orchestrator.master.result import RunResult, judge, provenance
from orchestrator.master.run import LoopPoint, _gauss_seidel_loop
from orchestrator.master.session import Session
from orchestrator.master.settings import MasterSettings, settings_of
from orchestrator.ssp import SystemStructure


def check_branch(model_descriptions: Mapping[str, Any], branch: Mapping[str, Mapping[str, Any]]) -> None:
    """Raise MasterError unless every ``component.variable`` of ``branch`` is an input or tunable parameter."""
    for comp, values in branch.items():
        if comp not in model_descriptions:
            raise MasterError(f"--branch: no component {comp!r} (components: {sorted(model_descriptions)})")
        variables = {v.name: v for v in model_descriptions[comp].modelVariables}
        for name in values:
            v = variables.get(name)
            if v is None:
                raise MasterError(f"--branch: component {comp!r} has no variable {name!r}")
            if not (v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")):
                raise MasterError(f"--branch: {comp}.{name} is a {v.variability} {v.causality}; a branch can set "
                                  "only inputs and tunable parameters after initialization (FMI 2.0)")


@dataclass
class SavedPoint:
    """The master's own state where a prefix paused (beside the FMUs' states).

    Attributes
    ----------
    point : LoopPoint
        Time, schedule and status counters of the paused loop.
    values : dict
        ``component -> {output: value}`` read at the pause.
    events_done : int
        Scenario events applied so far.
    staging_time_s : float
        The plant's staging time (the schedule's stage boundary), s.
    """

    point: LoopPoint
    values: dict
    events_done: int
    staging_time_s: float


def fly_prefix(session: Session, prefix: RunResult, start: float, branch_at_s: float,
               overrides: Mapping[str, Mapping[str, Any]] = {}) -> SavedPoint:  # noqa: B006
    """Initialize ``session`` (its recorder: the prefix CSV), fly to the first communication point
    at or after ``branch_at_s`` and return the master's state there (the FMUs' states are the caller's).

    Raises
    ------
    MasterError
        The flight reached the cut-off before ``branch_at_s``.
    StepFailure
        The prefix failed.
    """
    session.bind_roles()  # plant, controller (main's Session binds them explicitly)
    session.open_recorder()
    session.initialize(start, overrides)
    prefix.staging_time_s = session.plant.get(session.settings.stage_time_parameter)
    session.record(start)
    point = _gauss_seidel_loop(session, prefix, start, pause_at_s=branch_at_s)
    prefix.rows = session.recorder.rows
    session.recorder.close()
    if point is None:
        raise MasterError(f"the flight reached the cut-off at t = {prefix.final_time_s!r} s, before the "
                          f"branch time {branch_at_s!r} s")
    return SavedPoint(point, {n: dict(c.values) for n, c in session.components.items()}, session.events_done,
                      prefix.staging_time_s)


def fly_branch(session: Session, saved: SavedPoint, changes: Mapping[str, Mapping[str, Any]], r: RunResult,
               start: float, label: str, write_csv: bool = True) -> RunResult:
    """Fly one branch on ``session`` whose FMUs the caller has set to the prefix's states.

    Restores the master's state (``saved``), opens the recorder in ``session.out_dir`` (rows from
    the branch time on), sets ``changes`` (inputs and tunable parameters, already checked) and flies
    to the cut-off; ``r`` gets the outcome (status ``ok``/``missed_target``/``failed``/``timeout``),
    as a straight run would. ``write_csv`` False: the rows are counted, not written (as
    :func:`~orchestrator.master.run.run_gauss_seidel`'s).
    """
    from orchestrator.master.run import TIMEOUT_KINDS

    for n, c in session.components.items():
        c.values = dict(saved.values[n])
    session.events_done = saved.events_done
    r.staging_time_s = saved.staging_time_s
    session.open_recorder(write_csv=write_csv)
    point = copy.deepcopy(saved.point)
    try:
        for comp, vals in changes.items():
            for name, value in vals.items():
                session.components[comp].set(name, value)
                r.notes.append(f"{label} at t = {point.t_s!r} s: {comp}.{name} = {value!r}")
        session.record(point.t_s)
        _gauss_seidel_loop(session, r, start, resume=point)
        r.status = "ok"
        judge(r, session)  # the verdict, as for a straight run (missed_target when outside tolerance)
    except StepFailure as f:
        r.status = "timeout" if f.kind in TIMEOUT_KINDS else "failed"
        r.failure = {"component": f.component, "variable": f.variable, "time_s": f.time_s,
                     "kind": f.kind, "message": str(f)}
        r.message = str(f)
    r.rows = session.recorder.rows
    session.recorder.close()
    r.abandoned = session.abandoned
    return r


def run_branches(structure: SystemStructure, model_descriptions: Mapping[str, Any], out_dir: Path, *,
                 branch_at_s: float, branches: Sequence[Mapping[str, Mapping[str, Any]]],
                 settings: Optional[MasterSettings] = None,
                 overrides: Mapping[str, Mapping[str, Any]] = {}) -> list[RunResult]:  # noqa: B006
    """Fly to ``branch_at_s`` once, then every branch from the saved state (module docstring).

    Parameters
    ----------
    branches : sequence of ``component -> {variable: value}``
        Typed values (:func:`orchestrator.ssp.check_overrides`).

    Returns
    -------
    list of RunResult
        One per branch (each also in ``out_dir/branch_<i>/summary.json``).

    Raises
    ------
    MasterError
        A branch that changes something other than an input or a tunable
        parameter, or a scenario that ends before ``branch_at_s``.
    """
    for b in branches:
        check_branch(model_descriptions, b)
    settings = settings if settings is not None else settings_of(structure, model_descriptions)
    out_dir = Path(out_dir)
    start = structure.start_time_s if structure.start_time_s is not None else 0.0
    prefix = RunResult(master="gauss-seidel")
    prefix.scenario, prefix.fmus, prefix.versions = provenance(structure, settings)
    results: list[RunResult] = []
    wall0 = time.perf_counter()
    with Session(structure, model_descriptions, out_dir / "prefix", settings) as session:
        saved_point = fly_prefix(session, prefix, start, branch_at_s, overrides)
        point = saved_point.point
        saved = {n: c.get_state() for n, c in session.components.items()}
        prefix_wall = time.perf_counter() - wall0
        for i, branch in enumerate(branches):
            t0 = time.perf_counter()
            r = RunResult(master="gauss-seidel")
            r.scenario, r.fmus, r.versions = dict(prefix.scenario), prefix.fmus, prefix.versions
            r.scenario["branch"] = {"index": i, "at_s": point.t_s, "requested_at_s": branch_at_s,
                                    "changes": {c: dict(v) for c, v in branch.items()},
                                    "prefix_csv": str(out_dir / "prefix" / "trajectory.csv"),
                                    "prefix_wall_time_s": prefix_wall}
            bdir = out_dir / f"branch_{i}"
            bdir.mkdir(parents=True, exist_ok=True)
            r.files = {"csv": str(bdir / "trajectory.csv"), "summary": str(bdir / "summary.json")}
            for n, c in session.components.items():
                c.set_state(saved[n])
            session.out_dir = bdir
            fly_branch(session, saved_point, branch, r, start, f"branch {i}")
            r.wall_time_s = time.perf_counter() - t0
            rec.write_summary(bdir / "summary.json", r.summary())
            results.append(r)
        for n, state in saved.items():
            session.components[n].free_state(state)
    (out_dir / "branches.json").write_text(json.dumps(
        [{"branch": r.scenario["branch"], "status": r.status, "final_time_s": r.final_time_s,
          "final_weight_lb": r.final_weight_lb, "terminal_error": r.terminal_error} for r in results],
        indent=1, default=str))
    return results
