"""The fixed schedule for any flat system: startTime to stopTime at a constant step (ssp/README.md).

:func:`plan_fixed` decides the step, the stop time and the stepping order
(:func:`orchestrator.master.graph.step_order`); :func:`run_fixed` runs it in the frame of
:mod:`orchestrator.master.run` (Gauss-Seidel along the order, or Jacobi).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional

from orchestrator.master.errors import MasterError
from orchestrator.master.graph import step_order
from orchestrator.master.result import RunResult
from orchestrator.master.run import _run
from orchestrator.master.schedules import FixedStepSchedule
from orchestrator.master.session import Session
from orchestrator.master.settings import MasterSettings, settings_of
from orchestrator.ssp import SystemStructure


#: Communication steps of the fixed schedule when neither --step-size, the annotation's
#: stepSize nor the FMUs' DefaultExperiment stepSize gives one.
DEFAULT_STEPS = 500


@dataclass(frozen=True)
class FixedPlan:
    """How a fixed-schedule run goes: stepping order, algorithm, step and stop time (s), where they came from."""

    order: tuple[str, ...]
    algorithm: str
    step_size_s: float
    stop_time_s: float
    step_source: str


def plan_fixed(structure: SystemStructure, model_descriptions: Mapping[str, Any], settings: MasterSettings, *,
               step_size_s: Optional[float] = None, stop_time_s: Optional[float] = None,
               algorithm: Optional[str] = None) -> FixedPlan:
    """The plan of a fixed-schedule run (see ssp/README.md for the rules).

    Step size: ``step_size_s`` (``--step-size``), else the annotation's ``stepSize``, else the
    smallest DefaultExperiment ``stepSize`` of the FMUs, else (stop - start) / :data:`DEFAULT_STEPS`.
    Stop time: ``stop_time_s`` (``--stop-time``), else the SSD's DefaultExperiment stopTime.

    Raises
    ------
    MasterError
        No stop time, a stop time not after the start, a bad step or order.
    """
    start = structure.start_time_s if structure.start_time_s is not None else 0.0
    stop = stop_time_s if stop_time_s is not None else structure.stop_time_s
    if stop is None:
        raise MasterError(f"{structure.display}: <ssd:DefaultExperiment> has no stopTime: the fixed schedule "
                          "runs from startTime to stopTime (give --stop-time, or stopTime in the SSD)")
    if not (math.isfinite(stop) and stop > start):
        raise MasterError(f"{structure.display}: stop time {stop!r} s is not after the start time {start!r} s")
    algorithm = algorithm or settings.algorithm
    if algorithm not in ("gauss-seidel", "jacobi"):
        raise MasterError(f"algorithm {algorithm!r}: expected gauss-seidel or jacobi")
    if step_size_s is not None:
        h, source = float(step_size_s), "--step-size"
    elif settings.step_size_s is not None:
        h, source = settings.step_size_s, "the master annotation's stepSize"
    else:
        fmu_steps = [float(md.defaultExperiment.stepSize) for md in model_descriptions.values()
                     if getattr(md, "defaultExperiment", None) is not None and md.defaultExperiment.stepSize]
        if fmu_steps:
            h, source = min(fmu_steps), "the smallest DefaultExperiment stepSize of the FMUs"
        else:
            h, source = (stop - start) / DEFAULT_STEPS, f"(stopTime - startTime) / {DEFAULT_STEPS}"
    if not (math.isfinite(h) and h > 0.0):
        raise MasterError(f"step size {h!r} s (from {source}): expected a finite step > 0")
    names = [c.name for c in structure.components]
    edges = [(c.start_element, c.end_element) for c in structure.connections]
    try:
        order = step_order(names, edges, settings.order)
    except ValueError as exc:
        raise MasterError(f"{structure.display}: <m:MasterSettings order>: {exc}") from None
    return FixedPlan(tuple(order), algorithm, h, float(stop), source)


def run_fixed(structure: SystemStructure, model_descriptions: Mapping[str, Any], out_dir: Path, *,
              settings: Optional[MasterSettings] = None, step_size_s: Optional[float] = None,
              stop_time_s: Optional[float] = None, algorithm: Optional[str] = None,
              overrides: Mapping[str, Mapping[str, Any]] = {},  # noqa: B006
              plot: bool = True, limits: Optional[Any] = None) -> RunResult:
    """Run any flat system on the fixed schedule: startTime to stopTime at a constant step.

    Gauss-Seidel: at each communication point, the components in the order of
    :func:`orchestrator.master.graph.step_order` each get their connected inputs (the current
    outputs: those of components earlier in the order are already at t_k+1) and step from t_k
    to t_k+1. Jacobi: every component gets the outputs of t_k and all step. Inputs are
    propagated along the order at initialization. The run ends at the stop time (status ``ok``).

    Parameters
    ----------
    structure, model_descriptions, out_dir, settings, overrides, plot
        As for :func:`run_gauss_seidel`.
    step_size_s, stop_time_s, algorithm : optional
        Override the plan (:func:`plan_fixed`).

    Returns
    -------
    RunResult
    """
    settings = settings if settings is not None else settings_of(structure, model_descriptions)
    plan = plan_fixed(structure, model_descriptions, settings, step_size_s=step_size_s, stop_time_s=stop_time_s,
                      algorithm=algorithm)

    def loop(session: Session, result: RunResult, t0: float) -> None:
        comps = [session.components[n] for n in plan.order]
        schedule = FixedStepSchedule(t0, plan.step_size_s, plan.stop_time_s)
        result.steps = {"fixed": 0}
        result.notes.append(f"fixed schedule: {plan.algorithm}, step {plan.step_size_s!r} s (from "
                            f"{plan.step_source}) to {plan.stop_time_s!r} s; order {', '.join(plan.order)}")
        t = t0
        while not schedule.done:
            step = schedule.next_step(t)
            session.apply_events(t, result)
            if plan.algorithm == "jacobi":
                snapshot = {n: dict(c.values) for n, c in session.components.items()}
                for comp in comps:
                    session.set_inputs(comp, snapshot, t)
                for comp in comps:
                    session.step_component(comp, t, step.dt_s)
            else:
                for comp in comps:
                    session.set_inputs(comp, t=t)
                    session.step_component(comp, t, step.dt_s)
            t = step.t_next_s
            result.steps["fixed"] += 1
            session.record(t)
        result.final_time_s = t
        result.message = f"reached the stop time t = {t!r} s after {result.steps['fixed']} steps"

    return _run(structure, model_descriptions, out_dir, settings, overrides, plot, plan.algorithm, loop, plan,
                limits=limits)
