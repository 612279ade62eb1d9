"""SSP 1.0 scenarios: reading, validation against the schemas and the FMUs, packing.

What is read
------------
An ``.ssd`` file (or the ``SystemStructure.ssd`` of an ``.ssp`` archive) with
one ``System`` of FMU ``Component`` elements, their ``Connectors`` (types and
units), ``Connections`` between components, ``ParameterBindings`` (``.ssv``
files next to the SSD, or inline ``ParameterValues``) on components or on the
system (hierarchical names ``component.variable``, optional ``prefix``), the
``Units`` and the ``DefaultExperiment``. Everything else that changes the
meaning of the system (nested systems, signal dictionaries, system connectors,
parameter mappings, connection transformations, Model-Exchange components,
Enumeration/Binary values) is rejected with :class:`SSPError`; purely
graphical elements and foreign annotations are ignored.

Deviation from SSP 1.0 (deliberate): a bound parameter whose name matches no
variable of its component is an error (SSP says "ignored"), so that a typo in
a scenario cannot pass silently.

Master settings annotation
--------------------------
``DefaultExperiment/Annotations/Annotation`` of type
``org.als-hjb-guidance.master`` (:data:`MASTER_ANNOTATION_TYPE`) holding one
element ``MasterSettings`` in the namespace ``urn:als-hjb-guidance:master:1``
(:data:`MASTER_NS`). Its attributes, all optional (defaults in
:class:`MasterSettings`): ``stepsStage1``, ``stepsStage2`` (communication
steps per stage), ``maxExtraSteps`` (steps after the planned ones while the
engine still burns), ``plant`` and ``controller`` (component names), and the
role names of the few variables the master must know: ``tfPredOutput``
(controller, s), ``burningOutput``, ``velocityOutput`` (ft/s),
``weightOutput`` (lb), ``cutoffTimeOutput`` (s), ``stageTimeParameter`` (s),
``startTimeParameter`` (s) of the plant, ``statusOutput`` of the controller
(counted per value in the summary). Example::

    <ssc:Annotation type="org.als-hjb-guidance.master">
      <m:MasterSettings xmlns:m="urn:als-hjb-guidance:master:1"
                        stepsStage1="400" stepsStage2="400" plant="vehicle"/>
    </ssc:Annotation>

Safety
------
XML is parsed with entity resolution, DTD loading and network access off, and
documents with a DOCTYPE are refused. Archives are unpacked by
:func:`safe_extract`, which refuses absolute paths, ``..``, links, and more
than a size or entry limit.

Errors are :class:`SSPError`: one line naming the file and the element.
"""
from __future__ import annotations

import math
import os
import stat
import zipfile
import zlib
from dataclasses import dataclass, replace
from pathlib import Path, PurePosixPath
from typing import Any, Mapping, NamedTuple, Optional, Sequence

from lxml import etree

# ----------------------------------------------------------------------
# Namespaces and names

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
#: Annotation type of the master settings.
MASTER_ANNOTATION_TYPE = "org.als-hjb-guidance.master"
#: XML namespace of the ``MasterSettings`` element.
MASTER_NS = "urn:als-hjb-guidance:master:1"
#: Name of the system structure inside an ``.ssp`` archive.
SSD_IN_ARCHIVE = "SystemStructure.ssd"
#: Default limits of :func:`safe_extract`.
MAX_UNPACKED_BYTES = 512 * 1024 * 1024
MAX_ENTRIES = 20000

FMU_MIME = "application/x-fmu-sharedlibrary"
SSV_MIME = "application/x-ssp-parameter-set"

REPO_ROOT = Path(__file__).resolve().parent.parent
#: The project's scenario folder.
SSP_DIR = REPO_ROOT / "ssp"


class SSPError(Exception):
    """A scenario file is broken or unsupported: one line naming the file and the element.

    Parameters
    ----------
    file : str or Path
        The file at fault (an SSD, an SSV, an FMU or an archive).
    element : str
        The element at fault, e.g. ``<Connection startElement="vehicle" ...> (line 42)``.
    message : str
        What is wrong.
    """

    def __init__(self, file: Any, element: str, message: str) -> None:
        self.file = str(file)
        self.element = element
        self.detail = " ".join(str(message).split())
        super().__init__(f"{self.file}: {self.element}: {self.detail}" if element
                         else f"{self.file}: {self.detail}")


# ----------------------------------------------------------------------
# Data

@dataclass(frozen=True)
class Unit:
    """A unit: SI base-unit exponents, factor and offset (value_SI = factor * value + offset)."""

    name: str
    exponents: tuple[tuple[str, int], ...]
    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Connector:
    """A component connector: name, kind, type (Real, Integer, Boolean, String), unit."""

    name: str
    kind: str
    type: Optional[str]
    unit: Optional[str]
    line: int = 0


@dataclass(frozen=True)
class ParameterValue:
    """One bound value: FMI variable name, type, Python value, unit, where it came from."""

    name: str
    type: str
    value: Any
    unit: Optional[str]
    file: str
    line: int = 0
    unit_definition: Optional[Unit] = None


@dataclass(frozen=True)
class Component:
    """An FMU component of the system.

    ``parameters`` are the bound values in application order (later ones
    override earlier ones); ``fmu`` is the resolved FMU file (None until
    resolved).
    """

    name: str
    source: str
    connectors: tuple[Connector, ...]
    parameters: tuple[ParameterValue, ...] = ()
    fmu: Optional[Path] = None
    line: int = 0

    def connector(self, name: str) -> Optional[Connector]:
        return next((c for c in self.connectors if c.name == name), None)


