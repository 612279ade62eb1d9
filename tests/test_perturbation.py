"""The perturbation eps g = f_full - f_zeroth (Eqs. 5.2, 6.12, 6.20) against the report's terms typed by hand."""
import numpy as np
import pytest

from fmus.guidance import perturbation as pt
from fmus.vehicle.model import VehicleData

D = VehicleData()
RNG = np.random.default_rng(5)
N = 40
H = RNG.uniform(0.0, 4.9e5, N)
V = RNG.uniform(600.0, 25000.0, N)
G = RNG.uniform(-0.05, 1.1, N)
M = RNG.uniform(2.0e4, 9.5e4, N)
A = RNG.uniform(-0.3, 0.3, N)
NE = RNG.choice([3, 10], N)


def eq_5_2_by_hand(h, V, g, m, a, n):
    """(dV, dgamma) of Eq. (5.2) without the factor r_e/h_s (i.e. eps g), typed from the report.

    The report's gravity term reads g_s r_e (2 r_e + h)/(r_e + h)^2; by (3.17) it is
    g_s h (2 r_e + h)/(r_e + h)^2 (so that it vanishes at h = 0), as in (6.12).
    """
    re, gs = 2.09256725e7, 32.174
    rho = 0.002377 * np.exp(-h / 23800.0)
    p = 2116.24 * np.exp(-h / 23200.0)
    ad = np.degrees(a)
    cl = 0.039962 * ad + 0.00100272 * ad ** 2
    cd = 0.2011 + 0.001811 * ad ** 2
    q = 0.5 * rho * V ** 2 * 1413.7
    L, Dr = cl * q, cd * q
    npa = n * p * 5814.8 / 144.0
    dg = gs * h * (2 * re + h) / (re + h) ** 2
    dV = -(Dr / m - dg * np.sin(g) + npa / m * np.cos(a))
    dgam = (L / m + (V ** 2 / (re + h) + dg) * np.cos(g) - npa / m * np.sin(a)) / V
    return dV, dgam


