"""3-D zeroth-order BVP (Appendix A, free node): Jacobian vs finite differences, the equatorial case vs
the 2-D BVP of chapter 4, re-flight by numerical integration, and the free-node optimality condition."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.guidance import bvp
from fmus.guidance.bvp_3d import BVP3DState, Targets3D, residual_3d, solve_3d
from fmus.vehicle.model import VehicleData

DATA = VehicleData()
M0 = 3021107.44 / DATA.g_s_ft_s2
G0 = math.radians(58.0)
U0, W0 = 660.0 * math.cos(G0), -660.0 * math.sin(G0)
OFF = BVP3DState(35.0, M0, 1.3, 3000.0, 9406.0, (U0, 250.0, W0))
TARGET = Targets3D(inclination_rad=math.radians(51.6))


@pytest.fixture(scope="module")
def off_plane():
    sol = solve_3d(OFF, TARGET, DATA)
    assert sol.converged, sol.message
    return sol


def test_equatorial_case_equals_the_2d_bvp():
    """i = 0, state in the plane: (lambda_h, C_u, C_w, t_f) of chapter 4 to 1e-10, lambda_Y = C_v = 0."""
    st = BVP3DState(35.0, M0, 0.0, 0.0, 9406.0, (U0, 0.0, W0), node_free=False)
    s3 = solve_3d(st, Targets3D(), DATA)
    s2 = bvp.solve(bvp.BVPState(35.0, 9406.0, 660.0, G0, M0))
    assert s3.converged and s2.converged
    assert s3.z[0] == 0.0 and s3.z[3] == 0.0
    for a, b in ((s3.z[1], s2.lambda_h), (s3.z[2], s2.c_u), (s3.z[4], s2.c_w), (s3.z[5], s2.t_f_s)):
        assert abs(a - b) <= 1e-10 * abs(b)


def test_jacobian_complex_step_matches_central_differences(off_plane):
    z = off_plane.z.copy()
    z[6] += 1e-3  # away from the solution
    _, J, _ = residual_3d(z, OFF, TARGET, DATA)
    rel = []
    for j in range(7):
        h = 1e-6 * max(abs(z[j]), 1e-6) if j != 5 else 1e-4
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        fd = (residual_3d(zp, OFF, TARGET, DATA, jacobian=False)[0]
              - residual_3d(zm, OFF, TARGET, DATA, jacobian=False)[0]) / (2 * h)
        rel.append(np.max(np.abs(fd - J[:, j])) / np.max(np.abs(J[:, j])))
    assert max(rel) < 1e-6, rel


def test_off_plane_solution_reflown_by_numerical_integration(off_plane):
    """Integrate (A.4)-(A.9) with the thrust of (A.13)-(A.14): the terminal conditions hold (1e-6)."""
    z = off_plane.z
    k = np.array([0.0, -z[0], z[1]])
    c0 = z[2:5]
    ts = DATA.t_stage_s
    y = np.r_[0.0, OFF.y_ft, OFF.h_ft, OFF.vel_ft_s]
    m = M0
    for a, b, stg in ((35.0, ts, 1), (ts, z[5], 2)):
        if stg == 2:
            m -= DATA.staging_drop_mass_slug
        T, q, ma = DATA.thrust_vac_lbf(stg), DATA.mass_flow_slug_s(stg), m

        def f(t, yy):
            lam = c0 + k * (t - 35.0)
            acc = -T * lam / np.linalg.norm(lam) / (ma - q * (t - a)) + np.array([0, 0, DATA.g_s_ft_s2])
            return np.r_[yy[3], yy[4], -yy[5], acc]

        y = solve_ivp(f, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-9).y[:, -1]
        m = ma - q * (b - a)
    x, yf, h, u, v, w = y
    th = OFF.theta_rad + x / DATA.r_e_ft
    s = z[6]
    assert abs(h - TARGET.h_f_ft) < 1e-3
    assert abs(u - TARGET.V_f_ft_s) < 1e-6 and abs(w) < 1e-6
    assert abs(yf - s * DATA.r_e_ft * math.cos(th)) < 1e-3
    assert abs(v - s * (-u * math.sin(th) - w * math.cos(th))) < 1e-6


def test_free_node_is_the_best_node(off_plane):
    """The free-node transversality condition makes t_f stationary (a minimum) over the planes of the family."""
    s_star = off_plane.z[6]
    t_f = {}
    for ds in (-2e-3, 0.0, 2e-3):
        st = BVP3DState(OFF.t0_s, OFF.m0_slug, OFF.theta_rad, OFF.y_ft, OFF.h_ft, OFF.vel_ft_s, node_free=False,
                        s_fixed=s_star + ds)
        sol = solve_3d(st, TARGET, DATA, guess=[off_plane.z[:6]])
        assert sol.converged, sol.message
        t_f[ds] = sol.t_f_s
    assert abs(t_f[0.0] - off_plane.t_f_s) < 1e-9
    assert t_f[-2e-3] > t_f[0.0] and t_f[2e-3] > t_f[0.0]
    # stationary: the first-order change is far below the second-order one
    assert abs(t_f[2e-3] - t_f[-2e-3]) < 0.05 * (t_f[2e-3] + t_f[-2e-3] - 2 * t_f[0.0])


def test_bad_state_is_a_failed_status_naming_the_value():
    st = BVP3DState(35.0, -1.0, 0.0, 0.0, 9406.0, (U0, 0.0, W0))
    sol = solve_3d(st, TARGET, DATA)
    assert sol.status == "failed" and "m0_slug" in sol.message
