"""3-D first order: R1 from model3d mapped to the target-plane frame. References: the chapter 5 first
order of the 2-D code (planar case), the 2-D pulses (6.6), a numerical integration of model3d (frame rates)."""
import math

import numpy as np
import pytest

from fmus.guidance import bvp
from fmus.guidance import first_order as fo
from fmus.guidance.bvp_3d import BVP3DState, Targets3D, solve_3d
from fmus.guidance.first_order_3d import (Frame3D, aero_force_flat, average_pulses_3d, earth_state, first_order_3d,
                                          flat_geometry, flat_rates)
from fmus.guidance.frames import cartesian_to_wind_multipliers
from fmus.guidance.frames_3d import plane_state
from fmus.guidance.pulses import default_edges, average_pulses, vacuum_path_sampler
from fmus.vehicle import model, model3d
from fmus.vehicle.model import VehicleData

D = VehicleData()
M0 = 3021107.44 / D.g_s_ft_s2
G0 = math.radians(58.0)
PLANAR = BVP3DState(35.0, M0, 0.0, 0.0, 9406.0, (660 * math.cos(G0), 0.0, -660 * math.sin(G0)), node_free=False)


@pytest.fixture(scope="module")
def planar():
    s3 = solve_3d(PLANAR, Targets3D(), D)
    s2 = bvp.solve(bvp.BVPState(35.0, 9406.0, 660.0, G0, M0))
    assert s3.converged and s2.converged
    return s3, s2


def test_planar_first_order_equals_chapter_5(planar):
    """Equator, no rotation: eps P1 and the corrected (lambda_V, lambda_gamma) at 35 s equal the 2-D code's."""
    s3, s2 = planar
    f3 = first_order_3d(s3, Frame3D(0.0, 0.0, 0.0, 0.0), D, n_nodes=24)
    f2 = fo.first_order_from_bvp(s2, D)
    assert f3.P1_s == pytest.approx(f2.P1_s, rel=1e-8)
    lV, lg = cartesian_to_wind_multipliers(f3.lam_corrected_vel[0], f3.lam_corrected_vel[2], 660.0, G0)
    assert float(lV) == pytest.approx(f2.lambda_V, rel=1e-7)
    assert float(lg) == pytest.approx(f2.lambda_gamma, rel=1e-7)
    assert f3.P1_vel[1] == 0.0 or abs(f3.P1_vel[1]) < 1e-12  # no out-of-plane correction


def test_planar_pulses_equal_the_2d_pulses(planar):
    """The flat-frame aerodynamic pulses (atmosphere on minus off in model3d) equal (6.6) of the 2-D code."""
    s3, s2 = planar
    p3 = average_pulses_3d(s3, Frame3D(0.0, 0.0, 0.0, 0.0), D, 48)
    p2 = average_pulses(vacuum_path_sampler(s2), default_edges(35.0, s2.t_f_s, D, 1), D, "local", 48)
    f = np.asarray(p3.forces_lbf)
    assert np.allclose(f[:, 0], p2.A1_lbf, rtol=1e-7) and np.allclose(f[:, 2], p2.A2_lbf, rtol=1e-7)
    assert np.all(np.abs(f[:, 1]) < 1e-6 * np.abs(f[:, 0]))


def test_aero_force_is_lift_and_drag_of_the_relative_wind():
    """|A| = sqrt(L^2 + D^2) of model.aero_forces_lbf at the Earth-relative speed and alpha (rotating Earth)."""
    fr = Frame3D(math.radians(40.0), 0.3, 1.1, model3d.EARTH_RATE_RAD_S)
    x = np.array([[0.0, 500.0, 30000.0, 2500.0, 300.0, -900.0]])
    d = np.array([[0.9, 0.1, -0.42]])
    d /= np.linalg.norm(d)
    t = np.array([80.0])
    A = aero_force_flat(t, x, d, np.array([5e4]), fr, D)
    _, alpha, _ = flat_rates(t, x, d, np.array([5e4]), fr, D)
    R, v, *_ = flat_geometry(x, fr, D)
    y, v_rel, _ = earth_state(t, R, v, D, fr.omega_rad_s)
    L, Dr = model.aero_forces_lbf(y[0], y[3], alpha, D)
    assert float(np.linalg.norm(A)) == pytest.approx(float(np.hypot(L, Dr)[0]), rel=1e-8)


