"""Speed of the first-order guidance: ms per update, closed-loop wall time, real-time factor.

Run: ``python benchmarks/bench_first_order.py [--orders zeroth first first_pulse] [--steps 400]``.
Prints, per order, the median / 90th-percentile wall time of one GuidanceLaw update, the wall
time of the whole closed-loop flight (400 steps per stage, in-process, RK4 plant of
fmus/vehicle/integrate.py) and the real-time factor (flight time / wall time), plus the final
time, weight and terminal errors. Not part of the test run.

:func:`fly` is the closed loop used by tests/test_first_order.py as well: GuidanceLaw +
:func:`fmus.vehicle.integrate.step` on the master's schedule
(:class:`orchestrator.master.schedules.StagedAscentSchedule`: stage-1 steps of (t_stage - t0)/400,
stage-2 steps re-derived each step as (t_f predicted - t)/(steps left), DESIGN.md), engine cut-off
on velocity inside the step, guidance re-solved to the last step. In-process, the law's update
needs no step size, so each stage-2 step is sized from the prediction of that same update (the
master, which must pass dt to the controller FMU's doStep, uses the previous step's).
"""
from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass, field

import numpy as np

from fmus.guidance.bvp import Targets
from fmus.guidance.law import GuidanceLaw
from fmus.vehicle import integrate, model
from fmus.vehicle.model import VehicleData
from orchestrator.master.schedules import StagedAscentSchedule


@dataclass
class Flight:
    """Outcome of :func:`fly` (time s, weight lb, errors ft, ft/s, deg; wall times s)."""

    order: str
    t_f_s: float
    weight_f_lb: float
    dh_ft: float
    dV_ft_s: float
    dgamma_deg: float
    wall_time_s: float
    update_times_s: list = field(default_factory=list)
    statuses: dict = field(default_factory=dict)
    n_updates: int = 0
    log: list = field(default_factory=list)

    @property
    def real_time_factor(self) -> float:
        return (self.t_f_s - 35.0) / self.wall_time_s


def fly(order: str = "zeroth", data: VehicleData = VehicleData(), targets: Targets = Targets(),
        steps_per_stage: int = 400, law: GuidanceLaw | None = None, t0_s: float = 35.0, h0_ft: float = 9406.0,
        V0_ft_s: float = 660.0, gamma0_deg: float = 58.0, weight0_lb: float = 3021107.44,
        theta0_deg: float = -79.0, keep_log: bool = False, max_extra_steps: int = 200) -> Flight:
    """Fly the closed loop from the chapter-7 initial state (ERRATA 1) to engine cut-off."""
    wall0 = time.perf_counter()
    if law is None:
        law = GuidanceLaw(order=order, targets=targets, data=data)
    s = integrate.initial_state(t0_s, h0_ft, V0_ft_s, math.radians(gamma0_deg), math.radians(theta0_deg),
                                model.mass_from_weight_slug(weight0_lb, data), data)
    v_cut = targets.V_f_ft_s
    schedule = StagedAscentSchedule(t0_s, data.t_stage_s, steps_per_stage, steps_per_stage, max_extra_steps,
                                    prediction_label="GuidanceLaw t_f_pred_s")
    fl = Flight(order, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan)
    cut = None
    while cut is None:
        w = time.perf_counter()
        out = law.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
        fl.update_times_s.append(time.perf_counter() - w)
        fl.statuses[out.status_name] = fl.statuses.get(out.status_name, 0) + 1
        if keep_log:
            fl.log.append((s.t_s, out.alpha_rad, out.lambda_V, out.lambda_gamma, out.t_f_pred_s))
        dt = schedule.next_step(s.t_s, out.t_f_pred_s).dt_s  # ScheduleError if it runs out of steps
        r = integrate.step(s, dt, out.alpha_rad, data, cutoff_velocity_ft_s=v_cut)
        s = r.state
        if r.cutoff_state is not None:
            cut = r.cutoff_state
    fl.wall_time_s = time.perf_counter() - wall0
    fl.n_updates = len(fl.update_times_s)
    fl.t_f_s = cut.t_s
    fl.weight_f_lb = float(model.weight_lb(cut.m_slug, data))
    fl.dh_ft = cut.h_ft - targets.h_f_ft
    fl.dV_ft_s = cut.V_ft_s - targets.V_f_ft_s
    fl.dgamma_deg = math.degrees(cut.gamma_rad - targets.gamma_f_rad)
    return fl


