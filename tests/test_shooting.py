"""The shooting optimum of the full problem (fmus.openloop.shooting) against independent references.

References: finite differences of H in alpha (necessary conditions), the
plant (model.equations_of_motion with the staging drop) flown by solve_ivp
with the optimal alpha(t), finite differences of the re-solved optimal final
time (the costates are its gradient), Table 7.1's shooting row and Table
8.1's shooting multipliers (converted as ERRATA 4 says) and ERRATA 3's
independent solution.
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from fmus.openloop import hamiltonian as ham
from fmus.openloop.hamiltonian import Dynamics
from fmus.openloop.io import load_or_solve
from fmus.openloop.shooting import (STATUS_FAILED, STATUS_OK, ShootingGuess, ShootingOptions, ShootingProblem,
                                    solve_shooting)
from fmus.vehicle import model

P = ShootingProblem()
SIGMA_T2 = P.data.mass_flow_slug_s(2)  # 125.79 slug/s: P_x = sigma T_vac,2 dt_f/dx (ERRATA 4)


@pytest.fixture(scope="session")
def default_solution(tmp_path_factory):
    """The default case, solved once per session (cached as JSON + NPZ under the session's base temp)."""
    res, _ = load_or_solve(P, tmp_path_factory.getbasetemp() / "openloop_cache")
    assert res.status == STATUS_OK, res.message
    return res


def _H(y, lam, a, m, n, dyn=Dynamics()):
    return float(ham.hamiltonian(y, lam, a, m, n, dyn))


def test_necessary_conditions_H_alpha_zero_and_legendre_clebsch(default_solution):
    r = default_solution
    segs = {s.stage: s for s in P.segments()}
    worst_ratio, min_haa = 0.0, math.inf
    for k in range(0, r.t_s.size, 8):
        seg = segs[int(r.stage[k])]
        y, lam, a, t = r.states[k], r.costates[k], r.alpha_rad[k], r.t_s[k]
        m = seg.mass_slug(t)
        f = ham.state_rates(y, a, m, seg.n_engines, Dynamics())
        terms = np.abs(lam * f).sum()  # size of the terms of H
        d = 1e-5
        Ha = (_H(y, lam, a + d, m, seg.n_engines) - _H(y, lam, a - d, m, seg.n_engines)) / (2 * d)
        d2 = 1e-3
        Haa = (_H(y, lam, a + d2, m, seg.n_engines) - 2 * _H(y, lam, a, m, seg.n_engines)
               + _H(y, lam, a - d2, m, seg.n_engines)) / d2 ** 2
        worst_ratio = max(worst_ratio, abs(Ha) / terms)
        min_haa = min(min_haa, Haa / terms)
    # Finite-difference H_alpha is at its rounding level (~1e-11 of the terms of H).
    assert worst_ratio < 1e-9
    assert min_haa > 0.01
    # The solver's own samples: |H_alpha| at rounding level, H_alpha_alpha > 0 everywhere.
    assert np.max(np.abs(r.H_alpha)) < 1e-12
    assert np.all(r.H_alpha_alpha > 0)


def test_terminal_conditions_and_transversality_H_tf_minus_one(default_solution):
    r = default_solution
    res = r.residuals
    assert abs(res["dh_ft"]) < 1e-4
    assert abs(res["dV_ft_s"]) < 1e-6
    assert abs(res["dgamma_deg"]) < 1e-8
    assert abs(res["dH"]) < 1e-9
    # Independently of the solver's bookkeeping: H at the last sample, alpha by a scalar minimiser.
    from scipy.optimize import minimize_scalar
    seg = P.segments()[-1]
    y, lam = r.states[-1], r.costates[-1]
    m = seg.mass_slug(r.t_s[-1])
    a = minimize_scalar(lambda a: _H(y, lam, a, m, seg.n_engines), bounds=(-0.3, 0.3), method="bounded",
                        options=dict(xatol=1e-10)).x
    assert _H(y, lam, a, m, seg.n_engines) == pytest.approx(-1.0, abs=1e-9)
    assert r.t_s[-1] == r.t_f_s


def test_plant_flown_by_solve_ivp_with_the_optimal_alpha_reaches_the_targets(default_solution):
    """States only, mass integrated as a state with the staging drop: no costates involved."""
    r, d = default_solution, P.data

    def rhs(t, x, n):
        return np.array(model.equations_of_motion(x[0], x[1], x[2], x[4], float(r.alpha(t)), n, d)[:5])

    x = np.array([P.h0_ft, P.V0_ft_s, P.gamma0_rad, 0.0, model.mass_from_weight_slug(P.weight0_lb, d)])
    for (a, b, n) in ((P.t0_s, d.t_stage_s, 10), (d.t_stage_s, r.t_f_s, 3)):
        sol = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-12, atol=1e-9, args=(n,))
        assert sol.success
        x = sol.y[:, -1].copy()
        if n == 10:
            x[4] -= d.staging_drop_mass_slug
    # Errors of alpha's cubic-spline interpolation (801 samples per arc), not of the optimum.
    assert x[0] - P.h_f_ft == pytest.approx(0.0, abs=0.05)
    assert x[1] - P.V_f_ft_s == pytest.approx(0.0, abs=1e-3)
    assert math.degrees(x[2] - P.gamma_f_rad) == pytest.approx(0.0, abs=1e-6)
    assert model.weight_lb(x[4], d) == pytest.approx(r.weight_f_lb, abs=1e-3)