@dataclass(frozen=True)
class Connection:
    """A connection start (output) -> end (input), with the unit conversion to apply.

    ``value_end = factor * value_start + offset`` (set by :func:`check_against_fmus`).
    """

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    suppress_unit_conversion: bool = False
    factor: float = 1.0
    offset: float = 0.0
    line: int = 0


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
    """Master settings of a scenario (the SSD annotation, see the module docstring)."""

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
    #: plant output -> plant output holding its value at the cut-off (used when present).
    cutoff_state_outputs: tuple[tuple[str, str], ...] = (("h_ft", "h_at_cutoff_ft"), ("V_ft_s", "V_at_cutoff_ft_s"),
                                                         ("gamma_deg", "gamma_at_cutoff_deg"),
                                                         ("weight_lb", "weight_at_cutoff_lb"))
    #: plant output -> controller parameter holding its target (terminal error).
    targets: tuple[tuple[str, str], ...] = (("h_ft", "h_f_ft"), ("V_ft_s", "V_f_ft_s"),
                                            ("gamma_deg", "gamma_f_deg"))
    #: Scenario events (``Event`` children of MasterSettings), by time.
    events: tuple[Event, ...] = ()


#: MasterSettings attribute in XML -> (field, type).
_MASTER_ATTRS: dict[str, tuple[str, type]] = {
    "stepsStage1": ("steps_stage1", int),
    "stepsStage2": ("steps_stage2", int),
    "maxExtraSteps": ("max_extra_steps", int),
    "plant": ("plant", str),
    "controller": ("controller", str),
    "tfPredOutput": ("tf_pred_output", str),
    "burningOutput": ("burning_output", str),
    "velocityOutput": ("velocity_output", str),
    "weightOutput": ("weight_output", str),
    "cutoffTimeOutput": ("cutoff_time_output", str),
    "stageTimeParameter": ("stage_time_parameter", str),
    "startTimeParameter": ("start_time_parameter", str),
    "statusOutput": ("status_output", str),
}


@dataclass(frozen=True)
class SystemStructure:
    """A scenario as read from an SSD (and resolved against its FMUs).

    Attributes
    ----------
    file : Path
        The SSD (inside an unpacked archive for an ``.ssp``).
    display : str
        How to name the SSD in messages (``x.ssp!SystemStructure.ssd`` for archives).
    name, system_name : str
        The SSD's and the system's names.
    components : tuple of Component
    connections : tuple of Connection
    units : dict
        Units declared in the SSD, by name.
    start_time_s, stop_time_s : float or None
        The default experiment, s.
    master : MasterSettings
    parameter_files : tuple of str
        The parameter sets bound (SSV paths relative to the SSD; ``inline`` for inline sets).
    archive : Path or None
        The ``.ssp`` the SSD came from.
    """

    file: Path
    display: str
    name: str
    system_name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]
    units: Mapping[str, Unit]
    start_time_s: Optional[float]
    stop_time_s: Optional[float]
    master: MasterSettings
    parameter_files: tuple[str, ...] = ()
    archive: Optional[Path] = None

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)


# ----------------------------------------------------------------------
# XML

def secure_parser() -> etree.XMLParser:
    """An lxml parser with entity resolution, DTD loading and network access off."""
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                           dtd_validation=False, huge_tree=False, remove_blank_text=False)


#: "<!DOCTYPE" in the encodings an XML parser auto-detects (UTF-8/ASCII, UTF-16, UTF-32).
_DOCTYPE_PATTERNS = tuple({"<!DOCTYPE".encode(e) for e in ("utf-8", "utf-16-le", "utf-16-be",
                                                          "utf-32-le", "utf-32-be")})


def refuse_doctype(data: bytes, display: str) -> None:
    """Refuse a document carrying a DOCTYPE *before* it is parsed.

    Entity declarations live only in a DOCTYPE; libxml2 expands internal entities in
    attribute values even with ``resolve_entities=False``, so an XML bomb must be
    stopped before parsing, not by inspecting the parsed tree (the parse is the attack).

    Raises
    ------
    SSPError
    """
    if any(pat in data for pat in _DOCTYPE_PATTERNS):
        raise SSPError(display, "<!DOCTYPE>", "DTDs and entity declarations are not supported "
                       "(no DOCTYPE allowed); refused before parsing")


def parse_xml(path: Path, display: Optional[str] = None) -> etree._ElementTree:
    """Parse an XML file safely; a DOCTYPE is refused.

    Raises
    ------
    SSPError
        If the file is missing, not well-formed, or carries a DOCTYPE.
    """
    display = display or str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SSPError(display, "", f"cannot read file ({exc.strerror or exc})") from None
    refuse_doctype(data, display)
    try:
        tree = etree.ElementTree(etree.fromstring(data, secure_parser()))
    except etree.XMLSyntaxError as exc:
        line = getattr(exc, "lineno", 0) or 0
        raise SSPError(display, f"line {line}", f"not well-formed XML: {exc.msg}") from None
    if tree.docinfo.doctype:
        raise SSPError(display, "<!DOCTYPE>", "DTDs are not supported (no DOCTYPE allowed)")
    return tree


def schema_dir() -> Path:
    """The SSP 1.0 XML schemas shipped with fmpy."""
    import fmpy.ssp

    return Path(fmpy.ssp.__file__).resolve().parent / "schema"


def load_schema(name: str) -> etree.XMLSchema:
    """The SSP schema ``name`` (e.g. ``SystemStructureDescription.xsd``) from fmpy."""
    path = schema_dir() / name
    return etree.XMLSchema(etree.parse(str(path), secure_parser()))


def validate_against_schema(root: etree._Element, schema_name: str, display: str) -> None:
    """Validate ``root`` against an SSP schema; raise :class:`SSPError` on the first error."""
    schema = load_schema(schema_name)
    if not schema.validate(root):
        err = schema.error_log[0]
        msg = err.message
        raise SSPError(display, f"line {err.line}", f"not valid against {schema_name}: {msg}")


def _tag(el: etree._Element) -> str:
    q = etree.QName(el)
    prefix = next((p for p, uri in NS.items() if uri == q.namespace), None)
    return f"{prefix}:{q.localname}" if prefix else q.localname


def _describe(el: etree._Element, *attrs: str) -> str:
    """``<ssd:Connection startElement="vehicle" ...> (line 12)`` for messages."""
    shown = " ".join(f'{a}="{el.get(a)}"' for a in attrs if el.get(a) is not None)
    return f"<{_tag(el)}{' ' + shown if shown else ''}> (line {el.sourceline})"


