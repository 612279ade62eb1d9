"""Closed-form zeroth-order arcs (4.29)-(4.59), pulses (6.10), against independent references.

References: numerical integration (solve_ivp DOP853, rtol 1e-12) of the
vehicle model's own equations of motion (fmus.vehicle.model, vacuum flat Earth,
3.1-3.3 = 4.1-4.3) with the pulse terms of (6.1)-(6.2), flown with the closed
form's pitch theta_p(t) as the control; the constant-pitch rocket solution
(lambda_h = 0); Taylor series for tiny arcs; central finite differences for
the partials; the report's printed formulas (4.41)-(4.43), (4.57)-(4.59),
(6.10) evaluated literally.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.guidance import zeroth_order as zo
from fmus.vehicle import model

DATA = model.VehicleData()
VAC = DATA.vacuum_flat_earth()
G = DATA.g_s_ft_s2
SIGMA = DATA.sigma_s_per_ft
T0, H0, V0, GAMMA0 = 35.0, 9406.0, 660.0, math.radians(58.0)
M0 = 3021107.44 / G
U0, W0 = V0 * math.cos(GAMMA0), -V0 * math.sin(GAMMA0)
# Multiplier constants of the order of the default case's solution (inputs, not expected outputs).
LH, CU, CW = -1.44e-5, -6.14e-3, 5.15e-3
PULSES = zo.PulseSchedule((100.0, DATA.t_stage_s, 300.0), (-3.0e5, -1.5e5, -2.0e4, -5.0e3),
                          (1.0e5, 4.0e4, 8.0e3, 1.0e3))


def _path(t_f=367.0, pulses=None, lh=LH, cu=CU, cw=CW):
    arcs = zo.make_arcs(T0, M0, t_f, DATA, pulses)
    return zo.ZerothOrderPath(arcs, U0, W0, H0, lh, cu, cw, G)


def _ivp_reference(path: zo.ZerothOrderPath, n_points: int = 10):
    """Integrate model.equations_of_motion (vacuum, flat Earth) + pulses (6.1)-(6.2) with theta_p(t) of ``path``.

    Returns (times, states u, w, h, X) at ``n_points`` per arc.
    """
    y = np.array([H0, V0, GAMMA0, 0.0, M0])
    times, out = [], []
    for k, arc in enumerate(path.arcs):
        if k > 0 and path.arcs[k - 1].stage == 1 and arc.stage == 2:
            y[4] -= VAC.staging_drop_mass_slug  # staging at t_stage (Table 3.1)
        n = VAC.engines(arc.stage)
        ax, az = arc.ax_lbf, arc.az_lbf

        def rhs(t, yy):
            theta = math.atan2(path.c_w + path.lambda_h * (t - path.t0_s), -path.c_u)  # Eq. (4.25)
            h, V, g, _, m = yy
            alpha = theta - g
            hd, Vd, gd, thd, md = model.equations_of_motion(h, V, g, m, alpha, n, VAC)  # (3.1)-(3.7)
            drag_like = ax * math.cos(g) - az * math.sin(g)  # Eq. (6.2)
            lift_like = ax * math.sin(g) + az * math.cos(g)
            return [hd, Vd + drag_like / m, gd - lift_like / (m * V), thd, md]  # Eq. (6.1)

        ts = np.linspace(arc.t_start_s, arc.t_end_s, n_points)
        r = solve_ivp(rhs, (arc.t_start_s, arc.t_end_s), y, method="DOP853", rtol=1e-12, atol=1e-12,
                      t_eval=ts)
        assert r.success, r.message
        h, V, g, th, m = r.y
        np.testing.assert_allclose(m, arc.m_start_slug - arc.mass_flow_slug_s * (ts - arc.t_start_s), rtol=1e-13)
        times.append(ts)
        out.append(np.array([V * np.cos(g), -V * np.sin(g), h, VAC.r_e_ft * th]))  # (4.11), X = r_e theta
        y = r.y[:, -1].copy()
    return np.concatenate(times), np.concatenate(out, axis=1)


@pytest.mark.parametrize("pulses", [None, PULSES], ids=["vacuum", "pulses"])
def test_closed_form_vs_dop853_across_staging(pulses):
    path = _path(pulses=pulses)
    assert len(path.arcs) == (2 if pulses is None else 4)
    t, ref = _ivp_reference(path)
    s = path.states(t)
    ours = np.array([s.u_ft_s, s.w_ft_s, s.h_ft, s.x_ft])
    rel = np.abs(ours - ref) / np.maximum(np.abs(ref), 1.0)
    assert rel.max() < 1e-9, rel.max(axis=1)


def test_pitch_and_multipliers_of_the_path():
    path = _path()
    t = np.linspace(T0, path.t_f_s, 7)
    smp = path.evaluate(t)
    np.testing.assert_allclose(smp.lambda_w, CW + LH * (t - T0), rtol=1e-15)  # (4.28), (4.45)-(4.46)
    np.testing.assert_allclose(smp.lambda_u, CU)
    np.testing.assert_allclose(np.tan(smp.theta_p_rad), smp.lambda_w / -CU, rtol=1e-12)  # linear tangent
    np.testing.assert_allclose(smp.alpha_rad, smp.theta_p_rad - smp.gamma_rad, atol=1e-15)
    np.testing.assert_allclose(smp.V_ft_s, np.hypot(smp.u_ft_s, smp.w_ft_s), rtol=1e-15)


def test_constant_pitch_limit_lambda_h_zero():
    """lambda_h = 0 (and tiny): constant pitch, the rocket equation in closed form (no division by lambda_h)."""
    T, q = DATA.thrust_vac_lbf(1), DATA.mass_flow_slug_s(1)
    tau = np.array([1e-6, 1e-2, 1.0, 50.0, 118.0])
    m = M0 - q * tau
    th = math.atan2(CW, -CU)
    lnr = np.log(M0 / m)
    big_l = m * np.log(m / M0) + M0 - m
    ref = np.array([U0 + T * math.cos(th) / q * lnr,
                    W0 + G * tau - T * math.sin(th) / q * lnr,
                    H0 - W0 * tau - 0.5 * G * tau ** 2 + T * math.sin(th) / q ** 2 * big_l,
                    U0 * tau + T * math.cos(th) / q ** 2 * big_l])
    for lh in (0.0, 1e-30, -1e-25):
        s = zo.burn_arc(m, m0_slug=M0, thrust_lbf=T, mass_flow_slug_s=q, lambda_h=lh, c_u=CU, lambda_w0=CW,
                        u0_ft_s=U0, w0_ft_s=W0, h0_ft=H0, x0_ft=0.0, g_s_ft_s2=G)
        ours = np.array([s.u_ft_s, s.w_ft_s, s.h_ft, s.x_ft])
        assert np.all(np.isfinite(ours))
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("tau,rel", [(1e-9, 1e-8), (1e-7, 1e-8), (1e-5, 1e-8), (1e-3, 1e-6)])
def test_tiny_arcs_against_taylor_series(tau, rel):
    """Increments over tiny arcs against the second-order Taylor series (cancellation check).

    The arc's time is the represented one, tau = (m0 - m)/q (mass is the
    independent variable); the increments must be right to ``rel`` (the Taylor
    truncation for the longest arc) plus a few ulps of the state itself.
    """
    T, q = DATA.thrust_vac_lbf(2), DATA.mass_flow_slug_s(2)
    m0 = 20000.0
    ax, az = -2.0e4, 5.0e3
    m = m0 - q * tau
    tau = (m0 - m) / q
    s = zo.burn_arc(m, m0_slug=m0, thrust_lbf=T, mass_flow_slug_s=q, lambda_h=LH, c_u=CU,
                    lambda_w0=CW, u0_ft_s=U0, w0_ft_s=W0, h0_ft=H0, x0_ft=0.0, g_s_ft_s2=G, ax_lbf=ax, az_lbf=az)
    rho2 = CU ** 2 + CW ** 2
    c, sn = -CU / math.sqrt(rho2), CW / math.sqrt(rho2)
    thd = LH * -CU / rho2  # d theta/dt of tan(theta) = lambda_w / -C_u
    ud = (T * c + ax) / m0
    wd = (-T * sn + az) / m0 + G
    udd = -T * sn * thd / m0 + (T * c + ax) * q / m0 ** 2
    wdd = -T * c * thd / m0 + (-T * sn + az) * q / m0 ** 2
    du = ud * tau + 0.5 * udd * tau ** 2
    dw = wd * tau + 0.5 * wdd * tau ** 2
    dh = -W0 * tau - 0.5 * wd * tau ** 2
    dx = U0 * tau + 0.5 * ud * tau ** 2
    for ours, ref, typical in ((s.u_ft_s - U0, du, abs(U0)), (s.w_ft_s - W0, dw, abs(W0)),
                               (s.h_ft - H0, dh, H0), (s.x_ft, dx, 0.0)):
        assert abs(float(ours) - ref) <= rel * abs(ref) + 8 * np.spacing(typical), (float(ours), ref)


@pytest.mark.parametrize("pulses", [None, PULSES], ids=["vacuum", "pulses"])
def test_path_partials_against_central_differences(pulses):
    """d(u, w, h)/d(lambda_h, C_u, C_w) of the chained path (analytic) vs central differences: 1e-6 relative."""
    path = _path(pulses=pulses)
    t = np.array([60.0, 150.0, 200.0, 300.0, path.t_f_s])
    _, du, dw, dh = path.partials(t)
    base = np.array([LH, CU, CW])
    for j in range(3):
        step = 1e-4 * abs(base[j])
        p_plus, p_minus = base.copy(), base.copy()
        p_plus[j] += step
        p_minus[j] -= step
        sp = _path(pulses=pulses, lh=p_plus[0], cu=p_plus[1], cw=p_plus[2]).states(t)
        sm = _path(pulses=pulses, lh=p_minus[0], cu=p_minus[1], cw=p_minus[2]).states(t)
        for name, an in (("u_ft_s", du), ("w_ft_s", dw), ("h_ft", dh)):
            fd = (getattr(sp, name) - getattr(sm, name)) / (2 * step)
            err = np.abs(fd - an[:, j]) / np.abs(an[:, j]).max()
            assert err.max() < 1e-6, (name, j, err)


def test_hamiltonian_rate_against_finite_differences():
    """dH/dt along the extremal = -q dH/dm (H not constant: mass depends on time, ERRATA 7)."""
    path = _path(pulses=PULSES)
    t = np.array([50.0, 120.0, 200.0, 350.0])
    h = 1e-3
    fd = (path.hamiltonian(t + h) - path.hamiltonian(t - h)) / (2 * h)
    np.testing.assert_allclose(path.hamiltonian_rate(t), fd, rtol=1e-7)


def test_hamiltonian_is_minimised_by_the_pitch_law():
    """H of (6.7) with the path's theta_p is below H with any other pitch (grid)."""
    path = _path(pulses=PULSES)
    t = np.array([80.0, 250.0])
    smp = path.evaluate(t)
    ax, az = path.pulses_lbf(t)
    T = path.thrust_lbf(t)
    grid = np.linspace(-np.pi, np.pi, 20001)[:, None]
    H = (-smp.lambda_h * smp.w_ft_s + smp.lambda_u * (T * np.cos(grid) + ax) / smp.m_slug
         + smp.lambda_w * ((-T * np.sin(grid) + az) / smp.m_slug + G))  # Eq. (6.7)
    assert np.all(smp.hamiltonian <= H.min(axis=0) + 1e-12)


