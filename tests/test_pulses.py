"""Pulse schedule and averaging (Eq. 6.6 with ERRATA 9) against hand quadrature and limits."""
import math

import numpy as np
import pytest

from fmus.guidance.perturbation import aerodynamic_force_components
from fmus.guidance.pulses import PulseSchedule, average_pulses, default_edges, tail_nodes
from fmus.vehicle.model import VehicleData

D = VehicleData()


def smooth_path(t):
    t = np.asarray(t, dtype=float)
    return {"h_ft": 9406.0 + 40.0 * (t - 35.0) ** 2, "V_ft_s": 660.0 + 60.0 * (t - 35.0),
            "gamma_rad": np.radians(58.0) - 0.004 * (t - 35.0), "alpha_rad": 0.2 * np.sin(0.03 * t)}


def test_eq_6_6_average_against_a_dense_trapezoid_rule_errata_9():
    edges = (35.0, 90.0, 153.54)
    ps = average_pulses(smooth_path, edges, D, "local", n_nodes=48)
    for i, (a, b) in enumerate(zip(edges[:-1], edges[1:])):
        t = np.linspace(a, b, 400001)
        p = smooth_path(t)
        f = aerodynamic_force_components(p["h_ft"], p["V_ft_s"], p["gamma_rad"], p["alpha_rad"], D)
        for key, got in (("A_x_lbf", ps.A1_lbf[i]), ("A_z_lbf", ps.A2_lbf[i])):
            ref = np.trapezoid(f[key], t) / (b - a)  # 1/(t_{i+1} - t_i): ERRATA 9
            assert got == pytest.approx(ref, rel=1e-8)
    # Drag dominates in x: the averaged horizontal force opposes the motion (would flip sign
    # with the report's 1/(t_i - t_{i+1})).
    assert all(a < 0.0 for a in ps.A1_lbf)


def test_body_average_of_a_constant_state_is_the_force_there():
    def const(t):
        t = np.asarray(t, dtype=float)
        return {k: np.full_like(t, v) for k, v in
                dict(h_ft=3e4, V_ft_s=2000.0, gamma_rad=0.5, alpha_rad=0.1).items()}
    ps = average_pulses(const, (35.0, 153.54), D, "body", n_nodes=8)
    f = aerodynamic_force_components(3e4, 2000.0, 0.5, 0.1, D)
    assert ps.A1_lbf[0] == pytest.approx(float(f["A_A_lbf"]), rel=1e-12)
    assert ps.A2_lbf[0] == pytest.approx(float(f["A_N_lbf"]), rel=1e-12)
    # Body components of (L, D): |A| = sqrt(L^2 + D^2)
    assert math.hypot(ps.A1_lbf[0], ps.A2_lbf[0]) == pytest.approx(
        math.hypot(float(f["L_lbf"]), float(f["D_lbf"])), rel=1e-12)


def test_tail_nodes_integrate_every_tail_exactly_for_polynomials_per_arc():
    """pulses.tail_nodes: for each start time t_k, the nodes of the segments from t_k on integrate over
    [t_k, t_f] exactly (to round-off) a function that is a polynomial of degree 2n - 1 on each arc and
    jumps at the arc boundary (closed-form integral); no segment crosses an arc boundary."""
    from types import SimpleNamespace

    arcs = [SimpleNamespace(t_start_s=35.0, t_end_s=153.54), SimpleNamespace(t_start_s=153.54, t_end_s=370.0)]
    t_k = np.array([40.0, 90.0, 150.0, 160.0, 300.0])
    n = 3
    t, w, seg = tail_nodes(arcs, t_k, n)
    assert t.size == w.size == seg.size == n * 6  # breakpoints 40, 90, 150, 153.54, 160, 300, 370
    assert np.all(np.diff(t) > 0.0) and not np.any((seg < 153.54) & (t > 153.54))

    def f(x):  # degree 5 on each arc, a jump at staging
        return np.where(x < 153.54, 1e-9 * (x - 35.0) ** 5 - 2.0 * x, 3.0 + 1e-9 * (x - 200.0) ** 5)

    def F1(x):  # the antiderivatives on the first and the second arc
        return 1e-9 * (x - 35.0) ** 6 / 6.0 - x * x

    def F2(x):
        return 3.0 * x + 1e-9 * (x - 200.0) ** 6 / 6.0

    for tk in t_k:
        sel = seg >= tk
        exact = (F1(153.54) - F1(tk) + F2(370.0) - F2(153.54)) if tk < 153.54 else F2(370.0) - F2(tk)
        assert abs(float(np.sum(w[sel] * f(t[sel]))) - exact) <= 1e-12 * (1.0 + abs(exact))


def test_default_edges_one_pulse_per_remaining_stage():
    assert default_edges(35.0, 369.6, D) == (35.0, D.t_stage_s, 369.6)
    assert default_edges(200.0, 369.6, D) == (200.0, 369.6)
    e = default_edges(35.0, 369.6, D, pulses_per_stage=2)
    assert e == pytest.approx((35.0, (35.0 + D.t_stage_s) / 2, D.t_stage_s,
                               (D.t_stage_s + 369.6) / 2, 369.6))
    with pytest.raises(ValueError, match="pulses_per_stage"):
        default_edges(35.0, 369.6, D, pulses_per_stage=0)