def _q(prefix: str, local: str) -> str:
    return f"{{{NS[prefix]}}}{local}"


# ----------------------------------------------------------------------
# Units

def _read_units(parent: Optional[etree._Element]) -> dict[str, Unit]:
    units: dict[str, Unit] = {}
    if parent is None:
        return units
    for u in parent.findall("ssc:Unit", NS):
        bu = u.find("ssc:BaseUnit", NS)
        exps = tuple(sorted((k, int(v)) for k, v in bu.attrib.items()
                            if k not in ("factor", "offset") and int(v) != 0))
        units[u.get("name")] = Unit(u.get("name"), exps, float(bu.get("factor", 1.0)),
                                    float(bu.get("offset", 0.0)))
    return units


def unit_conversion(from_unit: Unit, to_unit: Unit) -> tuple[float, float]:
    """(factor, offset) with ``value_to = factor * value_from + offset``.

    Raises
    ------
    ValueError
        If the units have different SI base-unit exponents.
    """
    if from_unit.exponents != to_unit.exponents:
        raise ValueError(f"unit {from_unit.name!r} cannot be converted to {to_unit.name!r} "
                         f"(different dimensions)")
    factor = from_unit.factor / to_unit.factor
    offset = (from_unit.offset - to_unit.offset) / to_unit.factor
    return factor, offset


def fmu_units(model_description) -> dict[str, Unit]:
    """The units of an fmpy ``ModelDescription`` (its UnitDefinitions) as :class:`Unit`."""
    units: dict[str, Unit] = {}
    for u in model_description.unitDefinitions or []:
        bu = u.baseUnit
        if bu is None:
            units[u.name] = Unit(u.name, (), 1.0, 0.0)
            continue
        exps = tuple(sorted((k, int(getattr(bu, k))) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                            if int(getattr(bu, k)) != 0))
        units[u.name] = Unit(u.name, exps, float(bu.factor), float(bu.offset))
    return units


# ----------------------------------------------------------------------
# Parameter sets

_VALUE_TYPES = ("Real", "Integer", "Boolean", "String")


def _parameter_set(root: etree._Element, display: str,
                   enclosing_units: Optional[Mapping[str, Unit]] = None) -> tuple[list[ParameterValue], dict[str, Unit]]:
    """The parameters of an ``ssv:ParameterSet`` element (already schema-valid).

    ``enclosing_units``: the units of the file that encloses an inline set (the
    SSD), which its values may reference too.
    """
    units = dict(enclosing_units or {})
    units.update(_read_units(root.find("ssv:Units", NS)))
    out: list[ParameterValue] = []
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        el = next(iter(p), None)
        while el is not None and not isinstance(el.tag, str):  # skip comments
            el = el.getnext()
        local = etree.QName(el).localname if el is not None else None
        if local not in _VALUE_TYPES:
            raise SSPError(display, _describe(p, "name"),
                           f"parameter type {local!r} is not supported (Real, Integer, Boolean, String)")
        raw = el.get("value")
        value: Any
        if local == "Real":
            value = float(raw)
        elif local == "Integer":
            value = int(raw)
        elif local == "Boolean":
            value = raw.strip() in ("true", "1")
        else:
            value = raw
        unit = el.get("unit") if local == "Real" else None
        if unit is not None and unit not in units:
            raise SSPError(display, _describe(p, "name"),
                           f"unit {unit!r} is not declared in the parameter set's Units"
                           + (" nor in the SSD's" if enclosing_units is not None else ""))
        out.append(ParameterValue(name, local, value, unit, display, p.sourceline or 0,
                                  units.get(unit) if unit is not None else None))
    return out, units


def read_ssv(path: Path, display: Optional[str] = None) -> tuple[list[ParameterValue], dict[str, Unit]]:
    """Read and validate an ``.ssv`` parameter set.

    Returns
    -------
    (list of ParameterValue, dict of Unit)
    """
    display = display or str(path)
    tree = parse_xml(path, display)
    validate_against_schema(tree.getroot(), "SystemStructureParameterValues.xsd", display)
    return _parameter_set(tree.getroot(), display)


# ----------------------------------------------------------------------
# SSD

def _master_settings(root: etree._Element, display: str) -> MasterSettings:
    settings = MasterSettings()
    found = None
    for ann in root.findall("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation", NS) + \
            root.findall("ssd:Annotations/ssc:Annotation", NS):
        if ann.get("type") != MASTER_ANNOTATION_TYPE:
            continue
        if found is not None:
            raise SSPError(display, _describe(ann, "type"), "more than one master-settings annotation")
        found = ann
    if found is None:
        return settings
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
            if v < (0 if attr == "maxExtraSteps" else 1):
                raise SSPError(display, _describe(el, attr), f"{attr} = {v} is out of range")
            changes[fname] = v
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
                            child.sourceline or 0))
    if events:
        changes["events"] = tuple(sorted(events, key=lambda e: e.time_s))
    return replace(settings, **changes)


def _connectors(el: etree._Element) -> tuple[Connector, ...]:
    out = []
    for c in el.findall("ssd:Connectors/ssd:Connector", NS):
        typ = unit = None
        for t in _VALUE_TYPES + ("Enumeration", "Binary"):
            te = c.find(f"ssc:{t}", NS)
            if te is not None:
                typ, unit = t, te.get("unit")
        out.append(Connector(c.get("name"), c.get("kind"), typ, unit, c.sourceline or 0))
    return tuple(out)


