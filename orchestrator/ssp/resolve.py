"""Resolution against the FMUs: locate them, read their model descriptions, check connectors,
connections and parameters against them (types, causalities, units converted)."""
from __future__ import annotations

import math
import zipfile
from dataclasses import replace
from pathlib import Path, PurePosixPath
from typing import Any, Mapping, Optional, Sequence

from orchestrator.ssp.errors import SSPError
from orchestrator.ssp.model import ParameterValue, SystemStructure, Unit
from orchestrator.ssp.units import _unit_of, fmu_units, unit_conversion, variable_unit
from orchestrator.ssp.xmlio import refuse_doctype


REPO_ROOT = Path(__file__).resolve().parents[2]


def _scenario_dir() -> Path:
    """The built-in scenarios: the package data ``orchestrator/scenarios`` of a regular install
    (setup.py maps the repository's ``ssp/`` folder there), else ``<repository>/ssp``."""
    import orchestrator

    installed = Path(orchestrator.__file__).resolve().parent / "scenarios"
    return installed if (installed / "closed_loop.ssd").is_file() else REPO_ROOT / "ssp"


#: The project's scenario folder (built-in scenarios, parameter sets and dispersions).
SSP_DIR = _scenario_dir()


def default_build_dir() -> Path:
    """Where ``compare`` builds by default: ``<repository>/build`` in a checkout, else ``./build``."""
    return REPO_ROOT / "build" if (REPO_ROOT / "pyproject.toml").is_file() else Path.cwd() / "build"


def builtin_scenario(path: Path) -> Path:
    """``path``, or the built-in scenario it names when it does not exist.

    A relative path that does not exist, written ``ssp/<file>`` (as in the
    README) or ``<file>``, names the ``.ssd`` of :data:`SSP_DIR` if there is
    one, so that ``run ssp/closed_loop.ssd`` works from any folder after an
    install.
    """
    path = Path(path)
    if path.exists() or path.is_absolute():
        return path
    parts = path.parts
    rel = Path(*parts[1:]) if len(parts) > 1 and parts[0] == "ssp" else path
    candidate = SSP_DIR / rel
    return candidate if candidate.is_file() and candidate.suffix.lower() == ".ssd" else path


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


