"""Thin FMI 2.0 glue shared by our pythonfmu slaves: units, descriptions, initial values, FMU state.

pythonfmu 0.7.0 writes neither units nor ``UnitDefinitions`` and leaves
``ModelStructure/InitialUnknowns`` empty. :class:`UnitSlave` fixes both when the
model description is generated: every variable is registered with a unit and a
description; the units used are declared with their SI base units so that other
tools can convert. Variables of a table (:mod:`fmus.common.slave`) are declared
by :meth:`UnitSlave._register_var`: outputs are ``initial="calculated"`` (no start
value) and listed in ``ModelStructure/InitialUnknowns`` with the parameters (and
inputs) their initial value depends on, or ``initial="exact"`` with a start value
that holds whatever the parameters. A slave that mixes in
:class:`fmus.common.slave.SlaveCore` declares ``canGetAndSetFMUstate`` and
``canSerializeFMUstate``.

Host requirements: pythonfmu runs the slave in the Python that the FMU binary
finds on the host; it needs numpy and scipy (:mod:`fmus.common.requirements`).

No module-level mutable state: everything lives on the slave instance.
"""
from __future__ import annotations

from types import MappingProxyType
from typing import Any, Callable, Mapping, Optional
from xml.etree.ElementTree import Element, SubElement

from fmus.common.slave import validate_vehicle_data, vehicle_data_from  # noqa: F401 (re-exported)
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real, String, Boolean
from pythonfmu.enums import Fmi2Status

from fmus.common.host import settle
from fmus.common.units import UNITS, insert_unit_definitions  # noqa: E402,F401 (one table for FMI 2.0 and 3.0)

_CAUSALITY: Mapping[str, Fmi2Causality] = MappingProxyType({
    "parameter": Fmi2Causality.parameter,
    "input": Fmi2Causality.input,
    "output": Fmi2Causality.output,
    "local": Fmi2Causality.local,
})