def test_initial_costates_are_the_gradient_of_the_optimal_final_time(default_solution):
    """lambda(t0) = d t_f* / d (h0, V0, gamma0): central differences of re-solved optima, to 5 digits."""
    r = default_solution
    steps = (("h0_ft", 20.0), ("V0_ft_s", 0.5), ("gamma0_rad", math.radians(0.05)))
    for i, (name, d) in enumerate(steps):
        tf = []
        for sgn in (1, -1):
            q = P.replace(**{name: getattr(P, name) + sgn * d})
            rq = solve_shooting(q, r.guess, sample=False)
            assert rq.status == STATUS_OK, rq.message
            tf.append(rq.t_f_s)
        grad = (tf[0] - tf[1]) / (2 * d)
        assert r.lam0[i] == pytest.approx(grad, rel=1e-5), name


def test_table_7_1_shooting_row(default_solution):
    """Table 7.1: 369.57 s, 330,678 lb; ERRATA 3's independent solution: 369.58 s, 330,645 lb.

    The table's 0.01-s rounding, the unknown reference area S (ERRATA 3) and
    its post-staging weight (1,205,010 lb vs our 1,205,012.6 lb) allow
    0.015 s and (4047 lb/s x 0.015 s + 3 lb) ~ 65 lb against the table.
    """
    r = default_solution
    assert r.t_f_s == pytest.approx(369.57, abs=0.015)
    assert r.weight_f_lb == pytest.approx(330678.0, abs=65.0)
    assert r.t_f_s == pytest.approx(369.58, abs=0.005)
    assert r.weight_f_lb == pytest.approx(330645.0, abs=5.0)
    # The weight follows from t_f through the known mass law (ERRATA 2).
    assert r.weight_f_lb == pytest.approx(1205012.6 - P.data.weight_flow_lb_s(2) * (r.t_f_s - 153.54), abs=0.1)


def test_table_8_1_shooting_multipliers_at_t0_errata_4(default_solution):
    """Table 8.1 shooting at T0 = 35 s: P_V = -1.2752, P_gamma = -139.48 (ERRATA 3: -1.2754, -139.50)."""
    P_V, P_g = default_solution.lam0[1] * SIGMA_T2, default_solution.lam0[2] * SIGMA_T2
    assert SIGMA_T2 == pytest.approx(125.79, abs=0.005)
    assert P_V == pytest.approx(-1.2752, rel=5e-4)
    assert P_g == pytest.approx(-139.48, rel=5e-4)
    assert P_V == pytest.approx(-1.2754, rel=1e-4)
    assert P_g == pytest.approx(-139.50, rel=1e-4)


