"""3-D zeroth-order arcs (Appendix A) against a numerical integration of the 3-D zeroth-order model,
the report's printed closed form (A.34)-(A.39), and the 2-D arcs of chapter 4."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.guidance.zeroth_order import burn_arc
from fmus.guidance.zeroth_order_3d import (PulseSchedule3D, burn_arc_3d, path_from_unknowns, report_arc,
                                           report_path_final, thrust_angles_rad, thrust_direction)
from fmus.vehicle.model import VehicleData

DATA = VehicleData()
M0 = 3021107.44 / DATA.g_s_ft_s2
G = DATA.g_s_ft_s2


def _integrate(t0, tf, y0, lam_xyh, c0, data, pulses=None):
    """DOP853 on (A.4)-(A.9) with the thrust along -lambda/|lambda| (A.13)-(A.14), staging at t_stage."""
    k = np.array([-lam_xyh[0], -lam_xyh[1], lam_xyh[2]])
    ts = data.t_stage_s
    y = np.asarray(y0, float)
    m = M0
    for a, b in ((t0, min(ts, tf)), (ts, tf)):
        if b <= a:
            continue
        stg = 1 if a < ts else 2
        if stg == 2 and t0 < ts:
            m -= data.staging_drop_mass_slug
        T, q = data.thrust_vac_lbf(stg), data.mass_flow_slug_s(stg)
        ma = m

        def f(t, yy):
            mm = ma - q * (t - a)
            lam = c0 + k * (t - t0)
            A = np.zeros(3) if pulses is None else pulses.at(t)
            acc = (-T * lam / np.linalg.norm(lam) + A) / mm + np.array([0.0, 0.0, G])
            return np.r_[yy[3], yy[4], -yy[5], acc]

        sol = solve_ivp(f, (a, b), y, method="DOP853", rtol=1e-13, atol=1e-10)
        y = sol.y[:, -1]
        m = ma - q * (b - a)
    return y


LAM = np.array([2e-7, -3e-6, 2e-5])  # lambda_X, lambda_Y, lambda_h [s/ft]
C0 = np.array([-1e-3, 2e-4, 4e-4])  # lambda_u, lambda_v, lambda_w at t0 [s^2/ft]
R0 = np.array([0.0, 1000.0, 9406.0])
V0 = np.array([350.0, 30.0, -560.0])


def test_arc_3d_matches_numerical_integration_of_the_zeroth_order_model():
    """Appendix A closed form vs DOP853 on (A.4)-(A.9), one arc with a pulse force, 1e-9 relative."""
    T, q = DATA.thrust_vac_lbf(1), DATA.mass_flow_slug_s(1)
    A = np.array([-2e5, 3e4, 1e5])
    tau = 60.0
    s = burn_arc_3d(M0 - q * tau, m0_slug=M0, thrust_lbf=T, mass_flow_slug_s=q, lambda_xyh=LAM, c0=C0, r0_ft=R0,
                    vel0_ft_s=V0, g_s_ft_s2=G, pulse_lbf=A)
    pul = PulseSchedule3D((), (tuple(A),))
    y = _integrate(0.0, tau, np.r_[R0, V0], LAM, C0, DATA.replace(t_stage_s=1e9), pul)
    got = np.r_[s.r_ft, s.vel_ft_s]
    assert np.max(np.abs(got - y) / np.maximum(np.abs(y), 1.0)) < 1e-9


def test_path_3d_across_staging_matches_numerical_integration():
    """Chained arcs with continuous multipliers across staging (Appendix A, corner conditions) vs DOP853."""
    t0, tf = 35.0, 367.0
    path = path_from_unknowns(t0, M0, R0, V0, LAM * 0.05, np.array([-6e-3, 3e-4, 5e-3]), tf, DATA)
    y = _integrate(t0, tf, np.r_[R0, V0], LAM * 0.05, np.array([-6e-3, 3e-4, 5e-3]), DATA)
    fs = path.final_state()
    got = np.r_[fs.r_ft, fs.vel_ft_s]
    assert np.max(np.abs(got - y) / np.maximum(np.abs(y), 1.0)) < 1e-9
    # also at an interior time, through states()
    s = path.states(np.array(200.0))
    y2 = _integrate(t0, 200.0, np.r_[R0, V0], LAM * 0.05, np.array([-6e-3, 3e-4, 5e-3]), DATA)
    assert np.max(np.abs(np.r_[s.r_ft, s.vel_ft_s] - y2) / np.maximum(np.abs(y2), 1.0)) < 1e-9


def test_report_closed_form_A34_A39_as_printed_equals_the_arcs():
    """The report's (A.17)-(A.39), implemented as printed, agree with the rotated 2-D arcs (1e-10)."""
    T, q = DATA.thrust_vac_lbf(2), DATA.mass_flow_slug_s(2)
    m0 = 0.3 * M0
    m = m0 - q * 150.0
    A = np.array([1e4, -2e4, 5e3])
    s = burn_arc_3d(m, m0_slug=m0, thrust_lbf=T, mass_flow_slug_s=q, lambda_xyh=LAM, c0=C0, r0_ft=R0,
                    vel0_ft_s=V0, g_s_ft_s2=G, pulse_lbf=A)
    rep = np.array(report_arc(m, m0=m0, thrust=T, flow=q, lambda_x=LAM[0], lambda_y=LAM[1], lambda_h=LAM[2],
                              c_u=C0[0], c_v=C0[1], c_w=C0[2], x0=R0[0], y0=R0[1], h0=R0[2], u0=V0[0], v0=V0[1],
                              w0=V0[2], g_s=G, a_x=A[0], a_y=A[1], a_z=A[2]))
    got = np.r_[s.r_ft, s.vel_ft_s]
    assert np.max(np.abs(got - rep) / np.maximum(np.abs(rep), 1.0)) < 1e-10
    fin = np.array(report_path_final(35.0, M0, R0, V0, LAM * 0.05, np.array([-6e-3, 3e-4, 5e-3]), 367.0, DATA))
    fs = path_from_unknowns(35.0, M0, R0, V0, LAM * 0.05, np.array([-6e-3, 3e-4, 5e-3]), 367.0, DATA).final_state()
    assert np.max(np.abs(np.r_[fs.r_ft, fs.vel_ft_s] - fin) / np.maximum(np.abs(fin), 1.0)) < 1e-10


