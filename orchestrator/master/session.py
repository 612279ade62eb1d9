"""A session: the FMU instances of one run, their wiring, parameters, initialization, events and recorder."""
from __future__ import annotations

import itertools
import math
import operator
import shutil
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Optional, Sequence

from orchestrator.master import runtemp
from orchestrator.master import recorder as rec
from orchestrator.master.stopping import RunLimits, StepAbandoned, StepCaller, stop_message
from orchestrator.master.errors import MasterError, StepFailure
from orchestrator.master.instance import _STATUS_LABEL, FmuComponent, real_type
from orchestrator.master.settings import MasterSettings
from orchestrator.ssp import SystemStructure, effective_parameters
from orchestrator.ssp.units import variable_unit

if TYPE_CHECKING:
    from orchestrator.master.result import RunResult


class Session:
    """The FMU instances of one run, their wiring and the recorder.

    Use as a context manager; :meth:`close` terminates and frees every
    instance and removes the scratch folder -- except after an fmi2Fatal
    (:attr:`fatal`) or an abandoned doStep (:attr:`abandoned`, over a
    wall-clock limit), when no FMI function may be called on any instance (FMI
    2.0): then the instances are left allocated. (With pythonfmu 0.7.0,
    ``fmi2FreeInstance`` after a Python exception in ``do_step`` corrupts the
    host process's memory: a later garbage collection segfaults.)

    ``components`` (optional): instances made (or reset) by the caller, one per
    component of ``structure`` by name -- a campaign worker's reused instances
    (orchestrator/campaign/pool.py). The session drives them but does not own
    them: :meth:`close` leaves them allocated for the caller.
    """

    def __init__(self, structure: SystemStructure, model_descriptions: Mapping[str, Any],
                 out_dir: Path, settings: MasterSettings, *,
                 components: Optional[Mapping[str, FmuComponent]] = None) -> None:
        self.structure = structure
        self.settings = settings
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._tmp = str(runtemp.make_temp_dir("orchestrator_"))
        self.limits: Optional[RunLimits] = None
        self.caller = StepCaller()  # direct calls unless limits are set (the run: limits.caller())
        self.abandoned = False
        self.components: dict[str, FmuComponent] = {}
        self.recorder: Optional[rec.CsvRecorder | rec.RowCounter] = None
        self.peak_q: Optional[rec.ColumnPeak] = None  # the plant's dynamic pressure, from the recorder's rows
        self.applied: dict[str, dict[str, Any]] = {}
        self.log_sink: dict[str, list[tuple[int, str, str]]] = {}
        self.fatal = False
        self.events_done = 0
        self.owns_components = components is None
        try:
            self._setup(structure, model_descriptions, settings, components)
        except Exception:
            self.close()
            raise

    def _setup(self, structure: SystemStructure, model_descriptions: Mapping[str, Any],
               settings: MasterSettings, given: Optional[Mapping[str, FmuComponent]] = None) -> None:
        if given is not None:
            names = [c.name for c in structure.components]
            if sorted(given) != sorted(names):
                raise MasterError(f"{structure.display}: the instances given are {sorted(given)}, "
                                  f"the scenario's components {sorted(names)}")
            self.components = {n: given[n] for n in names}
            self.log_sink = next(iter(self.components.values()))._sink if names else {}
        for c in structure.components if given is None else ():
            self.components[c.name] = FmuComponent(c.name, c.fmu, model_descriptions[c.name], Path(self._tmp),
                                                   self.log_sink)
        # Inputs of each component: (input name, source component, source output, factor, offset).
        self.wiring: dict[str, list[tuple[str, str, str, float, float]]] = {n: [] for n in self.components}
        for cn in structure.connections:
            self.wiring[cn.end_element].append((cn.end_connector, cn.start_element, cn.start_connector,
                                                cn.factor, cn.offset))
        self.columns: list[tuple[str, str]] = [(n, v.name) for n, comp in self.components.items()
                                               for v in comp.outputs]
        self._input_plans: dict[str, list] = {}
        self.plant: Optional[FmuComponent] = None
        self.controller: Optional[FmuComponent] = None
        self.controllers: list[FmuComponent] = []

    def bind_roles(self) -> None:
        """The staged-ascent roles: plant, controllers (every other component), the controller
        whose prediction sizes stage 2; their role variables checked.

        Raises
        ------
        MasterError
            A role that no component or variable fills (naming the annotation attribute to set).
        """
        s, structure = self.settings, self.structure
        if s.plant not in self.components:
            raise MasterError(f"{structure.display}: plant {s.plant!r} is not a component")
        self.plant = self.components[s.plant]
        self.controllers = [self.components[c.name] for c in structure.components if c.name != s.plant]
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

    def _require(self, comp: FmuComponent, name: str, causality: str, typ: str) -> None:
        v = comp.variables.get(name)
        if v is None or v.causality != causality or real_type(v.type) != typ:
            have = f"{v.causality} {v.type}" if v is not None else "no such variable"
            raise MasterError(f"{self.structure.display}: component {comp.name!r} needs a {typ} {causality} "
                              f"{name!r} for its role in the master ({have}); set the role name in the "
                              "MasterSettings annotation")

    # -- setup ------------------------------------------------------------
    def initialize(self, start_time_s: float, overrides: Mapping[str, Mapping[str, Any]] = {},  # noqa: B006
                   order: Optional[Sequence[str]] = None, stop_time_s: Optional[float] = None) -> None:
        """setupExperiment, bound parameters (+ overrides), initialization; first outputs read.

        With ``order`` (a stepping order), connected inputs are propagated along it inside
        initialization mode and once more after it (so that the first row is consistent along
        acyclic chains, direct feedthrough included); without, the FMUs initialize on their
        bound values and start values alone (the staged-ascent schedule: its controllers get
        their inputs at the first step).
        """
        for c in self.structure.components:
            comp = self.components[c.name]
            comp.setup_experiment(start_time_s, stop_time_s)
            params = {name: p.value for name, p in effective_parameters(c).items()}
            params.update(overrides.get(c.name, {}))
            for name, value in params.items():
                try:
                    comp.set(name, value)
                except Exception as exc:  # noqa: BLE001
                    raise StepFailure(c.name, start_time_s, f"setting parameter {c.name}.{name} = {value!r} "
                                      f"failed: {exc}; {comp.last_error()}", name) from None
            self.applied[c.name] = params
        if order is None:
            for comp in self.components.values():
                self._init_call(comp, start_time_s, comp.enter_initialization, comp.exit_initialization)
                comp.read_outputs()
        else:
            for comp in self.components.values():
                self._init_call(comp, start_time_s, comp.enter_initialization)
            self.propagate(order, start_time_s)
            for comp in self.components.values():
                self._init_call(comp, start_time_s, comp.exit_initialization)
            self.propagate(order, start_time_s)
        # A plant that refuses its own initialization logs an error but returns OK (pythonfmu):
        for comp in self.components.values():
            errs = [m for m in comp.messages if m[0] >= 3]
            if errs:
                raise StepFailure(comp.name, start_time_s, f"{comp.name!r} logged an error during "
                                  f"initialization: {errs[-1][2]}", kind="initialization")

    @staticmethod
    def _init_call(comp: FmuComponent, t: float, *calls: Any) -> None:
        for call in calls:
            try:
                call()
            except Exception as exc:  # noqa: BLE001
                raise StepFailure(comp.name, t, f"initialization of {comp.name!r} failed: {exc}; "
                                  f"FMU log: {comp.last_error()}", kind="initialization") from None

    def propagate(self, order: Sequence[str], t: float) -> None:
        """Along ``order``: set each component's connected inputs, then read its outputs."""
        for name in order:
            comp = self.components[name]
            self.set_inputs(comp, t=t)
            try:
                comp.read_outputs()
            except Exception as exc:  # noqa: BLE001
                raise StepFailure(comp.name, t, f"reading the outputs of {comp.name} failed: {exc}",
                                  kind="exception") from None

    def open_recorder(self, csv_name: str = "trajectory.csv", write_csv: bool = True) -> None:
        """Open the recorder of the rows from now on: ``out_dir/csv_name``, or (``write_csv`` False: a run
        whose rows nobody keeps) a :class:`~orchestrator.master.recorder.RowCounter` (a CSV of an earlier run
        there is removed). Either way the
        plant's dynamic-pressure output (the role ``dynamic_pressure_output``), if it has one, is
        followed by :attr:`peak_q` over the same rows (:func:`orchestrator.master.result.dynamic_pressure`)."""
        units = {n: {v.name: variable_unit(v) for v in comp.outputs} for n, comp in self.components.items()}
        cols = [rec.column_name(n, var, units[n][var]) for n, var in self.columns]
        if write_csv:
            self.recorder = rec.CsvRecorder(self.out_dir / csv_name, cols)
        else:  # and no CSV of an earlier run left beside this run's summary
            rec.remove_stale(self.out_dir / csv_name)
            self.recorder = rec.RowCounter(cols)
        key = (self.plant.name, self.settings.dynamic_pressure_output) if self.plant is not None else None
        self.peak_q = rec.ColumnPeak(self.columns.index(key)) if key in self.columns else None

    def record(self, t: float) -> None:
        """Record the row of ``t``; then stop (StepFailure) if a limit or a stop request says so."""
        getters = self.__dict__.get("_row_getters")
        if getters is None:  # the columns in runs of one component: [(component, C-level getter of the run)]
            getters = self._row_getters = []
            for n, run in itertools.groupby(self.columns, key=operator.itemgetter(0)):
                names = [var for _, var in run]
                getters.append((self.components[n], operator.itemgetter(*names) if len(names) > 1
                                else (lambda d, k=names[0]: (d[k],))))
        row: list = []
        for comp, get in getters:
            row.extend(get(comp.values))  # comp.values read at each row: a branch may replace the dict
        self.recorder.record(t, row)
        if self.peak_q is not None:
            self.peak_q.add(t, row)
        why = self.limits.check() if self.limits is not None else None
        if why is not None:
            who = self.plant.name if self.plant is not None else "master"
            raise StepFailure(who, t, stop_message(why, t, self.limits, self.recorder.rows), kind=why)

    # -- stepping ---------------------------------------------------------
    def _input_plan(self, comp: FmuComponent) -> list:
        """``comp``'s connected inputs grouped by type: [(set(values) or None, [wiring entries])].

        A group with a setter is set in one FMI call (:meth:`FmuComponent.batch_setter`); None:
        one :meth:`FmuComponent.set` per input.
        """
        groups: dict[str, list] = {}
        for entry in self.wiring[comp.name]:
            v = comp.variables.get(entry[0])
            groups.setdefault(v.type if v is not None else "", []).append(entry)
        plan = []
        for typ, entries in groups.items():
            names = [e[0] for e in entries]
            setter = comp.batch_setter(names) if typ and len(set(names)) == len(names) else None
            plan.append((setter, entries))
        return plan

    def set_inputs(self, comp: FmuComponent, source: Optional[Mapping[str, Mapping[str, Any]]] = None,
                   t: float = math.nan) -> None:
        """Set ``comp``'s connected inputs from the current (or given snapshot of) outputs.

        The inputs of one type go in one FMI call; if that call fails, they are set one by one
        again so that the error names the input at fault.
        """
        plan = self._input_plans.get(comp.name)
        if plan is None:
            plan = self._input_plans[comp.name] = self._input_plan(comp)
        comps = self.components
        for setter, entries in plan:
            if setter is None:
                self._set_inputs_one_by_one(comp, entries, source, t)
                continue
            vals = []
            for _, src_comp, src_var, factor, offset in entries:
                v = (source[src_comp] if source is not None else comps[src_comp].values)[src_var]
                if isinstance(v, float):
                    v = factor * v + offset
                vals.append(v)
            try:
                setter(vals)
            except Exception as exc:  # noqa: BLE001 -- name the input: one by one
                self._set_inputs_one_by_one(comp, entries, source, t)
                raise StepFailure(comp.name, t, f"setting the inputs {', '.join(e[0] for e in entries)} of "
                                  f"{comp.name} failed: {exc}; FMU log: {comp.last_error()}",
                                  entries[0][0]) from None

    def _set_inputs_one_by_one(self, comp: FmuComponent, entries: Sequence[tuple],
                               source: Optional[Mapping[str, Mapping[str, Any]]], t: float) -> None:
        for inp, src_comp, src_var, factor, offset in entries:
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
        caller = self.caller
        try:
            if caller.direct and not caller.abandoned:  # no limits: what caller.call would do, one frame less
                comp.do_step(t, dt)
            else:
                caller.call(comp.do_step, t, dt)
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
        if not self.fatal and not self.abandoned and self.owns_components:
            for comp in getattr(self, "components", {}).values():
                comp.free()
        self.caller.close()
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