def test_table_8_1_shooting_multipliers_at_staging(default_solution):
    """Table 8.1 shooting at T0 = 153.54 s: P_V = -0.8151, P_gamma = -860.63 (costates continuous, 4.44)."""
    r = default_solution
    before = r.costates_at(P.data.t_stage_s - 1e-9) * SIGMA_T2
    after = r.costates_at(P.data.t_stage_s + 1e-9) * SIGMA_T2
    np.testing.assert_allclose(before, after, rtol=1e-7)
    assert after[1] == pytest.approx(-0.8151, rel=2e-4)
    assert after[2] == pytest.approx(-860.63, rel=2e-4)


def test_alpha_interpolant_mean_is_its_exact_integral_and_matches_the_minimiser(default_solution):
    r = default_solution
    for a, b in ((35.0, 35.3), (153.3, 153.8), (200.0, 260.0), (369.0, 371.0)):
        ref = quad(lambda t: float(r.alpha(t)), a, b, points=[153.54], epsabs=1e-13, limit=200)[0] / (b - a)
        assert r.alpha_mean(a, b) == pytest.approx(ref, abs=1e-10)
    # alpha(t) between samples agrees with the minimiser at the interpolated states and costates.
    segs = {s.stage: s for s in P.segments()}
    for t in (40.123, 120.77, 153.0, 154.2, 250.5, 369.2):
        seg = segs[1 if t < P.data.t_stage_s else 2]
        a = ham.optimal_alpha(r.states_at(t), r.costates_at(t), seg.mass_slug(t), seg.n_engines, Dynamics())
        assert float(r.alpha(t)) == pytest.approx(a.alpha_rad, abs=1e-8)


