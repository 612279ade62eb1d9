"""SSP parameter mappings (``.ssm`` files or inline ``ssm:ParameterMapping``): names and transformations.

A ``ParameterBinding`` may carry a ``ParameterMapping``: each ``MappingEntry`` renames a
parameter of the binding's source (``source``) to a parameter of the component or system
(``target``), optionally with a transformation (``ssc:LinearTransformation``,
``ssc:BooleanMappingTransformation``, ``ssc:IntegerMappingTransformation``) applied after the
unit conversion to the target's unit (SSP 1.0), and ``suppressUnitConversion``. Parameters the
mapping does not mention keep their names (with the binding's prefix). An
``EnumerationMappingTransformation`` is refused.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional

from lxml import etree

from orchestrator.ssp.errors import SSPError
from orchestrator.ssp.model import ParameterValue, Transform
from orchestrator.ssp.xmlio import NS, _copy, _describe, load_schema, parse_xml, validate_against_schema

SSM_MIME = "application/x-ssp-parameter-mapping"
_SSM = "http://ssp-standard.org/SSP1/SystemStructureParameterMapping"


@dataclass(frozen=True)
class MappingEntry:
    """``source`` (name in the parameter source) -> ``target`` (name in the component), transformation."""

    source: str
    target: str
    transform: Optional[Transform] = None
    suppress_unit_conversion: bool = False
    line: int = 0


def transformation(el: etree._Element, display: str, desc: str) -> Optional[Transform]:
    """The transformation child of a mapping entry or connection (None if none).

    Raises
    ------
    SSPError
        For an unsupported transformation (naming the element).
    """
    found = [t for t in el if isinstance(t.tag, str) and etree.QName(t).localname.endswith("Transformation")]
    if not found:
        return None
    t = found[0]
    local = etree.QName(t).localname
    where = _describe(t)
    if local == "LinearTransformation":
        return Transform("linear", float(t.get("factor", 1.0)), float(t.get("offset", 0.0)), where=where)
    if local in ("BooleanMappingTransformation", "IntegerMappingTransformation"):
        conv = (lambda x: x.strip() in ("true", "1")) if local.startswith("Boolean") else int
        table = tuple((conv(m.get("source")), conv(m.get("target"))) for m in t.findall("ssc:MapEntry", NS))
        return Transform("boolean" if local.startswith("Boolean") else "integer", table=table, where=where)
    raise SSPError(display, where, f"{local} is not supported in {desc} (supported: LinearTransformation, "
                   "BooleanMappingTransformation, IntegerMappingTransformation)")


def _entries(root: etree._Element, display: str) -> dict[str, MappingEntry]:
    out: dict[str, MappingEntry] = {}
    for e in root.findall(f"{{{_SSM}}}MappingEntry"):
        desc = _describe(e, "source", "target")
        if e.get("source") in out:
            raise SSPError(display, desc, f"parameter {e.get('source')!r} mapped twice")
        out[e.get("source")] = MappingEntry(e.get("source"), e.get("target"),
                                            transformation(e, display, "a parameter mapping"),
                                            e.get("suppressUnitConversion", "false") in ("true", "1"),
                                            e.sourceline or 0)
    return out


def read_mapping(binding: etree._Element, base: Path, display: str, base_display: str, files: list[str],
                 safe_relative) -> Optional[dict[str, MappingEntry]]:
    """The mapping of a ``ssd:ParameterBinding`` (None if it has none), by source name.

    Raises
    ------
    SSPError
        A broken mapping (schema, missing file, unsupported transformation).
    """
    pm = binding.find("ssd:ParameterMapping", NS)
    if pm is None:
        return None
    desc = _describe(pm, "source")
    if pm.get("type", SSM_MIME) != SSM_MIME:
        raise SSPError(display, desc, f"parameter mapping type {pm.get('type')!r} is not supported")
    if pm.get("sourceBase", "SSD") != "SSD":
        raise SSPError(display, desc, "sourceBase='component' is not supported")
    inline = pm.find(f"{{{_SSM}}}ParameterMapping")
    src = pm.get("source")
    if src and inline is not None:
        raise SSPError(display, desc, "both a source and an inline ssm:ParameterMapping")
    if src:
        rel = safe_relative(src, display, desc)
        path = base / rel
        if not path.is_file():
            raise SSPError(display, desc, f"parameter mapping {src!r} not found (looked for {path})")
        sub_display = f"{base_display}{rel}"
        root = parse_xml(path, sub_display).getroot()
        validate_against_schema(root, "SystemStructureParameterMapping.xsd", sub_display)
        files.append(str(rel))
        return _entries(root, sub_display)
    if inline is None:
        raise SSPError(display, desc, "a parameter mapping needs a source or an inline ssm:ParameterMapping")
    schema = load_schema("SystemStructureParameterMapping.xsd")
    if not schema.validate(etree.ElementTree(_copy(inline))):
        raise SSPError(display, _describe(inline), "inline parameter mapping not valid against "
                       f"SystemStructureParameterMapping.xsd: {schema.error_log[0].message}")
    return _entries(inline, display)


def apply_mapping(values: list[ParameterValue], mapping: Optional[dict[str, MappingEntry]],
                  prefix: str) -> list[tuple[str, ParameterValue]]:
    """(name in the component, value) of each value, renamed and given its transformation."""
    out = []
    for v in values:
        e = mapping.get(v.name) if mapping else None
        if e is None:
            out.append((prefix + v.name, v))
            continue
        changed = ParameterValue(e.target, v.type, v.value, None if e.suppress_unit_conversion else v.unit,
                                 v.file, v.line, None if e.suppress_unit_conversion else v.unit_definition,
                                 e.transform)
        out.append((e.target, changed))
    return out
