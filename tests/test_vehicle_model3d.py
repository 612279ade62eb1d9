"""The 3-D rotating-Earth model (fmus/vehicle/model3d.py, integrate3d.py) against independent references.

* The report's 2-D case (equator, heading 90 deg, Earth rate 0) against the 2-D model
  (fmus/vehicle/model.py) and the 2-D RK4 plant (fmus/vehicle/integrate.py).
* The rotating-Earth terms (Coriolis, centrifugal, transport) against Newton's law in
  Earth-centred inertial Cartesian coordinates, written here from vectors only.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.vehicle import integrate, integrate3d, model, model3d
from fmus.vehicle.model import VehicleData

D = VehicleData()
W = model3d.EARTH_RATE_RAD_S


def test_equatorial_eastward_nonrotating_rates_equal_the_2d_model_bit_for_bit():
    rng = np.random.default_rng(3)
    n = 200
    h = rng.uniform(0.0, 5e5, n)
    V = rng.uniform(500.0, 26000.0, n)
    g = rng.uniform(-0.2, 1.2, n)
    m = rng.uniform(3e4, 1e5, n)
    a = rng.uniform(-0.2, 0.2, n)
    lon = rng.uniform(-3.0, 3.0, n)
    for eng in (10, 3):
        for data in (D, D.vacuum_flat_earth(), D.replace(atmosphere=False)):
            hd, Vd, gd, thd, md = model.equations_of_motion(h, V, g, m, a, eng, data)
            r3 = model3d.equations_of_motion_3d(h, 0.0, lon, V, g, math.radians(90.0), m, a, 0.0, eng, data,
                                                omega_rad_s=0.0)
            for two, three in ((hd, r3[0]), (Vd, r3[3]), (gd, r3[4]), (thd, r3[2]), (md, r3[6])):
                np.testing.assert_array_equal(three, two)
            np.testing.assert_array_equal(r3[5], 0.0)  # heading stays east
            assert np.max(np.abs(r3[1])) < 1e-18  # latitude rate: V cos(gamma) cos(pi/2) / r, rounding only


def _alpha_pitch_program(t, gamma_rad):
    """alpha = theta_p(t) - gamma with a linear pitch program 58 -> -30 deg (reaches 25,770 ft/s), rad."""
    theta_p = math.radians(58.0 - 88.0 * (t - 35.0) / 340.0)
    return min(0.2, max(-0.2, theta_p - gamma_rad))


def test_equatorial_trajectory_reproduces_the_2d_rk4_plant_to_1e_9():
    # 400 steps per stage to the velocity cut-off, as the report's closed loop.
    t0, ts, v_cut = 35.0, D.t_stage_s, 25770.0
    m0 = model.mass_from_weight_slug(3021107.44, D)
    s2 = integrate.initial_state(t0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0), m0, D)
    s3 = integrate3d.initial_state(t0, 9406.0, 0.0, math.radians(-79.0), 660.0, math.radians(58.0),
                                   math.radians(90.0), m0, D)
    times = list(np.linspace(t0, ts, 401)) + list(np.linspace(ts, 380.0, 401)[1:])
    cut2 = cut3 = None
    for a, b in zip(times[:-1], times[1:]):
        al = _alpha_pitch_program(a, s2.gamma_rad)
        r2 = integrate.step(s2, b - a, al, D, cutoff_velocity_ft_s=v_cut)
        r3 = integrate3d.step(s3, b - a, al, 0.0, D, omega_rad_s=0.0, cutoff_velocity_ft_s=v_cut)
        s2, s3 = r2.state, r3.state
        cut2 = r2.cutoff_state or cut2
        cut3 = r3.cutoff_state or cut3
        two = np.array([s2.h_ft, s2.V_ft_s, s2.gamma_rad, s2.theta_rad, s2.m_slug])
        three = np.array([s3.h_ft, s3.V_ft_s, s3.gamma_rad, s3.lon_rad, s3.m_slug])
        np.testing.assert_allclose(three, two, rtol=1e-9, atol=0.0)  # (measured: equal bit for bit)
        assert abs(s3.lat_rad) < 1e-12 and s3.chi_rad == pytest.approx(math.pi / 2, abs=1e-12)
    assert cut2 is not None and cut3 is not None  # reached V_f: the cut-off path is exercised
    assert cut3.t_s == pytest.approx(cut2.t_s, rel=1e-12)
    assert cut3.m_slug == pytest.approx(cut2.m_slug, rel=1e-12)


# ----------------------------------------------------------------------
# Independent formulation: Newton's law in inertial Cartesian coordinates

def _eci_rhs(t, x, alpha, bank, n_eng, data, w):
    """d/dt (R, v_I, m): forces from vectors (relative wind, local vertical), inverse-square gravity."""
    R, v, m = x[0:3], x[3:6], x[6]
    r = np.linalg.norm(R)
    h = r - data.r_e_ft
    e_r = R / r
    v_rel = v - np.cross([0.0, 0.0, w], R)  # the atmosphere turns with the Earth
    V = np.linalg.norm(v_rel)
    e_v = v_rel / V
    right = np.cross(e_v, e_r)
    right /= np.linalg.norm(right)
    up_perp = np.cross(right, e_v)
    n_lift = math.cos(bank) * up_perp + math.sin(bank) * right  # positive bank: lift to the right
    T = model.thrust_lbf(h, n_eng, data)
    L, Dr = model.aero_forces_lbf(h, V, alpha, data)
    thrust_dir = math.cos(alpha) * e_v + math.sin(alpha) * n_lift
    acc = (T * thrust_dir + L * n_lift - Dr * e_v) / m - model.gravity_ft_s2(h, data) * e_r
    mdot = -data.sigma_s_per_ft * n_eng * data.thrust_vac_per_engine_lbf
    return np.concatenate((v, acc, [mdot]))


CASES = [  # (lat0 deg, heading0 deg, Earth rate, alpha deg, bank deg)
    (28.5, 90.0, W, 2.0, 0.0),
    (28.5, 45.0, W, 1.0, 15.0),
    (-34.0, 160.0, 20 * W, -1.5, -30.0),  # 20 x the Earth rate: the rotating terms dominate
]


@pytest.mark.parametrize("lat0,chi0,w,alpha_deg,bank_deg", CASES)
def test_rates_equal_newton_in_inertial_cartesian_coordinates(lat0, chi0, w, alpha_deg, bank_deg):
    # Chain rule: d/dt of (R, v_I)(t, y(t)) from the spherical rates == the Cartesian law.
    t = 80.0
    y = np.array([4e4, math.radians(lat0), math.radians(-80.6), 3000.0, math.radians(30.0),
                  math.radians(chi0), 6e4])
    a, b = math.radians(alpha_deg), math.radians(bank_deg)
    ydot = model3d.rates_vector(y, a, b, 10, D, w)
    eps = 1e-30
    J = np.zeros((6, 8))
    for k in range(7):
        yy = y.astype(complex)
        yy[k] += 1j * eps
        R, v = model3d.to_inertial_cartesian(t, yy, D, w)
        J[:, k] = np.imag(np.concatenate((R, v))) / eps
    R, v = model3d.to_inertial_cartesian(t + 1j * eps, y.astype(complex), D, w)
    J[:, 7] = np.imag(np.concatenate((R, v))) / eps
    chain = J[:, :7] @ ydot + J[:, 7]
    R, v = model3d.to_inertial_cartesian(t, y, D, w)
    newton = _eci_rhs(t, np.concatenate((R, v, [y[6]])), a, b, 10, D, w)[:6]
    np.testing.assert_allclose(chain[:3], newton[:3], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(chain[3:], newton[3:], rtol=1e-10, atol=1e-9 * np.max(np.abs(newton[3:])))


@pytest.mark.parametrize("lat0,chi0,w,alpha_deg,bank_deg", CASES)
def test_trajectory_equals_integration_in_inertial_cartesian_coordinates(lat0, chi0, w, alpha_deg, bank_deg):
    t0, t1 = 35.0, 150.0
    y0 = np.array([9406.0, math.radians(lat0), math.radians(-80.6), 660.0, math.radians(58.0),
                   math.radians(chi0), model.mass_from_weight_slug(3021107.44, D)])
    a, b = math.radians(alpha_deg), math.radians(bank_deg)
    sph = solve_ivp(lambda t, y: model3d.rates_vector(y, a, b, 10, D, w), (t0, t1), y0, method="DOP853",
                    rtol=1e-12, atol=1e-12)
    R0, v0 = model3d.to_inertial_cartesian(t0, y0, D, w)
    cart = solve_ivp(_eci_rhs, (t0, t1), np.concatenate((R0, v0, [y0[6]])), method="DOP853", rtol=1e-12,
                     atol=1e-9, args=(a, b, 10, D, w))
    assert sph.success and cart.success
    back = model3d.from_inertial_cartesian(t1, cart.y[0:3, -1], cart.y[3:6, -1], D, w)
    ys = sph.y[:, -1]
    assert back[0] == pytest.approx(ys[0], rel=1e-9)  # altitude, ft
    np.testing.assert_allclose(back[1:3], ys[1:3], atol=1e-10)  # lat, lon, rad (~2 ft)
    assert back[3] == pytest.approx(ys[3], rel=1e-9)
    np.testing.assert_allclose(back[4:6], ys[4:6], atol=1e-9)
    # and the rotation matters at this level (the check could fail):
    no_rot = solve_ivp(lambda t, y: model3d.rates_vector(y, a, b, 10, D, 0.0), (t0, t1), y0, method="DOP853",
                       rtol=1e-10, atol=1e-10)
    assert abs(no_rot.y[3, -1] - ys[3]) > 1.0


def test_inertial_velocity_inclination_and_launch_azimuth():
    # Due east from 28.5 deg: inclination 28.5 deg, with or without Earth rate.
    lat = math.radians(28.5)
    V_I, g_I, chi_I = model3d.inertial_velocity(0.0, lat, 1000.0, 0.0, math.pi / 2, D, W)
    assert V_I == pytest.approx(1000.0 + W * D.r_e_ft * math.cos(lat), rel=1e-14)
    assert chi_I == pytest.approx(math.pi / 2, abs=1e-15)
    assert math.degrees(model3d.inclination_rad(lat, chi_I)) == pytest.approx(28.5, abs=1e-12)
    # An orbit of 51.6 deg: the azimuth formula and the inclination formula are inverses.
    i = math.radians(51.6)
    az = model3d.launch_azimuth_rad(lat, i)
    assert model3d.inclination_rad(lat, az) == pytest.approx(i, abs=1e-14)
    # The relative heading that gives that inertial azimuth.
    chi = model3d.relative_heading_for_inertial_azimuth_rad(1e4, lat, 2000.0, 0.3, az, D, W)
    assert model3d.inertial_velocity(1e4, lat, 2000.0, 0.3, chi, D, W)[2] == pytest.approx(az, abs=1e-14)
    # The node from h = R x v_I: an equatorial crossing going north sits on the node.
    y = np.array([1e5, 0.0, 0.3, 20000.0, 0.0, math.radians(40.0)])
    node = model3d.ascending_node_rad(10.0, y, D, W)
    assert node == pytest.approx(0.3 + W * 10.0, abs=1e-14)


def test_round_trip_inertial_cartesian():
    y = np.array([2e5, 0.4, -1.2, 15000.0, 0.1, 2.0])
    R, v = model3d.to_inertial_cartesian(123.0, y, D, W)
    np.testing.assert_allclose(model3d.from_inertial_cartesian(123.0, R, v, D, W), y, rtol=1e-13, atol=1e-13)


def test_orbit_quantities_equal_the_arctan2_forms_and_take_complex_steps():
    y = (3e5, math.radians(20.0), 24000.0, math.radians(0.5), math.radians(70.0))
    V_I, g_I, chi_I = model3d.inertial_velocity(*y, D, W)
    q = model3d.orbit_quantities(*y, D, W)
    assert q[0] == pytest.approx(V_I, rel=1e-15)
    assert q[1] == pytest.approx(g_I, abs=1e-15)
    assert q[2] == pytest.approx(model3d.inclination_rad(y[1], chi_I), abs=1e-14)
    # d(inclination)/d(heading) by complex step against a central difference
    yc = list(y)
    yc[4] = y[4] + 1e-30j
    cs = np.imag(model3d.orbit_quantities(*yc, D, W)[2]) / 1e-30
    hp, hm = list(y), list(y)
    hp[4] += 1e-6
    hm[4] -= 1e-6
    fd = (model3d.orbit_quantities(*hp, D, W)[2] - model3d.orbit_quantities(*hm, D, W)[2]) / 2e-6
    assert cs == pytest.approx(fd, rel=1e-7)


def test_non_rotating_rates_are_the_reports_3d_equations_3_1_to_3_7():
    # CR-4568 (3.1)-(3.7) with beta = 0 (Q = 0), mu = bank, heading chi_R from east positive toward
    # the south, phi the latitude: chi (from north, clockwise) = pi/2 + chi_R.
    rng = np.random.default_rng(5)
    for _ in range(20):
        h, phi, V, g, chiR, m = rng.uniform([1e4, -1.2, 800, -0.3, -3.0, 3e4], [4e5, 1.2, 25000, 1.2, 3.0, 1e5])
        a, mu = rng.uniform(-0.2, 0.2), rng.uniform(-3.0, 3.0)
        T = model.thrust_lbf(h, 3, D)
        L, Dr = model.aero_forces_lbf(h, V, a, D)
        gr, r = model.gravity_ft_s2(h, D), D.r_e_ft + h
        report = (V * math.sin(g),  # (3.1)
                  -V * math.cos(g) * math.sin(chiR) / r,  # (3.6) phi
                  V * math.cos(g) * math.cos(chiR) / (r * math.cos(phi)),  # (3.5) theta
                  (T * math.cos(a) - Dr) / m - gr * math.sin(g),  # (3.2)
                  (T * math.sin(a) + L) * math.cos(mu) / (m * V) + (V / r - gr / V) * math.cos(g),  # (3.3)
                  (T * math.sin(a) + L) * math.sin(mu) / (m * V * math.cos(g))
                  + V * math.tan(phi) * math.cos(g) * math.cos(chiR) / r)  # (3.4)
        ours = model3d.equations_of_motion_3d(h, phi, 0.3, V, g, math.pi / 2 + chiR, m, a, mu, 3, D, 0.0)
        np.testing.assert_allclose(ours[:6], report, rtol=1e-12, atol=1e-15)