# ----------------------------------------------------------------------
# The report's printed formulas, evaluated literally

def _report_coefficients(T, m0, cbar, lh, cu):
    sT = SIGMA * T
    a = cu ** 2 + cbar ** 2  # Eq. (4.34)
    b = -2.0 * lh * cbar / sT  # Eq. (4.33)
    c = lh ** 2 / sT ** 2  # Eq. (4.32)
    D = 4.0 * (lh * cu) ** 2 / sT ** 2  # Eq. (4.40)

    def A1(m1, m2):
        return math.asinh((2 * c * m2 + b) / math.sqrt(D)) - math.asinh((2 * c * m1 + b) / math.sqrt(D))

    def A2(m1, m2):
        return (math.asinh((2 * a + b * m2) / (m2 * math.sqrt(D)))
                - math.asinh((2 * a + b * m1) / (m1 * math.sqrt(D))))

    def Q(m):
        return math.sqrt(c * m * m + b * m + a)

    return sT, a, b, c, A1, A2, Q


@pytest.mark.parametrize("lh", [2.0e-5, -1.44e-5])
def test_eq_4_41_to_4_43_as_printed(lh):
    """The single-arc formulas (4.41)-(4.43) (both forms of h, and X) equal the arc function."""
    T, q = DATA.thrust_vac_lbf(1), DATA.mass_flow_slug_s(1)
    m = M0 - q * 100.0
    cbar = CW + lh * M0 / (SIGMA * T)  # Eq. (4.35)
    sT, a, b, c, A1, A2, Q = _report_coefficients(T, M0, cbar, lh, CU)
    u = U0 - CU / (SIGMA * math.sqrt(a)) * A2(M0, m)  # (4.41)
    w = W0 - G / sT * (m - M0) - lh / (SIGMA ** 2 * T * math.sqrt(c)) * A1(M0, m) \
        - cbar / (SIGMA * math.sqrt(a)) * A2(M0, m)  # (4.42)
    h_first = (H0 - G / (2 * sT ** 2) * (m - M0) ** 2 + (m - M0) / sT * W0
               - lh / (SIGMA * sT ** 2 * math.sqrt(c)) * (m + b / (2 * c)) * A1(M0, m)
               - m * cbar / (SIGMA * sT * math.sqrt(a)) * A2(M0, m)
               - cbar / (SIGMA * sT * math.sqrt(c)) * A1(M0, m)
               - lh / (SIGMA * sT ** 2 * c) * (Q(M0) - Q(m)))  # (4.43), first form
    h_simple = (H0 - G / (2 * sT ** 2) * (m - M0) ** 2 + (m - M0) / sT * W0
                - m * lh / (SIGMA * sT ** 2 * math.sqrt(c)) * A1(M0, m)
                - m * cbar / (SIGMA * sT * math.sqrt(a)) * A2(M0, m)
                - lh / (SIGMA * sT ** 2 * c) * (Q(M0) - Q(m)))  # (4.43), simplified
    x = (-(m - M0) / sT * U0 + m * CU / (SIGMA * sT * math.sqrt(a)) * A2(M0, m)
         + CU / (SIGMA * sT * math.sqrt(c)) * A1(M0, m))  # (4.43), X
    s = zo.burn_arc(m, m0_slug=M0, thrust_lbf=T, mass_flow_slug_s=q, lambda_h=lh, c_u=CU, lambda_w0=CW,
                    u0_ft_s=U0, w0_ft_s=W0, h0_ft=H0, x0_ft=0.0, g_s_ft_s2=G)
    np.testing.assert_allclose([float(s.u_ft_s), float(s.w_ft_s), float(s.h_ft), float(s.h_ft), float(s.x_ft)],
                               [u, w, h_first, h_simple, x], rtol=1e-11)


