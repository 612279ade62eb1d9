"""The fixed-step Gauss-Seidel co-simulation master on fmpy's ``FMU2Slave`` (DESIGN.md).

One communication step from t_k to t_k+1 = t_k + dt_k:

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

Step sizes: stage 1 from t_0 to the plant's staging time (its ``t_stage_s``
parameter) in ``steps_stage1`` equal steps (skipped when t_0 is at or after
staging); stage 2 in ``steps_stage2`` steps, each of
``(t_f_pred - t_k) / (steps left)`` with ``t_f_pred`` the controller's latest
``t_f_pred_s`` output (computed in the previous step; at the first stage-2
step, the latest available). The plant cuts its engine when V reaches its
cut-off velocity; the run ends at the first communication point where the plant
reports ``burning`` = false. While it still burns after the planned steps (or
when the prediction no longer lies ahead), the master continues with the last
step size for at most ``max_extra_steps`` steps, then fails.

Failures (an FMI call that returns discard/error/fatal, an exception, a NaN
output) stop the run cleanly: the rows so far stay on disk, the summary says
``failed`` with the component, the variable, the time and the FMU's last log
message.

Terminal values are taken at the cut-off: time from the plant's
``cutoff_time_out_s``, weight, h, V, gamma from the plant's cut-off-state
outputs if it has them (role ``cutoff_state_outputs``, default
``*_at_cutoff_*``), else the plant's outputs at the end of the cut-off
step, which include a coast of ``coast_after_cutoff_s`` after the cut-off (the
plant coasts to the end of the step; with stage-2 steps sized to end on the
predicted cut-off, that coast is short); ``terminal_state_source`` in the
summary says which.
"""
from __future__ import annotations

import math
import os
import shutil
import time
from ctypes import byref
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional

from orchestrator import recorder as rec
from orchestrator import runtemp
from orchestrator.stopping import RunLimits, StepAbandoned, StepCaller
from orchestrator.verdict import default_tolerances, describe_missed, not_judged, verdict
from orchestrator.ssp import (MasterSettings, SystemStructure, effective_parameters,
                              safe_extract)

#: Stage 2 step sizes below this are treated as "the prediction is not ahead", s.
MIN_STEP_S = 1e-9
_STATUS_LABEL = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


class MasterError(Exception):
    """A run cannot start (inconsistent scenario for this master); one line."""


class StepFailure(Exception):
    """A failure during the run: which component, variable and time."""

    def __init__(self, component: str, time_s: float, message: str, variable: Optional[str] = None,
                 kind: str = "error") -> None:
        self.component = component
        self.time_s = time_s
        self.variable = variable
        self.kind = kind
        super().__init__(message)


# ----------------------------------------------------------------------
# One FMU instance

