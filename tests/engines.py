"""Run an SSP archive of ours in co-simulation engines we did not write: Ecos (ecospy) and libcosim (libcosimpy).

Both are fixed-step masters that step every component and then pass the
connections (one-step delay, like a Jacobi master); both run until the vehicle
reports ``burning`` false and read the terminal values from the vehicle's
``*_at_cutoff_*`` outputs. How each applies parameter sets (ssp/README.md):

* **Ecos 0.7.2** applies an ``.ssv`` ParameterSet only when its ``name`` is passed
  to ``init``, one set per init, to every component that binds it, with the values
  as written (no unit conversion: our .ssv files are in the FMUs' units). The
  other bound sets are given with ``set_real``/``set_string`` before ``init``
  (Ecos queues them and applies them in initialization mode). Its clock starts at
  0 whatever start time ``init`` passes to the FMUs: the FMUs refuse (fmi2Discard)
  the steps before t0 and Ecos carries on, so the step must divide t0 and the
  runner steps to t0 first.
* **libcosim** (libcosimpy 0.0.6) applies the *first* ParameterBinding of each
  component (its default parameter set, here ``vehicle_data.ssv``) when the
  execution is created from the SSP and starts at the SSD's DefaultExperiment
  startTime; the other bound sets are given as initial values
  (``real_initial_value`` ...), libcosim's way to set start values.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence


#: Terminal outputs of the vehicle read at the end.
TERMINAL = ("cutoff_time_out_s", "weight_at_cutoff_lb", "h_at_cutoff_ft", "V_at_cutoff_ft_s", "gamma_at_cutoff_deg")


def bound_parameters(ssp: Path, skip_sets: Sequence[str] = ()) -> dict[str, dict[str, Any]]:
    """component -> {name: value} of every parameter bound in the archive, except the sets named in
    ``skip_sets`` (those the engine applies itself); read by our SSP reader (units converted)."""
    from orchestrator.ssp import read_ssd
    from orchestrator.ssp.archive import safe_extract
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        safe_extract(Path(ssp), Path(tmp))
        structure = read_ssd(Path(tmp) / "SystemStructure.ssd")
        out: dict[str, dict[str, Any]] = {}
        for c in structure.components:
            vals = {}
            for p in c.parameters:
                if getattr(p, "set_name", None) in skip_sets or _set_name(p) in skip_sets:
                    continue
                vals[p.name] = p.value
            out[c.name] = vals
    return out


def _set_name(p: Any) -> Optional[str]:
    """The name of the ParameterSet a bound value comes from (its .ssv file stem if not recorded)."""
    f = getattr(p, "file", None)
    return Path(str(f)).stem if f is not None else None


def _result(get_real, t0: float, targets: Mapping[str, float], steps: int, wall: float) -> dict[str, float]:
    t_f, w, h, V, g = (get_real(n) for n in TERMINAL)
    return {"t_f_s": t_f, "weight_f_lb": w, "dh_ft": h - targets["h_f_ft"], "dV_ft_s": V - targets["V_f_ft_s"],
            "dgamma_deg": g - targets["gamma_f_deg"], "steps": steps, "wall_time_s": wall}


def run_ecos(ssp: Path, step_s: float, t0_s: float = 35.0, parameter_set: Optional[str] = "targets",
             values: Optional[Mapping[str, Mapping[str, Any]]] = None, order: Optional[str] = None,
             stop_s: float = 400.0, targets: Mapping[str, float] = None) -> dict[str, float]:
    """Ecos on ``ssp`` at a fixed ``step_s`` from ``t0_s`` to cut-off (see the module docstring)."""
    import time

    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("err")
    if values is None:
        values = bound_parameters(ssp, skip_sets=(parameter_set,) if parameter_set else ())
    n0 = t0_s / step_s
    if abs(n0 - round(n0)) > 1e-9:
        raise ValueError(f"Ecos starts its clock at 0: step {step_s} s must divide t0 = {t0_s} s")
    wall0 = time.perf_counter()
    sim = EcosSimulation(step_size=step_s, ssp_path=str(ssp))
    try:
        for comp, vals in values.items():
            for name, v in vals.items():
                ident = f"{comp}::{name}"
                if isinstance(v, bool):
                    sim.set_bool(ident, v)
                elif isinstance(v, int):
                    sim.set_integer(ident, v)
                elif isinstance(v, float):
                    sim.set_real(ident, v)
                else:
                    sim.set_string(ident, str(v))
        if order is not None:
            sim.set_string("guidance::order", order)
        if not sim.init(t0_s, parameter_set):
            raise RuntimeError(f"Ecos init failed: {EcosLib.get_last_error()}")
        sim.step(int(round(n0)))  # Ecos's clock from 0 to t0 (the FMUs refuse these steps)
        steps = 0
        while sim.get_bool("vehicle::burning"):
            if t0_s + steps * step_s > stop_s:
                raise RuntimeError(f"Ecos: no cut-off by t = {stop_s} s")
            sim.step()
            steps += 1
        tg = targets or {n: sim.get_real(f"guidance::{n}") for n in ("h_f_ft", "V_f_ft_s", "gamma_f_deg")}
        return _result(lambda n: sim.get_real(f"vehicle::{n}"), t0_s, tg, steps, time.perf_counter() - wall0)
    finally:
        sim.terminate()
        sim.free()


def run_libcosim(ssp: Path, step_s: float, values: Optional[Mapping[str, Mapping[str, Any]]] = None,
                 order: Optional[str] = None, stop_s: float = 400.0, workdir: Optional[Path] = None,
                 targets: Mapping[str, float] = None) -> dict[str, float]:
    """libcosim on ``ssp`` (extracted into ``workdir``) at a fixed ``step_s`` to cut-off."""
    import tempfile
    import time

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    if values is None:
        first = _first_bindings(ssp)
        values = {c: {n: v for n, v in vals.items()} for c, vals in bound_parameters(ssp, skip_sets=first).items()}
    tmp = None
    if workdir is None:
        tmp = tempfile.TemporaryDirectory()
        workdir = Path(tmp.name)
    try:
        with zipfile.ZipFile(ssp) as z:
            z.extractall(workdir)
        wall0 = time.perf_counter()
        ex = CosimExecution.from_ssp_file(str(workdir), step_size=int(round(step_s * 1e9)))
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        index = {}
        for comp in ("vehicle", "guidance"):
            i = ex.slave_index_from_instance_name(comp)
            index[comp] = (i, {v.name.decode(): (v.reference, v.type) for v in ex.slave_variables(i)})
        for comp, vals in dict(values, **({"guidance": dict(values.get("guidance", {}), order=order)}
                                         if order else {})).items():
            i, refs = index[comp]
            for name, v in vals.items():
                ref = refs[name][0]
                if isinstance(v, bool):
                    ex.boolean_initial_value(i, ref, v)
                elif isinstance(v, int):
                    ex.integer_initial_value(i, ref, v)
                elif isinstance(v, float):
                    ex.real_initial_value(i, ref, v)
                else:
                    ex.string_initial_value(i, ref, str(v))
        vi, vrefs = index["vehicle"]
        gi, grefs = index["guidance"]
        steps = 0
        ex.step(1)
        steps += 1
        while obs.last_boolean_values(vi, [vrefs["burning"][0]])[0]:
            if ex.status().current_time * 1e-9 > stop_s:
                raise RuntimeError(f"libcosim: no cut-off by t = {stop_s} s")
            ex.step(1)
            steps += 1
        tg = targets or {n: obs.last_real_values(gi, [grefs[n][0]])[0] for n in ("h_f_ft", "V_f_ft_s", "gamma_f_deg")}
        return _result(lambda n: obs.last_real_values(vi, [vrefs[n][0]])[0], 0.0, tg, steps,
                       time.perf_counter() - wall0)
    finally:
        if tmp is not None:
            tmp.cleanup()


def _first_bindings(ssp: Path) -> tuple[str, ...]:
    """The names of the first ParameterBinding's set of each component (libcosim's default set)."""
    from lxml import etree

    with zipfile.ZipFile(ssp) as z:
        root = etree.fromstring(z.read("SystemStructure.ssd"))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    names = []
    for comp in root.iterfind(".//ssd:Component", ns):
        b = comp.find("ssd:ParameterBindings/ssd:ParameterBinding", ns)
        if b is not None and b.get("source"):
            names.append(Path(b.get("source")).stem)
    return tuple(names)


def with_changed_ssv(ssp: Path, out: Path, ssv: str, name: str, value: float) -> Path:
    """A copy of the archive ``ssp`` whose ``ssv`` sets parameter ``name`` to ``value`` (unit unchanged)."""
    from lxml import etree

    ns = {"ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    with zipfile.ZipFile(ssp) as zin, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            data = zin.read(item)
            if item.filename == ssv:
                root = etree.fromstring(data)
                p = root.find(f".//ssv:Parameter[@name='{name}']", ns)
                if p is None:
                    raise KeyError(f"{ssv} has no parameter {name}")
                p[0].set("value", repr(float(value)))
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            zout.writestr(item, data)
    return out


def finite(r: Mapping[str, float]) -> bool:
    return all(math.isfinite(v) for v in r.values())
