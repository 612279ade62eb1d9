"""What our slaves do, independent of the FMI version: variable tables, initial values, FMU state.

Plain Python (no pythonfmu import): the FMI 2.0 glue (:mod:`fmus.common.fmi`,
pythonfmu) and the FMI 3.0 glue (:mod:`fmus.common.fmi3`, pythonfmu3) both
mix :class:`SlaveCore` into their slave base class, and each FMU's behaviour
(``fmus/<part>/slave.py``) is written once against it.

Variable tables
---------------
Each FMU declares its variables in one table of :class:`Var` (made with
:func:`parameter`, :func:`input_`, :func:`output`): name, causality, type,
unit, description, default. Adding a variable is one line. Parameters and
inputs carry their default (the FMI start value). Outputs are
``initial="calculated"`` (no start value; listed in the model structure's
initial unknowns with the variables they depend on) unless ``exact=`` gives a
value that holds at initialization whatever the parameters (e.g. "no cut-off
yet": -1).

Initial values (FMI 2.0 section 3.2.2, FMI 3.0 section 2.2.5): in
initialization mode (and before it) a calculated output is computed from the
current parameters (and inputs) when it is read: :meth:`SlaveCore._initial_outputs`,
which each slave implements and may cache; ``exit_initialization_mode`` uses
the same computation, so the values read in initialization mode are those
after it.

FMU state
---------
:meth:`SlaveCore._capture_state` packs the value of every table variable and
of every attribute named in the slave's ``STATE_ATTRS`` (its whole internal
state) with :func:`fmus.common.state.pack`; :meth:`SlaveCore._restore_state`
checks and restores one. A refused state is logged as an error naming why,
leaves the slave as it was, and makes every later ``doStep`` refuse until a
valid state is set (pythonfmu cannot return fmi2Error from Python, and an
exception would be fmi2Fatal).

No module-level mutable state.
"""
from __future__ import annotations

import math
import operator
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Optional

from fmus.common import state as fmu_state

#: Python type -> FMI type name (FMI 2.0 spelling; FMI 3.0 uses Float64, Int32).
FMI_TYPES = {float: "Real", int: "Integer", bool: "Boolean", str: "String"}


@dataclass(frozen=True)
class Var:
    """One FMI variable of a slave's table.

    Attributes
    ----------
    name : str
        FMI name (also the slave's attribute).
    causality : str
        ``parameter``, ``input`` or ``output``.
    type : type
        float, int, bool or str.
    unit : str
        Unit of a float (a key of :data:`fmus.common.fmi.UNITS`); ``""`` otherwise.
    description : str
        FMI description.
    start : Any
        Parameters and inputs: the default. Outputs: the ``exact`` start value,
        or None for ``initial="calculated"``.
    tunable : bool
        Tunable parameter (may change during the simulation).
    initial_inputs : bool
        A calculated output whose initial value depends on the inputs as well
        as on the parameters.
    """

    name: str
    causality: str
    type: type
    unit: str
    description: str
    start: Any = None
    tunable: bool = False
    initial_inputs: bool = False

    @property
    def calculated(self) -> bool:
        """An output with ``initial="calculated"``."""
        return self.causality == "output" and self.start is None

    @property
    def placeholder(self) -> Any:
        """The attribute's value before any computation."""
        if self.start is not None:
            return self.start
        return {float: 0.0, int: 0, bool: False, str: ""}[self.type]


def parameter(name: str, unit: str, description: str, default: Any, *, tunable: bool = False) -> Var:
    """A parameter whose type is that of ``default`` (a float parameter needs a unit)."""
    typ = type(default)
    return Var(name, "parameter", typ, unit if typ is float else "", description, default, tunable)


def input_(name: str, unit: str, description: str, default: float) -> Var:
    """A Real input."""
    return Var(name, "input", float, unit, description, float(default))


def output(name: str, unit: str, description: str, *, type: type = float, exact: Any = None,
           initial_inputs: bool = False) -> Var:
    """An output: ``initial="calculated"`` unless ``exact`` is given."""
    return Var(name, "output", type, unit if type is float else "", description,
               None if exact is None else type(exact), False, initial_inputs)


def vehicle_parameters(prefix: str = "") -> tuple[Var, ...]:
    """Every :class:`~fmus.vehicle.model.VehicleData` field as a fixed parameter (one naming everywhere)."""
    from fmus.vehicle.model import VehicleData

    defaults = VehicleData()
    return tuple(parameter(prefix + name, unit, description, getattr(defaults, name))
                 for name, _, unit, description in VehicleData.field_specs())