def test_planar_case_reduces_to_the_2d_arc():
    """lambda_X = lambda_Y = C_v = v = 0: the 3-D arc is the chapter 4 arc (4.41)-(4.43) to 1e-13."""
    T, q = DATA.thrust_vac_lbf(1), DATA.mass_flow_slug_s(1)
    m = M0 - q * np.array([1.0, 50.0, 118.0])
    lh, cu, cw = -1.4e-5, -6.1e-3, 5.1e-3
    s3 = burn_arc_3d(m, m0_slug=M0, thrust_lbf=T, mass_flow_slug_s=q, lambda_xyh=(0.0, 0.0, lh), c0=(cu, 0.0, cw),
                     r0_ft=(0.0, 0.0, 9406.0), vel0_ft_s=(350.0, 0.0, -560.0), g_s_ft_s2=G)
    s2 = burn_arc(m, m0_slug=M0, thrust_lbf=T, mass_flow_slug_s=q, lambda_h=lh, c_u=cu, lambda_w0=cw, u0_ft_s=350.0,
                  w0_ft_s=-560.0, h0_ft=9406.0, g_s_ft_s2=G)
    for a, b in ((s3.u_ft_s, s2.u_ft_s), (s3.w_ft_s, s2.w_ft_s), (s3.h_ft, s2.h_ft), (s3.x_ft, s2.x_ft)):
        assert np.max(np.abs(a - b) / np.abs(b)) < 1e-13
    assert np.all(s3.v_ft_s == 0.0) and np.all(s3.y_ft == 0.0)


def test_thrust_angles_A13_A14_minimise_the_hamiltonian():
    """theta_p, psi of (A.13)-(A.14) (ERRATA 14) give the thrust -lambda/|lambda|, the minimiser of (A.10)."""
    rng = np.random.default_rng(3)
    lam = rng.normal(size=(20, 3))
    th, psi = thrust_angles_rad(lam)
    d = np.stack([np.cos(th) * np.cos(psi), np.cos(th) * np.sin(psi), -np.sin(th)], axis=-1)  # (A.7)-(A.9)
    assert np.allclose(d, thrust_direction(lam), atol=1e-14)
    # no other unit direction gives a smaller lambda . d
    e = rng.normal(size=(2000, 3))
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    for i in range(5):
        assert lam[i] @ d[i] <= np.min(e @ lam[i]) + 1e-12
        assert math.isclose(lam[i] @ d[i], -np.linalg.norm(lam[i]), rel_tol=1e-13)


def test_pulse_schedule_3d_rejects_bad_input():
    with pytest.raises(ValueError, match="A_x, A_y, A_z"):
        PulseSchedule3D((100.0,), ((0.0, 0.0, 0.0),))