def _chained_report(lh, m, corrected):
    """(4.57)-(4.59) as printed, or with the two corrections found here (see the test)."""
    T1, T2 = DATA.thrust_vac_lbf(1), DATA.thrust_vac_lbf(2)
    ms1 = M0 - DATA.mass_flow_slug_s(1) * (DATA.t_stage_s - T0)
    ms2 = ms1 - DATA.staging_drop_mass_slug
    cbar = CW + lh * M0 / (SIGMA * T1)  # Eq. (4.35)
    cbarp = cbar + lh * (ms2 / (SIGMA * T2) - ms1 / (SIGMA * T1))  # Eq. (4.55)
    sT1, a, b, c, A1, A2, Q = _report_coefficients(T1, M0, cbar, lh, CU)
    sT2, ap, bp, cp, A1p, A2p, Qp = _report_coefficients(T2, ms2, cbarp, lh, CU)
    u = U0 - CU / (SIGMA * math.sqrt(a)) * A2(M0, ms1) - CU / (SIGMA * math.sqrt(ap)) * A2p(ms2, m)  # (4.57)
    sign = -1.0 if corrected else 1.0
    w = (W0 - G / sT1 * (ms1 - M0) + sign * cbar / (SIGMA * math.sqrt(a)) * A2(M0, ms1)
         - cbarp / (SIGMA * math.sqrt(ap)) * A2p(ms2, m)
         - lh / (SIGMA ** 2 * T1 * math.sqrt(c)) * A1(M0, ms1)
         - lh / (SIGMA ** 2 * T2 * math.sqrt(cp)) * A1p(ms2, m))  # (4.58)
    if corrected:
        w -= G / sT2 * (m - ms2)  # the stage-2 gravity term (4.42) applied to the second arc
    w_stage = (W0 - G / sT1 * (ms1 - M0) - cbar / (SIGMA * math.sqrt(a)) * A2(M0, ms1)
               - lh / (SIGMA ** 2 * T1 * math.sqrt(c)) * A1(M0, ms1))  # the braces of (4.59)
    coef = (ms1 / sT1 - ms2 / sT2) if corrected else (ms2 / sT2 - ms1 / sT1)
    h = (H0 + G * (ms1 ** 2 - M0 ** 2) / (2 * sT1 ** 2) + G * (m ** 2 - ms2 ** 2) / (2 * sT2 ** 2)
         + m * w / sT2 - M0 * W0 / sT1 + coef * w_stage
         + lh / (SIGMA * sT2 ** 2 * cp) * (Qp(m) - Qp(ms2)) + lh / (SIGMA * sT1 ** 2 * c) * (Q(ms1) - Q(M0)))  # (4.59)
    return u, w, h


