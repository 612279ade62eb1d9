"""Zeroth-order guidance with the dynamic-pressure point constraint (Appendix C, Eqs. C.6-C.12).

References: central finite differences of the closed-form residuals (the analytic Jacobians
through the corner) and of re-solved problems (the first-order P1x of Eq. C.7); the corner
conditions recomputed from the two subarcs; the unconstrained law (a limit far away must give
its command to the last digit); an infeasible limit must give a status, never NaN.
"""
import math

import numpy as np
import pytest

from fmus.guidance import bvp
from fmus.guidance.bvp import BVPState, Targets
from fmus.guidance.law import GuidanceLaw
from fmus.guidance.qlimit import (first_order_split, predicted_peak_q, solve_split, split_residual, _q_parts)
from fmus.vehicle.model import VehicleData, mass_from_weight_slug

D = VehicleData()
TG = Targets()
Q = 1500.0  # binding on the vacuum path from t0 = 35 s (its peak: 1,651 lbf/ft^2)


def _state(V=660.0, g=math.radians(58.0)):
    return BVPState(35.0, 9406.0, V, g, float(mass_from_weight_slug(3021107.44, D)))


@pytest.fixture(scope="module")
def vac():
    u = bvp.solve(_state(), TG, D)
    assert u.converged
    return u


@pytest.fixture(scope="module")
def split(vac):
    s = solve_split(_state(), TG, D, Q, unconstrained=vac)
    assert s.converged, s.message
    return s


def test_split_solution_meets_the_limit_at_t1_and_the_targets(split):
    assert np.all(np.abs(split.residual[:5]) < [1e-4, 1e-6, 1e-6, 1e-10, 1e-6])
    q_pk, t_pk = predicted_peak_q(split.path, split.t0_s, split.t_f_s, D)
    assert q_pk == pytest.approx(Q, rel=1e-5)
    assert abs(t_pk - split.t1_s) < 0.1


def test_corner_conditions_c9_c12_from_the_two_subarcs(split):
    pre, post, t1 = split.path.pre, split.path.post, split.t1_s
    s1 = pre.states(np.array([t1]))
    q, n, _ = _q_parts(float(s1.h_ft[0]), float(s1.u_ft_s[0]), float(s1.w_ft_s[0]), D)
    assert q == pytest.approx(Q, rel=1e-9)
    lw_m = float(pre.lambda_w(np.array([t1]))[0])
    lw_p = float(post.lambda_w(np.array([t1]))[0])
    Pi = split.Pi
    assert pre.lambda_h - post.lambda_h == pytest.approx(Pi * n[2], rel=1e-10)  # Eq. (C.9), h
    assert pre.c_u - post.c_u == pytest.approx(Pi * n[0], rel=1e-10)  # u
    assert lw_m - lw_p == pytest.approx(Pi * n[1], rel=1e-10)  # w
    Hm = float(pre.hamiltonian(np.array([t1]))[0])
    Hp = float(post.hamiltonian(np.array([t1]))[0])
    assert abs(Hm - Hp) < 1e-9  # Eq. (C.12), i = 0
    s1p = post.states(np.array([t1]))
    assert float(s1p.h_ft[0]) == pytest.approx(float(s1.h_ft[0]), abs=1e-6)  # states continuous


@pytest.mark.parametrize("q_max", [Q, 750.0])
def test_analytic_jacobians_against_central_differences(vac, q_max):
    st = _state()
    s = solve_split(st, TG, D, q_max, unconstrained=vac)
    assert s.converged, s.message
    p = s.p
    ev = split_residual(p, st, TG, D, q_max)
    J = np.zeros((6, 6))
    for i in range(6):
        h = 1e-6 * abs(p[i]) if i < 3 or i == 5 else 1e-4
        pp, pm = p.copy(), p.copy()
        pp[i] += h
        pm[i] -= h
        J[:, i] = (split_residual(pp, st, TG, D, q_max, jacobian=False).r
                   - split_residual(pm, st, TG, D, q_max, jacobian=False).r) / (2 * h)
    # central differences are good to about 1e-5 here (rounding in the closed forms); entries that
    # vanish (dh_f/dt_f = -w_f = 0) are compared against the row's scale
    floor = 1e-6 * np.max(np.abs(J), axis=1, keepdims=True)
    assert np.all(np.abs(J - ev.J) <= 1e-4 * np.abs(J) + floor), np.abs(J - ev.J) / np.maximum(np.abs(J), 1e-30)
    Jx = np.zeros((6, 3))
    for j, (name, h) in enumerate((("h0_ft", 1e-2), ("u0", 1e-4), ("w0", 1e-4))):
        def r_at(sign):
            if name == "h0_ft":
                st2 = BVPState(st.t0_s, st.h0_ft + sign * h, st.V0_ft_s, st.gamma0_rad, st.m0_slug)
            else:
                u, w = st.u0_ft_s, st.w0_ft_s
                u, w = (u + sign * h, w) if name == "u0" else (u, w + sign * h)
                st2 = BVPState(st.t0_s, st.h0_ft, math.hypot(u, w), math.atan2(-w, u), st.m0_slug)
            return split_residual(p, st2, TG, D, q_max, jacobian=False).r
        Jx[:, j] = (r_at(1) - r_at(-1)) / (2 * h)
    floor = 1e-6 * np.max(np.abs(Jx), axis=1, keepdims=True)
    assert np.all(np.abs(Jx - ev.Jx) <= 1e-4 * np.abs(Jx) + floor), np.abs(Jx - ev.Jx)