def test_s0_shooting_reproduces_the_zeroth_order_closed_form_of_guidance_bvp():
    """At s = 0 the shooting problem IS the zeroth-order problem: from a linear-tangent start (no closed
    form involved) it must land on fmus.guidance.bvp's closed-form solution, along the whole path."""
    from fmus.openloop.shooting import integrate_extremal, own_zeroth_order_start, zeroth_order_solution
    g, nfev, it, path = own_zeroth_order_start(P)
    assert g is not None and it > 3, path
    cf = zeroth_order_solution(P)
    assert cf.converged, cf.message
    assert g.t_f_s == pytest.approx(cf.t_f_s, abs=1e-8)
    ext = integrate_extremal(P, g.lam0, g.t_f_s, Dynamics(P.data, 0.0), dense=True)
    assert ext.ok
    for sol in ext.solutions:
        t = np.linspace(sol.t[0], sol.t[-1], 9)[1:-1]
        x = sol.sol(t)
        ref = cf.evaluate(t)
        np.testing.assert_allclose(x[0], ref.h_ft, rtol=1e-9, atol=1e-5)
        np.testing.assert_allclose(x[1], ref.V_ft_s, rtol=1e-10)
        np.testing.assert_allclose(x[2], ref.gamma_rad, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(x[3], ref.lambda_h, rtol=1e-8)
        np.testing.assert_allclose(x[4], ref.lambda_V, rtol=1e-8)
        np.testing.assert_allclose(x[5], ref.lambda_gamma, rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize("name, change", [
    ("V0-3%,gamma0+2deg", dict(V0_ft_s=660.0 * 0.97, gamma0_rad=math.radians(60.0))),
    ("h0+1500ft,S-20%", dict(h0_ft=9406.0 + 1500.0, data=P.data.replace(s_ref_ft2=1413.7 * 0.8))),
])
def test_cold_start_from_zeroth_order_converges_on_perturbed_cases(name, change):
    q = P.replace(**change)
    r = solve_shooting(q, sample=False)
    assert r.status == STATUS_OK, (name, r.message, r.path)
    assert abs(r.residuals["dV_ft_s"]) < 1e-6 and abs(r.residuals["dH"]) < 1e-9
    assert r.iterations > 0 and r.nfev > 0 and r.wall_time_s > 0


def test_coarse_phase_leads_the_cold_start_to_the_optimum_of_the_loose_and_full_phases(default_solution):
    """Two routes to the same optimum: with the coarse phase (default) and without it (coarse_rtol=None)."""
    coarse = [p for p in default_solution.path if p["message"].startswith("coarse phase")]
    assert coarse and coarse[0]["converged"], default_solution.path
    plain = solve_shooting(P, options=ShootingOptions(coarse_rtol=None), sample=False)
    assert plain.status == STATUS_OK, plain.message
    assert not any(p["message"].startswith("coarse phase") for p in plain.path)
    assert abs(float(default_solution.t_f_s) - float(plain.t_f_s)) < 1e-8
    np.testing.assert_allclose(default_solution.lam0, plain.lam0, rtol=1e-8)
    assert default_solution.nfev < plain.nfev  # the coarse iterations are the cheap ones


def test_failures_end_with_a_status_and_a_message():
    bad = solve_shooting(P.replace(weight0_lb=-1.0))
    assert bad.status == STATUS_FAILED and "weight0_lb" in bad.message
    bad = solve_shooting(P.replace(h_f_ft=5000.0))
    assert bad.status == STATUS_FAILED and "h_f_ft" in bad.message
    # Newton out of iterations (budget 2, no continuation): status 2, a message, the last iterate.
    r = solve_shooting(P.replace(V_f_ft_s=31000.0), guess=ShootingGuess((-1.6e-4, -1e-2, -1.1), 369.0),
                       options=ShootingOptions(max_iter=2, continuation=False))
    assert r.status == STATUS_FAILED and not r.success
    assert r.message.startswith("shooting failed") and "iterations" in r.message
    assert r.path and np.all(np.isfinite(r.lam0)) and r.residual_norm > 0
    # A start beyond the zero-mass time: the integration refuses, the solve reports it.
    r = solve_shooting(P, guess=ShootingGuess((-1.6e-4, -1e-2, -1.1), 500.0),
                       options=ShootingOptions(continuation=False))
    assert r.status == STATUS_FAILED and "zero-mass" in r.message
    # Not enough mass to survive the staging drop: refused before any integration.
    bad = solve_shooting(P.replace(weight0_lb=1.7e6))
    assert bad.status == STATUS_FAILED and "weight0_lb" in bad.message and "stage 2" in bad.message
    # No start at all (closed form and own s = 0 solve both fail): status 2, NaN answer, the path of attempts.
    from fmus.openloop.shooting import own_zeroth_order_start
    g, _, it, path = own_zeroth_order_start(P, ShootingOptions(max_iter=1))
    assert g is None and it == 1 and not path[-1]["converged"] and "iterations" in path[-1]["message"]


def test_report_defect_table_7_1_optimum_burns_past_the_core_propellant_of_table_3_1(default_solution):
    """Not in ERRATA.md: the three core engines burn core propellant from lift-off (section 3.4: the booster's
    1,449,980 lb feed only its 7 engines), 4,047.28 lb/s, so Table 3.1's 1,479,180 lb of core propellant
    last 365.47 s; the optimum cuts off at 369.57 s (Table 7.1), 16,600 lb later, below the core's
    inert + payload + margin + fairing weight. Decision: as the report, no propellant limit (mass is a
    known function of time); the final weights of Table 7.1 require it."""
    core_burnout_s = 1479180.0 / P.data.weight_flow_lb_s(2)
    dry_and_payload_lb = 176130.0 + 120000.0 + 12000.0 + 39120.0
    assert core_burnout_s == pytest.approx(365.475, abs=1e-3)
    assert 330678.0 < dry_and_payload_lb and 369.57 > core_burnout_s            # the report itself
    assert default_solution.t_f_s > core_burnout_s                                # and our optimum
    assert dry_and_payload_lb - default_solution.weight_f_lb == pytest.approx(16605.0, abs=10.0)
