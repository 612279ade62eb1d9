"""The 3-D rotating-Earth optimum (fmus/openloop/shooting3d.py, direct3d.py) against independent references.

* The 2-D optimum (fmus/openloop/shooting.py): with no Earth rate a launch from 28.5 deg N due
  east into 28.5 deg is the 2-D problem in that great circle.
* The optimal t_f's gradient: the initial costates lambda_lat, lambda_chi equal central
  differences of re-solved optimal final times.
* Pontryagin's minimum: the controls minimise H against a brute-force grid of (alpha, bank).
* A direct method with no costates (SLSQP on alpha and bank nodes) to 0.01 s in t_f.
* Re-flying the optimum through the 3-D RK4 plant (400 steps per stage) to the orbit.
"""
import math

import numpy as np
import pytest

from fmus.openloop import direct3d, openloop3d, shooting3d
from fmus.openloop.hamiltonian import Dynamics
from fmus.openloop.io import load_or_solve
from fmus.openloop.shooting import STATUS_OK, ShootingProblem
from fmus.openloop.shooting3d import Problem3D, solve_shooting_3d
from fmus.vehicle import model3d

EAST = Problem3D()  # 28.5 deg N, 80.6 deg W, due east, into 28.5 deg, rotating Earth
#: Another azimuth: heading 42.8 deg (the Earth-relative azimuth of a 51.6-deg orbit at orbital speed).
NORTH_EAST = Problem3D(chi0_rad=math.radians(42.8), incl_f_rad=math.radians(51.6))


@pytest.fixture(scope="session")
def optimum_2d(tmp_path_factory):
    res, _ = load_or_solve(ShootingProblem(), tmp_path_factory.getbasetemp() / "openloop_cache")
    assert res.status == STATUS_OK, res.message
    return res


@pytest.fixture(scope="session")
def east(optimum_2d, tmp_path_factory):
    # Solved once per session (from the 2-D embedding, or warm from the cache of another module).
    r, _ = openloop3d.solve_cached(EAST, optimum_2d, tmp_path_factory.getbasetemp() / "openloop_cache")
    assert r.success, r.message
    return r


def test_non_rotating_due_east_from_28_5_deg_is_the_2d_optimum(optimum_2d):
    r = solve_shooting_3d(EAST.replace(omega_rad_s=0.0), two_d=optimum_2d, sample=False)
    assert r.success, r.message
    assert r.t_f_s == pytest.approx(optimum_2d.t_f_s, abs=1e-6)
    np.testing.assert_allclose(r.lam0[[0, 2, 3]], optimum_2d.lam0, rtol=1e-6)
    assert abs(r.lam0[1]) < 1e-8 and abs(r.lam0[4]) < 1e-8  # no out-of-plane sensitivity


def test_rotating_due_east_converges_to_the_orbit_with_the_necessary_conditions(east):
    res = east.residuals
    assert abs(res["dh_ft"]) < 1e-5 and abs(res["dV_inertial_ft_s"]) < 1e-7
    assert abs(res["dgamma_inertial_deg"]) < 1e-9 and abs(res["dincl_deg"]) < 1e-9
    assert abs(res["dH"]) < 1e-11 and abs(res["transversality"]) < 1e-10
    assert np.all(east.H_alpha_alpha > 0)  # strengthened Legendre-Clebsch along the path
    assert east.H[-1] == pytest.approx(-1.0, abs=1e-9)
    # Earth rotation helps: faster (heavier) than the non-rotating optimum (369.58 s) by seconds.
    assert 355.0 < east.t_f_s < 368.0
    term = east.terminal()
    assert term["inclination_deg"] == pytest.approx(28.5, abs=1e-8)
    assert term["V_inertial_ft_s"] == pytest.approx(25770.0, abs=1e-6)


def _resolved_t_f(problem, start):
    r = solve_shooting_3d(problem, guess=(start.lam0, start.t_f_s), sample=False)
    assert r.success and r.start == "given", r.message
    return r.t_f_s


def test_initial_costates_are_the_gradient_of_the_optimal_final_time(east):
    # lambda(t0) = d t_f* / d y0 (H(t_f) = -1 normalisation): latitude and heading, by re-solving.
    # t_f*(lat0) is strongly curved here (due east from the latitude equal to the target inclination:
    # one-sided slopes 5.50 / 4.44 s/rad at +-1e-4 rad), so the latitude step is 1e-6 rad.
    d_lat, d_chi = 1e-6, 1e-3
    g_lat = (_resolved_t_f(EAST.replace(lat0_rad=EAST.lat0_rad + d_lat), east)
             - _resolved_t_f(EAST.replace(lat0_rad=EAST.lat0_rad - d_lat), east)) / (2 * d_lat)
    g_chi = (_resolved_t_f(EAST.replace(chi0_rad=EAST.chi0_rad + d_chi), east)
             - _resolved_t_f(EAST.replace(chi0_rad=EAST.chi0_rad - d_chi), east)) / (2 * d_chi)
    assert g_lat == pytest.approx(east.lam0[1], rel=1e-4)
    assert g_chi == pytest.approx(east.lam0[4], rel=2e-3, abs=1e-6)


