"""First-order HJB correction (chapter 5) against finite differences, chapter 8, and its own convergence."""
import math

import numpy as np
import pytest

from fmus.guidance import bvp
from fmus.guidance import chapter8 as c8
from fmus.guidance import first_order as fo
from fmus.vehicle.model import VehicleData

D = VehicleData()
TARGETS = bvp.Targets()
X0 = dict(t0_s=35.0, h0_ft=9406.0, V0_ft_s=660.0, gamma0_rad=math.radians(58.0),
          m0_slug=3021107.44 / 32.174)  # ERRATA 1
P_SCALE = D.mass_flow_slug_s(2)  # ERRATA 4: Table 8.1 = 125.79 slug/s x minimum-time costates


def solve(guess=None, **over):
    r = bvp.solve(bvp.BVPState(**dict(X0, **over)), TARGETS, D, guess=guess)
    assert r.converged, r.message
    return r


@pytest.fixture(scope="module")
def at35():
    return solve()


@pytest.fixture(scope="module")
def at_staging(at35):
    """The state reached at 153.54 s on the open-loop vacuum zeroth-order path from 35 s (after the drop)."""
    ts = D.t_stage_s
    s = at35.evaluate(np.array([ts]))
    return solve(at35, t0_s=ts, h0_ft=float(s.h_ft[0]), V0_ft_s=float(s.V_ft_s[0]),
                 gamma0_rad=float(s.gamma_rad[0]), m0_slug=float(s.m_slug[0]))


def test_closed_form_bvp_against_numerical_shooting(at35):
    """G0's closed-form BVP and chapter 8's shooting on the integrated ODE find the same constants."""
    r = c8.solve_zeroth_numerically(X0["t0_s"], X0["h0_ft"], X0["V0_ft_s"], X0["gamma0_rad"], X0["m0_slug"],
                                    (TARGETS.h_f_ft, TARGETS.V_f_ft_s, TARGETS.gamma_f_rad), D,
                                    (at35.lambda_h * 1.01, at35.c_u * 0.99, at35.c_w * 1.01, at35.t_f_s + 0.5))
    assert r.status == "converged", r.message
    c = r.constants
    np.testing.assert_allclose([c.lambda_h, c.C_u, c.C_w, c.t_f_s],
                               [at35.lambda_h, at35.c_u, at35.c_w, at35.t_f_s], rtol=1e-8)


def test_P1x_against_central_differences_of_P1(at35):
    """eps P1x (analytic path partials + complex step + the linear system 5.31) against central
    differences of eps P1(x), each side re-solving the zeroth-order problem: 1e-6 relative."""
    r = fo.first_order_from_bvp(at35, D, n_nodes=32)
    assert r.status == "ok", r.message
    fd = []
    for key, d in (("V0_ft_s", 0.02), ("gamma0_rad", 4e-6)):
        v = X0[key]
        hi = fo.first_order_P1(solve(at35, **{key: v + d}).path, D, n_nodes=32)
        lo = fo.first_order_P1(solve(at35, **{key: v - d}).path, D, n_nodes=32)
        fd.append((hi - lo) / (2 * d))
    np.testing.assert_allclose(r.P1x, fd, rtol=1e-6)


def test_constant_sensitivities_against_re_solved_bvp(at35):
    """d(lambda_h, C_u, C_w, t_f)/d(V0, gamma0) of the linear system (5.31) against re-solved BVPs."""
    dp = fo.constant_sensitivities(at35)
    for k, (key, d) in enumerate((("V0_ft_s", 0.02), ("gamma0_rad", 4e-6))):
        hi, lo = solve(at35, **{key: X0[key] + d}), solve(at35, **{key: X0[key] - d})
        fd = (hi.unknowns().vector() - lo.unknowns().vector()) / (2 * d)
        np.testing.assert_allclose(dp[:, k], fd, rtol=1e-6)


def test_chapter8_agrees_with_chapter5_at_35_s(at35):
    """First-order multipliers and final-time change: HJB quadratures vs expanded Euler-Lagrange
    equations with the numerically integrated STM (Table 8.1: they agree to 4-5 digits; here 6+)."""
    r5 = fo.first_order_from_bvp(at35, D)
    r8 = c8.first_order_multipliers_ch8(c8.constants_from_bvp(at35), D)
    assert r8.status == "ok", r8.message
    assert r5.lambda_V == pytest.approx(r8.lambda_V, rel=1e-6)
    assert r5.lambda_gamma == pytest.approx(r8.lambda_gamma, rel=1e-6)
    assert r5.P1x == pytest.approx([r8.lambda_V1, r8.lambda_gamma1], rel=1e-6)
    assert r5.P1_s == pytest.approx(r8.tau_1f_s, rel=1e-8)


