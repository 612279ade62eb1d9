"""Units: SSD/SSV ``ssc:Units``, an FMU's UnitDefinitions, and the conversion between two units."""
from __future__ import annotations

from typing import Any, Mapping, Optional

from lxml import etree

from orchestrator.ssp.model import Unit
from orchestrator.ssp.xmlio import NS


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


def _unit_of(name: Optional[str], *tables: Mapping[str, Unit]) -> Optional[Unit]:
    if name is None:
        return None
    for t in tables:
        if name in t:
            return t[name]
    return None


def variable_unit(variable: Any) -> Optional[str]:
    """The unit of an fmpy model variable: its own, else that of its ``declaredType`` (None if neither)."""
    unit = getattr(variable, "unit", None)
    if unit:
        return unit
    dt = getattr(variable, "declaredType", None)
    return getattr(dt, "unit", None) or None