def _bindings(el: etree._Element, base: Path, display: str, base_display: str,
              ssd_units: Mapping[str, Unit], files: list[str]) -> list[tuple[str, ParameterValue]]:
    """(prefixed name, value) of every binding of ``el``, in document order."""
    out: list[tuple[str, ParameterValue]] = []
    for b in el.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        desc = _describe(b, "source", "prefix")
        if b.get("type", SSV_MIME) != SSV_MIME:
            raise SSPError(display, desc, f"parameter binding type {b.get('type')!r} is not supported")
        if b.get("sourceBase", "SSD") != "SSD":
            raise SSPError(display, desc, "sourceBase='component' is not supported")
        if b.find("ssd:ParameterMapping", NS) is not None:
            raise SSPError(display, desc, "parameter mappings are not supported")
        prefix = b.get("prefix", "")
        src = b.get("source")
        inline = b.find("ssd:ParameterValues", NS)
        if src is not None and inline is not None:
            raise SSPError(display, desc, "both a source and inline ParameterValues")
        if src is not None:
            rel = _safe_relative(src, display, desc)
            path = base / rel
            sub_display = f"{base_display}{rel}"
            if not path.is_file():
                raise SSPError(display, desc, f"parameter set {src!r} not found (looked for {path})")
            values, _ = read_ssv(path, sub_display)
            files.append(str(rel))
        elif inline is not None:
            ps = inline.find("ssv:ParameterSet", NS)
            if ps is None:
                raise SSPError(display, desc, "inline ParameterValues must hold an ssv:ParameterSet")
            schema = load_schema("SystemStructureParameterValues.xsd")
            # Validate a copy, so that line numbers in messages stay those of the SSD.
            if not schema.validate(etree.ElementTree(_copy(ps))):
                err = schema.error_log[0]
                raise SSPError(display, _describe(ps, "name"),
                               f"inline parameter set not valid against SystemStructureParameterValues.xsd: "
                               f"{err.message}")
            values, _ = _parameter_set(ps, display, ssd_units)
            files.append("inline")
        else:
            raise SSPError(display, desc, "a parameter binding needs a source or inline ParameterValues")
        out.extend((prefix + v.name, v) for v in values)
    return out


def _copy(el: etree._Element) -> etree._Element:
    return etree.fromstring(etree.tostring(el), secure_parser())


def _safe_relative(uri: str, display: str, desc: str) -> PurePosixPath:
    """A relative, in-tree path from an SSP URI (no scheme, absolute path or '..')."""
    if "://" in uri or uri.startswith("file:") or ":" in uri.split("/")[0]:
        raise SSPError(display, desc, f"only relative references are supported, not {uri!r}")
    p = PurePosixPath(uri)
    if p.is_absolute() or ".." in p.parts or "\\" in uri:
        raise SSPError(display, desc, f"reference {uri!r} leaves the scenario folder")
    return p


def read_ssd(path: Path, display: Optional[str] = None) -> SystemStructure:
    """Read and validate an SSD file (schema and supported subset); FMUs are not opened.

    Parameters
    ----------
    path : Path
        The ``.ssd`` file; ``.ssv`` sources are resolved relative to its folder.
    display : str, optional
        How to name the file in messages (default: the path).

    Raises
    ------
    SSPError
    """
    path = Path(path)
    display = display or str(path)
    tree = parse_xml(path, display)
    root = tree.getroot()
    validate_against_schema(root, "SystemStructureDescription.xsd", display)
    base = path.parent
    base_display = display[: len(display) - len(path.name)] if display.endswith(path.name) else ""
    units = _read_units(root.find("ssd:Units", NS))
    system = root.find("ssd:System", NS)
    sdesc = _describe(system, "name")
    if system.find("ssd:SignalDictionaries", NS) is not None:
        raise SSPError(display, sdesc, "signal dictionaries are not supported")
    if system.find("ssd:Connectors", NS) is not None:
        raise SSPError(display, sdesc, "system connectors are not supported (flat systems only)")
    files: list[str] = []
    components: list[Component] = []
    elements = system.find("ssd:Elements", NS)
    children = [] if elements is None else [e for e in elements if isinstance(e.tag, str)]
    for el in children:
        local = etree.QName(el).localname
        if local != "Component":
            raise SSPError(display, _describe(el, "name"), f"{local} elements are not supported (flat systems of FMUs only)")
        desc = _describe(el, "name", "source")
        if el.get("type", FMU_MIME) != FMU_MIME:
            raise SSPError(display, desc, f"component type {el.get('type')!r} is not supported (FMUs only)")
        if el.get("implementation", "any") not in ("any", "CoSimulation"):
            raise SSPError(display, desc, "only co-simulation FMUs are supported")
        name = el.get("name")
        if any(c.name == name for c in components):
            raise SSPError(display, desc, f"duplicate component name {name!r}")
        conns = _connectors(el)
        seen = set()
        for c in conns:
            if c.name in seen:
                raise SSPError(display, f"<ssd:Connector name=\"{c.name}\"> (line {c.line})",
                               f"duplicate connector on component {name!r}")
            seen.add(c.name)
            if c.type in ("Enumeration", "Binary"):
                raise SSPError(display, f"<ssd:Connector name=\"{c.name}\"> (line {c.line})",
                               f"connector type {c.type} is not supported")
            if c.unit is not None and c.unit not in units:
                raise SSPError(display, f"<ssd:Connector name=\"{c.name}\"> (line {c.line})",
                               f"unit {c.unit!r} is not declared in the SSD's Units")
        bound = _bindings(el, base, display, base_display, units, files)
        params = []
        for pname, v in bound:
            params.append(replace(v, name=pname))
        _safe_relative(el.get("source"), display, desc)
        components.append(Component(name, el.get("source"), conns, tuple(params), None, el.sourceline or 0))
    if not components:
        raise SSPError(display, sdesc, "the system has no components")
    # System-level bindings: hierarchical names component.variable; they take precedence.
    sys_bound = _bindings(system, base, display, base_display, units, files)
    by_name = {c.name: c for c in components}
    extra: dict[str, list[ParameterValue]] = {c.name: [] for c in components}
    for pname, v in sys_bound:
        comp, dot, var = pname.partition(".")
        if not dot or comp not in by_name:
            raise SSPError(v.file, f"<ssv:Parameter name=\"{v.name}\"> (line {v.line})",
                           f"system-level parameter {pname!r} does not name a component "
                           f"(expected component.variable with component in {sorted(by_name)})")
        extra[comp].append(replace(v, name=var))
    components = [replace(c, parameters=c.parameters + tuple(extra[c.name])) for c in components]
    connections = []
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        desc = _describe(c, "startElement", "startConnector", "endElement", "endConnector")
        if c.get("startElement") is None or c.get("endElement") is None:
            raise SSPError(display, desc, "connections to system connectors are not supported")
        if c.find("ssc:LinearTransformation", NS) is not None or len(
                [t for t in c if isinstance(t.tag, str) and etree.QName(t).localname.endswith("Transformation")]):
            raise SSPError(display, desc, "connection transformations are not supported")
        for end in ("start", "end"):
            comp = by_name.get(c.get(f"{end}Element"))
            if comp is None:
                raise SSPError(display, desc, f"{end}Element {c.get(end + 'Element')!r} is not a component "
                               f"(components: {', '.join(by_name)})")
            conn = comp.connector(c.get(f"{end}Connector"))
            if conn is None:
                raise SSPError(display, desc, f"connector {c.get(end + 'Connector')!r} is not declared on "
                               f"component {comp.name!r}")
            want = ("output",) if end == "start" else ("input",)
            if conn.kind not in want + ("inout",):
                raise SSPError(display, desc, f"{end} connector {comp.name}.{conn.name} has kind "
                               f"{conn.kind!r}, expected {want[0]!r}")
        connections.append(Connection(c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                                      c.get("endConnector"),
                                      c.get("suppressUnitConversion", "false") in ("true", "1"),
                                      line=c.sourceline or 0))
    ends = {}
    for cn in connections:
        key = (cn.end_element, cn.end_connector)
        if key in ends:
            raise SSPError(display, f"<ssd:Connection endElement=\"{cn.end_element}\" endConnector="
                           f"\"{cn.end_connector}\"> (line {cn.line})", "input connected twice")
        ends[key] = cn
    de = root.find("ssd:DefaultExperiment", NS)
    start = stop = None
    if de is not None:
        start = float(de.get("startTime")) if de.get("startTime") is not None else None
        stop = float(de.get("stopTime")) if de.get("stopTime") is not None else None
    master = _master_settings(root, display)
    if master.plant not in by_name:
        raise SSPError(display, "<m:MasterSettings>", f"plant {master.plant!r} is not a component "
                       f"(components: {', '.join(by_name)})")
    for ev in master.events:
        if ev.component not in by_name:
            raise SSPError(display, f"<m:Event component=\"{ev.component}\"> (line {ev.line})",
                           f"component {ev.component!r} is not a component (components: {', '.join(by_name)})")
    if master.controller is not None and master.controller not in by_name:
        raise SSPError(display, "<m:MasterSettings>", f"controller {master.controller!r} is not a component "
                       f"(components: {', '.join(by_name)})")
    return SystemStructure(path, display, root.get("name"), system.get("name"), tuple(components),
                           tuple(connections), units, start, stop, master, tuple(files))


