"""What an SSD describes, as frozen data: units, connectors, bound values, components, connections.

The system as a whole is :class:`SystemStructure`; vendor annotations (e.g. a
master's settings) are kept as :class:`Annotation` (type and XML text) for
whoever interprets them: this layer knows no master.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional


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
class Transform:
    """An SSP transformation of a mapped parameter value.

    ``kind`` is ``linear`` (``factor``, ``offset``: target = factor * source + offset, the source
    already in the target's unit), ``boolean`` or ``integer`` (``table``: source -> target).
    """

    kind: str
    factor: float = 1.0
    offset: float = 0.0
    table: tuple[tuple[Any, Any], ...] = ()
    where: str = ""

    def apply(self, value: Any, file: str = "", element: str = "") -> Any:
        """The transformed value.

        Raises
        ------
        SSPError
            A mapping table without an entry for ``value``, or a linear transformation of a non-number.
        """
        from orchestrator.ssp.errors import SSPError

        if self.kind == "linear":
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SSPError(file, element, f"a LinearTransformation needs a Real value, not {value!r}")
            return self.factor * float(value) + self.offset
        for a, b in self.table:
            if a == value:
                return b
        raise SSPError(file, element, f"{self.where or self.kind + ' mapping'} has no entry for the value {value!r}")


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
    #: A parameter mapping's transformation, applied after the unit conversion (then None).
    transform: Optional["Transform"] = None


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
    #: The connection's ssc:LinearTransformation (factor, offset), applied after the unit conversion.
    transform: Optional[tuple[float, float]] = None


@dataclass(frozen=True)
class Annotation:
    """A vendor ``ssc:Annotation`` of the SSD, kept for the layer that interprets it.

    Attributes
    ----------
    type : str
        The annotation's ``type`` attribute (e.g. ``org.als-hjb-guidance.master``).
    xml : bytes
        The annotation element, serialized (picklable; parse with
        :func:`orchestrator.ssp.xmlio.parse_fragment`).
    line : int
        Its line in the SSD.
    where : str
        ``DefaultExperiment`` or ``SystemStructureDescription``: the element it annotates.
    """

    type: str
    xml: bytes
    line: int = 0
    where: str = ""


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
    annotations : tuple of Annotation
        The vendor annotations of the SSD and of its DefaultExperiment.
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
    annotations: tuple[Annotation, ...] = ()
    parameter_files: tuple[str, ...] = ()
    archive: Optional[Path] = None

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(name)

    def annotation(self, type_: str) -> list[Annotation]:
        """The annotations of type ``type_``, in document order."""
        return [a for a in self.annotations if a.type == type_]