def read_model_descriptions(structure: SystemStructure,
                            fmi_versions: Optional[Sequence[str]] = None) -> dict[str, Any]:
    """fmpy model descriptions of every (located) component, by component name.

    Raises
    ------
    SSPError
        If an FMU cannot be read or is not an FMI 2.0 co-simulation FMU.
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
        accepted = (md.fmiVersion == "2.0" or str(md.fmiVersion).startswith("3.")) if fmi_versions is None \
            else md.fmiVersion in fmi_versions
        if not accepted or md.coSimulation is None:
            raise SSPError(c.fmu, "modelDescription.xml",
                           f"not an FMI {'2.0 or 3.0' if fmi_versions is None else '/'.join(fmi_versions)} "
                           "co-simulation FMU (fmiVersion "
                           f"{md.fmiVersion}, coSimulation {'yes' if md.coSimulation else 'no'})")
        for v in md.modelVariables:
            if v.causality not in ("input", "output", "parameter"):
                continue
            if type_family(v.type) not in ("Real", "Integer", "Enumeration", "Boolean", "String") or \
                    getattr(v, "dimensions", None):
                raise SSPError(c.fmu, f'<{v.type} name="{v.name}">', f"{v.causality} of type {v.type}"
                               + (" with dimensions (an array)" if getattr(v, "dimensions", None) else "")
                               + " is not supported (scalar Real/Float, Integer, Boolean, String only)")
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
            if con.type is not None and con.type != type_family(v.type) and not (
                    con.type == "Integer" and v.type == "Enumeration"):
                raise SSPError(d, cdesc, f"type {con.type} but {c.fmu.name} declares {v.type}")
            vu = variable_unit(v)
            if con.unit is not None and type_family(v.type) == "Real" and (vu or None) != con.unit:
                cu = _unit_of(con.unit, structure.units)
                fu = _unit_of(vu, funits, structure.units)
                if cu is None or fu is None or cu.exponents != fu.exponents or \
                        not math.isclose(cu.factor, fu.factor, rel_tol=1e-12) or cu.offset != fu.offset:
                    raise SSPError(d, cdesc, f"unit {con.unit!r} differs from the FMU's unit "
                                   f"{vu!r} (connector units must match their FMU variables)")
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
            if type_family(v.type) != p.type and not (v.type == "Enumeration" and p.type == "Integer"):
                raise SSPError(p.file, pdesc, f"wrong type: the parameter set gives {p.type}, "
                               f"{c.fmu.name} declares {v.type}")
            value = convert_parameter(p, variable_unit(v), pdesc, funits, structure.units) if p.type == "Real" \
                else p.value
            if p.type != "Real" and p.transform is not None:
                value = p.transform.apply(value, p.file, pdesc)
            params.append(replace(p, value=value, unit=variable_unit(v) if p.type == "Real" else None, transform=None,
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
        if type_family(vs.type) != type_family(ve.type):
            raise SSPError(d, desc, f"type mismatch: {cn.start_element}.{cn.start_connector} is {vs.type}, "
                           f"{cn.end_element}.{cn.end_connector} is {ve.type}")
        factor, offset = 1.0, 0.0
        if type_family(vs.type) == "Real" and not cn.suppress_unit_conversion:
            su = structure.component(cn.start_element).connector(cn.start_connector).unit or variable_unit(vs)
            eu = structure.component(cn.end_element).connector(cn.end_connector).unit or variable_unit(ve)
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
        if cn.transform is not None:  # SSP 1.0: target = factor * (source in the target unit) + offset
            if type_family(vs.type) != "Real":
                raise SSPError(d, desc, f"a LinearTransformation needs Real connectors, not {vs.type}")
            ft, ot = cn.transform
            factor, offset = ft * factor, ft * offset + ot
        conns.append(replace(cn, factor=factor, offset=offset))
    structure = replace(structure, connections=tuple(conns))
    return structure


def convert_parameter(p: ParameterValue, to_unit: Optional[str], where: str,
                      *tables: Mapping[str, Unit]) -> float:
    """A bound Real value in the unit ``to_unit`` (the variable's), converted from the unit it is given in.

    The one path from an SSV value to a number: the value's own unit definition (from its SSV or
    SSD), else the first of ``tables`` that defines it; ``to_unit`` from ``tables`` (an FMU's
    UnitDefinitions, then the SSD's). A value without a unit, or in ``to_unit`` already, is taken as is.
    Then a parameter mapping's transformation, if any (SSP 1.0: after the unit conversion).

    Raises
    ------
    SSPError
        A non-finite value, or units that differ and cannot be converted (naming ``where``).
    """
    value = p.value
    if not math.isfinite(value):
        raise SSPError(p.file, where, f"value {value!r} is not finite")
    if p.unit is None or p.unit == (to_unit or None):
        return p.transform.apply(value, p.file, where) if p.transform is not None else value
    pu = p.unit_definition or _unit_of(p.unit, *tables)
    fu = _unit_of(to_unit, *tables)
    if pu is None or fu is None:
        raise SSPError(p.file, where, f"unit {p.unit!r} differs from the FMU's unit {to_unit!r} and cannot be converted")
    try:
        f, o = unit_conversion(pu, fu)
    except ValueError as exc:
        raise SSPError(p.file, where, str(exc)) from None
    value = f * value + o
    return p.transform.apply(value, p.file, where) if p.transform is not None else value


#: FMI 3.0 variable types -> the SSP / FMI 2.0 type family.
_FMI3_FAMILY = {"Float64": "Real", "Float32": "Real", "Int8": "Integer", "UInt8": "Integer", "Int16": "Integer",
                "UInt16": "Integer", "Int32": "Integer", "UInt32": "Integer", "Int64": "Integer",
                "UInt64": "Integer", "Boolean": "Boolean", "String": "String"}


def type_family(fmi_type: str) -> str:
    """The SSP type family (Real, Integer, Enumeration, Boolean, String) of an FMI 2.0 or 3.0 variable type."""
    return _FMI3_FAMILY.get(fmi_type, fmi_type)
