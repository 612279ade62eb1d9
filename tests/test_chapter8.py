"""Chapter 8 (expanded Euler-Lagrange equations, numerical state-transition matrix) against
independent references: the report's A-matrix entries (section 8.6), finite differences of the
first-order return function P1 (re-solving the zeroth-order problem), and Table 8.1."""
import math

import numpy as np
import pytest

from fmus.guidance import chapter8 as c8
from fmus.guidance.perturbation import engines_at, first_order_integrand
from fmus.vehicle.model import VehicleData

D = VehicleData()
TARGETS = (486080.0, 25770.0, 0.0)
X0 = dict(t0_s=35.0, h0_ft=9406.0, V0_ft_s=660.0, gamma0_rad=math.radians(58.0),
          m0_slug=3021107.44 / 32.174)  # ERRATA 1
GUESS = (-1.44e-5, -6.14e-3, 5.15e-3, 367.2)
P_SCALE = D.mass_flow_slug_s(2)  # ERRATA 4: Table 8.1 is 125.79 slug/s x minimum-time costates


def solve(**over):
    x = dict(X0, **over)
    r = c8.solve_zeroth_numerically(x["t0_s"], x["h0_ft"], x["V0_ft_s"], x["gamma0_rad"], x["m0_slug"],
                                    TARGETS, D, GUESS)
    assert r.status == "converged", r.message
    return r.constants


@pytest.fixture(scope="module")
def zeroth():
    return solve()


def p1_by_quadrature(c, n_nodes=64):
    """eps P1 = int lambda0^T (f_full - f_zeroth) along the numerically integrated path (ERRATA 17)."""
    total = 0.0
    for a, b in ((c.t0_s, D.t_stage_s), (D.t_stage_s, c.t_f_s)):
        x, w = np.polynomial.legendre.leggauss(n_nodes)
        t = a + 0.5 * (b - a) * (x + 1)
        _, ts, z = c8.integrate_zeroth_path(c, D, t_eval=t)
        assert np.allclose(ts, t)
        V, g = c8.wind_from_cartesian(z[0], z[1])
        lV, lg = c8.multipliers_to_wind(z[3], z[4], V, g)
        theta = np.arctan2(z[3], -z[4])  # Eq. (4.25)
        m = np.array([float(np.squeeze(__import__("fmus.vehicle.model", fromlist=["x"]).mass_slug(
            ti, c.t0_s, c.m0_slug, D))) for ti in t])
        f = first_order_integrand(lV, lg, z[2], V, g, m, theta - g, engines_at(t, D), D)
        total += 0.5 * (b - a) * np.sum(w * f)
    return total


def test_numerical_zeroth_bvp_meets_targets_and_transversality(zeroth):
    r = c8.first_order_multipliers_ch8(zeroth, D, targets=TARGETS)
    assert r.status == "ok", r.message
    assert np.all(np.abs(r.terminal_state_error) < np.array([1e-5, 1e-5, 1e-3]))
    assert r.H0_tf == pytest.approx(-1.0, abs=1e-10)


def test_a_matrix_entries_section_8_6(zeroth):
    """a_14, a_15 = a_24, a_25 of section 8.6 (denominator lambda_u cos th - lambda_w sin th),
    the -1 of dh/dt = -w and the +1 of dlambda_w/dt = lambda_h, against the complex-step A."""
    for tau in (40.0, 120.0, 200.0, 350.0):
        _, _, z = c8.integrate_zeroth_path(zeroth, D, t_eval=np.array([tau]))
        z = z[:, 0]
        A = c8.canonical_jacobian(zeroth, D, tau, z)
        lw, lu = z[3], z[4]
        th = math.atan2(lw, -lu)
        n_eng = int(engines_at(tau, D))
        T = n_eng * 580110.0
        from fmus.vehicle.model import mass_slug
        m = float(mass_slug(tau, zeroth.t0_s, zeroth.m0_slug, D))
        den = lu * math.cos(th) - lw * math.sin(th)
        a14 = T / m * math.cos(th) ** 2 / den
        a25 = T / m * math.sin(th) ** 2 / den
        a15 = T / m * math.cos(th) * math.sin(th) / den
        assert A[0, 3] == pytest.approx(a14, rel=1e-10)
        assert A[1, 4] == pytest.approx(a25, rel=1e-10)
        assert A[0, 4] == pytest.approx(a15, rel=1e-10)
        assert A[1, 3] == pytest.approx(a15, rel=1e-10)
        expected_zero = np.ones((6, 6), bool)
        expected_zero[[0, 0, 1, 1], [3, 4, 3, 4]] = False
        expected_zero[2, 0] = expected_zero[3, 5] = False
        assert A[2, 0] == pytest.approx(-1.0, rel=1e-14) and A[3, 5] == pytest.approx(1.0, rel=1e-14)
        assert np.all(np.abs(A[expected_zero]) < 1e-12 * np.abs(A).max())