def test_schedule_lookup_and_validation():
    ps = PulseSchedule("local", (35.0, 153.54, 369.6), (-1e6, -4e3), (-7e5, -3e3))
    a1, a2 = ps.values(np.array([0.0, 35.0, 100.0, 153.54, 300.0, 400.0]))
    np.testing.assert_array_equal(a1, [-1e6, -1e6, -1e6, -4e3, -4e3, -4e3])
    assert ps.kwargs(100.0)["A_z_lbf"] == -7e5
    assert ps.breakpoints(35.0, 369.6) == [153.54]
    with pytest.raises(ValueError, match="frame"):
        PulseSchedule("wind", (0.0, 1.0), (0.0,), (0.0,))
    with pytest.raises(ValueError, match="increasing"):
        PulseSchedule("local", (1.0, 0.0), (0.0,), (0.0,))
    with pytest.raises(ValueError, match="2 values"):
        PulseSchedule("body", (0.0, 1.0, 2.0), (0.0,), (0.0,))


# ----------------------------------------------------------------------
# The zeroth-order problem with pulses: closed form vs numerical integration, chapter 5 vs chapter 8

from fmus.guidance import bvp  # noqa: E402
from fmus.guidance import chapter8 as c8  # noqa: E402
from fmus.guidance import first_order as fo  # noqa: E402
from fmus.guidance.pulses import solve_with_body_pulses, solve_with_pulses  # noqa: E402

STATE = bvp.BVPState(35.0, 9406.0, 660.0, math.radians(58.0), 3021107.44 / 32.174)
TARGETS = (486080.0, 25770.0, 0.0)


@pytest.fixture(scope="module")
def vacuum():
    r = bvp.solve(STATE, bvp.Targets(), D)
    assert r.converged, r.message
    return r


@pytest.mark.parametrize("frame", ["local", "body"])
def test_pulse_bvp_closed_form_against_numerical_integration(vacuum, frame):
    """Eqs. (6.10)/(6.17): the closed-form solution's constants, integrated numerically with the
    pulse forces (chapter 8's integrator, body pitch law 6.16), land on the targets with H(t_f) = -1."""
    solver = solve_with_pulses if frame == "local" else solve_with_body_pulses
    sol, ps = solver(STATE, bvp.Targets(), D, vacuum)
    assert sol.converged, sol.message
    assert ps.frame == frame and ps.n_intervals == 2
    r8 = c8.first_order_multipliers_ch8(c8.constants_from_bvp(sol), D, pulses=ps, targets=TARGETS)
    assert np.all(np.abs(r8.terminal_state_error) < np.array([1e-4, 1e-4, 1e-2]))
    assert r8.H0_tf == pytest.approx(-1.0, abs=1e-9)


@pytest.mark.parametrize("frame", ["local", "body"])
def test_pulse_first_order_chapter5_against_chapter8(vacuum, frame):
    """First-order multipliers with pulses (6.13, 6.19) from the HJB quadratures and from the
    Euler-Lagrange expansion agree to 6 digits; the final-time change too."""
    solver = solve_with_pulses if frame == "local" else solve_with_body_pulses
    sol, ps = solver(STATE, bvp.Targets(), D, vacuum)
    r5 = fo.first_order_from_bvp(sol, D, pulses=ps)
    r8 = c8.first_order_multipliers_ch8(c8.constants_from_bvp(sol), D, pulses=ps)
    assert r5.lambda_V == pytest.approx(r8.lambda_V, rel=1e-6)
    assert r5.lambda_gamma == pytest.approx(r8.lambda_gamma, rel=1e-6)
    assert r5.P1_s == pytest.approx(r8.tau_1f_s, rel=1e-7)


def test_one_pulse_schedule_type_for_the_arcs_and_the_averages():
    """Issue 10: one pulse-schedule type. The zeroth-order form (boundaries, ax, az) is the same type
    as the averaging's (frame, edges, A1, A2), and both give the same arcs."""
    from fmus.guidance import pulse_schedule, zeroth_order
    from fmus.guidance.pulses import to_bvp_pulses

    assert zeroth_order.PulseSchedule is PulseSchedule is pulse_schedule.PulseSchedule
    legacy = zeroth_order.PulseSchedule((153.54,), (-1e5, -4e3), (6e4, 2e3))
    edges = PulseSchedule("local", (35.0, 153.54, 369.6), (-1e5, -4e3), (6e4, 2e3))
    assert legacy == PulseSchedule.local((153.54,), (-1e5, -4e3), (6e4, 2e3))
    assert legacy.boundaries_s == edges.boundaries_s == (153.54,) and legacy.ax_lbf == edges.A1_lbf
    t = np.array([0.0, 100.0, 153.54, 200.0, 500.0])
    for a, b in zip(legacy.forces_lbf(t), edges.forces_lbf(t)):
        np.testing.assert_array_equal(a, b)
    m0 = 3021107.44 / D.g_s_ft_s2
    assert zeroth_order.make_arcs(35.0, m0, 369.6, D, legacy) == zeroth_order.make_arcs(35.0, m0, 369.6, D,
                                                                                       to_bvp_pulses(edges))
    body = PulseSchedule("body", (35.0, 369.6), (1.0,), (2.0,))
    with pytest.raises(ValueError, match="local-horizon"):
        zeroth_order.make_arcs(35.0, m0, 369.6, D, body)
    with pytest.raises(ValueError, match="local-horizon"):
        body.forces_lbf(100.0)
