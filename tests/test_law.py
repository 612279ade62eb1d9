"""GuidanceLaw in closed loop with the plant integrator (fmus.vehicle.integrate), in-process.

References: the targets themselves and the law's own first prediction in the
vacuum limit (the plant's perturbations switched off, the closed loop must fly
the zeroth-order extremal), and Table 7.1's zeroth-order row for the full
model. 400 steps per stage (chapter 7), stage-2 step re-derived from the
predicted t_f, engine cut-off on V = V_f inside the step (DESIGN.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from fmus.guidance import bvp
from fmus.guidance.law import ORDERS, STATUS_CODES, GuidanceLaw, ZerothOrderStrategy
from fmus.guidance.zeroth_order import pitch_angle_rad
from fmus.vehicle import integrate, model
from orchestrator.master.schedules import StagedAscentSchedule

DATA = model.VehicleData()
TARGETS = bvp.Targets()
TABLE_7_1_ZEROTH = dict(t_f_s=371.50, weight_lb=322861.0, dgamma_deg=-0.24, dh_ft=35.0)


@dataclass
class Flight:
    cutoff: integrate.PlantState
    outputs: list
    first: object
    times: list


def fly(data: model.VehicleData, steps: int = 400, freeze_time_to_go_s: float = 0.0, law=None) -> Flight:
    """Closed loop: GuidanceLaw -> integrate.step (RK4, alpha held), cut-off on V located in the step,
    on the master's staged-ascent schedule (stage 2 sized from this update's prediction)."""
    law = law or GuidanceLaw(data=data, targets=TARGETS, freeze_time_to_go_s=freeze_time_to_go_s)
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                3021107.44 / data.g_s_ft_s2, data)
    outs, times = [], []
    schedule = StagedAscentSchedule(35.0, data.t_stage_s, steps, steps, max_extra_steps=50)
    for _ in range(2 * steps + 50):
        o = law.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
        assert math.isfinite(o.alpha_rad)
        outs.append(o)
        times.append(s.t_s)
        dt = schedule.next_step(s.t_s, o.t_f_pred_s).dt_s
        r = integrate.step(s, dt, o.alpha_rad, data, cutoff_velocity_ft_s=TARGETS.V_f_ft_s)
        if r.cutoff_state is not None:
            return Flight(r.cutoff_state, outs, outs[0], times)
        s = r.state
    raise AssertionError("no engine cut-off")


@pytest.fixture(scope="module")
def vacuum_flight() -> Flight:
    return fly(DATA.vacuum_flat_earth())


@pytest.fixture(scope="module")
def full_flight() -> Flight:
    return fly(DATA)


def _errors(c: integrate.PlantState):
    return c.h_ft - TARGETS.h_f_ft, c.V_ft_s - TARGETS.V_f_ft_s, math.degrees(c.gamma_rad - TARGETS.gamma_f_rad)


def test_vacuum_limit_reaches_the_target_at_the_first_prediction(vacuum_flight):
    """Atmosphere, back pressure and spherical Earth off: the loop flies the zeroth-order extremal."""
    c, first = vacuum_flight.cutoff, vacuum_flight.first
    dh, dV, dg = _errors(c)
    print(f"\nvacuum limit: t_f {c.cutoff_time_s:.4f} s (first prediction {first.t_f_pred_s:.4f} s), "
          f"dh {dh:.2e} ft, dV {dV:.2e} ft/s, dgamma {dg:.2e} deg")
    assert abs(dh) < 0.1
    assert abs(dV) < 1e-3
    assert abs(dg) < 1e-5
    assert abs(c.cutoff_time_s - first.t_f_pred_s) < 0.01
    assert abs(c.m_slug * DATA.g_s_ft_s2 - first.weight_f_pred_lb) < 0.01 * DATA.weight_flow_lb_s(2)


def test_warm_solves_take_at_most_3_newton_iterations(vacuum_flight, full_flight):
    for flight in (vacuum_flight, full_flight):
        its = [o.iterations for o in flight.outputs[1:]]
        assert all(o.status == STATUS_CODES["converged"] for o in flight.outputs)
        assert not any(o.solution.cold_start for o in flight.outputs[1:])
        print(f"\nNewton iterations per warm update: {np.bincount(its).tolist()} (index = iterations)")
        assert max(its) <= 3


def test_table_7_1_zeroth_order_row_full_model(full_flight):
    c = full_flight.cutoff
    dh, dV, dg = _errors(c)
    w = c.m_slug * DATA.g_s_ft_s2
    ref = TABLE_7_1_ZEROTH
    print(f"\n{'':14s}{'t_f s':>10s}{'weight lb':>12s}{'dgamma deg':>12s}{'dh ft':>9s}"
          f"\n{'ours':14s}{c.cutoff_time_s:10.3f}{w:12.0f}{dg:12.4f}{dh:9.2f}"
          f"\n{'Table 7.1':14s}{ref['t_f_s']:10.2f}{ref['weight_lb']:12.0f}{ref['dgamma_deg']:12.2f}{ref['dh_ft']:9.0f}")
    assert abs(dV) < 1e-6  # cut-off on V
    assert abs(dh) < 100.0 and abs(dg) < 0.5  # reaches the target (the zeroth-order end game misses by tens of ft)
    assert abs(c.cutoff_time_s - ref["t_f_s"]) < 0.1
    assert abs(w - ref["weight_lb"]) < 1e-3 * ref["weight_lb"]
    assert abs(dg - ref["dgamma_deg"]) < 0.05
    assert abs(dh - ref["dh_ft"]) < 10.0


def test_multipliers_and_predictions_of_the_outputs(full_flight):
    o = full_flight.outputs[100]
    sol = o.solution
    st = sol.state
    smp = sol.evaluate(np.array(st.t0_s))
    assert o.lambda_h == sol.lambda_h
    assert math.isclose(o.lambda_V, float(smp.lambda_V), rel_tol=1e-12)
    assert math.isclose(o.lambda_gamma, float(smp.lambda_gamma), rel_tol=1e-12)
    assert math.isclose(o.theta_p_rad, float(pitch_angle_rad(sol.c_u, sol.c_w)), rel_tol=1e-14)
    assert math.isclose(o.alpha_rad, o.theta_p_rad - st.gamma0_rad, abs_tol=1e-14)
    assert o.t_f_pred_s == sol.t_f_s and o.weight_f_pred_lb == sol.weight_f_lb


def test_freeze_holds_the_last_solution_and_flies_its_open_loop_law():
    flight = fly(DATA, steps=100, freeze_time_to_go_s=5.0)
    frozen = [o for o in flight.outputs if o.status == STATUS_CODES["frozen"]]
    assert frozen and all(o.iterations == 0 for o in frozen)
    held = frozen[0].solution
    assert all(o.solution is held for o in frozen)
    # the command is the held law at the current time: theta_p(t) = atan2(lambda_w(t), -C_u)
    for o, t in zip(flight.outputs, flight.times):
        if o.status == STATUS_CODES["frozen"]:
            assert o.theta_p_rad == pytest.approx(
                float(pitch_angle_rad(held.c_u, held.c_w + held.lambda_h * (t - held.t0_s))), abs=1e-14)
            assert held.t_f_s - t < 5.0
        else:
            assert o.status == STATUS_CODES["converged"] and o.solution.t_f_s - t >= 5.0
    dh, dV, dg = _errors(flight.cutoff)
    print(f"\nfreeze 5 s (100 steps/stage): t_f {flight.cutoff.cutoff_time_s:.3f} s, dh {dh:.1f} ft, "
          f"dgamma {dg:.3f} deg")
    assert abs(dV) < 1e-6


class _FailAfter(ZerothOrderStrategy):
    """A zeroth-order strategy whose solve fails from the n-th call on (to exercise the fallback)."""

    name = "zeroth"

    def __init__(self, n_ok: int) -> None:
        super().__init__()
        self.calls, self.n_ok = 0, n_ok

    def solve(self, state, targets, data, guess, tol, max_iter):
        self.calls += 1
        if self.calls > self.n_ok:
            return bvp.solve(state, bvp.Targets(V_f_ft_s=1e6), data, tol=tol, max_iter=2)
        return super().solve(state, targets, data, guess, tol, max_iter)


def test_fallback_flies_the_last_good_solution():
    law = GuidanceLaw(strategy=_FailAfter(2))
    st = [(35.0, 9406.0, 660.0, 58.0, 3021107.44), (35.3, 9570.0, 675.0, 57.9, 3017060.0),
          (35.6, 9740.0, 690.0, 57.8, 3013010.0)]
    outs = [law.update(t, h, V, math.radians(g), W / DATA.g_s_ft_s2) for t, h, V, g, W in st]
    assert [o.status_name for o in outs] == ["converged", "converged", "fallback"]
    good = outs[1].solution
    o = outs[2]
    assert o.status == 1 and o.solution is good and "fallback" in o.message
    theta = math.atan2(good.c_w + good.lambda_h * (35.6 - good.t0_s), -good.c_u)  # (4.25) at the current time
    assert o.theta_p_rad == pytest.approx(theta, abs=1e-14)
    assert o.alpha_rad == pytest.approx(theta - math.radians(57.8), abs=1e-14)
    assert o.t_f_pred_s == good.t_f_s


def test_failed_without_a_solution_gives_alpha_zero():
    law = GuidanceLaw(targets=bvp.Targets(V_f_ft_s=1e6))
    o = law.update(35.0, 9406.0, 660.0, math.radians(58.0), 3021107.44 / DATA.g_s_ft_s2)
    assert o.status == STATUS_CODES["failed"] and o.status_name == "failed"
    assert o.alpha_rad == 0.0 and math.isnan(o.t_f_pred_s) and math.isnan(o.lambda_V)
    assert "no solution" in o.message


def test_unknown_order_is_rejected_naming_it_and_the_allowed_ones():
    with pytest.raises(ValueError) as exc:
        GuidanceLaw("second")
    assert "'second'" in str(exc.value) and "'zeroth'" in str(exc.value)
    assert "zeroth" in ORDERS
    with pytest.raises(ValueError, match="freeze_time_to_go_s"):
        GuidanceLaw(freeze_time_to_go_s=-1.0)


@pytest.mark.parametrize("name,value", [("h_ft", math.nan), ("V_ft_s", -5.0), ("m_slug", 0.0), ("t_s", math.inf)])
def test_bad_input_raises_naming_the_variable(name, value):
    args = dict(t_s=35.0, h_ft=9406.0, V_ft_s=660.0, gamma_rad=1.0, m_slug=9.0e4)
    args[name] = value
    with pytest.raises(ValueError, match=name):
        GuidanceLaw().update(**args)


def test_laws_keep_their_state_on_the_instance():
    """Two interleaved laws give what each gives alone (no module-level state)."""
    states = [(35.0 + 0.3 * k, 9406.0 + 170.0 * k, 660.0 + 15.0 * k, math.radians(58.0 - 0.1 * k),
               (3021107.44 - 4047.0 * k) / DATA.g_s_ft_s2) for k in range(4)]
    other = bvp.Targets(h_f_ft=450000.0)
    a, b = GuidanceLaw(), GuidanceLaw(targets=other)
    inter = [(a.update(*s).alpha_rad, b.update(*s).alpha_rad) for s in states]
    a2, b2 = GuidanceLaw(), GuidanceLaw(targets=other)
    alone = list(zip([a2.update(*s).alpha_rad for s in states], [b2.update(*s).alpha_rad for s in states]))
    assert inter == alone
    assert inter[0][0] != inter[0][1]
    a.reset()
    assert a.last_solution is None and a.update(*states[0]).solution.cold_start