def test_flat_rates_equal_a_numerical_derivative_of_a_model3d_flight():
    """flat_rates (the full model in the target-plane frame) vs central differences of the flat coordinates
    of a model3d trajectory integrated by RK4 over +-0.002 s (rotating Earth, off-plane, banked)."""
    w = model3d.EARTH_RATE_RAD_S
    inc, node = math.radians(51.6), 0.7
    y0 = np.array([60000.0, math.radians(30.0), math.radians(-80.0), 4000.0, math.radians(20.0), math.radians(50.0)])
    m0, alpha, bank, t0 = 4e4, math.radians(4.0), math.radians(12.0), 120.0

    def rk4(y, m, t, h):
        def f(z):
            return np.array(model3d.equations_of_motion_3d(*z[:6], z[6], alpha, bank, 10, D, w), dtype=float)
        z = np.r_[y, m]
        k1 = f(z)
        k2 = f(z + 0.5 * h * k1)
        k3 = f(z + 0.5 * h * k2)
        k4 = f(z + h * k3)
        return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def flat(t, y):
        R, v = model3d.to_inertial_cartesian(t, y, D, w)
        ps = plane_state(R, v, inc, node, D)
        return np.r_[D.r_e_ft * ps.theta_rad, ps.y_ft, ps.h_ft, ps.vel_ft_s], ps

    h = 0.002
    zp, zm = rk4(y0, m0, t0, h), rk4(y0, m0, t0, -h)
    fd = (flat(t0 + h, zp[:6])[0] - flat(t0 - h, zm[:6])[0]) / (2 * h)
    x0, ps = flat(t0, y0)
    fr = Frame3D(inc, node, ps.theta_rad, w)
    xf = np.array([[0.0, *x0[1:]]])
    # the thrust direction of (alpha, bank), in the flat frame
    R, v, E, N, U = flat_geometry(xf, fr, D)
    from fmus.guidance.frames_3d import thrust_from_alpha_bank
    _, v_rel, _ = earth_state(np.array([t0]), R, v, D, w)
    dI = thrust_from_alpha_bank(alpha, bank, R[0], v_rel[0])
    d = np.array([[dI @ E[0], dI @ N[0], -(dI @ U[0])]])
    rates, a_out, b_out = flat_rates(np.array([t0]), xf, d, np.array([m0]), fr, D)
    assert a_out[0] == pytest.approx(alpha, abs=1e-12) and b_out[0] == pytest.approx(bank, abs=1e-12)
    assert np.allclose(rates[0], fd, rtol=1e-8, atol=1e-7), (rates[0], fd)


def test_written_out_cross_product_is_np_cross_bit_for_bit():
    """first_order_3d._cross (the flat-frame rates' cross products) against np.cross: real and complex
    (complex step) arrays, a (3,) vector against (N, 3) rows, (N, 3) against (N, 3): identical values."""
    from fmus.guidance.first_order_3d import _cross

    rng = np.random.default_rng(12)
    a, b = rng.normal(size=(50, 3)) * 1e7, rng.normal(size=(50, 3))
    ac = a + 1j * 1e-30 * rng.normal(size=(50, 3))
    n = rng.normal(size=3)
    for x, y in ((a, b), (n, b), (b, n), (ac, b), (n, ac), (ac, ac), (n, n)):
        got, ref = _cross(x, y), np.cross(x, y)
        assert got.shape == ref.shape and got.dtype == ref.dtype
        assert np.array_equal(got.view(np.float64), ref.view(np.float64))
