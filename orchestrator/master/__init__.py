"""The co-simulation master: FMU instances, settings, sessions, schedules, runs, recording.

Modules
-------
``instance``        :class:`FmuComponent`: one FMU instance through fmpy, by variable name
``settings``        :class:`MasterSettings` from the SSD's master annotation; :func:`load_scenario`
``session``         :class:`Session`: the instances of one run, wiring, parameters, events, recorder
``schedules``       where the communication points are (:class:`StagedAscentSchedule`, :class:`FixedStepSchedule`)
``graph``           the Gauss-Seidel stepping order from the connection graph (rule for cycles)
``run``             the run frame; :func:`run_gauss_seidel` (the scenario's schedule), :func:`run_jacobi`
``fixed``           :func:`run_fixed`: any system on the fixed schedule (:func:`plan_fixed`: step, stop, order)
``result``          :class:`RunResult` (summary.json), terminal values, the run's plot
``recorder``        CSV written as it happens, summary.json, provenance hashes, trajectory plots
``fmpy_reference``  fmpy's own ``simulate_ssp``, for reference
``errors``          :class:`MasterError` (cannot start), :class:`StepFailure` (failed during a run)
"""
from orchestrator.master.errors import MasterError, StepFailure
from orchestrator.master.instance import FmuComponent
from orchestrator.master.result import RunResult
from orchestrator.master.graph import step_order
from orchestrator.master.fixed import DEFAULT_STEPS, FixedPlan, plan_fixed, run_fixed
from orchestrator.master.run import DEFAULT_STOP_TIME_S, run_gauss_seidel, run_jacobi
from orchestrator.master.schedules import (MIN_STEP_S, FixedStepSchedule, ScheduleError, StagedAscentSchedule, Step,
                                           fixed_times, jacobi_times, stage1_times, stage2_step)
from orchestrator.master.session import Session
from orchestrator.master.settings import (MASTER_ANNOTATION_TYPE, MASTER_NS, Event, MasterSettings, Scenario,
                                          check_settings, load_scenario, parse_settings, settings_of)

__all__ = ["DEFAULT_STEPS", "DEFAULT_STOP_TIME_S", "FixedPlan", "fixed_times", "plan_fixed", "run_fixed", "step_order", "Event", "FixedStepSchedule", "FmuComponent", "MASTER_ANNOTATION_TYPE", "MASTER_NS",
           "MIN_STEP_S", "MasterError", "MasterSettings", "RunResult", "Scenario", "ScheduleError", "Session",
           "StagedAscentSchedule", "Step", "StepFailure", "check_settings", "jacobi_times", "load_scenario",
           "parse_settings", "run_gauss_seidel", "run_jacobi", "settings_of", "stage1_times",
           "stage2_step"]