@pytest.mark.parametrize("lh", [2.0e-5, -1.44e-5])
def test_eq_4_57_to_4_59_typos(lh):
    """(4.57) is right; (4.58) and (4.59) as printed are wrong, and right with these corrections:

    (4.58): the stage-1 Cbar_w asinh term carries a minus sign (as in 4.42), and the stage-2
    gravity term -g_s (m - m_stage2)/(sigma T_2) is missing;
    (4.59): the staging vertical speed {...} is multiplied by (m_stage1/(sigma T_1) - m_stage2/(sigma T_2)).
    """
    t = 300.0
    path = _path(t_f=t, lh=lh)
    m = path.m_f_slug
    s = path.final_state()
    ours = np.array([float(s.u_ft_s), float(s.w_ft_s), float(s.h_ft)])
    printed = np.array(_chained_report(lh, m, corrected=False))
    fixed = np.array(_chained_report(lh, m, corrected=True))
    np.testing.assert_allclose(fixed, ours, rtol=1e-11)
    assert abs(printed[0] - ours[0]) < 1e-7 * abs(ours[0])  # (4.57) right as printed
    assert abs(printed[1] - ours[1]) > 100.0  # (4.58) as printed: off by hundreds of ft/s
    assert abs(printed[2] - ours[2]) > 1e4  # (4.59) as printed