def test_first_order_P1x_c7_against_differences_of_resolved_problems(vac, split):
    fo = first_order_split(split, D)
    assert fo["status"] == "ok"

    def P1(V, g):
        st = _state(V, g)
        u = bvp.solve(st, TG, D, guess=vac)
        s = solve_split(st, TG, D, Q, guess=split, unconstrained=u)
        assert s.converged
        return first_order_split(s, D)["P1_s"]
    g0 = math.radians(58.0)
    dV = (P1(660.0 + 1e-2, g0) - P1(660.0 - 1e-2, g0)) / 2e-2
    dg = (P1(660.0, g0 + 1e-6) - P1(660.0, g0 - 1e-6)) / 2e-6
    assert fo["P1x"][0] == pytest.approx(dV, rel=1e-5)
    assert fo["P1x"][1] == pytest.approx(dg, rel=1e-5)
    assert np.all(fo["corner_term"] != 0.0)  # the touch time moves with the state (C.7)


@pytest.mark.parametrize("order", ["zeroth", "first_pulse"])
def test_far_limit_recovers_the_unconstrained_law_exactly(order):
    a = GuidanceLaw(order)
    b = GuidanceLaw(order, q_max_lbf_ft2=1e5)
    st = _state()
    for t, h, V, g, m in ((35.0, st.h0_ft, st.V0_ft_s, st.gamma0_rad, st.m0_slug),
                          (35.3, 9600.0, 668.0, math.radians(57.9), st.m0_slug - 125.0)):
        oa, ob = a.update(t, h, V, g, m), b.update(t, h, V, g, m)
        assert oa.alpha_rad == ob.alpha_rad and oa.t_f_pred_s == ob.t_f_pred_s
    assert b.strategy.q_status == "inactive"


def test_infeasible_limit_gives_a_status_and_the_unconstrained_fallback():
    a = GuidanceLaw("zeroth")
    b = GuidanceLaw("zeroth", q_max_lbf_ft2=100.0)
    st = _state()
    oa = a.update(35.0, st.h0_ft, st.V0_ft_s, st.gamma0_rad, st.m0_slug)
    ob = b.update(35.0, st.h0_ft, st.V0_ft_s, st.gamma0_rad, st.m0_slug)
    assert b.strategy.q_status == "infeasible" and b.strategy.q_status_code == 4
    assert "infeasible" in b.strategy.q_message and "fallback" in b.strategy.q_message
    assert math.isfinite(ob.alpha_rad) and ob.alpha_rad == oa.alpha_rad
    assert ob.status_name == "converged"


def test_bad_limit_is_refused_naming_the_parameter():
    with pytest.raises(ValueError, match="q_max_lbf_ft2"):
        GuidanceLaw("zeroth", q_max_lbf_ft2=-1.0)


def test_full_dynamics_q_prediction_against_dop853_on_the_same_pitch_program(split):
    """fmus.guidance.qlimit_predict: RK4 (0.25 s) + parabola peak vs DOP853 (rtol 1e-10) + a fine grid."""
    from scipy.integrate import solve_ivp

    from fmus.guidance.qlimit_predict import LinearMultipliers, full_dynamics_peak_q
    from fmus.guidance.zeroth_order import pitch_angle_rad
    from fmus.vehicle import model

    st = _state()
    off = math.radians(0.7)
    for sol in (split, LinearMultipliers(split.lambda_h, split.c_u, split.c_w, st.t0_s)):
        q_pk, t_pk = full_dynamics_peak_q(sol, st.t0_s, st.h0_ft, st.V0_ft_s, st.gamma0_rad, st.m0_slug, 120.0, D,
                                          alpha_offset_rad=off)

        def f(t, y, sol=sol):
            a = float(pitch_angle_rad(*sol.multipliers_at(t)[1:])) - y[2] + off
            d = model.equations_of_motion(y[0], y[1], y[2], y[3], a, D.engines_stage1, D)
            return [d[0], d[1], d[2], d[4]]
        r = solve_ivp(f, (35.0, 120.0), [st.h0_ft, st.V0_ft_s, st.gamma0_rad, st.m0_slug], method="DOP853",
                      rtol=1e-10, atol=[1e-6, 1e-8, 1e-12, 1e-6], dense_output=True)
        t = np.linspace(35.0, 120.0, 85001)
        y = r.sol(t)
        q = model.dynamic_pressure_lbf_ft2(y[0], y[1], D)
        k = int(np.argmax(q))
        assert q_pk == pytest.approx(float(q[k]), rel=2e-5)
        assert t_pk == pytest.approx(float(t[k]), abs=0.05)