def test_eq_5_2_perturbation_typed_by_hand():
    gV, gg = pt.perturbation_wind(H, V, G, M, A, NE, D)
    rV, rg = eq_5_2_by_hand(H, V, G, M, A, NE)
    np.testing.assert_allclose(gV, rV, rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(gg, rg, rtol=1e-11, atol=1e-15)


def test_integrand_is_minus_eps_R1_errata_17():
    lV = RNG.uniform(-0.02, 0.0, N)
    lg = RNG.uniform(-10.0, 2.0, N)
    rV, rg = eq_5_2_by_hand(H, V, G, M, A, NE)
    eps_R1 = -(lV * rV + lg * rg)  # R1 = -P0x g (5.2)
    got = pt.first_order_integrand(lV, lg, H, V, G, M, A, NE, D)
    np.testing.assert_allclose(got, -eps_R1, rtol=1e-10, atol=1e-14)


def test_local_pulse_equal_to_the_aero_force_removes_it_eq_6_12():
    f = pt.aerodynamic_force_components(H, V, G, A, D)
    gV, gg = pt.perturbation_wind(H, V, G, M, A, NE, D, A_x_lbf=f["A_x_lbf"], A_z_lbf=f["A_z_lbf"])
    rV, rg = pt.perturbation_wind(H, V, G, M, A, NE, D.replace(atmosphere=False))
    np.testing.assert_allclose(gV, rV, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(gg, rg, rtol=1e-9, atol=1e-13)


def test_body_pulse_equal_to_the_aero_force_removes_it_eq_6_20():
    f = pt.aerodynamic_force_components(H, V, G, A, D)
    gV, gg = pt.perturbation_wind(H, V, G, M, A, NE, D, A_A_lbf=f["A_A_lbf"], A_N_lbf=f["A_N_lbf"])
    rV, rg = pt.perturbation_wind(H, V, G, M, A, NE, D.replace(atmosphere=False))
    np.testing.assert_allclose(gV, rV, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(gg, rg, rtol=1e-9, atol=1e-13)


def test_pulse_accelerations_eq_6_5_in_cartesian():
    """Local pulses add A_x/m to du/dt and A_z/m to dw/dt (Eq. 6.5, w down)."""
    Ax, Az = RNG.uniform(-1e6, 1e6, N), RNG.uniform(-1e6, 1e6, N)
    dV, dg = pt.pulse_wind_accelerations(V, G, M, A_x_lbf=Ax, A_z_lbf=Az)
    du = dV * np.cos(G) - V * dg * np.sin(G)
    dw = -dV * np.sin(G) - V * dg * np.cos(G)
    np.testing.assert_allclose(du, Ax / M, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(dw, Az / M, rtol=1e-10, atol=1e-9)


def test_body_pulses_eq_6_14_in_cartesian():
    """Body pulses: du = (A_A cos th - A_N sin th)/m, dw = (-A_A sin th - A_N cos th)/m, th = alpha + gamma."""
    AA, AN = RNG.uniform(-1e6, 1e6, N), RNG.uniform(-1e6, 1e6, N)
    dV, dg = pt.pulse_wind_accelerations(V, G, M, A, A_A_lbf=AA, A_N_lbf=AN)
    th = A + G
    du = dV * np.cos(G) - V * dg * np.sin(G)
    dw = -dV * np.sin(G) - V * dg * np.cos(G)
    np.testing.assert_allclose(du, (AA * np.cos(th) - AN * np.sin(th)) / M, rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(dw, (-AA * np.sin(th) - AN * np.cos(th)) / M, rtol=1e-9, atol=1e-8)


def test_vacuum_problem_has_no_perturbation():
    gV, gg = pt.perturbation_wind(H, V, G, M, A, NE, D.vacuum_flat_earth())
    assert np.all(gV == 0.0) and np.all(gg == 0.0)


def test_complex_step_safe():
    h = 1e-30
    d = pt.first_order_integrand(-0.01, -1.0, 5e4, 3000.0 + 1j * h, 0.5, 6e4, 0.05, 10, D)
    fd = (pt.first_order_integrand(-0.01, -1.0, 5e4, 3000.0 + 1e-3, 0.5, 6e4, 0.05, 10, D)
          - pt.first_order_integrand(-0.01, -1.0, 5e4, 3000.0 - 1e-3, 0.5, 6e4, 0.05, 10, D)) / 2e-3
    assert np.imag(d) / h == pytest.approx(fd, rel=1e-6)


def _complex_rows(x, scale):
    """Complex-step-like inputs: x + i * scale * (a different small number per element)."""
    return x + 1j * scale * RNG.uniform(0.5, 2.0, np.shape(x))


def test_fast_zeroth_order_rates_equal_the_vehicle_model_bit_for_bit():
    """perturbation's vacuum, flat-Earth (dV, dgamma) with the vanishing terms dropped is
    model.equations_of_motion with data.vacuum_flat_earth() to the last bit, real and complex."""
    from fmus.vehicle import model

    Z = D.vacuum_flat_earth()
    cases = [(H, V, G, M, A, NE),
             (_complex_rows(H, 1e-30), _complex_rows(V, 1e-30), _complex_rows(G, 1e-30), M,
              _complex_rows(A, 1e-30), NE),
             (5e4, 3000.0 + 1e-30j, 0.5, 6e4, 0.05, 10), (5e4, 3000.0, 0.5, 6e4, 0.05, 3)]
    for h, v, g, m, a, n in cases:
        ref = model.equations_of_motion(h, v, g, m, a, n, Z)
        got = pt._zeroth_wind_rates(h, v, g, m, a, n, Z)
        for r, x in zip((ref[1], ref[2]), got):
            np.testing.assert_array_equal(np.real(x), np.real(r))
            np.testing.assert_array_equal(np.imag(x), np.imag(r))
        got = pt._zeroth_wind_rates(h, v, g, m, a, n, D, limit=True)  # the full data standing for its limit
        for r, x in zip((ref[1], ref[2]), got):
            np.testing.assert_array_equal(np.real(x), np.real(r))
            np.testing.assert_array_equal(np.imag(x), np.imag(r))
    # with a switch on the model itself is used
    W = Z.replace(atmosphere=True)
    ref = model.equations_of_motion(H, V, G, M, A, NE, W)
    np.testing.assert_array_equal(pt._zeroth_wind_rates(H, V, G, M, A, NE, W)[0], ref[1])


@pytest.mark.parametrize("frame", ["local", "body"])
def test_pulse_terms_of_one_frame_equal_the_four_term_formula(frame):
    """_pulse_wind drops the other frame's scalar zeros: the same values as pulse_wind_accelerations."""
    f1, f2 = RNG.uniform(-4e5, 4e5, N), RNG.uniform(-4e5, 4e5, N)
    kw = {"A_x_lbf": f1, "A_z_lbf": f2} if frame == "local" else {"A_A_lbf": f1, "A_N_lbf": f2}
    for g, a in ((G, A), (_complex_rows(G, 1e-30), _complex_rows(A, 1e-30))):
        ref = pt.pulse_wind_accelerations(V, g, M, a, **kw)
        full = {"A_x_lbf": 0.0, "A_z_lbf": 0.0, "A_A_lbf": 0.0, "A_N_lbf": 0.0, **kw}
        got = pt._pulse_wind(V, g, M, a, full["A_x_lbf"], full["A_z_lbf"], full["A_A_lbf"], full["A_N_lbf"])
        for r, x in zip(ref, got):
            np.testing.assert_array_equal(x, r)


def test_shared_trigonometry_gives_the_same_perturbation():
    """perturbation_wind with the caller's (sin, cos) of gamma and alpha (the first-order integrand
    computes them once) equals the call that computes its own, bit for bit, real and complex step."""
    f1, f2 = RNG.uniform(-4e5, 4e5, N), RNG.uniform(-4e5, 4e5, N)
    for kw in ({}, {"A_x_lbf": f1, "A_z_lbf": f2}, {"A_A_lbf": f1, "A_N_lbf": f2}):
        for g, a in ((G, A), (_complex_rows(G, 1e-30), _complex_rows(A, 1e-30))):
            ref = pt.perturbation_wind(H, V, g, M, a, NE, D, **kw)
            got = pt.perturbation_wind(H, V, g, M, a, NE, D, trig=(np.sin(g), np.cos(g), np.sin(a), np.cos(a)), **kw)
            for r, x in zip(ref, got):
                np.testing.assert_array_equal(x, r)


def test_engines_at_a_float_equals_the_array_path():
    """engines_at on a Python float (the per-update path, no numpy) gives the array path's count: 10 before
    staging, 3 from staging on (a time exactly at staging is stage 2, ERRATA 7)."""
    d = VehicleData()
    ts = d.t_stage_s
    times = [35.0, ts - 1e-9, ts, ts + 1e-9, 369.6]
    got = [pt.engines_at(t, d) for t in times]
    assert got == [int(n) for n in pt.engines_at(np.array(times), d)] == [10, 10, 3, 3, 3]
    assert all(type(n) is int for n in got)