def test_eq_6_10_with_errata_10_11():
    """(6.10) with A_x in the u line (ERRATA 10) and Delta = 4 (C_u lambda_h/(sigma T))^2 (ERRATA 11)."""
    T, q = DATA.thrust_vac_lbf(2), DATA.mass_flow_slug_s(2)
    m0, m = 37000.0, 15000.0
    ax, az = -2.0e4, 6.0e3
    lh = -1.44e-5
    cbar = CW + lh * m0 / (SIGMA * T)  # (6.11)
    sT, a, b, c, A1, A2, Q = _report_coefficients(T, m0, cbar, lh, CU)
    assert math.isclose(4 * a * c - b * b, 4 * (CU * lh / sT) ** 2, rel_tol=1e-9)  # ERRATA 11
    u = U0 - ax / sT * math.log(m / m0) - CU / (SIGMA * math.sqrt(a)) * A2(m0, m)
    w = (W0 - G * (m - m0) / sT - az / sT * math.log(m / m0) - cbar / (SIGMA * math.sqrt(a)) * A2(m0, m)
         - lh / (SIGMA ** 2 * T * math.sqrt(c)) * A1(m0, m))
    h = (H0 + W0 * (m - m0) / sT - G * (m - m0) ** 2 / (2 * sT ** 2) + lh / (SIGMA * sT ** 2 * c) * (Q(m) - Q(m0))
         - cbar * m / (SIGMA * sT * math.sqrt(a)) * A2(m0, m) - lh * m / (SIGMA * sT ** 2 * math.sqrt(c)) * A1(m0, m)
         - az / sT ** 2 * (m * math.log(m / m0) - m + m0))
    s = zo.burn_arc(m, m0_slug=m0, thrust_lbf=T, mass_flow_slug_s=q, lambda_h=lh, c_u=CU, lambda_w0=CW,
                    u0_ft_s=U0, w0_ft_s=W0, h0_ft=H0, x0_ft=0.0, g_s_ft_s2=G, ax_lbf=ax, az_lbf=az)
    np.testing.assert_allclose([float(s.u_ft_s), float(s.w_ft_s), float(s.h_ft)], [u, w, h], rtol=1e-11)


