"""The Hamiltonian, the optimal alpha and the costate equations of fmus.openloop.hamiltonian.

References: central finite differences of the model-based H (independent of
the complex-step and hand-derived derivatives), the closed-form vacuum law
(4.8) and costates (4.26)-(4.28) with (4.12)-(4.13), a bounded scalar
minimiser, and the identity dH/dt = dH/dm dm/dt along an extremal.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp
from scipy.optimize import minimize_scalar

from fmus.openloop import hamiltonian as ham
from fmus.openloop.hamiltonian import Dynamics
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

D = VehicleData()
SEGS = ham.burn_segments(35.0, 3021107.44, D)

# (t, y, lam, segment): a low stage-1 point (large q), a mid stage-1 point, a stage-2 point.
POINTS = [
    (35.0, (9406.0, 660.0, math.radians(58.0)), (-1.6e-4, -1.0e-2, -1.1), SEGS[0]),
    (100.0, (1.3e5, 4500.0, math.radians(25.0)), (-1.2e-4, -9.0e-3, -3.0), SEGS[0]),
    (300.0, (4.6e5, 17000.0, math.radians(1.5)), (-1.5e-5, -1.2e-2, -5.0), SEGS[1]),
]


def _H(y, lam, a, t, seg, dyn):
    return float(np.real(ham.hamiltonian(y, lam, a, seg.mass_slug(t), seg.n_engines, dyn)))


@pytest.mark.parametrize("s", [1.0, 0.4, 0.0])
@pytest.mark.parametrize("t, y, lam, seg", POINTS)
def test_costate_equations_dH_dy_against_central_differences(t, y, lam, seg, s):
    dyn = Dynamics(D, s)
    a = 0.05
    g = ham.hamiltonian_gradient(y, lam, a, seg.mass_slug(t), seg.n_engines, dyn)
    steps = (1.0, 1e-3, 1e-6)  # ft, ft/s, rad
    for i, d in enumerate(steps):
        yp, ym = list(y), list(y)
        yp[i] += d
        ym[i] -= d
        fd = (_H(yp, lam, a, t, seg, dyn) - _H(ym, lam, a, t, seg, dyn)) / (2 * d)
        scale = abs(lam[i]) * 1e-3 + abs(fd)  # H_h may be tiny
        assert g[i] == pytest.approx(fd, rel=2e-6, abs=1e-9 * scale), (i, g[i], fd)


@pytest.mark.parametrize("t, y, lam, seg", POINTS)
def test_H_alpha_and_H_alpha_alpha_against_central_differences(t, y, lam, seg):
    dyn = Dynamics(D, 0.7)
    m = seg.mass_slug(t)
    for a in (-0.2, 0.0, 0.08, 0.3):
        Ha, Haa = ham.hamiltonian_alpha_derivatives(y, lam, a, m, seg.n_engines, dyn)
        d = 1e-5
        fd1 = (_H(y, lam, a + d, t, seg, dyn) - _H(y, lam, a - d, t, seg, dyn)) / (2 * d)
        d2 = 1e-4
        fd2 = (_H(y, lam, a + d2, t, seg, dyn) - 2 * _H(y, lam, a, t, seg, dyn)
               + _H(y, lam, a - d2, t, seg, dyn)) / d2 ** 2
        assert Ha == pytest.approx(fd1, rel=1e-7, abs=1e-9 * abs(Haa))
        assert Haa == pytest.approx(fd2, rel=1e-4)


@pytest.mark.parametrize("t, y, lam, seg", POINTS)
def test_eq_4_8_vacuum_law_is_the_global_minimiser_in_vacuum(t, y, lam, seg):
    dyn = Dynamics(D, 0.0)
    m = seg.mass_slug(t)
    sol = ham.optimal_alpha(y, lam, m, seg.n_engines, dyn)
    law = ham.alpha_vacuum_law(y[1], lam[1], lam[2])
    assert sol.converged and sol.alpha_rad == pytest.approx(law, abs=1e-13)
    # Sign of (4.8): a brute-force scan over the whole circle finds the same minimum.
    grid = np.linspace(-math.pi, math.pi, 20001)
    Hg = [_H(y, lam, a, t, seg, dyn) for a in grid]
    assert abs(math.remainder(grid[int(np.argmin(Hg))] - law, 2 * math.pi)) < 2 * (grid[1] - grid[0])
    assert sol.H_alpha_alpha > 0


@pytest.mark.parametrize("t, y, lam, seg", POINTS)
def test_full_model_alpha_is_the_local_minimum_found_by_a_bounded_scalar_minimiser(t, y, lam, seg):
    dyn = Dynamics(D, 1.0)
    m = seg.mass_slug(t)
    sol = ham.optimal_alpha(y, lam, m, seg.n_engines, dyn)
    assert sol.converged and sol.H_alpha_alpha > 0
    a0 = sol.alpha_start_rad
    ref = minimize_scalar(lambda a: _H(y, lam, a, t, seg, dyn), bounds=(a0 - 0.3, a0 + 0.3),
                          method="bounded", options=dict(xatol=1e-10))
    assert sol.alpha_rad == pytest.approx(ref.x, abs=1e-6)
    assert _H(y, lam, sol.alpha_rad, t, seg, dyn) <= ref.fun + 1e-14 * abs(ref.fun)


def test_alpha_newton_stays_local_errata_5():
    # ERRATA 5: far from the vacuum law the lopsided lift can make H lower; Newton must not go there.
    t, y, lam, seg = POINTS[0]
    dyn = Dynamics(D, 1.0)
    sol = ham.optimal_alpha(y, lam, seg.mass_slug(t), seg.n_engines, dyn)
    assert abs(sol.alpha_rad - sol.alpha_start_rad) < 0.2


def test_vacuum_costates_match_closed_form_4_26_to_4_28_across_staging():
    """At s = 0, lambda_u = C_u, lambda_w = C_w + lambda_h (t - t0); to wind axes by (4.12)-(4.13)."""
    dyn = Dynamics(D, 0.0)
    t0, y0 = 35.0, np.array([9406.0, 660.0, math.radians(58.0)])
    lam_h, C_u, C_w = -1.4e-5, -4.0e-3, 6.0e-3
    lam_V0 = C_u * math.cos(y0[2]) - C_w * math.sin(y0[2])
    lam_g0 = -y0[1] * (C_u * math.sin(y0[2]) + C_w * math.cos(y0[2]))
    x = np.concatenate((y0, [lam_h, lam_V0, lam_g0]))
    checks = []
    for seg, t_end in ((SEGS[0], SEGS[0].t_end_s), (SEGS[1], 300.0)):
        sol = solve_ivp(ham.canonical_rhs, (seg.t_start_s, t_end), x, method="DOP853", rtol=1e-12,
                        atol=1e-12 * np.array([1e3, 1e2, 1e-2, 1e-5, 1e-3, 1e-2]), args=(seg, dyn),
                        dense_output=True)
        assert sol.success
        for t in np.linspace(seg.t_start_s, t_end, 7):
            checks.append((t, sol.sol(t)))
        x = sol.y[:, -1]
    for t, xt in checks:
        V, g = xt[1], xt[2]
        lam_w = C_w + lam_h * (t - t0)  # Eq. (4.28)
        lam_V = C_u * math.cos(g) - lam_w * math.sin(g)  # Eq. (4.12)
        lam_g = -V * (C_u * math.sin(g) + lam_w * math.cos(g))  # Eq. (4.13)
        assert xt[3] == pytest.approx(lam_h, rel=1e-9)  # Eq. (4.26)
        assert xt[4] == pytest.approx(lam_V, rel=1e-8, abs=1e-12)
        assert xt[5] == pytest.approx(lam_g, rel=1e-8, abs=1e-10)


def test_dH_dt_equals_H_m_dm_dt_along_a_full_model_extremal():
    """Along an extremal dH/dt = partial H / partial t = H_m dm/dt (the mass is the only explicit time)."""
    dyn = Dynamics(D, 1.0)
    seg = SEGS[0]
    t_a, t_b = 35.0, 150.0
    x0 = np.array([9406.0, 660.0, math.radians(58.0), -1.6e-4, -1.0e-2, -1.1])
    sol = solve_ivp(ham.canonical_rhs, (t_a, t_b), x0, method="DOP853", rtol=1e-12,
                    atol=1e-12 * np.array([1e3, 1e2, 1e-2, 1e-4, 1e-2, 1.0]), args=(seg, dyn),
                    dense_output=True)
    assert sol.success

    def H_and_Hm(t):
        x = sol.sol(t)
        y, lam, m = x[:3], x[3:], seg.mass_slug(t)
        a = ham.optimal_alpha(y, lam, m, seg.n_engines, dyn).alpha_rad
        return (float(ham.hamiltonian(y, lam, a, m, seg.n_engines, dyn)),
                ham.hamiltonian_mass_derivative(y, lam, a, m, seg.n_engines, dyn))

    rate = quad(lambda t: H_and_Hm(t)[1] * (-seg.flow_slug_s), t_a, t_b, epsabs=0, epsrel=1e-10, limit=200)[0]
    dH = H_and_Hm(t_b)[0] - H_and_Hm(t_a)[0]
    assert dH == pytest.approx(rate, rel=1e-7)
    assert abs(dH) > 1e-3  # H is not constant along the path (ERRATA 7)


def test_burn_segments_follow_model_mass_and_staging_drop():
    seg1, seg2 = SEGS
    m0 = model.mass_from_weight_slug(3021107.44, D)
    assert seg1.mass_slug(100.0) == pytest.approx(float(model.mass_slug(100.0, 35.0, m0, D)), rel=1e-14)
    assert seg2.mass_slug(300.0) == pytest.approx(float(model.mass_slug(300.0, 35.0, m0, D)), rel=1e-14)
    drop = seg1.mass_slug(D.t_stage_s) - seg2.m_start_slug
    assert drop == pytest.approx(D.staging_drop_mass_slug, rel=1e-9)
    assert (seg1.n_engines, seg2.n_engines) == (10, 3)
