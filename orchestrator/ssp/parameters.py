"""Parameter values: ``.ssv`` parameter sets (and inline ones), typing, overrides, the values that apply."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping, Optional

from lxml import etree

from orchestrator.ssp.errors import SSPError
from orchestrator.ssp.model import Component, ParameterValue, SystemStructure, Unit
from orchestrator.ssp.units import _read_units
from orchestrator.ssp.xmlio import NS, _describe, parse_xml, validate_against_schema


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


def coerce_value(value: Any, typ: str) -> Any:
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
        component or variable, a variable that is not a settable parameter (inputs
        are refused: their values come from connections), or a value of the wrong type.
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
            if v.causality == "input":
                raise SSPError("overrides", where, "an input, not a parameter: its value comes from its "
                               "connection (or its start value); --set changes parameters only")
            if v.causality != "parameter" or v.variability == "constant":
                raise SSPError("overrides", where, f"causality {v.causality!r}: not a settable parameter")
            try:
                out.setdefault(comp, {})[var] = coerce_value(value, v.type)
            except (TypeError, ValueError) as exc:
                raise SSPError("overrides", where, f"wrong type for {v.type}: {exc}") from None
    return out


def effective_parameters(component: Component) -> dict[str, ParameterValue]:
    """The bound values that apply (later bindings override earlier ones), by variable name."""
    out: dict[str, ParameterValue] = {}
    for p in component.parameters:
        out[p.name] = p
    return out
