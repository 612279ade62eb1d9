"""The zeroth-order boundary-value problem (5.29)-(5.38): Newton with the analytic Jacobian.

References: central finite differences (Jacobian, report's 5.32-5.35,
sensitivities); an independent DOP853 integration of the wind-axis equations
(4.1)-(4.3) with the solution's pitch, and the wind-axis Hamiltonian (4.6);
the principle of optimality (a cold start from a point of an extremal finds
the same extremal); cold and warm starts from the same state (same answer).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst
from scipy.integrate import solve_ivp

from fmus.guidance import bvp
from fmus.guidance import zeroth_order as zo
from fmus.guidance.frames import cartesian_to_wind_multipliers
from fmus.vehicle import integrate, model

DATA = model.VehicleData()
VAC = DATA.vacuum_flat_earth()
G = DATA.g_s_ft_s2
TARGETS = bvp.Targets()
DEFAULT = bvp.BVPState(35.0, 9406.0, 660.0, math.radians(58.0), 3021107.44 / G)
PULSES = zo.PulseSchedule((DATA.t_stage_s,), (-2.0e5, -1.0e4), (6.0e4, 2.0e3))


@pytest.fixture(scope="module")
def default_solution() -> bvp.BVPResult:
    r = bvp.solve(DEFAULT, TARGETS, DATA)
    assert r.converged, r.message
    return r


@pytest.fixture(scope="module")
def closed_loop_states():
    """States of a full-model closed loop (GuidanceLaw, 100 steps per stage, cut-off on V) with its solutions."""
    from fmus.guidance.law import GuidanceLaw

    law = GuidanceLaw(data=DATA)
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0), DEFAULT.m0_slug, DATA)
    out = []
    n, k2 = 100, 0
    dt1 = (DATA.t_stage_s - 35.0) / n
    for k in range(3 * n):
        o = law.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
        assert o.status == 0, o.message
        out.append((s, o.solution))
        if k < n:
            dt = (DATA.t_stage_s - s.t_s) / (n - k)
        else:
            dt = (o.t_f_pred_s - s.t_s) / max(n - k2, 1)
            k2 += 1
        r = integrate.step(s, dt, o.alpha_rad, DATA, cutoff_velocity_ft_s=TARGETS.V_f_ft_s)
        if r.cutoff_state is not None:
            break
        s = r.state
    return out


def _fd_jacobian(z, state, pulses=None, rel=1e-5):
    J = np.empty((4, 4))
    for j in range(4):
        h = rel * abs(z[j]) if j < 3 else rel * (z[3] - state.t0_s)
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        rp = bvp.residual_and_jacobian(zp, state, TARGETS, DATA, pulses, jacobian=False)[0]
        rm = bvp.residual_and_jacobian(zm, state, TARGETS, DATA, pulses, jacobian=False)[0]
        J[:, j] = (rp - rm) / (2 * h)
    return J


@pytest.mark.parametrize("case", ["solution", "perturbed", "pulses", "stage2"])
def test_analytic_jacobian_vs_central_differences(default_solution, case):
    z = default_solution.unknowns().vector()
    state, pulses = DEFAULT, None
    if case == "perturbed":
        z = z * np.array([1.3, 0.9, 1.2, 1.0]) + np.array([0.0, 0.0, 0.0, -5.0])
    elif case == "pulses":
        pulses = PULSES
    elif case == "stage2":
        state = bvp.BVPState(200.0, 150000.0, 9000.0, math.radians(12.0), 30000.0)
        z = np.array([-2e-5, -6e-3, 2e-3, 360.0])
    _, J, _ = bvp.residual_and_jacobian(z, state, TARGETS, DATA, pulses)
    Jfd = _fd_jacobian(z, state, pulses)
    # relative to the size of each row (entries near zero, e.g. dh_f/dt_f = -w_f ~ 0, are compared absolutely)
    err = np.abs(J - Jfd) / np.abs(Jfd).max(axis=1, keepdims=True)
    assert err.max() < 1e-6, err


def test_default_state_converged_residuals(default_solution):
    r = default_solution
    assert r.converged and r.status == "converged"
    assert abs(r.residual[0]) < 1e-6  # ft
    assert abs(r.residual[1]) < 1e-8 and abs(r.residual[2]) < 1e-8  # ft/s
    assert abs(r.residual[3]) < 1e-10  # H_f + 1
    assert r.residual_norm < 1.0
    assert r.iterations <= 10 and r.nfev >= r.iterations and r.wall_time_s > 0.0
    assert math.isclose(r.weight_f_lb, r.m_f_slug * G, rel_tol=1e-15)
    assert math.isclose(r.m_f_slug, r.path.mass_slug(np.array(r.t_f_s)), rel_tol=1e-12)


def test_solution_flown_by_independent_integration_reaches_the_target(default_solution):
    """DOP853 of (4.1)-(4.3) (model.equations_of_motion, vacuum, flat Earth) with alpha = theta_p(t) - gamma."""
    r = default_solution
    y = np.array([DEFAULT.h0_ft, DEFAULT.V0_ft_s, DEFAULT.gamma0_rad, 0.0, DEFAULT.m0_slug])
    for k, arc in enumerate(r.path.arcs):
        if k and arc.stage == 2 and r.path.arcs[k - 1].stage == 1:
            y[4] -= VAC.staging_drop_mass_slug
        n = VAC.engines(arc.stage)

        def rhs(t, yy):
            theta = math.atan2(r.c_w + r.lambda_h * (t - r.t0_s), -r.c_u)  # Eq. (4.25)
            return model.equations_of_motion(yy[0], yy[1], yy[2], yy[4], theta - yy[2], n, VAC)

        sol = solve_ivp(rhs, (arc.t_start_s, arc.t_end_s), y, method="DOP853", rtol=1e-12, atol=1e-10)
        y = sol.y[:, -1].copy()
    h, V, g, _, m = y
    assert abs(h - TARGETS.h_f_ft) < 1e-4
    assert abs(V - TARGETS.V_f_ft_s) < 1e-6
    assert abs(g - TARGETS.gamma_f_rad) < 1e-10
    # H(t_f) = -1 with the wind-axis Hamiltonian (4.6) and multipliers (4.12)-(4.13)
    lw = r.c_w + r.lambda_h * (r.t_f_s - r.t0_s)
    lV, lg = (float(x) for x in cartesian_to_wind_multipliers(r.c_u, lw, V, g))
    alpha = math.atan2(lw, -r.c_u) - g
    T = DATA.thrust_vac_lbf(2)
    H = (r.lambda_h * V * math.sin(g) + lV * (T / m * math.cos(alpha) - G * math.sin(g))
         + lg * (T / (m * V) * math.sin(alpha) - G / V * math.cos(g)))  # Eq. (4.6)
    assert abs(H + 1.0) < 1e-9


def test_principle_of_optimality_cold_starts_on_the_extremal(default_solution):
    """Cold starts from 10 points of the default extremal (35 s to 360 s) find the same extremal."""
    r0 = default_solution
    for t in np.linspace(35.0, 360.0, 10):
        smp = r0.evaluate(np.array(t))
        st = bvp.BVPState(float(t), float(smp.h_ft), float(smp.V_ft_s), float(smp.gamma_rad), float(smp.m_slug),
                          stage=zo.stage_at(t, float(smp.m_slug), DATA))
        r = bvp.solve(st, TARGETS, DATA)
        assert r.converged and r.cold_start, (t, r.message)
        assert abs(r.t_f_s - r0.t_f_s) < 1e-7, t
        assert math.isclose(r.lambda_h, r0.lambda_h, rel_tol=1e-6), t
        assert math.isclose(r.c_u, r0.c_u, rel_tol=1e-6), t
        assert math.isclose(r.c_w, float(r0.path.lambda_w(np.array(t))), rel_tol=1e-6, abs_tol=1e-12), t


def test_cold_start_along_the_closed_loop_nominal_path(closed_loop_states):
    """Cold starts from 10 full-model closed-loop states (35 s ... 360 s) and from 3 in the last 3 s before
    cut-off converge to the warm-started solutions of the loop."""
    times = [s.t_s for s, _ in closed_loop_states]
    t_cut = closed_loop_states[-1][1].t_f_s
    picks = [int(np.argmin(np.abs(np.array(times) - t))) for t in np.linspace(35.0, 360.0, 10)]
    picks += [len(times) - 3, len(times) - 2, len(times) - 1]
    for i in picks:
        s, warm = closed_loop_states[i]
        r = bvp.solve(warm.state, TARGETS, DATA)
        assert r.converged and r.cold_start, (s.t_s, r.message)
        assert abs(r.t_f_s - warm.t_f_s) < 1e-7, s.t_s
        assert math.isclose(r.c_u, warm.c_u, rel_tol=1e-6)
    assert t_cut - closed_loop_states[picks[-1]][0].t_s < 3.0


def test_warm_start_on_the_extremal_needs_no_iteration(default_solution):
    """Unknowns.at moves C_w along lambda_w(t): from a point of the extremal the old solution is already exact."""
    r0 = default_solution
    t = 120.0
    smp = r0.evaluate(np.array(t))
    st = bvp.BVPState(t, float(smp.h_ft), float(smp.V_ft_s), float(smp.gamma_rad), float(smp.m_slug))
    r = bvp.solve(st, TARGETS, DATA, guess=r0)
    assert r.converged and not r.cold_start
    assert r.iterations <= 1


def test_sensitivity_against_resolving_from_perturbed_states(default_solution):
    """BVPResult.sensitivity (implicit function theorem, 5.31) = finite differences of re-solved constants."""
    r0 = default_solution
    S = r0.sensitivity()
    u0, w0 = DEFAULT.u0_ft_s, DEFAULT.w0_ft_s
    for j, (dh, du, dw) in enumerate(((1.0, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 0.01))):
        zs = []
        for sgn in (1.0, -1.0):
            u, w = u0 + sgn * du, w0 + sgn * dw
            st = replace(DEFAULT, h0_ft=DEFAULT.h0_ft + sgn * dh, V0_ft_s=math.hypot(u, w), gamma0_rad=math.atan2(-w, u))
            r = bvp.solve(st, TARGETS, DATA, guess=r0)
            assert r.converged
            zs.append(r.unknowns().vector())
        fd = (zs[0] - zs[1]) / (2 * (dh + du + dw))
        np.testing.assert_allclose(S[:, j], fd, rtol=1e-5, atol=1e-12 * np.abs(fd).max())


def test_report_eq_5_32_to_5_35_and_the_sigma_squared_typo():
    """(5.32)-(5.34) as printed equal finite differences of H_f (5.29, w_f held) on a stage-2 arc;
    (5.35) does only with sigma T instead of the printed sigma^2 T (units: 1/slug)."""
    sig = DATA.sigma_s_per_ft
    T = DATA.thrust_vac_lbf(2)
    q = DATA.mass_flow_slug_s(2)
    m0 = 30000.0
    st = bvp.BVPState(200.0, 150000.0, 9000.0, math.radians(12.0), m0)
    lh, cu, cw, m_f = -2e-5, -6e-3, 2e-3, 12000.0
    w_f = TARGETS.w_f_ft_s

    def H(lh_, cu_, cw_, mf_):
        lw = cw_ + lh_ * (m0 - mf_) / (sig * T)  # Eq. (4.30)
        return -lh_ * w_f - T * math.hypot(cu_, lw) / mf_ + lw * G  # Eq. (5.29), optimal pitch

    x = np.array([lh, cu, cw, m_f])
    fd = []
    for j in range(4):
        h = 1e-6 * abs(x[j])
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        fd.append((H(*xp) - H(*xm)) / (2 * h))
    lw_f = cw + lh * (m0 - m_f) / (sig * T)
    rho = math.hypot(cu, lw_f)
    printed = [-w_f - G * (m_f - m0) / (sig * T) + (m_f - m0) * lw_f / (sig * m_f * rho),  # (5.32)
               -cu * T / (m_f * rho),  # (5.33)
               G - lw_f * T / (m_f * rho),  # (5.34)
               T * rho / m_f ** 2 - G * lh / (sig ** 2 * T) + lh * lw_f / (sig * m_f * rho)]  # (5.35) as printed
    fixed_535 = T * rho / m_f ** 2 - G * lh / (sig * T) + lh * lw_f / (sig * m_f * rho)
    np.testing.assert_allclose(printed[:3], fd[:3], rtol=1e-7)
    assert math.isclose(fixed_535, fd[3], rel_tol=1e-7)
    assert not math.isclose(printed[3], fd[3], rel_tol=1e-2)
    # and our Jacobian's t_f column is the same derivative (dm_f = -q dt_f), with w_f held at the target
    z = np.array([lh, cu, cw, st.t0_s + (m0 - m_f) / q])
    r, J, path = bvp.residual_and_jacobian(z, st, TARGETS, DATA)
    w_path = float(path.final_state().w_ft_s)
    dw_dtf = J[2, 3]
    assert math.isclose(J[3, 3] + lh * dw_dtf, -q * fixed_535, rel_tol=1e-9)
    assert math.isclose(J[3, 1] + lh * J[2, 1], printed[1], rel_tol=1e-9)
    assert math.isclose(J[3, 2] + lh * J[2, 2], printed[2], rel_tol=1e-9)
    assert math.isclose(J[3, 0] + lh * J[2, 0] + (w_path - w_f), printed[0], rel_tol=1e-9)


def test_failures_are_statuses_not_exceptions(default_solution):
    r = bvp.solve(DEFAULT, bvp.Targets(V_f_ft_s=1.0e6), DATA)  # unreachable
    assert r.status == "failed" and not r.converged and r.message
    r = bvp.solve(replace(DEFAULT, V0_ft_s=float("nan")), TARGETS, DATA)
    assert r.status == "failed" and "V0_ft_s" in r.message and "nan" in r.message
    r = bvp.solve(replace(DEFAULT, m0_slug=-1.0), TARGETS, DATA)
    assert r.status == "failed" and "m0_slug" in r.message
    # a warm start that cannot converge in 0 iterations and no cold fallback
    r = bvp.solve(replace(DEFAULT, t0_s=60.0), TARGETS, DATA, guess=default_solution, max_iter=0, cold_fallback=False)
    assert r.status == "failed" and "no convergence in 0 iterations" in r.message
    assert np.all(np.isfinite(r.residual)) and r.residual_norm > 1.0
    # an unusable warm start (t_f before t0) falls back to the cold start
    bad = bvp.Unknowns(default_solution.lambda_h, default_solution.c_u, default_solution.c_w, 30.0, 35.0)
    r = bvp.solve(DEFAULT, TARGETS, DATA, guess=bad)
    assert r.converged and r.cold_start and "warm start unusable" in r.message


def test_pulses_change_the_solution_and_converge(default_solution):
    r = bvp.solve(DEFAULT, TARGETS, DATA, pulses=PULSES, guess=default_solution)
    assert r.converged, r.message
    assert abs(r.residual[0]) < 1e-6 and abs(r.residual[3]) < 1e-10
    assert r.t_f_s > default_solution.t_f_s  # drag-like pulses cost time
    assert [a.ax_lbf for a in r.path.arcs] == list(PULSES.ax_lbf)


@settings(max_examples=15, deadline=None)
@given(t=hst.floats(35.0, 370.0), h=hst.floats(-1000.0, 6.0e5), V=hst.floats(50.0, 27000.0),
       g=hst.floats(-30.0, 90.0), m=hst.floats(5000.0, 95000.0))
def test_any_state_gives_a_status_never_an_exception_or_a_warning(t, h, V, g, m):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        r = bvp.solve(bvp.BVPState(t, h, V, math.radians(g), m), TARGETS, DATA)
    assert r.status in ("converged", "failed") and r.message
    if r.converged:
        assert np.all(np.abs(r.residual) < bvp.Tolerances().vector())
        assert r.t_f_s > t and r.m_f_slug > 0.0
