"""Thin FMI 3.0 glue (pythonfmu3): the same variable tables and behaviour as the FMI 2.0 FMUs.

:class:`UnitSlave3` puts a slave of :mod:`fmus.common.slave` on pythonfmu3's
``Fmi3Slave``: Float64/Int32/Boolean/String variables from the table, units
from :data:`fmus.common.fmi.UNITS` (one source) with their SI base units,
``Output`` elements with ``dependencies=""`` (sampled data, no direct
feedthrough), ``InitialUnknown`` elements with the value references their
initial values depend on, and ``canGetAndSetFMUState``/``canSerializeFMUState``
(the FMU state is the same bytes as in FMI 2.0).

pythonfmu3 0.3.4 facts: ``do_step`` may return a bool (False: fmi3Discard);
``setup_experiment(start_time)`` is called from ``fmi3EnterInitializationMode``
before ``enter_initialization_mode``; any Python exception is fmi3Fatal; the
slave class is found by a regular expression on the script's text (a
``class X(... Fmi3Slave ...):`` line), so the scripts name ``Fmi3Slave`` in
their class statement.
"""
from __future__ import annotations

from typing import Any, Callable, Optional
from xml.etree.ElementTree import Element

from pythonfmu3 import Fmi3Slave
from pythonfmu3.enums import Fmi3Causality, Fmi3Initial, Fmi3Status, Fmi3Variability
from pythonfmu3.variables import Boolean, Float64, Int32, String

from fmus.common.host import settle
from fmus.common.slave import initial_dependencies
from fmus.common.units import UNITS, insert_unit_definitions

_CAUSALITY = {"parameter": Fmi3Causality.parameter, "input": Fmi3Causality.input,
              "output": Fmi3Causality.output}
_TYPES = {float: Float64, int: Int32, bool: Boolean, str: String}


class UnitSlave3(Fmi3Slave):
    """pythonfmu3 base of our FMI 3.0 slaves (mixed after a :class:`fmus.common.slave.SlaveCore`)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._units3: dict[str, str] = {}
        # In a built FMU: isolate its code from the host's and from other FMUs' (fmus/common/host.py).
        settle(self, kwargs.get("resources"))

    # -- logging (SlaveCore's interface) ---------------------------------
    def _log_error(self, message: str) -> None:
        self.log(message, Fmi3Status.error)

    def _log_warning(self, message: str) -> None:
        self.log(message, Fmi3Status.warning)

    def _log_info(self, message: str) -> None:
        self.log(message, Fmi3Status.ok)

    # -- reading values: the table's in one pass (SlaveCore._table_values), else pythonfmu3's loop
    def _table_values(self, vrs, var_class: type, convert) -> None:
        """None: a slave without a :class:`fmus.common.slave.SlaveCore` table reads through pythonfmu3
        (SlaveCore, mixed in before this class, overrides this)."""
        return None

    def get_float64(self, vrs):
        values = self._table_values(vrs, Float64, float)
        return super().get_float64(vrs) if values is None else values

    def get_int32(self, vrs):
        values = self._table_values(vrs, Int32, int)
        return super().get_int32(vrs) if values is None else values

    def get_boolean(self, vrs):
        values = self._table_values(vrs, Boolean, bool)
        return super().get_boolean(vrs) if values is None else values

    # -- variables ----------------------------------------------------------
    def _register_var(self, var, getter: Optional[Callable[[], Any]] = None) -> None:
        """Register a :class:`fmus.common.slave.Var` (calculated outputs read through ``getter``)."""
        cls = _TYPES[var.type]
        kw: dict[str, Any] = dict(causality=_CAUSALITY[var.causality], description=var.description)
        if var.causality == "parameter":
            kw["variability"] = Fmi3Variability.tunable if var.tunable else Fmi3Variability.fixed
        else:
            kw["variability"] = Fmi3Variability.continuous if cls is Float64 else Fmi3Variability.discrete
        if var.causality == "output":
            kw["initial"] = Fmi3Initial.calculated if var.calculated else Fmi3Initial.exact
        if getter is not None:
            kw["getter"] = getter
        if cls is Float64:
            if var.unit not in UNITS:
                raise ValueError(f"unit {var.unit!r} of variable {var.name!r} is not declared in "
                                 "fmus.common.units.UNITS")
            kw["unit"] = var.unit
            self._units3[var.name] = var.unit
        self.register_variable(cls(var.name, **kw))

    def _register_independent(self, getter: Callable[[], float]) -> None:
        """The independent variable ``time`` (required by FMI 3.0), after the table's variables."""
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, getter=getter,
                                       description="time from lift-off", unit="s"))
        self._units3["time"] = "s"

    # -- model description ----------------------------------------------
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:  # noqa: B006 (pythonfmu3's signature)
        options = dict(model_options)
        options.setdefault("canGetAndSetFMUState", True)
        options.setdefault("canSerializeFMUState", True)
        root = super().to_xml(options)
        cs = root.find("CoSimulation")
        if cs is not None:  # pythonfmu3 0.3.4 copies another option's value here
            cs.set("canHandleVariableCommunicationStepSize", "true")
        for out in root.findall("ModelStructure/Output"):
            out.set("dependencies", "")
        table = self.VARIABLES
        vr = {v.name: v.value_reference for v in self.vars.values()}
        by_name = {v.name: v for v in table}
        for unknown in root.findall("ModelStructure/InitialUnknown"):
            if int(unknown.get("valueReference")) not in {vr[v.name] for v in table}:
                continue
            name = next(v.name for v in self.vars.values() if v.value_reference == int(unknown.get("valueReference")))
            deps = sorted(vr[n] for n in initial_dependencies(table, by_name[name]))
            unknown.set("dependencies", " ".join(str(d) for d in deps))
        used = list(dict.fromkeys(self._units3.values()))
        if used and root.find("UnitDefinitions") is None:
            insert_unit_definitions(root, used)
        return root