# ----------------------------------------------------------------------
# Arcs

def test_make_arcs_staging_and_pulse_split():
    arcs = zo.make_arcs(T0, M0, 360.0, DATA, PULSES)
    assert [a.stage for a in arcs] == [1, 1, 2, 2]
    assert [a.t_start_s for a in arcs] == [T0, 100.0, DATA.t_stage_s, 300.0]
    assert arcs[-1].t_end_s == 360.0
    # the mass drops by the booster's inert mass at staging (Table 3.1, ERRATA 2)
    assert math.isclose(arcs[1].m_end_slug - arcs[2].m_start_slug, DATA.staging_drop_mass_slug, rel_tol=1e-12)
    assert math.isclose(arcs[2].m_start_slug * G, 1205010.0, rel_tol=2e-5)
    np.testing.assert_allclose([a.ax_lbf for a in arcs], PULSES.ax_lbf)
    assert arcs[0].thrust_lbf == 10 * 580110.0 and arcs[2].thrust_lbf == 3 * 580110.0
    np.testing.assert_allclose(arcs[0].mass_flow_slug_s * G, 13490.93, rtol=1e-6)  # ERRATA 7


def test_make_arcs_rejects_bad_input():
    with pytest.raises(ValueError, match="t_f_s"):
        zo.make_arcs(100.0, M0, 90.0, DATA)
    with pytest.raises(ValueError, match="m0_slug"):
        zo.make_arcs(100.0, float("nan"), 200.0, DATA)
    with pytest.raises(ValueError, match="final mass"):
        zo.make_arcs(200.0, 1000.0, 400.0, DATA)
    with pytest.raises(ValueError, match="boundaries"):
        zo.PulseSchedule((1.0, 2.0), (0.0, 0.0), (0.0, 0.0, 0.0))


def test_stage_at_staging_time_decided_by_mass():
    ts = DATA.t_stage_s
    m_before = DATA.liftoff_weight_lb / G - DATA.mass_flow_slug_s(1) * ts
    assert zo.stage_at(ts, m_before, DATA) == 1
    assert zo.stage_at(ts, m_before - DATA.staging_drop_mass_slug, DATA) == 2
    assert zo.stage_at(ts - 1e-3, m_before, DATA) == 1
    assert zo.stage_at(ts + 1e-3, 1.0, DATA) == 2
    # a stage-1 state at t_stage with the pre-drop mass stages at once
    a = zo.make_arcs(ts, m_before, 300.0, DATA)
    assert len(a) == 1 and a[0].stage == 2
    assert math.isclose(a[0].m_start_slug, m_before - DATA.staging_drop_mass_slug)