# ----------------------------------------------------------------------
# Resolution against the FMUs

def default_fmu_dirs() -> list[Path]:
    """Where FMUs of a bare ``.ssd`` are looked for after its own folder: ./build, <repo>/build."""
    out = [Path.cwd() / "build", REPO_ROOT / "build"]
    uniq: list[Path] = []
    for p in out:
        if p.resolve() not in [u.resolve() for u in uniq]:
            uniq.append(p)
    return uniq


def locate_fmus(structure: SystemStructure, fmu_dirs: Sequence[Path] = ()) -> SystemStructure:
    """Resolve each component's ``source`` to an FMU file.

    Looked for, in order: relative to the SSD's folder (the archive layout,
    ``resources/X.fmu``); then ``<dir>/<basename>`` for each of ``fmu_dirs``.

    Raises
    ------
    SSPError
        Naming the component whose FMU is missing.
    """
    comps = []
    for c in structure.components:
        rel = PurePosixPath(c.source)
        cands = [structure.file.parent / rel] + [Path(d) / rel.name for d in fmu_dirs]
        found = next((p for p in cands if p.is_file()), None)
        if found is None:
            raise SSPError(structure.display, f"<ssd:Component name=\"{c.name}\" source=\"{c.source}\"> "
                           f"(line {c.line})", "FMU not found (looked in: "
                           + ", ".join(str(p) for p in cands) + ")")
        comps.append(replace(c, fmu=found.resolve()))
    return replace(structure, components=tuple(comps))


#: FMI 3.0 type name -> SSP 1.0 type name (FMI 2.0 names are SSP's).
_SSP_TYPE_OF_FMI3 = {"Float64": "Real", "Float32": "Real", "Int8": "Integer", "UInt8": "Integer",
                     "Int16": "Integer", "UInt16": "Integer", "Int32": "Integer", "UInt32": "Integer",
                     "Int64": "Integer", "UInt64": "Integer"}


def _as_ssp_typed(v: Any) -> Any:
    """An fmpy variable with its type spelled as SSP 1.0 does (FMI 3.0 Float64 -> Real, Int32 -> Integer)."""
    typ = _SSP_TYPE_OF_FMI3.get(v.type)
    if typ is None:
        return v
    import copy

    w = copy.copy(v)
    w.type = typ
    return w


def read_model_descriptions(structure: SystemStructure, fmi_versions: Sequence[str] = ("2.0",)) -> dict[str, Any]:
    """fmpy model descriptions of every (located) component, by component name.

    Raises
    ------
    SSPError
        If an FMU cannot be read or is not a co-simulation FMU of one of
        ``fmi_versions`` (the master runs FMI 2.0; packing also accepts 3.0).
    """
    from fmpy import read_model_description

    out = {}
    for c in structure.components:
        if c.fmu is None:
            raise SSPError(structure.display, f"<ssd:Component name=\"{c.name}\">", "FMU not located")
        try:
            _check_zip(c.fmu)
            _check_model_description_xml(c.fmu)
            md = read_model_description(str(c.fmu), validate=False)
        except SSPError:
            raise
        except Exception as exc:  # noqa: BLE001 -- fmpy raises plain Exceptions
            raise SSPError(c.fmu, "modelDescription.xml", f"cannot read the FMU: {exc}") from None
        if md.fmiVersion not in fmi_versions or md.coSimulation is None:
            raise SSPError(c.fmu, "modelDescription.xml",
                           f"not an FMI {'/'.join(fmi_versions)} co-simulation FMU (fmiVersion "
                           f"{md.fmiVersion}, coSimulation {'yes' if md.coSimulation else 'no'})")
        out[c.name] = md
    return out


