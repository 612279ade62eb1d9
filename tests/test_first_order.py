"""First-order HJB correction (chapter 5) against finite differences, chapter 8, and its own convergence."""
import math

import numpy as np
import pytest

from fmus.guidance import chapter8 as c8
from fmus.guidance import first_order as fo
from fmus.guidance.zeroth_order import ZerothOrderPath, make_arcs
from fmus.vehicle.model import VehicleData

D = VehicleData()
TARGETS = (486080.0, 25770.0, 0.0)
X0 = dict(t0_s=35.0, h0_ft=9406.0, V0_ft_s=660.0, gamma0_rad=math.radians(58.0),
          m0_slug=3021107.44 / 32.174)  # ERRATA 1
GUESS = (-1.44e-5, -6.14e-3, 5.15e-3, 367.2)


def solve_constants(guess=GUESS, **over):
    """The zeroth-order BVP solved by numerical shooting (chapter8), independent of the closed form."""
    x = dict(X0, **over)
    r = c8.solve_zeroth_numerically(x["t0_s"], x["h0_ft"], x["V0_ft_s"], x["gamma0_rad"], x["m0_slug"],
                                    TARGETS, D, guess)
    assert r.status == "converged", r.message
    return r.constants


def GUESS_FROM(c):
    return (c.lambda_h, c.C_u, c.C_w, c.t_f_s)


def closed_form_path(c):
    arcs = make_arcs(c.t0_s, c.m0_slug, c.t_f_s, D)
    return ZerothOrderPath(arcs, c.V0_ft_s * math.cos(c.gamma0_rad), -c.V0_ft_s * math.sin(c.gamma0_rad),
                           c.h0_ft, c.lambda_h, c.C_u, c.C_w, D.g_s_ft_s2)


def newton_closed_form(c, **over):
    """Re-solve the zeroth-order BVP on the closed form from ``c`` with a changed initial state.

    Plain Newton on R = (h_f - h_T, u_f - u_T, w_f - w_T, H_f + 1); the Jacobian only steers
    the iteration (the answer is fixed by R = 0), converged to |R| ~ 1e-12 (scaled)."""
    from dataclasses import replace
    c = replace(c, **over)
    target = np.array([TARGETS[0], TARGETS[1], 0.0])
    for _ in range(30):
        p = closed_form_path(c)
        f = p.final_state()
        R = np.array([float(f.h_ft) - target[0], float(f.u_ft_s) - target[1], float(f.w_ft_s) - target[2],
                      float(p.hamiltonian(np.array([p.t_f_s]))[0]) + 1.0])
        Rp, _ = fo.terminal_jacobians(p)
        dp = np.linalg.solve(Rp, -R)
        c = replace(c, lambda_h=c.lambda_h + dp[0], C_u=c.C_u + dp[1], C_w=c.C_w + dp[2], t_f_s=c.t_f_s + dp[3])
        if abs(dp[3]) < 1e-11 and np.max(np.abs(R[:3] / [1e4, 1e3, 1e3])) < 1e-12:
            return closed_form_path(c)
    raise AssertionError(f"Newton on the closed form did not converge: R = {R}")


@pytest.fixture(scope="module")
def at35():
    c = solve_constants()
    return c, closed_form_path(c)


@pytest.fixture(scope="module")
def at_staging(at35):
    """The state reached at 153.54 s on the open-loop vacuum zeroth-order path from 35 s (after the drop)."""
    c, p = at35
    ts = D.t_stage_s
    s = p.evaluate(np.array([ts]))
    g = (c.lambda_h, c.C_u, c.C_w + c.lambda_h * (ts - c.t0_s), c.t_f_s)
    c2 = solve_constants(g, t0_s=ts, h0_ft=float(s.h_ft[0]), V0_ft_s=float(s.V_ft_s[0]),
                         gamma0_rad=float(s.gamma_rad[0]), m0_slug=float(s.m_slug[0]))
    return c2, closed_form_path(c2)


def test_closed_form_path_meets_the_numerical_bvp(at35):
    """G0's closed form, driven by constants from numerical shooting, lands on the targets."""
    c, p = at35
    f = p.final_state()
    assert float(f.h_ft) == pytest.approx(TARGETS[0], abs=1e-4)
    assert float(f.u_ft_s) == pytest.approx(TARGETS[1], abs=1e-6)
    assert float(f.w_ft_s) == pytest.approx(0.0, abs=1e-6)
    assert float(p.hamiltonian(np.array([p.t_f_s]))[0]) == pytest.approx(-1.0, abs=1e-10)