def test_controls_minimise_the_hamiltonian_against_a_brute_force_grid(east):
    dyn = Dynamics(EAST.data, 1.0)
    for k in (50, 400, 900, 1500):
        t = east.t_s[k]
        seg = EAST.segments()[east.stage[k] - 1]
        y, lam = east.states[k, :5], east.costates[k]
        m = seg.mass_slug(t)
        a, b, _ = shooting3d.optimal_controls(y, lam, m, seg.n_engines, dyn)
        H0 = shooting3d.hamiltonian(y, lam, a, b, m, seg.n_engines, EAST.data, EAST.omega_rad_s)
        A, B = np.meshgrid(a + np.linspace(-0.05, 0.05, 41), b + np.linspace(-0.5, 0.5, 41))
        Hg = [shooting3d.hamiltonian(y, lam, ai, bi, m, seg.n_engines, EAST.data, EAST.omega_rad_s)
              for ai, bi in zip(A.ravel(), B.ravel())]
        assert H0 <= min(Hg) + 1e-12 * abs(H0)


def test_transversality_null_vector_is_orthogonal_to_the_constraint_gradients(east):
    y = east.states[-1, :5]
    M = shooting3d.orbit_jacobian(EAST, y)
    D = np.array(shooting3d.Options3D().state_scales)
    Ms = M * D
    n = np.array([(-1) ** k * np.linalg.det(np.delete(Ms, k, axis=1)) for k in range(5)])
    np.testing.assert_allclose(Ms @ n, 0.0, atol=1e-12 * np.linalg.norm(n) * np.abs(Ms).max())
    # and the costates at t_f lie in the span of the constraint gradients (lambda_f = nu psi_y)
    lam_f = east.costates[-1]
    nu, *_ = np.linalg.lstsq(M.T, lam_f, rcond=None)
    np.testing.assert_allclose(M.T @ nu, lam_f, rtol=1e-7, atol=1e-9 * np.abs(lam_f).max())


def test_direct_method_lands_on_the_shooting_optimum_within_0_01_s(east):
    # Start: the optimum's controls (folded to |bank| <= 90 deg), perturbed, and t_f + 1 s.
    def alpha0(t):
        return direct3d.fold_controls(east.alpha(t), east.bank(t))[0] + 0.01

    def bank0(t):
        return direct3d.fold_controls(east.alpha(t), east.bank(t))[1] + 0.05

    # 4 RK4 substeps per control interval (40 steps per stage): the 0.01 s claim holds on that grid with the
    # same margin as on 8 substeps (t_f +0.000429 s against +0.000426 s, h -0.013 ft against -0.016 ft,
    # measured), at 57 % of the cost.
    d = direct3d.solve_direct_3d(EAST, alpha0, bank0, east.t_f_s + 1.0,
                                 direct3d.Direct3DOptions(intervals_per_stage=10, substeps=4, maxiter=80))
    # Measured: +0.0004 s after 80 SLSQP iterations (SLSQP stops on its iteration limit at ftol 1e-14).
    assert -1e-3 < d.t_f_s - east.t_f_s < 0.01
    assert abs(d.residuals["dh_ft"]) < 0.1 and abs(d.residuals["dV_inertial_ft_s"]) < 0.01
    assert abs(d.residuals["dincl_deg"]) < 1e-5 and abs(d.residuals["dgamma_inertial_deg"]) < 1e-4


def test_optimum_re_flown_through_the_rk4_plant_reaches_the_orbit(east):
    f = shooting3d.fly_open_loop(east)
    assert f["cutoff"]
    # Measured: t_f +9e-6 s, h +0.59 ft, gamma_I +1.7e-5 deg, inclination -2e-6 deg.
    assert f["t_f_s"] == pytest.approx(east.t_f_s, abs=1e-3)
    assert abs(f["dh_ft"]) < 2.0 and abs(f["dgamma_inertial_deg"]) < 1e-3 and abs(f["dincl_deg"]) < 1e-4
    assert abs(f["dV_inertial_ft_s"]) < 1e-6


def test_another_azimuth_into_51_6_deg_and_the_payload_of_earth_rotation(east, optimum_2d):
    r = solve_shooting_3d(NORTH_EAST, two_d=optimum_2d, sample=False)
    assert r.success, r.message
    assert abs(r.residuals["dincl_deg"]) < 1e-9
    # Earth rotation buys payload, most of it due east: non-rotating < 51.6 deg < due east.
    assert optimum_2d.weight_f_lb < r.weight_f_lb < east.weight_f_lb
    # Order of magnitude (rocket equation at the end of the burn): the eastward surface speed
    # omega r_e cos(lat) = 1,341 ft/s saved costs W_f / (I_sp g_s) lb per ft/s.
    v_surface = model3d.EARTH_RATE_RAD_S * EAST.data.r_e_ft * math.cos(EAST.lat0_rad)
    assert v_surface == pytest.approx(1341.0, abs=1.0)
    expected = east.weight_f_lb / (EAST.data.isp_s * EAST.data.g_s_ft_s2) * v_surface
    gain_east = east.weight_f_lb - optimum_2d.weight_f_lb
    assert 0.8 < gain_east / expected < 1.2
