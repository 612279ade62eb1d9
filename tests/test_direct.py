"""The direct (SLSQP) method lands on the shooting optimum within its discretisation error and never beats it.

Reference: the shooting optimum of fmus.openloop.shooting (an indirect
method: costates, H_alpha = 0), against a method with no costates at all
(node-parameterised alpha, RK4, SLSQP with terminal equalities). Also the
direct method's own convergence in the number of control intervals (the loss
of a piecewise-linear control is O(dt^4): second order in the O(dt^2)
control error), and an independent DOP853 integration of its RK4 solution.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.openloop.direct import DirectOptions, simulate, solve_direct
from fmus.openloop.io import load_or_solve
from fmus.openloop.shooting import STATUS_OK, ShootingProblem
from fmus.vehicle import model

P = ShootingProblem()
#: 120 RK4 steps per stage for the main comparison.
OPT20 = DirectOptions(intervals_per_stage=20, substeps=6, ftol=1e-12)
OPT10 = DirectOptions(intervals_per_stage=10, substeps=6, ftol=1e-12)  # 60 RK4 steps per stage (RK4 error ~5e-7 s)


@pytest.fixture(scope="session")
def shooting_optimum(tmp_path_factory):
    res, _ = load_or_solve(P, tmp_path_factory.getbasetemp() / "openloop_cache")
    assert res.status == STATUS_OK, res.message
    return res


@pytest.fixture(scope="module")
def direct20(shooting_optimum):
    r = solve_direct(P, shooting_optimum.alpha, shooting_optimum.t_f_s, OPT20)
    assert r.status == STATUS_OK, r.message
    return r


@pytest.fixture(scope="module")
def direct10(shooting_optimum):
    """The direct solution on 10 intervals per stage from the shooting optimum (shared: the convergence
    order and the perturbed start)."""
    r = solve_direct(P, shooting_optimum.alpha, shooting_optimum.t_f_s, OPT10)
    assert r.status == STATUS_OK, r.message
    return r


def _exact_terminal_state(direct_result):
    """The direct solution's control flown by DOP853 (node interval by node interval: alpha has kinks there)."""
    d = P.data

    def rhs(t, x, n):
        hd, Vd, gd, _, md = model.equations_of_motion(x[0], x[1], x[2], x[3], float(direct_result.alpha(t)), n, d)
        return np.array([hd, Vd, gd, md])

    x = np.array([P.h0_ft, P.V0_ft_s, P.gamma0_rad, model.mass_from_weight_slug(P.weight0_lb, d)])
    for nt, n in zip(direct_result.node_times_s, (10, 3)):
        for a, b in zip(nt[:-1], nt[1:]):
            sol = solve_ivp(rhs, (a, b), x, method="DOP853", rtol=1e-12, atol=1e-9, args=(n,))
            assert sol.success
            x = sol.y[:, -1].copy()
        if n == 10:
            x[3] -= d.staging_drop_mass_slug
    return x


def test_direct_lands_on_the_shooting_optimum_and_does_not_beat_it(direct20, shooting_optimum):
    r, s = direct20, shooting_optimum
    assert sum(len(a) for a in r.alpha_nodes_rad) >= 40
    assert abs(r.residuals["dh_ft"]) < 1e-3 and abs(r.residuals["dV_ft_s"]) < 1e-5
    assert abs(r.residuals["dgamma_deg"]) < 1e-8
    loss = r.t_f_s - s.t_f_s
    # The RK4 error (120 steps per stage) as a time, to first order: the terminal miss dx of an exact
    # integration of the same control, times lambda(t_f) = d t_go / d x (the shooting costates at t_f).
    x = _exact_terminal_state(r)
    dx = x[:3] - P.y_target
    rk4_err_s = abs(float(s.costates[-1] @ dx))
    assert rk4_err_s < 1e-7                   # 3e-8 s measured (= the t_f change from 6 to 12 substeps)
    assert loss > -rk4_err_s - 1e-9          # never beats the optimum
    assert loss < 1e-5                        # and lands on it (1.2e-6 s measured)
    assert r.weight_f_lb <= s.weight_f_lb + 4047.3 * (rk4_err_s + 1e-9)
    # The control itself: within 0.05 deg of the shooting alpha at the nodes.
    for nt, a in zip(r.node_times_s, r.alpha_nodes_rad):
        inner = nt[1:-1]
        assert np.degrees(np.max(np.abs(a[1:-1] - s.alpha(inner)))) < 0.05


def test_direct_loss_is_fourth_order_in_the_control_interval(direct20, direct10, shooting_optimum):
    loss10 = direct10.t_f_s - shooting_optimum.t_f_s
    loss20 = direct20.t_f_s - shooting_optimum.t_f_s
    assert loss10 > loss20 > 0
    assert 8.0 < loss10 / loss20 < 32.0       # 2^4 = 16 (16.4 measured)


def test_direct_moves_to_the_optimum_from_a_perturbed_start(direct10, shooting_optimum):
    # On the 10-interval grid (the same problem, 40 % cheaper than 20 intervals): the claim is that SLSQP
    # from a start 2 deg and 3 s off converges to the solution it reaches from the optimum (88 iterations,
    # t_f within 2e-11 s, alpha within 1e-4 deg measured on both grids).
    s = shooting_optimum
    start = lambda t: s.alpha(t) + math.radians(2.0) * np.sin(np.asarray(t) / 30.0)  # noqa: E731
    r = solve_direct(P, start, s.t_f_s + 3.0, OPT10)
    assert r.status == STATUS_OK, r.message
    assert r.iterations > 20
    assert r.t_f_s == pytest.approx(direct10.t_f_s, abs=1e-7)
    for a, b in zip(r.alpha_nodes_rad, direct10.alpha_nodes_rad):
        np.testing.assert_allclose(a, b, atol=math.radians(1e-3))


def test_batched_complex_step_rk4_matches_the_real_one():
    nodes = [np.radians(np.linspace(6.0, 3.0, 5)), np.radians(np.linspace(2.0, -1.0, 5))]
    base = simulate(P, nodes, 369.0, 4)
    eps = 1e-30
    dn = [n.astype(complex) for n in nodes]
    dn[1][2] += 1j * eps
    pert = simulate(P, dn, 369.0 + 0j, 4)
    for i in range(3):
        assert np.real(pert[i]) == pytest.approx(float(base[i]), rel=1e-14)
    # complex-step derivative against a central difference
    d = 1e-6
    up = [n.copy() for n in nodes]
    dw = [n.copy() for n in nodes]
    up[1][2] += d
    dw[1][2] -= d
    fd = (np.array(simulate(P, up, 369.0, 4)) - np.array(simulate(P, dw, 369.0, 4))) / (2 * d)
    np.testing.assert_allclose(np.imag(pert) / eps, fd, rtol=1e-6)