def test_zeroth_order_depends_on_the_state_only_through_hdot_eq_4_19(zeroth):
    _, _, z = c8.integrate_zeroth_path(zeroth, D, t_eval=np.array([100.0]))
    J = c8.zeroth_state_jacobian(zeroth, D, 100.0, z[:, 0])
    expected = np.zeros((3, 3))
    expected[2, 0] = -1.0
    np.testing.assert_allclose(J, expected, atol=1e-13)


def test_final_time_change_equals_P1_quadrature_errata_17(zeroth):
    """tau_1f of the Euler-Lagrange expansion is the first-order change of the optimal final time,
    i.e. eps P1 = + int lambda0^T (f_full - f_zeroth) (ERRATA 17), computed here by Gauss-Legendre."""
    r = c8.first_order_multipliers_ch8(zeroth, D)
    assert r.tau_1f_s == pytest.approx(p1_by_quadrature(zeroth), rel=1e-8)
    assert r.tau_1f_s > 0.0  # the atmosphere costs time


def test_first_order_multipliers_equal_finite_differences_of_P1(zeroth):
    """lambda1(t0) = d(eps P1)/dx with x = (V0, gamma0): central differences, each side re-solving
    the zeroth-order problem numerically (no pulses)."""
    r = c8.first_order_multipliers_ch8(zeroth, D)
    dV, dg = 0.05, 1e-5
    fV = (p1_by_quadrature(solve(V0_ft_s=X0["V0_ft_s"] + dV))
          - p1_by_quadrature(solve(V0_ft_s=X0["V0_ft_s"] - dV))) / (2 * dV)
    fg = (p1_by_quadrature(solve(gamma0_rad=X0["gamma0_rad"] + dg))
          - p1_by_quadrature(solve(gamma0_rad=X0["gamma0_rad"] - dg))) / (2 * dg)
    assert r.lambda_V1 == pytest.approx(fV, rel=2e-6)
    assert r.lambda_gamma1 == pytest.approx(fg, rel=2e-6)


def test_table_8_1_new_first_row_at_35_s(zeroth):
    """Table 8.1 'new first' at T0 = 35 s: P_V = -2.2535, P_gamma = -843.12 (ERRATA 4 units).

    ERRATA.md: an independent evaluation with our defaults (ERRATA 1-3: swapped h0/V0,
    guessed S) reproduces this row to about 0.3% and 3%."""
    r = c8.first_order_multipliers_ch8(zeroth, D)
    assert P_SCALE * r.lambda_V == pytest.approx(-2.2535, rel=0.01)
    assert P_SCALE * r.lambda_gamma == pytest.approx(-843.12, rel=0.04)


# State at 153.54 s on the shooting optimum of the default problem (fmus/openloop/shooting.py,
# solve_shooting(ShootingProblem())): an input here, not an output of the code under test.
STAGING_ON_SHOOTING_PATH = dict(t0_s=153.54, h0_ft=188702.162, V0_ft_s=8704.01725, gamma0_rad=0.293694415)


def test_table_8_1_new_first_row_at_staging_from_the_shooting_path():
    """Table 8.1 at T0 = 153.54 s: 'new first' P_V = -0.8547, P_gamma = -908.35, from the state at
    staging on the optimal path (ERRATA: the tight row, about 0.3%); also ERRATA 17's check
    t_f0 + eps P1 = 368.2 s."""
    from fmus.guidance import bvp
    from fmus.vehicle.model import mass_slug
    m = float(mass_slug(153.54, X0["t0_s"], X0["m0_slug"], D))
    vac = bvp.solve(bvp.BVPState(m0_slug=m, **STAGING_ON_SHOOTING_PATH), bvp.Targets(), D)
    assert vac.converged, vac.message
    r = c8.first_order_multipliers_ch8(c8.constants_from_bvp(vac), D)
    assert r.status == "ok", r.message
    assert P_SCALE * r.lambda_V == pytest.approx(-0.8547, rel=1e-3)
    assert P_SCALE * r.lambda_gamma == pytest.approx(-908.35, rel=5e-3)
    assert vac.t_f_s + r.tau_1f_s == pytest.approx(368.2, abs=0.05)


