"""Tests of fmus/guidance/experimental.py: the second-order term eps^2 P2 of the HJB expansion.

References: the shooting optimum of the full problem (fmus/openloop/shooting.py: its final time and
costates along its own path are the exact value function and its gradient), central differences with
two step sizes, and the report's method first_pulse flown in the same closed loop.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.bench_first_order import fly
from fmus.guidance.bvp import BVPState, Targets
from fmus.guidance.experimental import (FirstPulsePlusStrategy, SecondOrderPulseStrategy, second_order_P2,
                                        second_order_P2x)
from fmus.guidance.first_order import first_order_P1
from fmus.guidance.law import GuidanceLaw
from fmus.openloop.shooting import ShootingProblem
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

DATA = VehicleData()


@pytest.fixture(scope="module")
def shooting(unconstrained):
    """The shooting optimum of the default case: the session's solution (conftest.py, also test_direct's,
    test_shooting3d's and the q-limit tests' reference), not a second cold solve."""
    assert unconstrained.problem == ShootingProblem(data=DATA)
    assert unconstrained.success, unconstrained.message
    return unconstrained


def _on_optimum(sh, t_s: float):
    """(state tuple, costates (lambda_h, lambda_V, lambda_gamma)) of the shooting optimum at t_s."""
    h, V, g = (float(x) for x in np.asarray(sh.states_at(np.array([t_s])))[0])
    m = float(model.mass_slug(t_s, 35.0, model.mass_from_weight_slug(3021107.44, DATA), DATA))
    return (t_s, h, V, g, m), np.asarray(sh.costates_at(np.array([t_s])))[0]


def _second_order_update(x):
    st = SecondOrderPulseStrategy(truncation="none")
    law = GuidanceLaw(strategy=st, data=DATA)
    out = law.update(*x)
    assert out.status_name == "converged", out.message
    return law, st, out


@pytest.mark.parametrize("t_s", [85.0, 140.0])
def test_shooting_final_time_second_order_value(shooting, t_s):
    """t_f0 + eps P1 + eps^2 P2 from a state of the optimum estimates the optimum's final time (the exact
    value of the minimum-time problem there) within 0.1 s, ten times better than t_f0 + eps P1
    (measured at 85 / 140 s: 0.04 / 0.004 s against 1.29 / 1.36 s)."""
    x, _ = _on_optimum(shooting, t_s)
    law, st, out = _second_order_update(x)
    sol = out.solution
    P1 = first_order_P1(sol.path, DATA, st.last_pulses)
    P2 = second_order_P2(sol, law.targets, DATA, st.last_pulses)
    assert P2.status == "ok", P2.message
    err1 = sol.t_f_s + P1 - shooting.t_f_s
    err2 = sol.t_f_s + P1 + P2.P2_s - shooting.t_f_s
    assert abs(err2) < 0.1
    assert abs(err2) < 0.1 * abs(err1)


def test_shooting_costates_second_order_multipliers_at_100_s(shooting):
    """At 100 s on the optimum, eps^2 P2x takes lambda_V to the shooting costate within 10 % of the
    first-order error (measured 2.6 %) and lambda_gamma within 50 % (measured 27 %: P2x over-corrects
    lambda_gamma by a quarter)."""
    x, lam = _on_optimum(shooting, 100.0)
    _, st, _ = _second_order_update(x)
    res = st.last_first_order
    second = res.lambda_corrected
    first = second - st.last_P2x
    exact = lam[1:3]
    assert abs(second[0] - exact[0]) < 0.1 * abs(first[0] - exact[0])
    assert abs(second[1] - exact[1]) < 0.5 * abs(first[1] - exact[1])


def test_second_order_P2x_forward_differences_step_independent(shooting):
    """eps^2 P2x by forward differences with the default steps (1e-4 ft/s, 4e-8 rad) and with 4x those agree to
    1e-4 relative: the difference quotient is dominated by neither truncation (O(d)) nor round-off."""
    x, _ = _on_optimum(shooting, 100.0)
    law, st, out = _second_order_update(x)
    state = BVPState(*x, stage=1)
    a, P2a, ma = second_order_P2x(state, Targets(), DATA, out.solution, st.last_pulses)
    b, P2b, mb = second_order_P2x(state, Targets(), DATA, out.solution, st.last_pulses, dV_ft_s=4e-4,
                                  dgamma_rad=1.6e-7)
    assert ma == mb == "ok" and P2a == P2b
    assert P2a == pytest.approx(second_order_P2(out.solution, Targets(), DATA, st.last_pulses).P2_s, rel=1e-14)
    np.testing.assert_allclose(a, b, rtol=1e-4)


def test_second_order_P2x_on_predicted_solutions_equals_resolved_bvps(shooting):
    """eps^2 P2x by forward differences on the first-order predicted solutions of the perturbed states
    (second_order_P2x) against central differences (0.5 ft/s, 2e-4 rad) on re-solved pulse BVPs with
    tolerances 100x tighter than the law's (the method until 2026-12): 1e-5 relative, which is the two
    quotients' truncation errors (measured at 70 s: 9e-7 and 1.8e-6 of the limit)."""
    from dataclasses import replace

    from fmus.guidance import bvp
    from fmus.guidance.pulses import to_bvp_pulses

    x, _ = _on_optimum(shooting, 100.0)
    law, st, out = _second_order_update(x)
    state, sol, sched = BVPState(*x, stage=1), out.solution, st.last_pulses
    got, _, msg = second_order_P2x(state, Targets(), DATA, sol, sched, n_nodes=4, inner_nodes=3)
    assert msg == "ok"
    tight = bvp.Tolerances(h_ft=1e-9, v_ft_s=1e-11, hamiltonian=1e-13)
    ref = np.empty(2)
    for j, (field, d) in enumerate((("V0_ft_s", 0.5), ("gamma0_rad", 2e-4))):
        vals = []
        for sgn in (1.0, -1.0):
            r = bvp.solve(replace(state, **{field: getattr(state, field) + sgn * d}), Targets(), DATA, guess=sol,
                          pulses=to_bvp_pulses(sched), cold_fallback=False, tol=tight)
            assert r.converged, r.message
            vals.append(second_order_P2(r, Targets(), DATA, sched, 4, 3).P2_s)
        ref[j] = (vals[0] - vals[1]) / (2.0 * d)
    np.testing.assert_allclose(got, ref, rtol=1e-5)


