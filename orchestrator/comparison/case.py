"""The scenario's case as numbers (through the SSP resolution and unit conversion the FMUs get) and the shooting solve."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from orchestrator.comparison.runs import CLOSED_LOOP_SSD, PLANT

#: The guidance's component name in the scenarios.
GUIDANCE = "guidance"


@dataclass(frozen=True)
class Case:
    """The default scenario's case, read from the SSP parameter files (what the FMUs are given).

    Attributes
    ----------
    t0_s, h0_ft, V0_ft_s, gamma0_rad, weight0_lb : float
        Initial state (``ssp/initial_state.ssv``).
    h_f_ft, V_f_ft_s, gamma_f_rad : float
        Terminal constraints (``ssp/targets.ssv``).
    data : VehicleData
        Model defaults with ``ssp/vehicle_data.ssv`` applied.
    """

    t0_s: float
    h0_ft: float
    V0_ft_s: float
    gamma0_rad: float
    weight0_lb: float
    h_f_ft: float
    V_f_ft_s: float
    gamma_f_rad: float
    data: Any

    @property
    def m0_slug(self) -> float:
        from fmus.vehicle import model

        return float(model.mass_from_weight_slug(self.weight0_lb, self.data))

    def shooting_problem(self):
        from fmus.openloop.shooting import ShootingProblem

        return ShootingProblem(t0_s=self.t0_s, h0_ft=self.h0_ft, V0_ft_s=self.V0_ft_s, gamma0_rad=self.gamma0_rad,
                               weight0_lb=self.weight0_lb, h_f_ft=self.h_f_ft, V_f_ft_s=self.V_f_ft_s,
                               gamma_f_rad=self.gamma_f_rad, data=self.data)

    def targets(self):
        from fmus.guidance.bvp import Targets

        return Targets(self.h_f_ft, self.V_f_ft_s, self.gamma_f_rad)


#: Case parameter -> (SSV file, unit expected there).
_CASE_PARAMETERS = MappingProxyType({
    "t0_s": ("initial_state.ssv", "s"), "h0_ft": ("initial_state.ssv", "ft"),
    "V0_ft_s": ("initial_state.ssv", "ft/s"), "gamma0_deg": ("initial_state.ssv", "deg"),
    "weight0_lb": ("initial_state.ssv", "lb"), "h_f_ft": ("targets.ssv", "ft"),
    "V_f_ft_s": ("targets.ssv", "ft/s"), "gamma_f_deg": ("targets.ssv", "deg"),
})


def _numerics_units() -> dict:
    """The units the numerics and the FMUs declare (fmus.common.fmi.UNITS, the FMUs' UnitDefinitions) as ssp Units."""
    from fmus.common.fmi import UNITS
    from orchestrator.ssp import Unit

    return {name: Unit(name, tuple(sorted((k, int(v)) for k, v in exps.items() if int(v) != 0)), float(factor), 0.0)
            for name, (exps, factor) in UNITS.items()}


def scenario_case(ssp_dir: Path = CLOSED_LOOP_SSD.parent, ssd_name: str = CLOSED_LOOP_SSD.name) -> Case:
    """The case of the scenario (initial state, targets, vehicle data) as numbers, as the FMUs get them.

    The SSD is read by :func:`orchestrator.ssp.read_ssd` (bindings, prefixes, system-level values,
    later bindings overriding earlier ones), and every value goes through
    :func:`orchestrator.ssp.convert_parameter` into the unit the numerics declare (the
    ``VehicleData`` field's unit; the case parameter's unit), as
    :func:`orchestrator.ssp.check_against_fmus` converts it into the FMU variable's unit. The
    initial state is the plant's (``vehicle``), the targets and vehicle data the guidance's
    (``guidance``); the plant's vehicle data must be the same.

    Raises
    ------
    ValueError
        If a parameter is missing, or the two components are given different vehicle data.
    orchestrator.ssp.SSPError
        If a value's unit cannot be converted.
    """
    from fmus.vehicle.model import VehicleData
    from orchestrator import ssp

    structure = ssp.read_ssd(Path(ssp_dir) / ssd_name)
    tables = (_numerics_units(), structure.units)
    specs = {n: unit for n, _, unit, _ in VehicleData.field_specs()}

    def resolved(component: str, wanted: dict) -> dict:
        params = ssp.effective_parameters(structure.component(component))
        out = {}
        for name, unit in wanted.items():
            p = params.get(name)
            if p is None:
                continue
            where = f"<ssv:Parameter name=\"{name}\"> (line {p.line}) for component {component!r}"
            out[name] = float(ssp.convert_parameter(p, unit, where, *tables)) if p.type == "Real" else p.value
        return out

    state = resolved(PLANT, {n: u for n, (f, u) in _CASE_PARAMETERS.items() if f == "initial_state.ssv"})
    targets = resolved(GUIDANCE, {n: u for n, (f, u) in _CASE_PARAMETERS.items() if f == "targets.ssv"})
    data_g = resolved(GUIDANCE, specs)
    data_p = resolved(PLANT, specs)
    differ = sorted(n for n in set(data_g) | set(data_p) if data_g.get(n) != data_p.get(n))
    if differ:
        raise ValueError(f"{structure.display}: the plant and the guidance are given different vehicle data "
                         f"({', '.join(differ)})")
    out = {**state, **targets}
    for name, (f, unit) in _CASE_PARAMETERS.items():
        if name not in out:
            raise ValueError(f"{f}: parameter {name} [{unit}] missing")
    data = VehicleData(**{n: specs_type(n, v) for n, v in data_g.items()})
    return Case(out["t0_s"], out["h0_ft"], out["V0_ft_s"], math.radians(out["gamma0_deg"]), out["weight0_lb"],
                out["h_f_ft"], out["V_f_ft_s"], math.radians(out["gamma_f_deg"]), data)


def specs_type(name: str, value: Any) -> Any:
    """A VehicleData field's value in the field's Python type (int fields from Integer parameters)."""
    from fmus.vehicle.model import VehicleData

    typ = {n: t for n, t, _, _ in VehicleData.field_specs()}[name]
    return typ(value)


def p_scale_slug_s(data=None) -> float:
    """sigma T_vac,2: the stage-2 mass flow, slug/s (ERRATA.md item 4: P_x = this x dt_f/dx)."""
    from fmus.vehicle.model import VehicleData

    return (data or VehicleData()).mass_flow_slug_s(2)


def solve_shooting_timed(problem) -> dict:
    """Solve the shooting problem cold (default start: the zeroth-order solution); return a record.

    Returns
    -------
    dict
        ``status``, ``message``, ``t_f_s``, ``weight_f_lb``, ``lam0``,
        ``iterations``, ``nfev``, ``residual_norm``, ``wall_time_s`` and
        ``result`` (the :class:`~fmus.openloop.shooting.ShootingResult`; not JSON).
    """
    from fmus.openloop import shooting

    res = shooting.solve_shooting(problem)
    return {"status": "ok" if res.success else "failed", "message": res.message, "t_f_s": res.t_f_s,
            "weight_f_lb": res.weight_f_lb, "lam0": [float(v) for v in res.lam0],
            "iterations": res.iterations, "nfev": res.nfev, "residual_norm": res.residual_norm,
            "residuals": res.residuals, "wall_time_s": res.wall_time_s, "result": res}