class UnitSlave(Fmi2Slave):
    """A pythonfmu slave whose variables all carry a unit and a description.

    Our slaves are sampled-data components: their outputs change only in
    ``do_step`` (and at initialization), never when an input is set, so every
    output is declared with ``dependencies=""`` (no direct feedthrough) and a
    master or tool sees no algebraic loop in a plant-controller ring.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._units: dict[str, str] = {}
        # In a built FMU: isolate its code from the host's and from other FMUs' (fmus/common/host.py).
        settle(self, kwargs.get("resources"))

    # ------------------------------------------------------------------
    def add_real(self, name: str, causality: str, unit: str, description: str, *,
                 tunable: bool = False, getter: Optional[Callable[[], float]] = None,
                 setter: Optional[Callable[[float], None]] = None) -> None:
        """Register a Real variable; its start value is the attribute's current value."""
        if unit not in UNITS:
            raise ValueError(f"unit {unit!r} of variable {name!r} is not declared in fmus.common.fmi.UNITS")
        self._register(Real, name, causality, description, tunable, getter, setter)
        self._units[name] = unit

    def add_integer(self, name: str, causality: str, description: str, *, tunable: bool = False,
                    getter=None, setter=None) -> None:
        self._register(Integer, name, causality, description, tunable, getter, setter)

    def add_boolean(self, name: str, causality: str, description: str, *, tunable: bool = False,
                    getter=None, setter=None) -> None:
        self._register(Boolean, name, causality, description, tunable, getter, setter)

    def add_string(self, name: str, causality: str, description: str, *, tunable: bool = False,
                   getter=None, setter=None) -> None:
        self._register(String, name, causality, description, tunable, getter, setter)

    def _register(self, cls, name, causality, description, tunable, getter, setter) -> None:
        c = _CAUSALITY[causality]
        kw: dict[str, Any] = dict(causality=c, description=description)
        if causality == "parameter":
            kw["variability"] = Fmi2Variability.tunable if tunable else Fmi2Variability.fixed
        elif causality == "output":
            kw["variability"] = Fmi2Variability.continuous if cls is Real else Fmi2Variability.discrete
            kw["initial"] = Fmi2Initial.exact
        elif causality == "input":
            kw["variability"] = Fmi2Variability.continuous if cls is Real else Fmi2Variability.discrete
        if getter is not None:
            kw["getter"] = getter
        if setter is not None:
            kw["setter"] = setter
        self.register_variable(cls(name, **kw))

    def _fail(self, message: str) -> bool:
        """Log ``message`` at error level and return False (fmi2Discard from ``do_step``).

        pythonfmu 0.7.0 maps a False ``do_step`` to fmi2Discard and any Python
        exception to fmi2Fatal; fmi2Error is not reachable from Python.
        """
        self.log(message, Fmi2Status.error)
        return False

    def _log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    # -- reading values: the table's in one pass (SlaveCore._table_values), else pythonfmu's loop
    def _table_values(self, vrs, var_class: type, convert) -> None:
        """None: a slave without a :class:`fmus.common.slave.SlaveCore` table reads through pythonfmu
        (SlaveCore, mixed in before this class, overrides this)."""
        return None

    def get_real(self, vrs):
        values = self._table_values(vrs, Real, float)
        return super().get_real(vrs) if values is None else values

    def get_integer(self, vrs):
        values = self._table_values(vrs, Integer, int)
        return super().get_integer(vrs) if values is None else values

    def get_boolean(self, vrs):
        values = self._table_values(vrs, Boolean, bool)
        return super().get_boolean(vrs) if values is None else values

    def _log_warning(self, message: str) -> None:
        self.log(message, Fmi2Status.warning)

    def _log_info(self, message: str) -> None:
        self.log(message, Fmi2Status.ok)

    def _register_var(self, var, getter: Optional[Callable[[], Any]] = None) -> None:
        """Register a :class:`fmus.common.slave.Var` (calculated outputs read through ``getter``)."""
        c = _CAUSALITY[var.causality]
        cls = {float: Real, int: Integer, bool: Boolean, str: String}[var.type]
        kw: dict[str, Any] = dict(causality=c, description=var.description)
        if var.causality == "parameter":
            kw["variability"] = Fmi2Variability.tunable if var.tunable else Fmi2Variability.fixed
        elif var.causality in ("output", "input"):
            kw["variability"] = Fmi2Variability.continuous if cls is Real else Fmi2Variability.discrete
        if var.causality == "output":
            kw["initial"] = Fmi2Initial.calculated if var.calculated else Fmi2Initial.exact
        if getter is not None:
            kw["getter"] = getter
        if var.type is float:
            if var.unit not in UNITS:
                raise ValueError(f"unit {var.unit!r} of variable {var.name!r} is not declared in "
                                 "fmus.common.fmi.UNITS")
            self._units[var.name] = var.unit
        self.register_variable(cls(var.name, **kw))

    # ------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 (pythonfmu's signature)
        """The model description with units, UnitDefinitions, ``dependencies=""`` on every output,
        the initial unknowns with their dependencies, and the FMU-state capabilities of a table slave."""
        options = dict(model_options)
        if hasattr(self, "_capture_state"):
            options.setdefault("canGetAndSetFMUstate", True)
            options.setdefault("canSerializeFMUstate", True)
        root = super().to_xml(options)
        outputs = root.find("ModelStructure/Outputs")
        if outputs is not None:
            for unknown in outputs.findall("Unknown"):
                unknown.set("dependencies", "")
        table = getattr(self, "VARIABLES", ())
        calculated = [v for v in table if v.calculated]
        if calculated:
            from fmus.common.slave import initial_dependencies

            index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
            structure = root.find("ModelStructure")
            initial = SubElement(structure, "InitialUnknowns")
            for var in sorted(calculated, key=lambda v: index[v.name]):
                deps = sorted(index[n] for n in initial_dependencies(table, var))
                SubElement(initial, "Unknown", index=str(index[var.name]),
                           dependencies=" ".join(str(d) for d in deps))
        used: list[str] = []
        for sv in root.iter("ScalarVariable"):
            unit = self._units.get(sv.get("name"))
            if unit is None:
                continue
            real = sv.find("Real")
            if real is not None:
                real.set("unit", unit)
                if unit not in used:
                    used.append(unit)
        if used:
            # UnitDefinitions goes before TypeDefinitions/LogCategories (FMI 2.0 schema order).
            insert_unit_definitions(root, used)
        return root


# ----------------------------------------------------------------------
# ----------------------------------------------------------------------
# Vehicle data as FMI parameters: one naming for every FMU and SSP file.

def register_vehicle_parameters(slave: UnitSlave, prefix: str = "") -> None:
    """Register every :class:`~fmus.vehicle.model.VehicleData` field as a fixed parameter.

    The FMI names are the field names (with ``prefix``), so one SSP parameter
    set binds the same vehicle data to the plant, the guidance and the open
    loop. Booleans become Boolean parameters, integers Integer parameters.
    """
    from fmus.vehicle.model import VehicleData

    defaults = VehicleData()
    for name, typ, unit, description in VehicleData.field_specs():
        attr = prefix + name
        setattr(slave, attr, getattr(defaults, name))
        if typ is bool:
            slave.add_boolean(attr, "parameter", description)
        elif typ is int:
            slave.add_integer(attr, "parameter", description)
        else:
            slave.add_real(attr, "parameter", unit, description)
