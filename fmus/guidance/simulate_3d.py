"""A pure-Python closed loop of :class:`fmus.guidance.law_3d.GuidanceLaw3D` and the 3-D plant (no FMI).

The same schedule as the orchestrator's staged-ascent master (DESIGN.md): 400
equal steps to staging, then 400 steps sized from the guidance's predicted
cut-off, extra steps of the last size while the engine burns; guidance before
plant (Gauss-Seidel, sampled data); engine cut-off on the inertial speed
(:mod:`fmus.vehicle.integrate3d`). Used by tests and by the 3-D results script;
the FMU runs go through the orchestrator.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from fmus.guidance.law_3d import GuidanceLaw3D
from fmus.vehicle import integrate3d, model3d
from fmus.vehicle.integrate3d import PlantState3D
from fmus.vehicle.model import VehicleData

__all__ = ["ClosedLoop3DResult", "fly_3d", "terminal_errors"]


@dataclass
class ClosedLoop3DResult:
    """Outcome of :func:`fly_3d`: the cut-off state, terminal errors, the trace (one row per step)."""

    status: str
    message: str
    final: PlantState3D
    t_f_s: float
    weight_f_lb: float
    errors: dict
    steps: int
    wall_time_s: float
    trace: dict = field(repr=False, default_factory=dict)
    guidance_status_counts: dict = field(default_factory=dict)


def terminal_errors(state: PlantState3D, targets, data: VehicleData, omega_rad_s: float) -> dict:
    """h, inertial V, inertial gamma and inclination errors at cut-off (ft, ft/s, deg, deg)."""
    V_I, g_I, chi_I = model3d.inertial_velocity(state.h_ft, state.lat_rad, state.V_ft_s, state.gamma_rad,
                                                state.chi_rad, data, omega_rad_s)
    inc = float(model3d.inclination_rad(state.lat_rad, chi_I))
    return {"h_err_ft": state.h_ft - targets.h_f_ft, "V_err_ft_s": float(V_I) - targets.V_f_ft_s,
            "gamma_err_deg": math.degrees(float(g_I) - targets.gamma_f_rad),
            "inclination_deg": math.degrees(inc),
            "inclination_err_deg": math.degrees(inc - targets.inclination_rad)}


def fly_3d(law: GuidanceLaw3D, start: PlantState3D, data: VehicleData, omega_rad_s: float,
           steps_per_stage: int = 400, max_extra_steps: int = 50, substeps: int = 1) -> ClosedLoop3DResult:
    """Fly the closed loop from ``start`` to engine cut-off (inertial speed = the law's V_f)."""
    wall0 = time.perf_counter()
    st = start
    trace = {k: [] for k in ("t_s", "h_ft", "lat_deg", "lon_deg", "V_ft_s", "gamma_deg", "chi_deg", "weight_lb",
                             "alpha_deg", "bank_deg", "t_f_pred_s", "status")}
    counts: dict = {}
    v_cut = law.targets.V_f_ft_s
    n = 0
    last_dt = math.nan
    cut = None

    def record(s, out):
        trace["t_s"].append(s.t_s)
        trace["h_ft"].append(s.h_ft)
        trace["lat_deg"].append(math.degrees(s.lat_rad))
        trace["lon_deg"].append(math.degrees(s.lon_rad))
        trace["V_ft_s"].append(s.V_ft_s)
        trace["gamma_deg"].append(math.degrees(s.gamma_rad))
        trace["chi_deg"].append(math.degrees(s.chi_rad))
        trace["weight_lb"].append(s.m_slug * data.g_s_ft_s2)
        trace["alpha_deg"].append(math.degrees(out.alpha_rad) if out else math.nan)
        trace["bank_deg"].append(math.degrees(out.bank_rad) if out else math.nan)
        trace["t_f_pred_s"].append(out.t_f_pred_s if out else math.nan)
        trace["status"].append(out.status if out else -1)

    def one(dt):
        nonlocal st, n, last_dt, cut
        out = law.update(st.t_s, st.h_ft, st.lat_rad, st.lon_rad, st.V_ft_s, st.gamma_rad, st.chi_rad, st.m_slug,
                         st.stage)
        counts[out.status_name] = counts.get(out.status_name, 0) + 1
        record(st, out)
        r = integrate3d.step(st, dt, out.alpha_rad, out.bank_rad, data, omega_rad_s, substeps,
                             cutoff_velocity_ft_s=v_cut)
        st = r.state
        n += 1
        last_dt = dt
        if r.cutoff_state is not None:
            cut = r.cutoff_state
            return True
        return not st.burning

    done = False
    t0, ts = st.t_s, data.t_stage_s
    if t0 < ts:
        for k in range(1, steps_per_stage + 1):
            t_next = ts if k == steps_per_stage else t0 + k * (ts - t0) / steps_per_stage
            if one(t_next - st.t_s):
                done = True
                break
    if not done:
        for j in range(steps_per_stage):
            tf = law.last_solution.t_f_s if law.last_solution is not None else math.nan
            dt = (tf - st.t_s) / (steps_per_stage - j)
            if not (math.isfinite(dt) and dt > 1e-9):
                break
            if one(dt):
                done = True
                break
    extra = 0
    while not done and extra < max_extra_steps:
        extra += 1
        done = one(last_dt)
    final = cut if cut is not None else st
    if not done:
        return ClosedLoop3DResult("failed", f"no cut-off after {n} steps", final, math.nan, math.nan, {}, n,
                                  time.perf_counter() - wall0, trace, counts)
    record(final, None)
    errs = terminal_errors(final, law.targets, data, omega_rad_s)
    t_f = final.cutoff_time_s if math.isfinite(final.cutoff_time_s) else final.t_s
    return ClosedLoop3DResult("ok", f"cut-off at t = {t_f:.6f} s after {n} steps ({extra} extra)", final, t_f,
                              final.m_slug * data.g_s_ft_s2, errs, n, time.perf_counter() - wall0,
                              {k: np.asarray(v) for k, v in trace.items()}, counts)