def test_P1x_against_central_differences_of_P1(at35):
    """eps P1x (analytic path partials + complex step + the linear system 5.31) against central
    differences of eps P1(x), each side re-solving the zeroth-order problem: 1e-6 relative."""
    c, p = at35
    r = fo.first_order_correction(p, D, c.V0_ft_s, c.gamma0_rad, n_nodes=32)
    assert r.status == "ok", r.message
    fd = []
    for key, d in (("V0_ft_s", 0.02), ("gamma0_rad", 4e-6)):
        v = X0[key]
        hi = fo.first_order_P1(newton_closed_form(c, **{key: v + d}), D, n_nodes=32)
        lo = fo.first_order_P1(newton_closed_form(c, **{key: v - d}), D, n_nodes=32)
        fd.append((hi - lo) / (2 * d))
    np.testing.assert_allclose(r.P1x, fd, rtol=1e-6)


def test_constant_sensitivities_against_re_solved_bvp(at35):
    """d(lambda_h, C_u, C_w, t_f)/dV0 of the linear system (5.31) against re-solved BVPs."""
    c, p = at35
    dp, resid = fo.constant_sensitivities(p, c.V0_ft_s, c.gamma0_rad)
    assert resid < 1e-12
    d = 0.02
    hi = solve_constants(GUESS_FROM(c), V0_ft_s=X0["V0_ft_s"] + d)
    lo = solve_constants(GUESS_FROM(c), V0_ft_s=X0["V0_ft_s"] - d)
    fd = np.array([(getattr(hi, k) - getattr(lo, k)) / (2 * d) for k in ("lambda_h", "C_u", "C_w", "t_f_s")])
    np.testing.assert_allclose(dp[:, 0], fd, rtol=1e-6)


def test_chapter8_agrees_with_chapter5_at_35_s(at35):
    """First-order multipliers and final-time change: HJB quadratures vs expanded Euler-Lagrange
    equations with the numerically integrated STM (Table 8.1: they agree to 4-5 digits; here 6+)."""
    c, p = at35
    r5 = fo.first_order_correction(p, D, c.V0_ft_s, c.gamma0_rad)
    r8 = c8.first_order_multipliers_ch8(c, D)
    assert r5.lambda_V == pytest.approx(r8.lambda_V, rel=1e-6)
    assert r5.lambda_gamma == pytest.approx(r8.lambda_gamma, rel=1e-6)
    assert r5.P1x == pytest.approx([r8.lambda_V1, r8.lambda_gamma1], rel=1e-6)
    assert r5.P1_s == pytest.approx(r8.tau_1f_s, rel=1e-8)


def test_chapter8_agrees_with_chapter5_at_staging(at_staging):
    c, p = at_staging
    r5 = fo.first_order_correction(p, D, c.V0_ft_s, c.gamma0_rad)
    r8 = c8.first_order_multipliers_ch8(c, D)
    assert r5.P1x == pytest.approx([r8.lambda_V1, r8.lambda_gamma1], rel=1e-6)
    assert r5.P1_s == pytest.approx(r8.tau_1f_s, rel=1e-8)


def test_P1x_converges_with_the_gauss_legendre_node_count(at35):
    """Spectral convergence: 8 -> 16 -> 24 nodes per arc; 24 (the default) is within 1e-9 of 64."""
    c, p = at35
    ref = fo.first_order_correction(p, D, c.V0_ft_s, c.gamma0_rad, n_nodes=64).P1x
    err = [np.max(np.abs(fo.first_order_correction(p, D, c.V0_ft_s, c.gamma0_rad, n_nodes=n).P1x / ref - 1))
           for n in (8, 16, 24)]
    assert err[0] > err[1] > err[2] or err[2] < 1e-12
    assert err[0] < 1e-3
    assert err[2] < 1e-9


def test_table_8_1_hjb_first_row_at_35_s(at35):
    """Table 8.1 'HJB first' at T0 = 35 s: P_V = -2.2535, P_gamma = -843.12 (ERRATA 4 units:
    125.79 slug/s x minimum-time costates). ERRATA: about 0.3% and 3% with our defaults."""
    c, p = at35
    r = fo.first_order_correction(p, D, c.V0_ft_s, c.gamma0_rad)
    k = D.mass_flow_slug_s(2)
    assert k == pytest.approx(125.79, abs=0.01)
    assert k * r.lambda_V == pytest.approx(-2.2535, rel=0.01)
    assert k * r.lambda_gamma == pytest.approx(-843.12, rel=0.04)