def test_chapter8_agrees_with_chapter5_at_staging(at_staging):
    r5 = fo.first_order_from_bvp(at_staging, D)
    r8 = c8.first_order_multipliers_ch8(c8.constants_from_bvp(at_staging), D)
    assert r5.lambda_V == pytest.approx(r8.lambda_V, rel=1e-6)
    assert r5.lambda_gamma == pytest.approx(r8.lambda_gamma, rel=1e-6)
    assert r5.P1_s == pytest.approx(r8.tau_1f_s, rel=1e-8)


def test_P1x_converges_with_the_gauss_legendre_node_count(at35):
    """Spectral convergence: 8 -> 16 -> 24 nodes per arc; 24 (the default) is within 1e-9 of 64."""
    ref = fo.first_order_from_bvp(at35, D, n_nodes=64).P1x
    err = [np.max(np.abs(fo.first_order_from_bvp(at35, D, n_nodes=n).P1x / ref - 1)) for n in (8, 16, 24)]
    assert err[0] > err[1] and err[0] < 1e-3
    assert err[2] < 1e-9


def test_table_8_1_hjb_first_row_at_35_s(at35):
    """Table 8.1 'HJB first' at T0 = 35 s: P_V = -2.2535, P_gamma = -843.12 (ERRATA 4 units).
    ERRATA: an independent evaluation with our defaults gets within about 0.3% and 3%."""
    r = fo.first_order_from_bvp(at35, D)
    assert P_SCALE == pytest.approx(125.79, abs=0.01)
    assert P_SCALE * r.lambda_V == pytest.approx(-2.2535, rel=0.01)
    assert P_SCALE * r.lambda_gamma == pytest.approx(-843.12, rel=0.04)


# ----------------------------------------------------------------------
# Closed loop (Table 7.1): GuidanceLaw + the RK4 plant, 400 steps per stage, cut-off on velocity.

@pytest.fixture(scope="module")
def flights(closed_loop_flights):
    """zeroth, first, first_pulse (the session's flights: first and first_pulse are also
    tests/test_chapter8_law.py's)."""
    return {order: closed_loop_flights[order] for order in ("zeroth", "first", "first_pulse")}


@pytest.fixture(scope="module")
def shooting_weight_lb(unconstrained):
    """The shooting optimum's final weight (the session's solution of ShootingProblem(), conftest.py)."""
    return float(unconstrained.weight_f_lb)


def test_table_7_1_ordering_of_the_final_weights(flights, shooting_weight_lb):
    """Table 7.1: zeroth 322,861 < first 329,293 < first pulse 330,576 <= shooting 330,678 lb."""
    w = {k: f.weight_f_lb for k, f in flights.items()}
    assert w["zeroth"] < w["first"] < w["first_pulse"] <= shooting_weight_lb


def test_table_7_1_first_pulse_within_0_05_percent_of_the_shooting_optimum(flights, shooting_weight_lb):
    gap = (shooting_weight_lb - flights["first_pulse"].weight_f_lb) / shooting_weight_lb
    assert 0.0 <= gap < 5e-4


@pytest.mark.parametrize("order", ["first", "first_pulse"])
def test_table_7_1_terminal_errors(flights, order):
    """Table 7.1 B.C. errors of the first-order rows: |dh| <= 1 ft, |dV| <= 0.1 ft/s, |dgamma| <= 0.001 deg."""
    f = flights[order]
    assert abs(f.dh_ft) <= 1.0
    assert abs(f.dV_ft_s) <= 0.1
    assert abs(f.dgamma_deg) <= 1e-3
    assert f.statuses.get("failed", 0) == 0


@pytest.mark.parametrize("order, t_f, weight", [("first", 369.91, 329293.0), ("first_pulse", 369.59, 330576.0)])
def test_table_7_1_rows_beside_the_report(flights, order, t_f, weight):
    """Our rows against the report's (ERRATA 1-3 defaults): within 0.1 s and 0.1% of the weight."""
    f = flights[order]
    assert f.t_f_s == pytest.approx(t_f, abs=0.1)
    assert f.weight_f_lb == pytest.approx(weight, rel=1e-3)


# ----------------------------------------------------------------------
# The fast paths against their references (issue 12)