def test_rescaled_path_same_states_scaled_multipliers():
    p = _path(pulses=PULSES)
    q = p.rescaled(2.5)
    t = np.array([50.0, 200.0, 360.0])
    np.testing.assert_allclose(q.states(t).h_ft, p.states(t).h_ft, rtol=1e-13)
    np.testing.assert_allclose(q.lambda_w(t), 2.5 * p.lambda_w(t), rtol=1e-15)
    np.testing.assert_allclose(q.hamiltonian(t), 2.5 * p.hamiltonian(t), rtol=1e-12)  # degree 1
    for a, b in zip(q.partials(t)[1:], p.partials(t)[1:]):
        np.testing.assert_allclose(a, b / 2.5, rtol=1e-10)


def test_terminal_state_and_partials_equal_the_evaluation_at_t_f():
    p = _path(pulses=PULSES)
    st, du, dw, dh = p.terminal()
    s2, du2, dw2, dh2 = p.partials(np.array(p.t_f_s))
    for a, b in ((st.u_ft_s, s2.u_ft_s), (st.w_ft_s, s2.w_ft_s), (st.h_ft, s2.h_ft), (st.x_ft, s2.x_ft)):
        assert math.isclose(float(a), float(b), rel_tol=1e-13, abs_tol=1e-9)
    for a, b in ((du, du2), (dw, dw2), (dh, dh2)):
        np.testing.assert_allclose(a, b, rtol=1e-11)
    np.testing.assert_allclose(p.terminal_rates(), [float(x) for x in p.rates(np.array(p.t_f_s))], rtol=1e-12)


def test_arc_helpers_fast_paths_equal_the_vectorised_reference_bit_for_bit():
    """_log_ratio_and_l (the small-arc series only where |e| < 1e-2, in floats for a few nodes) and
    _asinh_over (no selection when nothing is small) give the values of the all-element formulas."""
    rng = np.random.default_rng(12)

    def log_ratio_ref(m0, m):
        e = (m0 - m) / m0
        small = np.abs(e) < 1e-2
        direct = (1.0 - e) * np.log1p(-np.where(small, 0.0, e)) + e
        series, p = np.zeros_like(e), e * e
        for n in range(2, 12):
            series, p = series + p / (n * (n - 1)), p * e
        return -np.log1p(-e), m0 * np.where(small, series, direct)

    for k in range(100):
        n = int(rng.integers(1, 120))
        m0 = rng.uniform(3e4, 1e5, n)
        m = m0 * (1.0 - rng.uniform(0.0, 0.3, n) * (rng.uniform(0.0, 1.0, n) < 0.5) - rng.uniform(0.0, 0.012, n))
        for got, ref in zip(zo._log_ratio_and_l(m0, m), log_ratio_ref(m0, m)):
            np.testing.assert_array_equal(got, ref)
        z = rng.uniform(-1e-3, 1e-3, n) * rng.choice([1e-3, 1.0, 100.0], n)
        small, z2 = np.abs(z) < 1e-4, z * z
        ref = np.where(small, 1.0 - z2 / 6.0 + 0.075 * z2 * z2, np.arcsinh(np.where(small, 1.0, z)) / np.where(small, 1.0, z))
        np.testing.assert_array_equal(zo._asinh_over(z), ref)
    for m in (8.99e4, 5e4):  # 0-d
        np.testing.assert_array_equal(zo._log_ratio_and_l(np.array(9e4), np.array(m))[1],
                                      log_ratio_ref(np.array(9e4), np.array(m))[1])


# -- u alone (the cold start's bisection): bit for bit the u of burn_arc