def initial_dependencies(table: Iterable[Var], var: Var) -> list[str]:
    """Names of the variables the initial value of the calculated output ``var`` depends on."""
    causalities = ("parameter", "input") if var.initial_inputs else ("parameter",)
    return [v.name for v in table if v.causality in causalities]


class SlaveCore:
    """FMI-independent behaviour of our slaves (mixed in before the FMI base class).

    A slave class sets ``VARIABLES`` (its table), ``STATE_ATTRS`` (the names
    of its internal attributes), ``STATE_VERSION`` (bumped when their layout
    changes) and implements ``_initial_outputs()``. The FMI base class
    provides ``_register_var(var, getter)`` and ``_log_error``/``_log_warning``/
    ``_log_info``.
    """

    VARIABLES: tuple[Var, ...] = ()
    STATE_ATTRS: tuple[str, ...] = ()
    STATE_VERSION: int = 1

    # -- set up ---------------------------------------------------------
    def _declare_variables(self) -> None:
        """Set every table variable to its default and register it with the FMI base class."""
        self._initialized = False
        self._state_error: Optional[str] = None
        self._code_fingerprint: Optional[str] = None
        for var in self.VARIABLES:
            setattr(self, var.name, var.placeholder)
            self._register_var(var, self._output_getter(var.name) if var.calculated else None)
        extra = getattr(self, "_register_independent", None)
        if extra is not None:  # FMI 3.0: the independent variable (time)
            extra(self._independent_time_s)

    def _independent_time_s(self) -> float:
        """The slave's current time, s (FMI 3.0's independent variable)."""
        raise NotImplementedError

    def _table_values(self, vrs, var_class: type, convert: Callable[[Any], Any]) -> Optional[list]:
        """The values of the table variables ``vrs`` (all of ``var_class``) as ``convert`` makes them,
        in one C-level attribute read; None where the FMI base class must read them itself.

        What ``get_real``/``get_integer``/``get_boolean`` (FMI 2.0) and ``get_float64``/``get_int32``/
        ``get_boolean`` (FMI 3.0) of the base classes return, minus their per-variable Python loop
        (the master reads every output of a plant at every step): only after initialization (before
        it, a calculated output is computed when read) and only for variables of the table (read
        as plain attributes), each checked once per list of value references against the base
        class's variable of that reference. Anything else (an unknown reference, another type, a
        variable outside the table such as FMI 3.0's ``time``) is left to the base class, which
        raises as it always did.
        """
        if not self._initialized:
            return None
        cache = self.__dict__.get("_table_readers")
        if cache is None:
            cache = self.__dict__["_table_readers"] = {}
        key = (var_class, tuple(vrs))
        read = cache.get(key)
        if read is None:
            table = {v.name for v in self.VARIABLES}
            names = []
            for vr in key[1]:
                var = self.vars.get(vr)
                if var is None or type(var) is not var_class or var.name not in table:
                    cache[key] = False
                    return None
                names.append(var.name)
            if not names:
                read = cache[key] = lambda obj: ()
            elif len(names) == 1:
                one = operator.attrgetter(names[0])
                read = cache[key] = lambda obj: (one(obj),)
            else:
                read = cache[key] = operator.attrgetter(*names)
        elif read is False:
            return None
        return list(map(convert, read(self)))

    def _output_getter(self, name: str) -> Callable[[], Any]:
        def get() -> Any:
            if not self._initialized:  # instantiated or initialization mode
                self._refresh_initial()
            return getattr(self, name)
        return get

    # -- initial values ---------------------------------------------------
    def _initial_outputs(self) -> None:
        """Set every calculated output from the current parameters (and inputs); may raise."""
        raise NotImplementedError

    def _refresh_initial(self) -> None:
        try:
            self._initial_outputs()
        except Exception as exc:  # noqa: BLE001 (an exception here would be fatal for the host)
            self._log_error(f"initialization mode: outputs not computable from the parameters: "
                            f"{type(exc).__name__}: {exc}")

    # -- FMU state ----------------------------------------------------------
    @property
    def _state_model(self) -> str:
        return type(self).__name__

    def _fingerprint(self) -> str:
        if self._code_fingerprint is None:
            self._code_fingerprint = fmu_state.code_fingerprint()
        return self._code_fingerprint

    def _capture_state(self) -> bytes:
        """The whole state (every table variable and every ``STATE_ATTRS`` attribute) as bytes."""
        payload = {"variables": {v.name: getattr(self, v.name) for v in self.VARIABLES},
                   "internal": {a: getattr(self, a) for a in self.STATE_ATTRS + ("_initialized",)}}
        return fmu_state.pack(self._state_model, self.STATE_VERSION, payload, self._fingerprint())

    def _restore_state(self, blob: Any) -> Optional[str]:
        """Restore a state of :meth:`_capture_state`; None if done, else why it was refused.

        A refused state changes nothing but makes every later ``doStep`` refuse
        (see the module docstring) until a valid state is set.
        """
        try:
            payload = fmu_state.unpack(blob, self._state_model, self.STATE_VERSION, self._fingerprint())
            variables, internal = payload.get("variables"), payload.get("internal")
            want_v = {v.name for v in self.VARIABLES}
            want_i = set(self.STATE_ATTRS) | {"_initialized"}
            if not isinstance(variables, dict) or set(variables) != want_v:
                raise fmu_state.FmuStateError(f"the {self._state_model} FMU state does not hold this FMU's "
                                              "variables")
            if not isinstance(internal, dict) or set(internal) != want_i:
                raise fmu_state.FmuStateError(f"the {self._state_model} FMU state does not hold this FMU's "
                                              f"internal state {sorted(want_i)}")
        except fmu_state.FmuStateError as exc:
            self._state_error = f"setFMUstate refused: {exc}"
            self._log_error(self._state_error + " (doStep is refused until a valid state is set)")
            return self._state_error
        for name, value in variables.items():
            setattr(self, name, value)
        for name, value in internal.items():
            setattr(self, name, value)
        self._state_error = None
        return None

    # pythonfmu / pythonfmu3 hooks: the state object is the bytes themselves.
    def _get_fmu_state(self) -> bytes:
        return self._capture_state()

    def _set_fmu_state(self, state: Any) -> None:
        self._restore_state(state)

    @staticmethod
    def _fmu_state_to_bytes(state: Any) -> bytes:
        return bytes(state) if isinstance(state, (bytes, bytearray)) else b""

    @staticmethod
    def _fmu_state_from_bytes(data: Any) -> bytes:
        return bytes(data)

    # -- helpers for the slaves ------------------------------------------
    def _fail(self, message: str) -> bool:
        """Log ``message`` at error level and return False (fmi2Discard / fmi3Discard from ``do_step``)."""
        self._log_error(message)
        return False

    def _state_refused(self) -> Optional[str]:
        """The message of a refused state that blocks ``doStep`` (None if there is none)."""
        return self._state_error

    @staticmethod
    def _finite(name: str, value: Any, unit: str) -> float:
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{name} = {v!r} [{unit}]: expected a finite number")
        return v

    def _signature(self, names: Iterable[str]) -> tuple:
        """The current values of ``names`` (a cache key of an initial computation)."""
        return tuple(repr(getattr(self, n)) for n in names)