def test_table_7_1_first_pulse_plus_beats_first_pulse_closed_loop_100_steps():
    """Closed loop, 100 RK4 steps per stage (~7 s): first_pulse_plus ends more than 20 lb heavier than
    the report's first_pulse (measured 330,587.4 against 330,545.3 lb; at 400 steps 330,594.0 against
    330,552.5, optimum 330,645.2) within |dh| <= 1 ft, |dV| <= 0.1 ft/s, |dgamma| <= 0.001 deg
    (measured -0.12 ft, 0, 9.3e-4 deg: the 100-step end game; 8e-5 deg at 400 steps) and with a gamma
    error no larger than first_pulse's (1.26e-3 deg)."""
    plus = fly(law=GuidanceLaw(strategy=FirstPulsePlusStrategy(), data=DATA), steps_per_stage=100)
    ref = fly("first_pulse", steps_per_stage=100)
    assert plus.weight_f_lb - ref.weight_f_lb > 20.0
    assert abs(plus.dh_ft) <= 1.0 and abs(plus.dV_ft_s) <= 0.1 and abs(plus.dgamma_deg) <= 1e-3
    assert abs(plus.dgamma_deg) <= abs(ref.dgamma_deg)
    assert set(plus.statuses) <= {"converged", "frozen"} and math.isfinite(plus.t_f_s)


def test_second_order_strategy_rejects_bad_options():
    """Unknown truncation rule and an inverted weight ramp are errors naming the values."""
    with pytest.raises(ValueError, match="truncation"):
        SecondOrderPulseStrategy(truncation="sometimes")
    with pytest.raises(ValueError, match="r_lo"):
        SecondOrderPulseStrategy(r_lo=0.8, r_hi=0.4)


@pytest.mark.parametrize("t_s", [35.0, 100.0, 200.0])
def test_nested_corrections_on_the_shared_tail_rule_converge_to_the_node_by_node_reference(t_s):
    """second_order_P2's nested first-order corrections on one shared rule of their tails
    (experimental._nodes_P1x, first_order.first_order_P1x_tails) against _node_P1x one node at a time
    (first_order_correction on each tail path with its own Gauss-Legendre rule per arc): with 48 nodes per
    arc the reference is converged (to 1e-12). 3 nodes per segment (first_pulse_plus) are within 1e-3 of it,
    and in stage 1 (where first_pulse_plus adds eps^2 P2x) no further than the 6 nodes per arc of each tail
    they replace (measured, relative: 5.1e-4 against 4.8e-3 at 35 s, 1.8e-4 against 5.7e-4 at 100 s; at 200 s,
    one arc, 3.1e-6 against 1.4e-7); 6 nodes per segment within 1e-7."""
    from fmus.guidance import experimental as ex
    from fmus.guidance.pulses import arc_nodes
    from fmus.vehicle import integrate

    law = GuidanceLaw(order="first_pulse", data=DATA)
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                model.mass_from_weight_slug(3021107.44, DATA), DATA)
    while s.t_s < t_s - 1e-9:  # fly the report's closed loop to t_s (staging on the grid)
        o = law.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
        dt = min(5.0, t_s - s.t_s, DATA.t_stage_s - s.t_s if s.t_s < DATA.t_stage_s else 5.0)
        s = integrate.step(s, dt, o.alpha_rad, DATA).state
    o = law.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
    sol, sched = o.solution, law.strategy.last_pulses
    t, _ = arc_nodes(sol.path.arcs, 4)
    ev = sol.evaluate(t)
    ats = [(float(ev.h_ft[k]), float(ev.V_ft_s[k]), float(ev.gamma_rad[k]), float(ev.m_slug[k]))
           for k in range(t.size)]

    def node_by_node(n):
        return np.array([ex._node_P1x(sol, float(t[k]), law.targets, DATA, sched, n, at=ats[k])
                         for k in range(t.size)])

    ref = node_by_node(48)
    np.testing.assert_allclose(node_by_node(32), ref, rtol=1e-12, atol=0.0)  # converged

    def err(P):
        return float(np.max(np.abs(P - ref) / np.abs(ref)))

    e3 = err(ex._nodes_P1x(sol, t, ats, law.targets, DATA, sched, 3))
    e6_per_arc = err(node_by_node(6))
    assert e3 <= 1e-3
    if t_s < DATA.t_stage_s:  # stage 1, where first_pulse_plus adds eps^2 P2x
        assert e3 <= e6_per_arc
    assert err(ex._nodes_P1x(sol, t, ats, law.targets, DATA, sched, 6)) <= 1e-7