def table_8_1(data: VehicleData = VehicleData(), targets: Targets = Targets()) -> list[tuple]:
    """Table 8.1 analogue: open-loop P_V, P_gamma (ERRATA 4: 125.79 slug/s x minimum-time costates).

    At t0 = 35 s from the chapter-7 state, and at 153.54 s from the state reached there on the
    shooting optimum (mass after the drop). Rows: HJB (chapter 5, one GuidanceLaw update of order
    first / first_pulse / first_pulse_body), new (chapter 8 on the same zeroth-order solution and
    pulses), shooting (the optimum's costates at that time).
    """
    from fmus.guidance.chapter8 import constants_from_bvp, first_order_multipliers_ch8
    from fmus.openloop.shooting import ShootingProblem, solve_shooting

    k = data.mass_flow_slug_s(2)
    sh = solve_shooting(ShootingProblem(data=data))
    m0 = model.mass_from_weight_slug(3021107.44, data)
    ts = data.t_stage_s
    hs, Vs, gs = (float(x) for x in np.asarray(sh.states_at(np.array([ts])))[0])
    points = [(35.0, 9406.0, 660.0, math.radians(58.0), m0),
              (ts, hs, Vs, gs, float(model.mass_slug(ts, 35.0, m0, data)))]
    rows = []
    for t0, h0, V0, g0, mm in points:
        for order in ("first", "first_pulse", "first_pulse_body"):
            law = GuidanceLaw(order, targets=targets, data=data)
            out = law.update(t0, h0, V0, g0, mm)
            r8 = first_order_multipliers_ch8(constants_from_bvp(out.solution), data, pulses=law.strategy.last_pulses)
            rows.append((t0, "HJB " + order, k * law.strategy.last_first_order.lambda_V,
                         k * law.strategy.last_first_order.lambda_gamma))
            rows.append((t0, "new " + order, k * r8.lambda_V, k * r8.lambda_gamma))
        lam = np.asarray(sh.costates_at(np.array([t0])))[0]
        rows.append((t0, "shooting", k * lam[1], k * lam[2]))
    return rows


REPORT_8_1 = {(35.0, "new first"): (-2.2535, -843.12), (35.0, "HJB first"): (-2.2535, -843.12),
              (35.0, "new first_pulse"): (-1.3925, -153.50), (35.0, "HJB first_pulse"): (-1.3954, -153.82),
              (35.0, "shooting"): (-1.2752, -139.48), (153.54, "new first"): (-0.8547, -908.35),
              (153.54, "HJB first"): (-0.8547, -908.36), (153.54, "shooting"): (-0.8151, -860.63)}


REPORT = {"zeroth": (371.50, 322861.0), "first": (369.91, 329293.0), "first_pulse": (369.59, 330576.0),
          "shooting": (369.57, 330678.0)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orders", nargs="*", default=["zeroth", "first", "first_pulse", "first_pulse_body"])
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--table81", action="store_true", help="also print the Table 8.1 analogue")
    a = ap.parse_args(argv)
    if a.table81:
        print(f"{'t0 s':>7s} {'method':22s} {'P_V':>9s} {'P_gamma':>10s}   report")
        for t0, name, pv, pg in table_8_1():
            rep = REPORT_8_1.get((t0, name))
            rs = f"{rep[0]:9.4f} {rep[1]:10.2f}" if rep else "        -          -"
            print(f"{t0:7.2f} {name:22s} {pv:9.4f} {pg:10.2f}   {rs}")
    print(f"{'order':12s} {'t_f s':>9s} {'weight lb':>10s} {'dh ft':>9s} {'dV ft/s':>9s} {'dgam deg':>10s} "
          f"{'med ms':>7s} {'p90 ms':>7s} {'wall s':>7s} {'RTF':>6s}  report (t_f, weight)")
    for order in a.orders:
        f = fly(order, steps_per_stage=a.steps)
        u = np.array(f.update_times_s) * 1e3
        rep = REPORT.get(order, (math.nan, math.nan))
        print(f"{order:12s} {f.t_f_s:9.3f} {f.weight_f_lb:10.0f} {f.dh_ft:9.4f} {f.dV_ft_s:9.2e} "
              f"{f.dgamma_deg:10.2e} {np.median(u):7.2f} {np.percentile(u, 90):7.2f} {f.wall_time_s:7.2f} "
              f"{f.real_time_factor:6.1f}  {rep[0]:.2f} s, {rep[1]:.0f} lb  {f.statuses}")


if __name__ == "__main__":
    main()