def _u_both(m, m0, T, q, lh, cu, l1, ax):
    full = zo.burn_arc(m, m0_slug=m0, thrust_lbf=T, mass_flow_slug_s=q, lambda_h=lh, c_u=cu, lambda_w0=l1,
                       u0_ft_s=0.0, w0_ft_s=0.0, h0_ft=0.0, x0_ft=0.0, g_s_ft_s2=32.174, ax_lbf=ax, az_lbf=-3.0e4)
    return zo._arc_u(m, m0, T, q, lh, cu, l1, 0.0, ax), full.u_ft_s


def test_arc_u_is_burn_arcs_u_bit_for_bit_on_random_arcs():
    """Random arcs, both signs of lambda_h and lambda_w0, multiplier vectors that turn by more than
    90 deg on the arc (p_bar.p < 0: the fallback ln N2 - ln N1), zero-length arcs (tau = 0)."""
    rng = np.random.default_rng(2026)
    n = 20000
    m0 = rng.uniform(2e4, 1e5, n)
    q = rng.uniform(50.0, 400.0, n)
    tau = rng.uniform(0.0, 200.0, n)
    tau[:500] = 0.0
    m = np.maximum(m0 - q * tau, 1e3)
    lh = rng.normal(0.0, 1e-3, n)
    cu = -rng.uniform(0.05, 2.0, n)
    l1 = rng.normal(0.0, 1.0, n)
    T = rng.uniform(1e6, 1e7, n)
    ax = rng.normal(0.0, 5e4, n)
    u, want = _u_both(m, m0, T, q, lh, cu, l1, ax)
    turned = (cu * cu + (l1 + lh / q * m0) * l1 < 0.0) | (cu * cu + (l1 + lh / q * m0) * (l1 + lh * (m0 - m) / q) < 0.0)
    assert turned.sum() > 100  # the fallback branch is exercised
    assert np.array_equal(u, want, equal_nan=True)


def test_arc_u_on_the_cold_grids_shapes_bit_for_bit():
    """The broadcast of bvp._grid_candidates: (candidates, 1) multipliers against (1, arcs) arcs."""
    from fmus.guidance.bvp import BVPState, _t_max
    from fmus.vehicle.model import VehicleData

    data = VehicleData()
    st = BVPState(t0_s=35.0, h0_ft=9406.0, V0_ft_s=660.0, gamma0_rad=math.radians(58.0),
                  m0_slug=model.mass_from_weight_slug(3021107.44, data), stage=1)
    t_max = _t_max(st, data)
    arcs = zo.make_arcs(st.t0_s, st.m0_slug, t_max, data, None, st.stage)
    a_t0 = np.array([a.t_start_s for a in arcs])[None, :]
    a_len = np.array([a.t_end_s - a.t_start_s for a in arcs])[None, :]
    a_m = np.array([a.m_start_slug for a in arcs])[None, :]
    a_q = np.array([a.mass_flow_slug_s for a in arcs])[None, :]
    a_T = np.array([a.thrust_lbf for a in arcs])[None, :]
    A, B = (x.ravel() for x in np.meshgrid(np.tan(np.radians(np.arange(-30.0, 85.1, 5.0))),
                                           np.tan(np.radians(np.arange(-80.0, 85.1, 5.0))), indexing="ij"))
    assert len(arcs) >= 2  # stage 1 and stage 2
    for tf in (np.full(A.size, 200.0), np.linspace(st.t0_s + 1.0, t_max, A.size)):
        lh = (B - A) / (tf - st.t0_s)
        tau = np.clip(tf[:, None] - a_t0, 0.0, a_len)
        l0 = A[:, None] + lh[:, None] * (a_t0 - st.t0_s)
        with np.errstate(all="ignore"):
            u, want = _u_both(a_m - a_q * tau, a_m, a_T, a_q, lh[:, None], -np.ones((A.size, 1)), l0, np.zeros((1, 1)))
        assert u.shape == want.shape == (A.size, len(arcs))
        assert np.array_equal(u, want, equal_nan=True)