class FmuComponent:
    """One co-simulation instance driven through fmpy's ``FMU2Slave``.

    Parameters
    ----------
    name : str
        Component (instance) name.
    fmu : Path
        The FMU file (unpacked with :func:`orchestrator.ssp.safe_extract`).
    model_description
        fmpy's model description of ``fmu``.
    workdir : Path
        Where to unpack it.
    log_sink : dict, optional
        ``instance name -> list of messages``, shared by the components of one
        run: pythonfmu 0.7.0 delivers every instance's log messages to the
        logger of the instance created last, so messages are routed by the
        instance name they carry, not by the callback that received them.

    Attributes
    ----------
    outputs : list
        The output variables (fmpy ``ModelVariable``), in model-description order.
    values : dict
        The latest output values read, by name.
    messages : list of (int, str, str)
        Log messages (fmi2Status, category, text) from the FMU.
    step_time_s : float
        Wall time spent in doStep, s.
    """

    def __init__(self, name: str, fmu: Path, model_description: Any, workdir: Path,
                 log_sink: Optional[dict[str, list[tuple[int, str, str]]]] = None) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        self.name = name
        self.fmu_path = Path(fmu)
        self.md = model_description
        self.variables = {v.name: v for v in model_description.modelVariables}
        self.outputs = [v for v in model_description.modelVariables if v.causality == "output"]
        self.values: dict[str, Any] = {}
        self._sink = {} if log_sink is None else log_sink
        self._sink.setdefault(name, [])
        self.step_time_s = 0.0
        self.steps = 0
        self._freed = False
        self._by_type: dict[str, list[Any]] = {}
        for v in self.outputs:
            self._by_type.setdefault(v.type, []).append(v)
        unzip = Path(workdir) / f"fmu_{name}"
        safe_extract(self.fmu_path, unzip)

        sink = self._sink

        def logger(component, instance, status, category, message):  # noqa: ARG001 (fmpy's signature)
            who = (instance or b"").decode("utf-8", "replace")
            sink.setdefault(who, []).append((int(status), (category or b"").decode("utf-8", "replace"),
                                             (message or b"").decode("utf-8", "replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._callbacks = cb  # keep the ctypes callbacks alive with the instance
        self._logger = logger
        self.slave = FMU2Slave(guid=model_description.guid, unzipDirectory=str(unzip),
                               modelIdentifier=model_description.coSimulation.modelIdentifier,
                               instanceName=name)
        self.slave.instantiate(callbacks=cb, loggingOn=True)

    @property
    def messages(self) -> list[tuple[int, str, str]]:
        """Log messages (fmi2Status, category, text) this instance sent."""
        return self._sink.setdefault(self.name, [])

    # -- values ---------------------------------------------------------
    def set(self, name: str, value: Any) -> None:
        """Set one variable by name, by its declared type."""
        v = self.variables[name]
        vr = [v.valueReference]
        if v.type == "Real":
            self.slave.setReal(vr, [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            self.slave.setInteger(vr, [int(value)])
        elif v.type == "Boolean":
            self.slave.setBoolean(vr, [bool(value)])
        elif v.type == "String":
            self.slave.setString(vr, [str(value)])
        else:
            raise TypeError(f"{self.name}.{name}: type {v.type} not supported")

    def get(self, name: str) -> Any:
        """Read one variable by name."""
        v = self.variables[name]
        vr = [v.valueReference]
        if v.type == "Real":
            return float(self.slave.getReal(vr)[0])
        if v.type in ("Integer", "Enumeration"):
            return int(self.slave.getInteger(vr)[0])
        if v.type == "Boolean":
            return bool(self.slave.getBoolean(vr)[0])
        s = self.slave.getString(vr)[0]
        return s.decode("utf-8") if isinstance(s, bytes) else s

    def read_outputs(self) -> dict[str, Any]:
        """Read every output (one FMI call per type) into :attr:`values`; return it."""
        for typ, vs in self._by_type.items():
            vrs = [v.valueReference for v in vs]
            if typ == "Real":
                got = [float(x) for x in self.slave.getReal(vrs)]
            elif typ in ("Integer", "Enumeration"):
                got = [int(x) for x in self.slave.getInteger(vrs)]
            elif typ == "Boolean":
                got = [bool(x) for x in self.slave.getBoolean(vrs)]
            else:
                got = [x.decode("utf-8") if isinstance(x, bytes) else x for x in self.slave.getString(vrs)]
            for v, x in zip(vs, got):
                self.values[v.name] = x
        return self.values

    def first_nan(self) -> Optional[str]:
        """Name of the first Real output that is NaN, or None."""
        for v in self._by_type.get("Real", ()):
            if math.isnan(self.values[v.name]):
                return v.name
        return None

    def last_error(self) -> str:
        """The FMU's last log message of status warning or worse (or its last message)."""
        for status, _, text in reversed(self.messages):
            if status >= 1:
                return text
        return self.messages[-1][2] if self.messages else ""

    # -- life cycle -----------------------------------------------------
    def do_step(self, t: float, dt: float) -> None:
        t0 = time.perf_counter()
        try:
            self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        finally:
            self.step_time_s += time.perf_counter() - t0
            self.steps += 1

    def free(self) -> None:
        """Terminate (if possible) and free the instance (idempotent; never raises)."""
        if self._freed:
            return
        self._freed = True
        try:
            self.slave.terminate()
        except Exception:  # noqa: BLE001 (terminate after a failed step may be refused)
            pass
        try:
            self.slave.freeInstance()
        except Exception:  # noqa: BLE001
            pass


def pin_fmus_package() -> Optional[str]:
    """Import the installed ``fmus`` package before any pythonfmu FMU is instantiated; return its folder.

    pythonfmu FMUs run in this process's interpreter and share ``sys.modules``.
    Each instantiation puts the FMU's extracted ``resources`` folder (holding a
    copy of ``fmus``) first on ``sys.path``; without this, the first FMU's copy
    would serve every FMU of every later run in the process, and would vanish
    when its run's scratch folder is removed. Pinning makes all FMUs use one
    copy, recorded in the summary (``fmus_package``). None if not installed
    (or if ``fmus`` resolves to a namespace folder, e.g. a folder of FMUs named
    ``fmus`` in the working directory: that is not imported).
    """
    import importlib
    import importlib.util
    import sys

    mod = sys.modules.get("fmus")
    if mod is None:
        spec = importlib.util.find_spec("fmus")
        if spec is None or spec.origin is None:  # not installed, or a namespace folder named fmus
            return None
        mod = importlib.import_module("fmus")
    origin = getattr(mod, "__file__", None)
    return str(Path(origin).resolve().parent) if origin else None


# ----------------------------------------------------------------------
# Result

@dataclass
class RunResult:
    """Outcome of one run (the content of summary.json, see :meth:`summary`).

    Attributes
    ----------
    status : str
        ``"ok"`` (the engine cut off) or ``"failed"``.
    message : str
        What happened, one line.
    final_time_s, final_weight_lb : float
        At the cut-off (NaN if the run failed before it).
    terminal_error : dict
        ``{h_ft, V_ft_s, gamma_deg}``: plant value at the cut-off minus the
        controller's target (None where no target is known).
    terminal_state : dict
        The plant's h, V, gamma at the cut-off.
    terminal_state_source : str
        ``"plant cut-off-state outputs"`` or ``"end of the cut-off step ..."``.
    coast_after_cutoff_s : float
        End of the cut-off step minus the cut-off time, s.
    steps : dict
        ``stage1``, ``stage2``, ``extra`` communication steps done.
    rows : int
        CSV data rows (communication points, t_0 included).
    wall_time_s, guidance_time_s, plant_time_s : float
        Wall time of the run, in the controllers' doStep, in the plant's doStep, s.
    setup_time_s, loop_time_s : float
        Wall time to the first recorded point (reading hashes, unpacking,
        instantiation, initialization) and of the stepping loop, s.
    failure : dict or None
        ``component``, ``variable``, ``time_s``, ``kind``, ``message`` of a failure.
    """

    status: str = "failed"
    message: str = ""
    master: str = "gauss-seidel"
    final_time_s: float = math.nan
    final_weight_lb: float = math.nan
    terminal_error: dict = field(default_factory=dict)
    terminal_state: dict = field(default_factory=dict)
    terminal_state_source: str = ""
    targets: dict = field(default_factory=dict)
    steps: dict = field(default_factory=lambda: {"stage1": 0, "stage2": 0, "extra": 0})
    rows: int = 0
    wall_time_s: float = 0.0
    guidance_time_s: float = 0.0
    plant_time_s: float = 0.0
    setup_time_s: float = math.nan
    loop_time_s: float = math.nan
    staging_time_s: float = math.nan
    coast_after_cutoff_s: float = math.nan
    controller_status_counts: dict = field(default_factory=dict)
    notes: list = field(default_factory=list)
    failure: Optional[dict] = None
    verdict: Optional[dict] = None
    abandoned: bool = False
    pid: int = field(default_factory=os.getpid)
    started_at_unix_s: float = field(default_factory=time.time)
    scenario: dict = field(default_factory=dict)
    fmus: dict = field(default_factory=dict)
    versions: dict = field(default_factory=dict)
    files: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The summary.json content."""
        return {
            "status": self.status, "message": self.message, "master": self.master,
            "final_time_s": self.final_time_s, "final_weight_lb": self.final_weight_lb,
            "terminal_error": self.terminal_error, "terminal_state": self.terminal_state,
            "terminal_state_source": self.terminal_state_source, "targets": self.targets,
            "steps": self.steps, "rows": self.rows, "wall_time_s": self.wall_time_s,
            "guidance_time_s": self.guidance_time_s, "plant_time_s": self.plant_time_s,
            "setup_time_s": self.setup_time_s, "loop_time_s": self.loop_time_s,
            "staging_time_s": self.staging_time_s, "coast_after_cutoff_s": self.coast_after_cutoff_s,
            "controller_status_counts": self.controller_status_counts, "notes": self.notes,
            "failure": self.failure, "verdict": self.verdict, "pid": self.pid,
            "started_at_unix_s": self.started_at_unix_s, "scenario": self.scenario, "fmus": self.fmus,
            "versions": self.versions, "files": self.files,
        }


# ----------------------------------------------------------------------
# Session: instantiate, parametrize, initialize, record, clean up (shared by the masters)

class Session:
    """The FMU instances of one run, their wiring and the recorder.

    Use as a context manager; :meth:`close` terminates and frees every
    instance and removes the scratch folder -- except after an fmi2Fatal
    (:attr:`fatal`), when no FMI function may be called on any instance (FMI
    2.0): then the instances are left allocated. (With pythonfmu 0.7.0,
    ``fmi2FreeInstance`` after a Python exception in ``do_step`` corrupts the
    host process's memory: a later garbage collection segfaults.)
    """

    def __init__(self, structure: SystemStructure, model_descriptions: Mapping[str, Any],
                 out_dir: Path, settings: MasterSettings) -> None:
        self.structure = structure
        self.settings = settings
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._tmp = str(runtemp.make_temp_dir("orchestrator_"))
        self.limits: Optional[RunLimits] = None
        self.caller = StepCaller()  # direct calls unless limits are set (run: session.caller = limits.caller())
        self.abandoned = False
        self.components: dict[str, FmuComponent] = {}
        self.recorder: Optional[rec.CsvRecorder] = None
        self.applied: dict[str, dict[str, Any]] = {}
        self.log_sink: dict[str, list[tuple[int, str, str]]] = {}
        self.fatal = False
        self.events_done = 0
        try:
            self._setup(structure, model_descriptions, settings)
        except Exception:
            self.close()
            raise

    def _setup(self, structure: SystemStructure, model_descriptions: Mapping[str, Any],
               settings: MasterSettings) -> None:
        self.fmus_package = pin_fmus_package()
        for c in structure.components:
            self.components[c.name] = FmuComponent(c.name, c.fmu, model_descriptions[c.name], Path(self._tmp),
                                                   self.log_sink)
        s = settings
        if s.plant not in self.components:
            raise MasterError(f"{structure.display}: plant {s.plant!r} is not a component")
        self.plant = self.components[s.plant]
        self.controllers = [self.components[c.name] for c in structure.components if c.name != s.plant]
        # Inputs of each component: (input name, source component, source output, factor, offset).
        self.wiring: dict[str, list[tuple[str, str, str, float, float]]] = {n: [] for n in self.components}
        for cn in structure.connections:
            self.wiring[cn.end_element].append((cn.end_connector, cn.start_element, cn.start_connector,
                                                cn.factor, cn.offset))
        # The controller whose t_f_pred sizes stage 2.
        if s.controller is not None:
            self.controller = self.components[s.controller]
        else:
            cands = [c for c in self.controllers if s.tf_pred_output in c.variables
                     and c.variables[s.tf_pred_output].causality == "output"]
            if len(cands) != 1:
                raise MasterError(f"{structure.display}: cannot tell the controller: "
                                  f"{len(cands)} components output {s.tf_pred_output!r}; "
                                  "name it in the MasterSettings annotation (controller=...)")
            self.controller = cands[0]
        self._require(self.controller, s.tf_pred_output, "output", "Real")
        self._require(self.plant, s.burning_output, "output", "Boolean")
        self._require(self.plant, s.stage_time_parameter, "parameter", "Real")
        self.columns: list[tuple[str, str]] = [(n, v.name) for n, comp in self.components.items()
                                               for v in comp.outputs]


    def _require(self, comp: FmuComponent, name: str, causality: str, typ: str) -> None:
        v = comp.variables.get(name)
        if v is None or v.causality != causality or v.type != typ:
            have = f"{v.causality} {v.type}" if v is not None else "no such variable"
            raise MasterError(f"{self.structure.display}: component {comp.name!r} needs a {typ} {causality} "
                              f"{name!r} for its role in the master ({have}); set the role name in the "
                              "MasterSettings annotation")

    # -- setup ------------------------------------------------------------
    def initialize(self, start_time_s: float, overrides: Mapping[str, Mapping[str, Any]] = {}) -> None:  # noqa: B006
        """setupExperiment, bound parameters (+ overrides), initialization; first outputs read."""
        for c in self.structure.components:
            comp = self.components[c.name]
            comp.slave.setupExperiment(startTime=start_time_s)
            params = {name: p.value for name, p in effective_parameters(c).items()}
            params.update(overrides.get(c.name, {}))
            for name, value in params.items():
                try:
                    comp.set(name, value)
                except Exception as exc:  # noqa: BLE001
                    raise StepFailure(c.name, start_time_s, f"setting parameter {c.name}.{name} = {value!r} "
                                      f"failed: {exc}; {comp.last_error()}", name) from None
            self.applied[c.name] = params
        for comp in self.components.values():
            try:
                comp.slave.enterInitializationMode()
                comp.slave.exitInitializationMode()
            except Exception as exc:  # noqa: BLE001
                raise StepFailure(comp.name, start_time_s, f"initialization of {comp.name!r} failed: {exc}; "
                                  f"FMU log: {comp.last_error()}", kind="initialization") from None
            comp.read_outputs()
        # A plant that refuses its own initialization logs an error but returns OK (pythonfmu):
        for comp in self.components.values():
            errs = [m for m in comp.messages if m[0] >= 3]
            if errs:
                raise StepFailure(comp.name, start_time_s, f"{comp.name!r} logged an error during "
                                  f"initialization: {errs[-1][2]}", kind="initialization")

    def open_recorder(self, csv_name: str = "trajectory.csv") -> None:
        units = {n: {v.name: v.unit for v in comp.outputs} for n, comp in self.components.items()}
        cols = [rec.column_name(n, var, units[n][var]) for n, var in self.columns]
        self.recorder = rec.CsvRecorder(self.out_dir / csv_name, cols)

    def record(self, t: float) -> None:
        """Record the row of ``t``; then stop (StepFailure) if a limit or a stop request says so."""
        self.recorder.record(t, [self.components[n].values[var] for n, var in self.columns])
        why = self.limits.check() if self.limits is not None else None
        if why is not None:
            raise StepFailure(self.plant.name, t, stop_message(why, t, self.limits, self.recorder.rows), kind=why)

    # -- stepping ---------------------------------------------------------
    def set_inputs(self, comp: FmuComponent, source: Optional[Mapping[str, Mapping[str, Any]]] = None,
                   t: float = math.nan) -> None:
        """Set ``comp``'s connected inputs from the current (or given snapshot of) outputs."""
        for inp, src_comp, src_var, factor, offset in self.wiring[comp.name]:
            values = source[src_comp] if source is not None else self.components[src_comp].values
            v = values[src_var]
            if isinstance(v, float):
                v = factor * v + offset
            try:
                comp.set(inp, v)
            except Exception as exc:  # noqa: BLE001
                raise StepFailure(comp.name, t, f"setting input {comp.name}.{inp} = {v!r} failed: {exc}; "
                                  f"FMU log: {comp.last_error()}", inp) from None

    def apply_events(self, t: float, result: "RunResult") -> None:
        """Apply the scenario events due at ``t`` (time_s <= t + 1e-9), each once, in time order."""
        events = self.settings.events
        while self.events_done < len(events) and events[self.events_done].time_s <= t + 1e-9:
            ev = events[self.events_done]
            self.events_done += 1
            comp = self.components[ev.component]
            try:
                comp.set(ev.variable, ev.value)
            except Exception as exc:  # noqa: BLE001
                raise StepFailure(comp.name, t, f"event at {ev.time_s!r} s: setting {comp.name}.{ev.variable} = "
                                  f"{ev.value!r} failed: {exc}; FMU log: {comp.last_error()}", ev.variable,
                                  kind="event") from None
            result.notes.append(f"event applied at t = {t!r} s (scheduled {ev.time_s!r} s): "
                                f"{comp.name}.{ev.variable} = {ev.value!r}")

    def step_component(self, comp: FmuComponent, t: float, dt: float) -> None:
        """doStep and read the outputs; a failure or a NaN output raises :class:`StepFailure`."""
        try:
            self.caller.call(comp.do_step, t, dt)
        except StepAbandoned as exc:
            self.abandoned = True
            raise StepFailure(comp.name, t, f"{comp.name}.doStep(t = {t!r} s, dt = {dt!r} s) did not return: "
                              + stop_message(exc.kind, t, self.limits, self.recorder.rows if self.recorder else 0,
                                             exc.elapsed_s), kind=exc.kind) from None
        except Exception as exc:  # noqa: BLE001 -- FMICallException or anything from ctypes
            status = getattr(exc, "status", None)
            label = _STATUS_LABEL.get(status, "exception") if status is not None else "exception"
            if status == 4:
                self.fatal = True
            log = comp.last_error()
            raise StepFailure(comp.name, t, f"{comp.name}.doStep(t = {t!r} s, dt = {dt!r} s) failed "
                              f"({label}): {exc}" + (f"; FMU log: {log}" if log else ""),
                              kind=f"fmi2{label.capitalize()}" if status is not None else "exception") from None
        try:
            comp.read_outputs()
        except Exception as exc:  # noqa: BLE001
            raise StepFailure(comp.name, t + dt, f"reading the outputs of {comp.name} failed: {exc}",
                              kind="exception") from None
        bad = comp.first_nan()
        if bad is not None:
            raise StepFailure(comp.name, t, f"output {comp.name}.{bad} is NaN after the step from "
                              f"t = {t!r} s (dt = {dt!r} s)", bad, kind="nan")

    # -- clean up ---------------------------------------------------------
    def close(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
        if not self.fatal and not self.abandoned:
            for comp in getattr(self, "components", {}).values():
                comp.free()
        self.caller.close()
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


# ----------------------------------------------------------------------
# Shared pieces of a run

def provenance(structure: SystemStructure, settings: MasterSettings) -> tuple[dict, dict, dict]:
    """(scenario, fmus, versions) fields of the summary."""
    scenario = {
        "file": str(structure.archive or structure.file), "ssd": structure.display,
        "name": structure.name, "system": structure.system_name,
        "start_time_s": structure.start_time_s, "stop_time_s": structure.stop_time_s,
        "parameter_files": list(structure.parameter_files),
        "connections": [f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}"
                        + (f" (x {c.factor:.12g} + {c.offset:.12g})" if (c.factor, c.offset) != (1.0, 0.0) else "")
                        for c in structure.connections],
        "master_settings": {k: (list(map(list, v)) if isinstance(v, tuple) else v)
                            for k, v in vars(settings).items()},
    }
    fmus = {c.name: {"file": f"{structure.archive}!{c.source}" if structure.archive else str(c.fmu),
                     "source": c.source, "sha256": rec.sha256_file(c.fmu)}
            for c in structure.components}
    return scenario, fmus, rec.environment_versions()


def finish_terminal(result: RunResult, session: Session, before: Mapping[str, Any], t_before: float,
                    t_after: float) -> None:
    """Fill the final time, weight, terminal state and errors from the plant at the cut-off."""
    s = session.settings
    plant = session.plant
    after = plant.values
    t_c = after.get(s.cutoff_time_output, math.nan)
    if not (isinstance(t_c, float) and t_before - 1e-9 <= t_c <= t_after + 1e-9):
        result.notes.append(f"plant output {s.cutoff_time_output!r} = {t_c!r} does not lie in the last step "
                            f"[{t_before!r}, {t_after!r}] s: final time taken as the end of the step")
        t_c = t_after
    result.final_time_s = float(t_c)
    cut = dict(s.cutoff_state_outputs)
    state, sources = {}, set()
    coast = t_after - float(t_c)
    for var in [v for v, _ in s.targets] + [s.weight_output]:
        if var not in after:
            continue
        cv = cut.get(var)
        if cv is not None and cv in after:
            state[var] = float(after[cv])
            sources.add("plant cut-off-state outputs")
        else:
            state[var] = float(after[var])
            sources.add(f"end of the cut-off step: includes {coast:.6g} s of coast after the cut-off "
                        "(the plant has no cut-off-state outputs)")
    result.coast_after_cutoff_s = coast
    result.final_weight_lb = state.pop(s.weight_output, math.nan)
    result.terminal_state = state
    result.terminal_state_source = "; ".join(sorted(sources))
    targets = {}
    for var, param in s.targets:
        v = session.controller.variables.get(param)
        targets[var] = session.controller.get(param) if v is not None and v.type == "Real" else None
    result.targets = targets
    result.terminal_error = {var: (state[var] - targets[var]) if targets.get(var) is not None and var in state
                             else None for var, _ in s.targets}


def _status_counts(session: Session, counts: dict) -> None:
    name = session.settings.status_output
    v = session.controller.values.get(name)
    if v is not None:
        counts[str(v)] = counts.get(str(v), 0) + 1


def plot_run(result: RunResult, session: Session, png: Path) -> Optional[Path]:
    """The PNG of alpha (controller), h, V, gamma (plant) against time, from the CSV."""
    header, data = rec.read_csv(Path(result.files["csv"]))
    if data.shape[0] < 2:
        return None
    t = data[:, 0]
    series = []
    units = {n: {v.name: v.unit for v in comp.outputs} for n, comp in session.components.items()}
    wanted = [(session.controller.name, "alpha_deg", True)] + [(session.plant.name, v, False)
                                                                for v in ("h_ft", "V_ft_s", "gamma_deg")]
    for comp, var, held in wanted:
        if var not in units.get(comp, {}):
            continue
        col = rec.column_name(comp, var, units[comp][var])
        series.append((col, data[:, header.index(col)], held))
    return rec.plot_trajectories(t, series, png, title=f"{session.structure.name}: {result.status}")


# ----------------------------------------------------------------------
# The Gauss-Seidel master

def stage1_times(t0_s: float, t_stage_s: float, n: int) -> list[float]:
    """Communication points t_1..t_n of stage 1: equal steps, the last exactly on ``t_stage_s``."""
    if t0_s >= t_stage_s:
        return []
    return [t_stage_s if k == n else t0_s + k * (t_stage_s - t0_s) / n for k in range(1, n + 1)]


def stage2_step(t_f_pred_s: float, t_s: float, steps_left: int) -> float:
    """dt_k = (t_f_pred - t_k) / (steps left), s (may be <= 0 or NaN: the caller checks)."""
    return (t_f_pred_s - t_s) / steps_left


def run_gauss_seidel(structure: SystemStructure, model_descriptions: Mapping[str, Any], out_dir: Path, *,
                     settings: Optional[MasterSettings] = None,
                     overrides: Mapping[str, Mapping[str, Any]] = {},  # noqa: B006
                     plot: bool = True, limits: Optional[RunLimits] = None) -> RunResult:
    """Run a scenario with the fixed-step Gauss-Seidel master (module docstring).

    Parameters
    ----------
    structure, model_descriptions
        From :func:`orchestrator.ssp.read_scenario`.
    out_dir : Path
        Gets ``trajectory.csv``, ``summary.json`` and ``trajectories.png``.
    settings : MasterSettings, optional
        Default: the scenario's.
    overrides : dict, optional
        ``component -> {variable: value}`` applied after the parameter bindings.
    plot : bool, optional
        Write the PNG.
    limits : RunLimits, optional
        Wall-time and per-step limits, an outside stop request (orchestrator/stopping.py).

    Returns
    -------
    RunResult
        Also written to ``out_dir/summary.json`` (``running`` from the start, replaced at the
        end; any previous summary is removed first). Status ``ok``, ``missed_target``
        (terminal errors outside the tolerances, see :func:`judge`), ``timeout`` or ``failed``. Never raises for a failure
        during the run (status ``failed``); raises :class:`MasterError` or
        :class:`~orchestrator.ssp.SSPError` if the run cannot start.
    """
    return _run(structure, model_descriptions, out_dir, settings or structure.master, overrides, plot,
                "gauss-seidel", _gauss_seidel_loop, limits)


#: Failure kinds that make the status ``timeout`` (rows kept).
TIMEOUT_KINDS = ("wall_timeout", "step_timeout")
#: Failure kinds of an outside stop (SIGTERM, SIGINT).
STOP_KINDS = ("terminated", "interrupted")


def stop_message(kind: str, t: float, limits: Optional[RunLimits], rows: int, elapsed_s: float = math.nan) -> str:
    """One line: why the run stopped at ``t`` (a limit or a signal)."""
    lim = limits or RunLimits()
    if kind == "wall_timeout":
        return (f"stopped at t = {t!r} s after {rows} rows: the run's wall time exceeded --max-wall-time = "
                f"{lim.max_wall_time_s!r} s")
    if kind == "step_timeout":
        return (f"no answer after {elapsed_s:.1f} s, over --max-step-wall-time = {lim.max_step_wall_time_s!r} s "
                "(the instance is abandoned: no further FMI call)")
    sig = {"terminated": "SIGTERM", "interrupted": "SIGINT"}.get(kind, kind)
    return f"stopped at t = {t!r} s after {rows} rows: {kind} ({sig})"


def judge(result: RunResult, session: Session) -> None:
    """The verdict: terminal errors against the scenario's tolerances (or the order's defaults)."""
    s = session.settings
    if getattr(s, "tolerances", ()):
        tol, source = dict(s.tolerances), "scenario (MasterSettings tolerances)"
    else:
        v = session.controller.variables.get("order")
        order = session.controller.get("order") if v is not None and v.type == "String" else None
        tol = default_tolerances(order)
        source = (f"default for the guidance order {order!r}" if order is not None
                  else "default (first-order tolerances)")
    tol = {k: x for k, x in tol.items() if k in result.terminal_error}
    result.verdict = verdict(result.terminal_error, tol, source)
    if result.verdict["met"] is False:
        result.status = "missed_target"
        result.message = f"{result.message}; {describe_missed(result.verdict)}"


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


def _run(structure, model_descriptions, out_dir, settings, overrides, plot, master_name, loop,
         limits: Optional[RunLimits] = None) -> RunResult:
    wall0 = time.perf_counter()
    out_dir = Path(out_dir)
    limits = limits if limits is not None else RunLimits()
    result = RunResult(master=master_name)
    result.scenario, result.fmus, result.versions = provenance(structure, settings)
    result.files = {"csv": str(out_dir / "trajectory.csv"), "summary": str(out_dir / "summary.json")}
    _begin(out_dir, result)
    limits.start()
    start = structure.start_time_s if structure.start_time_s is not None else 0.0
    interrupted: Optional[BaseException] = None
    with Session(structure, model_descriptions, out_dir, settings) as session:
        session.limits = limits
        session.caller = limits.caller()
        try:
            session.open_recorder()
            session.initialize(start, overrides)
            result.scenario["parameters_applied"] = session.applied
            result.scenario["fmus_package"] = session.fmus_package
            rec.write_summary(out_dir / "summary.json", result.summary())  # still running, with the parameters
            st = settings.start_time_parameter
            if st in session.plant.variables:
                t0_plant = session.plant.get(st)
                if abs(t0_plant - start) > 1e-9:
                    raise StepFailure(session.plant.name, start, f"the experiment starts at {start!r} s but the "
                                      f"plant's {st} = {t0_plant!r} s", st, kind="configuration")
            result.staging_time_s = session.plant.get(settings.stage_time_parameter)
            session.record(start)
            t_loop = time.perf_counter()
            result.setup_time_s = t_loop - wall0
            try:
                loop(session, result, start)
            finally:
                result.loop_time_s = time.perf_counter() - t_loop
            for ev in settings.events[session.events_done:]:
                result.notes.append(f"event at {ev.time_s!r} s not applied: the run ended before it "
                                    f"({ev.component}.{ev.variable} = {ev.value!r})")
            result.status = "ok"
            judge(result, session)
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
            result.verdict = not_judged(f"not judged: the run {result.status} before the cut-off")
        result.rows = session.recorder.rows if session.recorder is not None else 0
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
                png = plot_run(result, session, out_dir / "trajectories.png")
                if png is not None:
                    result.files["plot"] = str(png)
            except Exception as exc:  # noqa: BLE001 -- a plot must not hide the run's outcome
                result.notes.append(f"plot failed: {type(exc).__name__}: {exc}")
    result.wall_time_s = time.perf_counter() - wall0
    rec.write_summary(out_dir / "summary.json", result.summary())
    if interrupted is not None:
        raise interrupted
    return result


def _gauss_seidel_loop(session: Session, result: RunResult, t0: float) -> None:
    s = session.settings
    plant = session.plant
    burning = s.burning_output
    counts: dict[str, int] = {}
    result.controller_status_counts = counts
    t = t0
    last_dt = math.nan
    prev_plant: dict[str, Any] = dict(plant.values)
    prev_t = t

    def one_step(dt: float, t_next: Optional[float] = None) -> bool:
        """One communication step from t (to ``t_next`` exactly if given); True at cut-off."""
        nonlocal t, last_dt, prev_plant, prev_t
        session.apply_events(t, result)
        for comp in session.controllers:
            session.set_inputs(comp, t=t)
            session.step_component(comp, t, dt)
        _status_counts(session, counts)
        session.set_inputs(plant, t=t)
        prev_plant, prev_t = dict(plant.values), t
        session.step_component(plant, t, dt)
        t = t + dt if t_next is None else t_next
        last_dt = dt
        session.record(t)
        return not plant.values[burning]

    if not plant.values[burning]:
        raise StepFailure(plant.name, t, f"the plant reports {burning} = false at the start", burning,
                          kind="configuration")
    # Stage 1: equal steps landing on the staging time.
    t_stage = result.staging_time_s
    for t_next in stage1_times(t0, t_stage, s.steps_stage1):
        result.steps["stage1"] += 1
        if one_step(t_next - t, t_next):
            finish_terminal(result, session, prev_plant, prev_t, t)
            result.message = f"engine cut-off at t = {result.final_time_s:.6f} s in stage 1"
            return
    # Stage 2: dt re-derived from the controller's latest prediction.
    tf_name = s.tf_pred_output
    for j in range(s.steps_stage2):
        left = s.steps_stage2 - j
        tf = session.controller.values[tf_name]
        dt = stage2_step(tf, t, left)
        if not (math.isfinite(dt) and dt > MIN_STEP_S):
            if not math.isfinite(last_dt):
                raise StepFailure(session.controller.name, t, f"cannot size the first stage-2 step: "
                                  f"{session.controller.name}.{tf_name} = {tf!r} s is not after t = {t!r} s",
                                  tf_name, kind="configuration")
            result.notes.append(f"stage-2 step {j + 1}: {session.controller.name}.{tf_name} = {tf!r} s is not "
                                f"after t = {t!r} s with {left} steps left; continuing with the last "
                                f"step size {last_dt!r} s")
            break
        result.steps["stage2"] += 1
        if one_step(dt):
            finish_terminal(result, session, prev_plant, prev_t, t)
            result.message = (f"engine cut-off at t = {result.final_time_s:.6f} s after "
                              f"{result.steps['stage1']} + {result.steps['stage2']} steps")
            return
    # Extra steps with the last step size while the engine still burns.
    if not math.isfinite(last_dt):
        raise StepFailure(plant.name, t, "no step was taken", kind="configuration")
    for _ in range(s.max_extra_steps):
        result.steps["extra"] += 1
        if one_step(last_dt):
            finish_terminal(result, session, prev_plant, prev_t, t)
            result.notes.append(f"{result.steps['extra']} extra step(s) of {last_dt!r} s after the planned ones "
                                "(the engine still burned)")
            result.message = (f"engine cut-off at t = {result.final_time_s:.6f} s after "
                              f"{result.steps['stage1']} + {result.steps['stage2']} + {result.steps['extra']} "
                              "(extra) steps")
            return
    raise StepFailure(plant.name, t, f"the engine still burns at t = {t!r} s after {result.steps['stage1']} + "
                      f"{result.steps['stage2']} planned and {result.steps['extra']} extra steps "
                      f"(maxExtraSteps = {s.max_extra_steps})", burning, kind="no-cutoff")
