"""The units our FMUs declare, with their SI base units (one table for the FMI 2.0 and 3.0 glue)."""
from __future__ import annotations

import math
from types import MappingProxyType
from typing import Mapping, Sequence
from xml.etree.ElementTree import Element, SubElement

#: Unit name -> (SI base-unit exponents, factor to SI) for UnitDefinitions (read-only).
UNITS: Mapping[str, tuple[dict[str, int], float]] = MappingProxyType({
    "1": ({}, 1.0),
    "s": ({"s": 1}, 1.0),
    "ft": ({"m": 1}, 0.3048),
    "ft/s": ({"m": 1, "s": -1}, 0.3048),
    "ft/s2": ({"m": 1, "s": -2}, 0.3048),
    "ft2": ({"m": 2}, 0.3048 ** 2),
    "lb": ({"kg": 1}, 0.45359237),  # weight in pounds (sea-level), as mass
    "lbf": ({"kg": 1, "m": 1, "s": -2}, 4.4482216152605),
    "lbf/ft2": ({"kg": 1, "m": -1, "s": -2}, 4.4482216152605 / 0.3048 ** 2),
    "slug": ({"kg": 1}, 14.5939029372064),
    "slug/ft3": ({"kg": 1, "m": -3}, 14.5939029372064 / 0.3048 ** 3),
    "slug/s": ({"kg": 1, "s": -1}, 14.5939029372064),
    "lb/s": ({"kg": 1, "s": -1}, 0.45359237),
    "deg": ({"rad": 1}, math.pi / 180.0),
    "rad": ({"rad": 1}, 1.0),
    "rad/s": ({"rad": 1, "s": -1}, 1.0),
    "1/deg": ({"rad": -1}, 180.0 / math.pi),
    "1/deg2": ({"rad": -2}, (180.0 / math.pi) ** 2),
    # Minimum-time costates (H(t_f) = -1): seconds per unit of the state.
    "s2/ft": ({"s": 2, "m": -1}, 1.0 / 0.3048),
    "s/ft": ({"s": 1, "m": -1}, 1.0 / 0.3048),
    "s/deg": ({"s": 1, "rad": -1}, 180.0 / math.pi),
    "s/rad": ({"s": 1, "rad": -1}, 1.0),
})


def insert_unit_definitions(root: Element, used: Sequence[str]) -> None:
    """Insert ``<UnitDefinitions>`` for the unit names ``used`` (keys of :data:`UNITS`) into a model
    description ``root``, after CoSimulation/ModelExchange (the FMI 2.0 and 3.0 schema order)."""
    defs = Element("UnitDefinitions")
    for u in used:
        exps, factor = UNITS[u]
        attrs = {k: str(v) for k, v in exps.items()}
        if factor != 1.0:
            attrs["factor"] = repr(factor)
        SubElement(SubElement(defs, "Unit", name=u), "BaseUnit", attrs)
    idx = next(i for i, ch in enumerate(list(root)) if ch.tag not in ("CoSimulation", "ModelExchange"))
    root.insert(idx, defs)