#: Largest modelDescription.xml accepted, bytes (ours are ~40 kB).
MAX_MODEL_DESCRIPTION_BYTES = 16 * 1024 * 1024


def _check_model_description_xml(path: Path) -> None:
    """fmpy parses modelDescription.xml with lxml's default parser (entities on): refuse a
    DOCTYPE (XML bomb, external entities) and an oversized file before fmpy sees it."""
    with zipfile.ZipFile(path) as z:
        info = z.getinfo("modelDescription.xml")
        if info.file_size > MAX_MODEL_DESCRIPTION_BYTES:
            raise SSPError(path, "modelDescription.xml", f"{info.file_size} bytes exceeds the limit "
                           f"{MAX_MODEL_DESCRIPTION_BYTES}")
        with z.open(info) as f:
            data = f.read(MAX_MODEL_DESCRIPTION_BYTES + 1)
    refuse_doctype(data, f"{path}!modelDescription.xml")


def _check_zip(path: Path) -> None:
    try:
        with zipfile.ZipFile(path) as z:
            z.getinfo("modelDescription.xml")
    except KeyError:
        raise SSPError(path, "", "no modelDescription.xml in the FMU") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise SSPError(path, "", f"not a valid FMU (zip) archive: {exc}") from None


def _unit_of(name: Optional[str], *tables: Mapping[str, Unit]) -> Optional[Unit]:
    if name is None:
        return None
    for t in tables:
        if name in t:
            return t[name]
    return None


def check_against_fmus(structure: SystemStructure, model_descriptions: Mapping[str, Any]) -> SystemStructure:
    """Check connectors, connections and parameters against the FMUs' model descriptions.

    Sets the unit conversion of each connection (factor, offset) and converts
    bound Real values to the FMU variable's unit.

    Raises
    ------
    SSPError
        Unknown connector or parameter, wrong causality or type, units that
        differ and cannot be converted.
    """
    d = structure.display
    causality_of_kind = {"input": ("input",), "output": ("output",), "parameter": ("parameter",),
                         "calculatedParameter": ("calculatedParameter",), "inout": ("input", "output")}
    comps = []
    for c in structure.components:
        md = model_descriptions[c.name]
        variables = {v.name: v for v in md.modelVariables}
        funits = fmu_units(md)
        for con in c.connectors:
            cdesc = f"<ssd:Connector name=\"{con.name}\"> (line {con.line}) of component {c.name!r}"
            v = variables.get(con.name)
            if v is None:
                raise SSPError(d, cdesc, f"no variable {con.name!r} in {c.fmu.name}")
            v = _as_ssp_typed(v)
            if v.causality not in causality_of_kind[con.kind]:
                raise SSPError(d, cdesc, f"kind {con.kind!r} but {c.fmu.name} declares causality {v.causality!r}")
            if con.type is not None and con.type != v.type:
                raise SSPError(d, cdesc, f"type {con.type} but {c.fmu.name} declares {v.type}")
            if con.unit is not None and v.type == "Real" and (v.unit or None) != con.unit:
                cu = _unit_of(con.unit, structure.units)
                fu = _unit_of(v.unit, funits, structure.units)
                if cu is None or fu is None or cu.exponents != fu.exponents or \
                        not math.isclose(cu.factor, fu.factor, rel_tol=1e-12) or cu.offset != fu.offset:
                    raise SSPError(d, cdesc, f"unit {con.unit!r} differs from the FMU's unit "
                                   f"{v.unit!r} (connector units must match their FMU variables)")
        params = []
        for p in c.parameters:
            pdesc = f"<ssv:Parameter name=\"{p.name}\"> (line {p.line}) for component {c.name!r}"
            v = variables.get(p.name)
            if v is None:
                raise SSPError(p.file, pdesc, f"unknown parameter: {c.fmu.name} has no variable {p.name!r}")
            v = _as_ssp_typed(v)
            if v.causality not in ("parameter", "input") or v.variability == "constant":
                raise SSPError(p.file, pdesc, f"{p.name!r} has causality {v.causality!r} and variability "
                               f"{v.variability!r}: not settable by a parameter binding")
            if v.type != p.type and not (v.type == "Enumeration" and p.type == "Integer"):
                raise SSPError(p.file, pdesc, f"wrong type: the parameter set gives {p.type}, "
                               f"{c.fmu.name} declares {v.type}")
            value = p.value
            if p.type == "Real":
                if not math.isfinite(value):
                    raise SSPError(p.file, pdesc, f"value {value!r} is not finite")
                if p.unit is not None and p.unit != (v.unit or None):
                    pu = p.unit_definition or _unit_of(p.unit, structure.units)
                    fu = _unit_of(v.unit, funits, structure.units)
                    if pu is None or fu is None:
                        raise SSPError(p.file, pdesc, f"unit {p.unit!r} differs from the FMU's unit "
                                       f"{v.unit!r} and cannot be converted")
                    try:
                        f, o = unit_conversion(pu, fu)
                    except ValueError as exc:
                        raise SSPError(p.file, pdesc, str(exc)) from None
                    value = f * value + o
            params.append(replace(p, value=value, unit=v.unit if p.type == "Real" else None,
                                  unit_definition=None))
        comps.append(replace(c, parameters=tuple(params)))
    structure = replace(structure, components=tuple(comps))
    # Connections: types and units.
    conns = []
    for cn in structure.connections:
        desc = (f"<ssd:Connection startElement=\"{cn.start_element}\" startConnector=\"{cn.start_connector}\" "
                f"endElement=\"{cn.end_element}\" endConnector=\"{cn.end_connector}\"> (line {cn.line})")
        vs = {v.name: v for v in model_descriptions[cn.start_element].modelVariables}[cn.start_connector]
        ve = {v.name: v for v in model_descriptions[cn.end_element].modelVariables}[cn.end_connector]
        if vs.type != ve.type:
            raise SSPError(d, desc, f"type mismatch: {cn.start_element}.{cn.start_connector} is {vs.type}, "
                           f"{cn.end_element}.{cn.end_connector} is {ve.type}")
        factor, offset = 1.0, 0.0
        if vs.type == "Real" and not cn.suppress_unit_conversion:
            su = structure.component(cn.start_element).connector(cn.start_connector).unit or vs.unit
            eu = structure.component(cn.end_element).connector(cn.end_connector).unit or ve.unit
            if (su or None) != (eu or None):
                us = _unit_of(su, structure.units, fmu_units(model_descriptions[cn.start_element]))
                ue = _unit_of(eu, structure.units, fmu_units(model_descriptions[cn.end_element]))
                if us is None or ue is None:
                    raise SSPError(d, desc, f"units differ ({su!r} -> {eu!r}) and one of them has no "
                                   "definition: cannot convert")
                try:
                    factor, offset = unit_conversion(us, ue)
                except ValueError as exc:
                    raise SSPError(d, desc, f"mismatched units: {exc}") from None
        conns.append(replace(cn, factor=factor, offset=offset))
    structure = replace(structure, connections=tuple(conns))
    # Events: a tunable parameter or an input of the FMU, value typed by the FMU.
    events = []
    for ev in structure.master.events:
        desc = f"<m:Event component=\"{ev.component}\" variable=\"{ev.variable}\"> (line {ev.line})"
        v = {x.name: x for x in model_descriptions[ev.component].modelVariables}.get(ev.variable)
        if v is None:
            raise SSPError(d, desc, f"{structure.component(ev.component).fmu.name} has no variable "
                           f"{ev.variable!r}")
        if not (v.causality == "input" or (v.causality == "parameter" and v.variability == "tunable")):
            raise SSPError(d, desc, f"{ev.variable!r} has causality {v.causality!r} and variability "
                           f"{v.variability!r}: only tunable parameters and inputs can change during a run")
        try:
            events.append(ev._replace(value=_coerce(ev.value, v.type)))
        except (TypeError, ValueError) as exc:
            raise SSPError(d, desc, f"value {ev.value!r}: wrong type for {v.type}: {exc}") from None
    if events:
        structure = replace(structure, master=replace(structure.master, events=tuple(events)))
    return structure