def test_open_loop_profile_meets_the_first_order_terminal_conditions_eq_8_27(zeroth):
    """The profile y1(tau), lambda1(tau): at t0 it gives the returned multipliers, at t_f
    y1(t_f) + y0'(t_f) tau_1f = 0 (Eq. 8.27: the perturbed path still ends on the targets)."""
    r = c8.first_order_multipliers_ch8(zeroth, D, profile_times_s=np.array([zeroth.t0_s, 200.0, zeroth.t_f_s]))
    p = r.profile
    assert p["lambda_V"][0] == pytest.approx(r.lambda_V, rel=1e-12)
    assert p["lambda_gamma"][0] == pytest.approx(r.lambda_gamma, rel=1e-12)
    np.testing.assert_allclose(p["z1"][:3, 0], 0.0, atol=1e-12)
    z0f = p["z0"][:, -1]
    thrust = D.thrust_vac_lbf(2)
    from fmus.vehicle.model import mass_slug
    m = float(mass_slug(zeroth.t_f_s, zeroth.t0_s, zeroth.m0_slug, D))
    rho = math.hypot(z0f[3], z0f[4])
    y0dot = np.array([D.g_s_ft_s2 - thrust * z0f[3] / (rho * m), -thrust * z0f[4] / (rho * m), -z0f[0]])  # (4.19)-(4.21)
    np.testing.assert_allclose(p["z1"][:3, -1] + y0dot * r.tau_1f_s, 0.0, atol=1e-6 * np.abs(p["z1"][:3, -1]).max())


def test_section_8_6_perturbation_has_A_z_in_w_and_A_x_in_u():
    """Section 8.6's g reads A_x/m in the w equation and A_z/m in the u equation; the model says the
    opposite (as Eq. 6.5): with only the atmosphere switched on, g = (A_z/m, A_x/m, 0) for y = (w, u, h),
    A_x, A_z of (8.37)-(8.38). (A new typo, like ERRATA 10.)"""
    from fmus.guidance.perturbation import aerodynamic_force_components
    aero_only = D.vacuum_flat_earth().replace(atmosphere=True)
    w, u, h, m, theta = -3000.0, 4000.0, 60000.0, 60000.0, 0.7
    g = c8.cartesian_rates(np.array([w, u, h]), theta, m, 10, aero_only) - c8.cartesian_rates(
        np.array([w, u, h]), theta, m, 10, D.vacuum_flat_earth())
    V, gam = math.hypot(u, w), math.atan2(-w, u)
    f = aerodynamic_force_components(h, V, gam, theta - gam, D)
    np.testing.assert_allclose(g, [float(f["A_z_lbf"]) / m, float(f["A_x_lbf"]) / m, 0.0], rtol=1e-12, atol=1e-12)


def test_open_loop_profile_in_wind_axes_is_first_order_consistent(zeroth):
    """Figs. 8.2-8.3 plot lambda_V, lambda_gamma of the open-loop first-order solution. They must be the
    first-order expansion (zeroth order + derivative of (4.12)-(4.17) along z1, here by complex step):
    against forward differences of the nonlinear transformation of z0 + s z1, and free of the sign flips
    that transforming z0 + z1 itself gives where u0 + u1 crosses zero (gamma through +-90 deg)."""
    tt = np.linspace(zeroth.t0_s, zeroth.t_f_s, 400)
    r = c8.first_order_multipliers_ch8(zeroth, D, profile_times_s=tt)
    p = r.profile
    z0, z1 = p["z0"], p["z1"]

    def wind(z):
        V, g = c8.wind_from_cartesian(z[0], z[1])
        return c8.multipliers_to_wind(z[3], z[4], V, g)

    s = 1e-5
    lV0, lg0 = wind(z0)
    lVs, lgs = wind(z0 + s * z1)
    np.testing.assert_allclose(p["lambda_V"], lV0 + (lVs - lV0) / s, rtol=1e-3, atol=1e-6 * np.abs(lV0).max())
    np.testing.assert_allclose(p["lambda_gamma"], lg0 + (lgs - lg0) / s, rtol=1e-3, atol=1e-6 * np.abs(lg0).max())
    # Smooth: no jump between neighbouring samples larger than a tenth of the profile's range.
    for q in (p["lambda_V"], p["lambda_gamma"]):
        assert np.abs(np.diff(q)).max() < 0.1 * np.ptp(q)
