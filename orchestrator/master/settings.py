"""Master settings: the SSD's ``org.als-hjb-guidance.master`` annotation, parsed and checked.

``DefaultExperiment/Annotations/Annotation`` of type
``org.als-hjb-guidance.master`` (:data:`MASTER_ANNOTATION_TYPE`) holding one
element ``MasterSettings`` in the namespace ``urn:als-hjb-guidance:master:1``
(:data:`MASTER_NS`). Its attributes, all optional (defaults in
:class:`MasterSettings`): ``schedule`` (``fixed`` or ``staged-ascent``; an annotation
without it means ``staged-ascent``, no annotation ``fixed``); for the fixed schedule
``stepSize`` (s), ``algorithm`` (``gauss-seidel``, ``jacobi``) and ``order`` (component
names, comma-separated); for the staged-ascent schedule ``stepsStage1``, ``stepsStage2`` (communication
steps per stage), ``maxExtraSteps`` (steps after the planned ones while the
engine still burns), ``plant`` and ``controller`` (component names), and the
role names of the few variables the master must know: ``tfPredOutput``
(controller, s), ``burningOutput``, ``velocityOutput`` (ft/s),
``weightOutput`` (lb), ``cutoffTimeOutput`` (s), ``stageTimeParameter`` (s),
``startTimeParameter`` (s) of the plant, ``statusOutput`` of the controller
(counted per value in the summary), ``cutoffStateOutputs`` and ``targets``
(``name:name`` pairs, comma-separated), ``tolerances`` of the verdict
(``"h_ft=1 V_ft_s=0.1 gamma_deg=0.001"``; default: orchestrator/master/verdict.py, by
the controller's guidance order). Steps per stage are at most
:data:`MAX_STEPS_PER_STAGE`, extra steps at most :data:`MAX_EXTRA_STEPS`. ``Event``
children change a variable at a time (:class:`Event`). ssp/README.md documents them all. Example::

    <ssc:Annotation type="org.als-hjb-guidance.master">
      <m:MasterSettings xmlns:m="urn:als-hjb-guidance:master:1"
                        stepsStage1="400" stepsStage2="400" plant="vehicle"/>
    </ssc:Annotation>
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Optional, Sequence

from lxml import etree

from orchestrator.ssp import SSPError, SystemStructure, parse_fragment, read_scenario
from orchestrator.ssp.parameters import coerce_value
from orchestrator.ssp.xmlio import _tag
from orchestrator.master.verdict import parse_tolerances

#: Annotation type of the master settings.
MASTER_ANNOTATION_TYPE = "org.als-hjb-guidance.master"
#: XML namespace of the ``MasterSettings`` element.
MASTER_NS = "urn:als-hjb-guidance:master:1"


class Event(NamedTuple):
    """A scenario event: set ``component.variable`` to ``value`` at ``time_s`` (retargeting, ch. 9).

    ``<m:Event time="200" component="guidance" variable="h_f_ft" value="490000"/>`` as a
    child of ``MasterSettings``. The variable must be a tunable parameter or an input
    (checked against the FMU by :func:`check_against_fmus`, which also types ``value``).
    The master applies it at the first communication point t_k >= ``time_s`` (within
    1e-9 s), before the controllers' doStep at t_k.
    """

    time_s: float
    component: str
    variable: str
    value: Any
    line: int = 0

@dataclass(frozen=True)
class MasterSettings:
    """Master settings of a scenario (the SSD annotation, see the module docstring).

    ``schedule`` selects the schedule: ``"fixed"`` (any system: startTime to stopTime at
    ``step_size_s``, components in ``algorithm`` order) or ``"staged-ascent"`` (the report's
    schedule, with the roles below). The dataclass default is ``"staged-ascent"``, what an
    annotation without a ``schedule`` attribute means (the scenarios written before there was a
    choice); a scenario without the annotation gets ``"fixed"`` (:func:`parse_settings`).
    """

    schedule: str = "staged-ascent"
    algorithm: str = "gauss-seidel"
    step_size_s: Optional[float] = None
    order: tuple[str, ...] = ()
    steps_stage1: int = 400
    steps_stage2: int = 400
    max_extra_steps: int = 50
    plant: str = "vehicle"
    controller: Optional[str] = None
    tf_pred_output: str = "t_f_pred_s"
    burning_output: str = "burning"
    velocity_output: str = "V_ft_s"
    weight_output: str = "weight_lb"
    cutoff_time_output: str = "cutoff_time_out_s"
    stage_time_parameter: str = "t_stage_s"
    start_time_parameter: str = "t0_s"
    status_output: str = "status"
    #: Plant output of the dynamic pressure (lbf/ft2; its peak goes into the summary when present) and the
    #: parameter holding the scenario's limit on it (plant first, then controller; 0 or absent = no limit).
    dynamic_pressure_output: str = "q_lbf_ft2"
    q_limit_parameter: str = "q_max_lbf_ft2"
    #: plant output -> plant output holding its value at the cut-off (used when present).
    cutoff_state_outputs: tuple[tuple[str, str], ...] = (("h_ft", "h_at_cutoff_ft"), ("V_ft_s", "V_at_cutoff_ft_s"),
                                                         ("gamma_deg", "gamma_at_cutoff_deg"),
                                                         ("weight_lb", "weight_at_cutoff_lb"))
    #: plant output -> controller parameter holding its target (terminal error).
    targets: tuple[tuple[str, str], ...] = (("h_ft", "h_f_ft"), ("V_ft_s", "V_f_ft_s"),
                                            ("gamma_deg", "gamma_f_deg"))
    #: Scenario events (``Event`` children of MasterSettings), by time.
    events: tuple[Event, ...] = ()
    #: Verdict tolerances ``((plant output, largest |terminal error|), ...)``; () = the defaults of
    #: orchestrator/master/verdict.py (by the controller's guidance order).
    tolerances: tuple[tuple[str, float], ...] = ()


#: Largest accepted steps per stage (the report: 400) and extra steps (default 50): more is a typo
#: that would run for hours.
MAX_STEPS_PER_STAGE = 100_000
MAX_EXTRA_STEPS = 100_000

#: Schedules (``schedule`` attribute) and algorithms of the fixed schedule (``algorithm``).
SCHEDULES: tuple[str, ...] = ("fixed", "staged-ascent")
ALGORITHMS: tuple[str, ...] = ("gauss-seidel", "jacobi")

#: MasterSettings attribute in XML -> (field, type); "pairs" is ``a:b,c:d``, "names" ``a,b,c``.
_MASTER_ATTRS: dict[str, tuple[str, Any]] = {
    "schedule": ("schedule", SCHEDULES),
    "algorithm": ("algorithm", ALGORITHMS),
    "stepSize": ("step_size_s", float),
    "order": ("order", "names"),
    "stepsStage1": ("steps_stage1", int),
    "stepsStage2": ("steps_stage2", int),
    "maxExtraSteps": ("max_extra_steps", int),
    "plant": ("plant", str),
    "controller": ("controller", str),
    "tfPredOutput": ("tf_pred_output", str),
    "burningOutput": ("burning_output", str),
    "velocityOutput": ("velocity_output", str),
    "weightOutput": ("weight_output", str),
    "dynamicPressureOutput": ("dynamic_pressure_output", str),
    "qLimitParameter": ("q_limit_parameter", str),
    "cutoffTimeOutput": ("cutoff_time_output", str),
    "stageTimeParameter": ("stage_time_parameter", str),
    "startTimeParameter": ("start_time_parameter", str),
    "statusOutput": ("status_output", str),
    "cutoffStateOutputs": ("cutoff_state_outputs", "pairs"),
    "targets": ("targets", "pairs"),
    "tolerances": ("tolerances", "tolerances"),
}


def parse_settings(structure: SystemStructure) -> MasterSettings:
    """The master settings of a scenario: its ``org.als-hjb-guidance.master`` annotation, or the defaults.

    Raises
    ------
    SSPError
        For a malformed annotation (naming the SSD and the element).
    """
    display = structure.display
    settings = MasterSettings()
    found = structure.annotation(MASTER_ANNOTATION_TYPE)
    if not found:
        return replace(settings, schedule="fixed")
    ann = found[0]
    if len(found) > 1:
        raise SSPError(display, f'<ssc:Annotation type="{MASTER_ANNOTATION_TYPE}"> (line {found[1].line})',
                       "more than one master-settings annotation")
    root = parse_fragment(ann.xml)
    off = ann.line - (root.sourceline or 1)

    def _describe(e: etree._Element, *attrs: str) -> str:
        shown = " ".join(f'{a}="{e.get(a)}"' for a in attrs if e.get(a) is not None)
        return f"<{_tag(e)}{' ' + shown if shown else ''}> (line {(e.sourceline or 0) + off})"

    found = root
    el = found.find(f"{{{MASTER_NS}}}MasterSettings")
    if el is None:
        raise SSPError(display, _describe(found, "type"),
                       f"expected a MasterSettings element in namespace {MASTER_NS}")
    changes: dict[str, Any] = {}
    for attr, raw in el.attrib.items():
        if attr not in _MASTER_ATTRS:
            raise SSPError(display, _describe(el), f"unknown attribute {attr!r} "
                           f"(known: {', '.join(_MASTER_ATTRS)})")
        fname, typ = _MASTER_ATTRS[attr]
        if typ is int:
            try:
                v = int(raw)
            except ValueError:
                raise SSPError(display, _describe(el, attr), f"{attr} must be an integer") from None
            lo, hi = (0, MAX_EXTRA_STEPS) if attr == "maxExtraSteps" else (1, MAX_STEPS_PER_STAGE)
            if not lo <= v <= hi:
                raise SSPError(display, _describe(el, attr), f"{attr} = {v} is out of range (expected {lo} to {hi})")
            changes[fname] = v
        elif typ == "tolerances":
            try:
                changes[fname] = parse_tolerances(raw)
            except ValueError as exc:
                raise SSPError(display, _describe(el, attr), str(exc)) from None
        elif typ is float:
            try:
                x = float(raw)
            except ValueError:
                raise SSPError(display, _describe(el, attr), f"{attr} must be a number") from None
            if not (math.isfinite(x) and x > 0.0):
                raise SSPError(display, _describe(el, attr), f"{attr} = {raw} must be finite and > 0")
            changes[fname] = x
        elif isinstance(typ, tuple):
            if raw not in typ:
                raise SSPError(display, _describe(el, attr), f"{attr} = {raw!r}: expected one of {', '.join(typ)}")
            changes[fname] = raw
        elif typ == "names":
            changes[fname] = tuple(n.strip() for n in raw.split(",") if n.strip())
        elif typ == "pairs":
            pairs = []
            for item in (x.strip() for x in raw.split(",") if x.strip()):
                a, colon, b = item.partition(":")
                if not colon or not a.strip() or not b.strip():
                    raise SSPError(display, _describe(el, attr), f"{attr}: {item!r} is not name:name")
                pairs.append((a.strip(), b.strip()))
            changes[fname] = tuple(pairs)
        else:
            changes[fname] = raw
    events = []
    for child in el:
        if not isinstance(child.tag, str):  # comments, processing instructions
            continue
        if child.tag != f"{{{MASTER_NS}}}Event":
            raise SSPError(display, _describe(child), "unknown element in MasterSettings (known: Event)")
        desc = _describe(child, "time", "component", "variable")
        extra = set(child.attrib) - {"time", "component", "variable", "value"}
        missing = {"time", "component", "variable", "value"} - set(child.attrib)
        if extra or missing:
            raise SSPError(display, desc, f"an Event has exactly the attributes time, component, variable, "
                           f"value (missing {sorted(missing)}, unknown {sorted(extra)})")
        try:
            t_ev = float(child.get("time"))
        except ValueError:
            raise SSPError(display, desc, f"time {child.get('time')!r} is not a number") from None
        if not math.isfinite(t_ev):
            raise SSPError(display, desc, f"time {child.get('time')!r} is not finite")
        events.append(Event(t_ev, child.get("component"), child.get("variable"), child.get("value"),
                            (child.sourceline or 0) + off))
    if events:
        changes["events"] = tuple(sorted(events, key=lambda e: e.time_s))
    return replace(settings, **changes)


def check_settings(structure: SystemStructure, model_descriptions: Mapping[str, Any],
                   settings: MasterSettings) -> MasterSettings:
    """Check the settings against the system: components exist; events set a tunable parameter
    or an input, their values typed by the FMU.

    Raises
    ------
    SSPError
        Naming the SSD and the element at fault.
    """
    d = structure.display
    names = [c.name for c in structure.components]
    for n in settings.order:
        if n not in names:
            raise SSPError(d, "<m:MasterSettings order>", f"order names {n!r}, not a component "
                           f"(components: {', '.join(names)})")
    if settings.schedule == "staged-ascent" and settings.plant not in names:
        raise SSPError(d, "<m:MasterSettings>", f"plant {settings.plant!r} is not a component "
                       f"(components: {', '.join(names)})")
    for ev in settings.events:
        if ev.component not in names:
            raise SSPError(d, f"<m:Event component=\"{ev.component}\"> (line {ev.line})",
                           f"component {ev.component!r} is not a component (components: {', '.join(names)})")
    if settings.schedule == "staged-ascent" and settings.controller is not None and settings.controller not in names:
        raise SSPError(d, "<m:MasterSettings>", f"controller {settings.controller!r} is not a component "
                       f"(components: {', '.join(names)})")
    events = []
    for ev in settings.events:
        desc = f"<m:Event component=\"{ev.component}\" variable=\"{ev.variable}\"> (line {ev.line})"
        v = {x.name: x for x in model_descriptions[ev.component].modelVariables}.get(ev.variable)
        if v is None:
            raise SSPError(d, desc, f"{structure.component(ev.component).fmu.name} has no variable "
                           f"{ev.variable!r}")
        if not (v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")):
            raise SSPError(d, desc, f"{ev.variable!r} has causality {v.causality!r} and variability "
                           f"{v.variability!r}: only tunable parameters and inputs can change during a run")
        try:
            events.append(ev._replace(value=coerce_value(ev.value, v.type)))
        except (TypeError, ValueError) as exc:
            raise SSPError(d, desc, f"value {ev.value!r}: wrong type for {v.type}: {exc}") from None
    return replace(settings, events=tuple(events)) if events else settings


def settings_of(structure: SystemStructure, model_descriptions: Mapping[str, Any]) -> MasterSettings:
    """:func:`parse_settings` then :func:`check_settings`."""
    return check_settings(structure, model_descriptions, parse_settings(structure))


@dataclass(frozen=True)
class Scenario:
    """A scenario ready to run: the checked system, its FMUs' model descriptions, the master settings."""

    structure: SystemStructure
    model_descriptions: Mapping[str, Any]
    settings: MasterSettings


def load_scenario(path: Path, workdir: Path, fmu_dirs: Optional[Sequence[Path]] = None) -> Scenario:
    """:func:`orchestrator.ssp.read_scenario` and the master settings of its annotation.

    Raises
    ------
    SSPError
    """
    structure, mds = read_scenario(path, workdir, fmu_dirs)
    return Scenario(structure, mds, settings_of(structure, mds))