# ----------------------------------------------------------------------
# Vehicle data from a slave's parameters (no FMI import: used by both adapters)

def vehicle_data_from(slave: Any, prefix: str = ""):
    """The :class:`~fmus.vehicle.model.VehicleData` held by ``slave``'s parameters.

    Raises
    ------
    ValueError
        If a value is not finite or not of the expected sign, naming the
        parameter and the value.
    """
    from fmus.vehicle.model import VehicleData

    values = {}
    for name, typ, unit, _ in VehicleData.field_specs():
        v = getattr(slave, prefix + name)
        if typ is float:
            v = float(v)
            if not math.isfinite(v):
                raise ValueError(f"parameter {prefix + name} = {v!r} [{unit}]: expected a finite number")
        elif typ is int:
            v = int(v)
        else:
            v = bool(v)
        values[name] = v
    data = VehicleData(**values)
    validate_vehicle_data(data, prefix)
    return data


def validate_vehicle_data(data, prefix: str = "") -> None:
    """Raise ``ValueError`` naming the first physically impossible vehicle datum."""
    positive = ["thrust_vac_per_engine_lbf", "isp_s", "g_s_ft_s2", "r_e_ft", "h_s_ft", "h_p_ft",
                "gamma_air", "t_stage_s", "liftoff_weight_lb", "s_ref_ft2", "engines_stage1",
                "engines_stage2", "booster_propellant_weight_lb"]
    non_negative = ["nozzle_exit_area_per_engine_ft2", "rho_s_slug_ft3", "p_s_lbf_ft2",
                    "staging_drop_weight_lb"]
    for name in positive:
        v = getattr(data, name)
        if not v > 0:
            raise ValueError(f"parameter {prefix + name} = {v!r}: expected > 0")
    for name in non_negative:
        v = getattr(data, name)
        if not v >= 0:
            raise ValueError(f"parameter {prefix + name} = {v!r}: expected >= 0")