def _coerce(value: Any, typ: str) -> Any:
    if typ == "Real":
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{value!r} is not a finite number")
        return v
    if typ in ("Integer", "Enumeration"):
        if isinstance(value, float) and not value.is_integer():
            raise ValueError(f"{value!r} is not an integer")
        return int(value)
    if typ == "Boolean":
        if isinstance(value, str):
            low = value.strip().lower()
            if low not in ("true", "false", "1", "0"):
                raise ValueError(f"{value!r} is not a Boolean (true/false)")
            return low in ("true", "1")
        return bool(value)
    if typ == "String":
        return str(value)
    raise ValueError(f"type {typ} is not supported")


def check_overrides(structure: SystemStructure, model_descriptions: Mapping[str, Any],
                    overrides: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Validate and type parameter overrides ``component -> {variable: value}``.

    Values may be text (command line) or numbers; they are converted to the
    FMU variable's type (no unit conversion: the FMU's unit is meant).

    Raises
    ------
    SSPError
        Naming ``component.variable`` (file ``overrides``) for an unknown
        component or variable, a variable that is not a settable parameter or
        input, or a value of the wrong type.
    """
    out: dict[str, dict[str, Any]] = {}
    names = [c.name for c in structure.components]
    for comp, values in overrides.items():
        if comp not in model_descriptions:
            raise SSPError("overrides", comp, f"unknown component (components: {', '.join(names)})")
        variables = {v.name: v for v in model_descriptions[comp].modelVariables}
        for var, value in values.items():
            v = variables.get(var)
            where = f"{comp}.{var}"
            if v is None:
                raise SSPError("overrides", where, "unknown parameter: no such variable in the FMU")
            if v.causality not in ("parameter", "input") or v.variability == "constant":
                raise SSPError("overrides", where, f"causality {v.causality!r}: not a settable parameter")
            try:
                out.setdefault(comp, {})[var] = _coerce(value, v.type)
            except (TypeError, ValueError) as exc:
                raise SSPError("overrides", where, f"wrong type for {v.type}: {exc}") from None
    return out


def effective_parameters(component: Component) -> dict[str, ParameterValue]:
    """The bound values that apply (later bindings override earlier ones), by variable name."""
    out: dict[str, ParameterValue] = {}
    for p in component.parameters:
        out[p.name] = p
    return out


# ----------------------------------------------------------------------
# Archives

def safe_extract(archive: Path, dest: Path, *, max_bytes: int = MAX_UNPACKED_BYTES,
                 max_entries: int = MAX_ENTRIES) -> Path:
    """Unpack a zip archive (``.ssp``, ``.fmu``) into ``dest`` refusing unsafe entries.

    Refused: absolute paths, drive letters, backslashes, ``..`` components,
    symbolic links and other non-regular files, more than ``max_entries``
    entries, more than ``max_bytes`` unpacked (counted while writing, so a
    lying header does not help).

    Raises
    ------
    SSPError
        Naming the archive and the entry.
    """
    archive = Path(archive)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    root = dest.resolve()
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SSPError(archive, "", f"not a valid zip archive: {exc}") from None
    with zf:
        infos = zf.infolist()
        if len(infos) > max_entries:
            raise SSPError(archive, "", f"{len(infos)} entries, more than the limit {max_entries}")
        declared = sum(i.file_size for i in infos)
        if declared > max_bytes:
            raise SSPError(archive, "", f"unpacked size {declared} bytes exceeds the limit {max_bytes}")
        total = 0
        seen: set[str] = set()
        for info in infos:
            name = info.filename
            entry = f"entry {name!r}"
            key = PurePosixPath(name).as_posix().rstrip("/")
            if key in seen:  # a second copy would silently replace the first
                raise SSPError(archive, entry, "duplicate entry name in archive")
            seen.add(key)
            mode = (info.external_attr >> 16) & 0xFFFF
            if "\\" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":"):
                raise SSPError(archive, entry, "absolute path or backslash in archive entry")
            parts = PurePosixPath(name).parts
            if ".." in parts:
                raise SSPError(archive, entry, "'..' in archive entry")
            ftype = stat.S_IFMT(mode)  # 0 when the archiver wrote permission bits only
            if ftype and ftype not in (stat.S_IFREG, stat.S_IFDIR):
                raise SSPError(archive, entry, "links and special files are not allowed in archives")
            target = (root / name).resolve()
            if target != root and root not in target.parents:
                raise SSPError(archive, entry, "entry leaves the extraction folder")
            if not info.is_dir() and target == root:
                raise SSPError(archive, entry, "a file entry names the extraction folder itself")
            try:
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(info) as src, open(target, "wb") as out:
                    while True:
                        chunk = src.read(1 << 20)
                        if not chunk:
                            break
                        total += len(chunk)
                        if total > max_bytes:
                            raise SSPError(archive, entry, f"unpacked size exceeds the limit {max_bytes} bytes")
                        out.write(chunk)
            except OSError as exc:  # e.g. a file entry and a folder entry of the same name
                raise SSPError(archive, entry, f"cannot unpack: {exc.strerror or exc}") from None
            except (zipfile.BadZipFile, EOFError, zlib.error) as exc:  # corrupt data or CRC
                raise SSPError(archive, entry, f"corrupt archive entry: {exc}") from None
    return dest


def read_scenario(path: Path, workdir: Path, fmu_dirs: Optional[Sequence[Path]] = None) -> tuple[SystemStructure, dict]:
    """Read an ``.ssp`` or ``.ssd``, locate its FMUs, check everything against them.

    Parameters
    ----------
    path : Path
        ``.ssp`` archive (unpacked into ``workdir/ssp``) or ``.ssd`` file (its
        FMUs: relative to it, then in ``fmu_dirs``, default :func:`default_fmu_dirs`).
    workdir : Path
        A scratch folder that outlives the returned structure.

    Returns
    -------
    (SystemStructure, dict of fmpy ModelDescription by component name)

    Raises
    ------
    SSPError
    """
    path = Path(path)
    if not path.exists():
        raise SSPError(path, "", "file not found")
    if path.suffix.lower() == ".ssp":
        unpacked = safe_extract(path, Path(workdir) / "ssp")
        ssd = unpacked / SSD_IN_ARCHIVE
        if not ssd.is_file():
            raise SSPError(path, SSD_IN_ARCHIVE, "the archive has no SystemStructure.ssd")
        structure = read_ssd(ssd, f"{path}!{SSD_IN_ARCHIVE}")
        structure = replace(structure, archive=path.resolve())
        structure = locate_fmus(structure, ())
    elif path.suffix.lower() == ".ssd":
        structure = read_ssd(path)
        structure = locate_fmus(structure, default_fmu_dirs() if fmu_dirs is None else fmu_dirs)
    else:
        raise SSPError(path, "", "expected an .ssp archive or an .ssd file")
    mds = read_model_descriptions(structure)
    structure = check_against_fmus(structure, mds)
    return structure, mds


def pack_ssp(ssd: Path, out: Path, fmu_dirs: Sequence[Path], fmi_versions: Sequence[str] = ("2.0",)) -> Path:
    """Pack an ``.ssp``: SystemStructure.ssd, its .ssv files and resources/*.fmu.

    The SSD is validated first (schema, supported subset; its FMUs are
    checked against it), so a broken scenario is not packed.

    Parameters
    ----------
    ssd : Path
        The ``.ssd`` (its ``.ssv`` sources next to it).
    out : Path
        The ``.ssp`` to write (replaced atomically).
    fmu_dirs : sequence of Path
        Where the FMUs are (by the basename of each component's source).

    Returns
    -------
    Path

    Raises
    ------
    SSPError
    """
    ssd = Path(ssd)
    structure = locate_fmus(read_ssd(ssd), fmu_dirs)
    check_against_fmus(structure, read_model_descriptions(structure, fmi_versions))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part")
    with zipfile.ZipFile(part, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.write(ssd, SSD_IN_ARCHIVE)
        for f in dict.fromkeys(structure.parameter_files):
            if f != "inline":
                z.write(ssd.parent / f, f)
        for c in structure.components:
            z.write(c.fmu, str(PurePosixPath(c.source)), compress_type=zipfile.ZIP_STORED)
    os.replace(part, out)
    return out


def pack_all(out_dir: Path, fmu_dir: Optional[Path] = None, ssp_dir: Path = SSP_DIR,
             fmi_versions: Sequence[str] = ("2.0",)) -> tuple[list[Path], list[str]]:
    """Pack every ``ssp_dir/*.ssd`` whose FMUs exist in ``fmu_dir`` into ``out_dir/<stem>.ssp``.

    Returns
    -------
    (list of Path, list of str)
        The archives written, and one line per SSD skipped (with the reason:
        a missing FMU, e.g. one not built yet).

    Raises
    ------
    SSPError
        For a broken scenario (other than a missing FMU).
    """
    out_dir = Path(out_dir)
    fmu_dir = out_dir if fmu_dir is None else Path(fmu_dir)
    written, skipped = [], []
    for ssd in sorted(Path(ssp_dir).glob("*.ssd")):
        structure = read_ssd(ssd)
        missing = [c for c in structure.components
                   if not (fmu_dir / PurePosixPath(c.source).name).is_file()]
        if missing:
            skipped.append(f"{ssd.name}: skipped, FMU {PurePosixPath(missing[0].source).name} not in {fmu_dir}")
            continue
        written.append(pack_ssp(ssd, out_dir / f"{ssd.stem}.ssp", [fmu_dir], fmi_versions))
    return written, skipped
