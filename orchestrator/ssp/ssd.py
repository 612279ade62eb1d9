"""Reading an ``.ssd``: schema, the supported subset of SSP 1.0, bindings resolved; FMUs are not opened."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Mapping, Optional

from lxml import etree

from orchestrator.ssp.errors import SSPError
from orchestrator.ssp.mapping import apply_mapping, read_mapping, transformation
from orchestrator.ssp.model import Annotation, Component, Connection, Connector, ParameterValue, SystemStructure, Unit
from orchestrator.ssp.parameters import _VALUE_TYPES, _parameter_set, read_ssv
from orchestrator.ssp.units import _read_units
from orchestrator.ssp.xmlio import NS, _copy, _describe, _safe_relative, load_schema, parse_xml, validate_against_schema


FMU_MIME = "application/x-fmu-sharedlibrary"


SSV_MIME = "application/x-ssp-parameter-set"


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
        mapping = read_mapping(b, base, display, base_display, files, _safe_relative)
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
        out.extend(apply_mapping(values, mapping, prefix))
    return out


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
        tr = transformation(c, display, "a connection")
        if tr is not None and tr.kind != "linear":
            raise SSPError(display, tr.where, "only LinearTransformation is supported on connections")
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
                                      line=c.sourceline or 0,
                                      transform=(tr.factor, tr.offset) if tr is not None else None))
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
    annotations = _annotations(root)
    return SystemStructure(path, display, root.get("name"), system.get("name"), tuple(components),
                           tuple(connections), units, start, stop, annotations, tuple(files))


def _annotations(root: etree._Element) -> tuple[Annotation, ...]:
    """The vendor annotations of the SSD and of its DefaultExperiment, serialized, in document order."""
    out = []
    for where, path in (("DefaultExperiment", "ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation"),
                        ("SystemStructureDescription", "ssd:Annotations/ssc:Annotation")):
        for ann in root.findall(path, NS):
            out.append(Annotation(ann.get("type", ""), etree.tostring(ann, with_tail=False), ann.sourceline or 0, where))
    return tuple(out)