def _reference_correction(path, data, V0, g0, dp_dx, pulses, n_nodes=fo.DEFAULT_NODES):
    """P1 and P1x as the correction computed them before the passes were merged: three calls of the
    public integrand_cartesian (real at the nodes, complex step at the nodes, real at t_f)."""
    from fmus.guidance.pulses import arc_nodes
    t, wq = arc_nodes(path.arcs, n_nodes)
    st, d_u, d_w, d_h = path.partials(t)
    lu, lw, m = np.full_like(t, path.c_u), path.lambda_w(t), path.mass_slug(t)
    args = [st.h_ft, st.u_ft_s, st.w_ft_s, lu, lw]
    F = np.real(fo.integrand_cartesian(t, *args, m, data, pulses))
    eye = 1j * fo._CS * np.eye(5).reshape(5, 5, 1)
    z = [np.broadcast_to(a, (5, t.size)) + eye[:, j] for j, a in enumerate(args)]
    grad = np.imag(fo.integrand_cartesian(t, *z, m, data, pulses)) / fo._CS
    dx0 = fo.initial_state_partials(V0, g0)
    s = (t - path.t0_s)[:, None]
    du = dx0[0][None, :] + d_u @ dp_dx[:3]
    dw = dx0[1][None, :] + d_w @ dp_dx[:3]
    dh = -s * dx0[1][None, :] + d_h @ dp_dx[:3]
    dF = (grad[0][:, None] * dh + grad[1][:, None] * du + grad[2][:, None] * dw
          + grad[3][:, None] * dp_dx[1][None, :] + grad[4][:, None] * (dp_dx[2][None, :] + s * dp_dx[0][None, :]))
    tf = np.array([path.t_f_s])
    sf = path.states(tf)
    Ff = float(np.real(fo.integrand_cartesian(tf, sf.h_ft, sf.u_ft_s, sf.w_ft_s, np.array([path.c_u]),
                                              path.lambda_w(tf), path.mass_slug(tf), data, pulses))[0])
    return float(np.sum(wq * F)), np.sum(wq[:, None] * dF, axis=0) + Ff * dp_dx[3]


@pytest.mark.parametrize("frame", ["vacuum", "local", "body"])
def test_merged_quadrature_passes_equal_the_three_call_reference(at35, frame):
    """first_order_correction (one real pass over the nodes and t_f, one complex-step pass) gives the
    P1 and P1x of three separate integrand_cartesian calls, to 1e-12 relative."""
    from fmus.guidance import pulses as pu
    st = at35.state
    if frame == "vacuum":
        sol, sched = at35, None
    elif frame == "local":
        sol, sched = pu.solve_with_pulses(st, TARGETS, D, at35)
    else:
        sol, sched = pu.solve_with_body_pulses(st, TARGETS, D, at35)
    assert sol.converged, sol.message
    dp = fo.constant_sensitivities(sol)
    got = fo.first_order_correction(sol.path, D, st.V0_ft_s, st.gamma0_rad, dp, pulses=sched)
    P1, P1x = _reference_correction(sol.path, D, st.V0_ft_s, st.gamma0_rad, dp, sched)
    assert got.P1_s == pytest.approx(P1, rel=1e-12, abs=0.0)
    np.testing.assert_allclose(got.P1x, P1x, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("order", ["first", "first_pulse", "first_pulse_body"])
def test_warm_start_predictor_gives_the_same_multipliers_in_fewer_iterations(order):
    """Along a closed loop the extrapolated warm starts of the vacuum and pulse BVPs converge to the
    multipliers of the plain warm start (the last solution) within 1e-9, with fewer Newton iterations."""
    from fmus.guidance.law import GuidanceLaw
    from fmus.vehicle import integrate, model

    fast, ref = GuidanceLaw(order=order, data=D), GuidanceLaw(order=order, data=D)
    ref.strategy.PREDICTOR_DEGREE = 0
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                model.mass_from_weight_slug(3021107.44, D), D)
    its = {"fast": 0, "ref": 0}
    worst = 0.0
    for k in range(24):
        a = fast.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
        b = ref.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
        assert a.status_name == b.status_name == "converged"
        if k > 0:
            its["fast"] += a.iterations
            its["ref"] += b.iterations
        for x, y in ((a.lambda_V, b.lambda_V), (a.lambda_gamma, b.lambda_gamma), (a.t_f_pred_s, b.t_f_pred_s)):
            assert x == pytest.approx(y, rel=1e-9)
            worst = max(worst, abs(x - y) / abs(y))
        assert a.alpha_rad == pytest.approx(b.alpha_rad, abs=1e-9)
        s = integrate.step(s, (D.t_stage_s - 35.0) / 18 if k < 18 else 1.0, b.alpha_rad, D).state  # across staging
    assert its["fast"] < its["ref"], its
    print(f"{order}: worst relative difference {worst:.1e}, Newton iterations {its}")
