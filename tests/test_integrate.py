"""RK4 plant integrator (fmus.vehicle.integrate) against independent references.

References: scipy's DOP853 (rtol 1e-11) on the same piecewise-constant alpha
schedule, split at the same events (tests/conftest.py: ivp_reference); the
closed-form mass (3.28) with the staging drop (model.mass_slug).

RK4 error bound used throughout (derived, not fitted to the code's output):
the global error of RK4 with step h on a smooth problem is e_h = C h^4 + O(h^5)
(alpha is constant within a step, so each step's ODE is smooth). Then
y_h - y_{h/2} = e_h - e_{h/2} = (15/16) e_h, so e_h = (16/15)(y_h - y_{h/2})
to leading order (Richardson). The bound asserted on |y_h - y_ref| is

    1.5 * (16/15) * |y_h - y_{h/2}|  +  10 * 1e-11 * |y_ref|  +  1e-12 * scale

(a 50% margin on the Richardson estimate, plus ten times the reference's
relative tolerance, plus round-off), and the step-halving ratio e_h / e_{h/2}
must lie in [12, 20] (16 +- 25%). Measured on the test grid (0.300 s steps in
stage 1, 0.542 s in stage 2): |e_h| = 2.6e-5 ft in h and 1.7e-7 ft/s in V at
150 s, 1.7e-4 ft and 5.4e-7 ft/s at 300 s; ratios 15.9-16.0.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fmus.vehicle import integrate, model
from fmus.vehicle.integrate import PlantState, advance, initial_state, step
from fmus.vehicle.model import VehicleData
from tests.conftest import ivp_reference

D = VehicleData()
V_CUT = 25770.0  # ft/s, the report's V_f (chapter 7)
#: Per-component scale for the round-off term of the bound (h ft, V ft/s, gamma, theta rad, m slug).
SCALE = np.array([1e6, 3e4, 1.0, 1.0, 1e5])


def rk4_run(y0, grid, alphas_rad, data=D, substeps=1, **kw):
    """Fly advance() on ``grid`` (communication points) from y0; return (states array, last PlantState)."""
    s = initial_state(grid[0], y0[0], y0[1], y0[2], y0[3], y0[4], data)
    out = [s.y()]
    for a, b, alpha in zip(grid[:-1], grid[1:], alphas_rad):
        s = advance(replace(s, t_s=float(a)), float(b - a), float(alpha), data, substeps=substeps, **kw)
        out.append(s.y())
    return np.array(out), s


def rk4_bound(y_h, y_h2, y_ref):
    """The derived RK4 error bound (module docstring) per component."""
    return 1.5 * (16.0 / 15.0) * np.abs(y_h - y_h2) + 10 * 1e-11 * np.abs(y_ref) + 1e-12 * SCALE


def report_grid(t_final=369.6, n1=400, n2=400):
    """The report's grid: 400 steps in stage 1 (ending on 153.54 s) and 400 in stage 2 (chapter 7)."""
    return np.concatenate([np.linspace(35.0, D.t_stage_s, n1 + 1), np.linspace(D.t_stage_s, t_final, n2 + 1)[1:]])


# ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def rk4_on_reference_grid(vehicle_reference):
    ref = vehicle_reference
    alphas = np.radians(ref.alphas_deg)
    return {n: rk4_run(ref.y0, ref.grid, alphas, substeps=n)[0] for n in (1, 2)}


@pytest.mark.parametrize("when", ["i150", "i300"])
def test_rk4_matches_dop853_at_150_and_300_s_within_derived_bound(vehicle_reference, rk4_on_reference_grid, when):
    ref = vehicle_reference
    i = getattr(ref, when)
    y_ref = ref.states[i]
    y1, y2 = rk4_on_reference_grid[1][i], rk4_on_reference_grid[2][i]
    err = np.abs(y1 - y_ref)
    bound = rk4_bound(y1, y2, y_ref)
    assert np.all(err <= bound), f"t = {ref.grid[i]} s: error {err} exceeds bound {bound}"
    # The bound is a real constraint: it is far below what a first-order slip would give
    # (e.g. 1 ms of timing error at staging moves h by ~V sin(gamma) * 1e-3 ~ 2 ft).
    assert bound[0] < 0.01 and bound[1] < 1e-4


@pytest.mark.parametrize("when", ["i150", "i300"])
def test_rk4_error_falls_16_fold_when_step_halved(vehicle_reference, rk4_on_reference_grid, when):
    ref = vehicle_reference
    i = getattr(ref, when)
    e1 = rk4_on_reference_grid[1][i] - ref.states[i]
    e2 = rk4_on_reference_grid[2][i] - ref.states[i]
    ratio = e1[:3] / e2[:3]  # h, V, gamma (theta and m are at round-off level)
    assert np.all((ratio > 12.0) & (ratio < 20.0)), f"error ratios {ratio} are not ~16 (fourth order)"


def test_mass_equals_closed_form_eq_3_28_with_staging_drop(vehicle_reference, rk4_on_reference_grid):
    ref = vehicle_reference
    m = rk4_on_reference_grid[1][:, 4]
    closed = model.mass_slug(ref.grid, ref.grid[0], ref.y0[4], D)
    np.testing.assert_allclose(m, closed, rtol=1e-12)
    # The grid straddles staging (153.25 -> 153.79 s): the drop happened inside a step.
    k = np.searchsorted(ref.grid, D.t_stage_s)
    assert ref.grid[k - 1] < D.t_stage_s < ref.grid[k]


def test_substeps_equal_as_many_short_steps():
    s0 = initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0), 93900.0, D)
    a = advance(s0, 2.0, 0.05, D, substeps=4)
    b = s0
    for _ in range(4):
        b = advance(b, 0.5, 0.05, D)
    np.testing.assert_allclose(a.y(), b.y(), rtol=1e-13, atol=1e-13)


# ----------------------------------------------------------------------
# Staging exact whatever the step

def test_staging_step_straddling_or_landing_on_153_54_s_same_state(vehicle_reference):
    ref = vehicle_reference
    grid = ref.grid[:450]
    alphas = np.radians(ref.alphas_deg[:449])
    k = int(np.searchsorted(grid, D.t_stage_s))
    # Same alpha(t): the straddling step is cut in two at 153.54 s, both halves keeping its alpha.
    grid_on = np.insert(grid, k, D.t_stage_s)
    alphas_on = np.insert(alphas, k - 1, alphas[k - 1])
    y_straddle, _ = rk4_run(ref.y0, grid, alphas)
    y_on, s_on = rk4_run(ref.y0, grid_on, alphas_on)
    assert s_on.stage == 2
    # The integrator splits at the event itself, so the two runs agree to round-off
    # (stronger than the RK4 error).
    np.testing.assert_allclose(y_straddle[-1], y_on[-1], rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(y_straddle[-1], ref.states[449], rtol=1e-8)


def test_staging_on_a_coarse_grid_not_landing_on_153_54_s_within_rk4_bound():
    # Constant alpha, one solve_ivp per stage; RK4 on 0.70 s steps (153.54 s inside a step).
    grid = np.linspace(35.0, 300.0, 379)
    assert not np.any(np.isclose(grid, D.t_stage_s, atol=1e-3))
    alphas = np.full(len(grid) - 1, math.radians(6.0))
    y0 = np.array([9406.0, 660.0, math.radians(58.0), math.radians(-79.0), 3021107.44 / D.g_s_ft_s2])
    ref, _ = ivp_reference(y0, grid[[0, -1]], alphas[:1], D)
    y1, _ = rk4_run(y0, grid, alphas)
    y2, _ = rk4_run(y0, grid, alphas, substeps=2)
    err = np.abs(y1[-1] - ref[-1])
    bound = rk4_bound(y1[-1], y2[-1], ref[-1])
    assert np.all(err <= bound), f"error {err} exceeds bound {bound}"
    # Sensitivity: staging at the end of the straddling step instead (what a plant that
    # only looks at step boundaries does) misses by far more than the bound.
    late = D.replace(t_stage_s=float(grid[np.searchsorted(grid, D.t_stage_s)]))
    y_late, _ = rk4_run(y0, grid, alphas, data=late)
    assert np.all(np.abs(y_late[-1] - ref[-1])[:3] > 100 * bound[:3])


# ----------------------------------------------------------------------
# Velocity cut-off located inside the step, then coast

@pytest.fixture(scope="module")
def cutoff_flight():
    grid = report_grid(t_final=376.0)  # 400 + 400 steps; V reaches 25770 ft/s at 369.2 s
    alphas = np.radians(6.0 - 3.0 * (grid[:-1] - 35.0) / 300.0 + 0.5 * np.sin(grid[:-1] / 7.0))
    y0 = np.array([9406.0, 660.0, math.radians(58.0), math.radians(-79.0), 3021107.44 / D.g_s_ft_s2])
    ref, t_cut_ref = ivp_reference(y0, grid, alphas, D, cutoff_velocity_ft_s=V_CUT)
    return grid, alphas, y0, ref, t_cut_ref


def _fly_to_cutoff(grid, alphas, y0, substeps=1):
    """RK4 flight; return (states, final PlantState, StepResult of the cut-off step)."""
    s = initial_state(grid[0], *y0, D)
    out = [s.y()]
    cut = None
    for a, b, alpha in zip(grid[:-1], grid[1:], alphas):
        r = step(replace(s, t_s=float(a)), float(b - a), float(alpha), D, substeps=substeps,
                 cutoff_velocity_ft_s=V_CUT)
        if r.cutoff_state is not None:
            cut = r
        s = r.state
        out.append(s.y())
    return np.array(out), s, cut


def test_velocity_cutoff_inside_step_hits_v_cut_and_coasts(cutoff_flight):
    grid, alphas, y0, ref, t_cut_ref = cutoff_flight
    assert grid[-2] - 5.0 > t_cut_ref > D.t_stage_s  # cut-off in stage 2, a few s before the end
    y1, s1, cut1 = _fly_to_cutoff(grid, alphas, y0)
    y2, s2, cut2 = _fly_to_cutoff(grid, alphas, y0, substeps=2)
    assert cut1 is not None and not s1.burning
    c = cut1.cutoff_state
    # V at the cut-off equals the cut-off velocity to ~1e-9 relative (Brent on tau, xtol 1e-12 s).
    assert c.V_ft_s == pytest.approx(V_CUT, rel=1e-9)
    assert cut1.residual_ft_s < 1e-6 and cut1.iterations > 0
    k = int(np.searchsorted(grid, c.t_s))
    assert grid[k - 1] < c.t_s < grid[k], "the cut-off is inside a step, not at a boundary"
    assert s1.cutoff_time_s == c.t_s
    # Cut-off time against DOP853's event location, within the RK4 bound (time error = V error / V_dot).
    t_bound = 1.5 * (16.0 / 15.0) * abs(c.t_s - cut2.cutoff_state.t_s) + 1e-9
    assert abs(c.t_s - t_cut_ref) <= t_bound
    # The coast: no mass flow after cut-off, and the final state (coasting) matches the reference.
    assert s1.m_slug == c.m_slug
    assert s1.V_ft_s != c.V_ft_s  # gravity and drag still act
    bound = rk4_bound(y1[-1], y2[-1], ref[-1])
    assert np.all(np.abs(y1[-1] - ref[-1]) <= bound), f"{np.abs(y1[-1] - ref[-1])} > {bound}"
    # Mass at cut-off: the closed form (3.28) at the located time.
    assert c.m_slug == pytest.approx(model.mass_slug(c.t_s, grid[0], y0[4], D), rel=1e-12)


def test_velocity_cutoff_same_state_whether_or_not_a_step_ends_there(cutoff_flight):
    grid, alphas, y0, ref, t_cut_ref = cutoff_flight
    _, s_in, cut = _fly_to_cutoff(grid, alphas, y0)
    t_c = cut.cutoff_state.t_s
    k = int(np.searchsorted(grid, t_c))
    grid_on = np.insert(grid, k, t_c)  # a step now ends at the cut-off (same alpha(t))
    alphas_on = np.insert(alphas, k - 1, alphas[k - 1])
    _, s_on, cut_on = _fly_to_cutoff(grid_on, alphas_on, y0)
    assert not s_on.burning
    assert cut_on.cutoff_state.t_s == pytest.approx(t_c, abs=1e-9)
    np.testing.assert_allclose(s_on.y(), s_in.y(), rtol=1e-10)


def test_backstop_cutoff_time_splits_the_step_exactly():
    y0 = np.array([9406.0, 660.0, math.radians(58.0), math.radians(-79.0), 3021107.44 / D.g_s_ft_s2])
    grid = np.linspace(35.0, 60.0, 51)
    alphas = np.full(50, math.radians(5.0))
    t_c = 47.123456789  # inside the step 47.0 -> 47.5
    ref, t_ref = ivp_reference(y0, grid, alphas, D, cutoff_time_s=t_c)
    y1, s1 = rk4_run(y0, grid, alphas, cutoff_time_s=t_c)
    y2, _ = rk4_run(y0, grid, alphas, substeps=2, cutoff_time_s=t_c)
    assert t_ref == t_c and s1.cutoff_time_s == t_c and not s1.burning
    assert s1.m_slug == pytest.approx(model.mass_slug(t_c, 35.0, y0[4], D), rel=1e-12)
    assert np.all(np.abs(y1[-1] - ref[-1]) <= rk4_bound(y1[-1], y2[-1], ref[-1]))


def test_cutoff_time_before_the_step_cuts_at_its_start():
    s0 = initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0), 93900.0, D)
    r = step(s0, 0.5, 0.0, D, cutoff_time_s=10.0)
    assert r.cutoff_state is not None and r.state.cutoff_time_s == 35.0
    assert r.state.m_slug == s0.m_slug  # no mass flow at all


def test_start_at_staging_time_is_stage_2():
    s = initial_state(D.t_stage_s, 2e5, 9000.0, 0.2, -1.3, 1205010.0 / D.g_s_ft_s2, D)
    assert s.stage == 2
    s1 = advance(s, 1.0, 0.0, D)
    assert s1.m_slug == pytest.approx(s.m_slug - D.mass_flow_slug_s(2) * 1.0, rel=1e-12)


# ----------------------------------------------------------------------
# Validation: ValueError naming the variable and its value

S0 = PlantState(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0), 93900.0)


@pytest.mark.parametrize("kwargs, words", [
    (dict(alpha_rad=math.nan), ["alpha_rad", "nan"]),
    (dict(alpha_rad=math.inf), ["alpha_rad", "inf"]),
    (dict(alpha_rad=5.0), ["alpha_rad", "5.0"]),
    (dict(dt_s=0.0), ["dt_s", "0.0"]),
    (dict(dt_s=-1.0), ["dt_s", "-1.0"]),
    (dict(dt_s=math.nan), ["dt_s", "nan"]),
    (dict(state=replace(S0, m_slug=-5.0)), ["m_slug", "-5.0"]),
    (dict(state=replace(S0, V_ft_s=0.0)), ["V_ft_s", "0.0"]),
    (dict(state=replace(S0, h_ft=math.nan)), ["h_ft", "nan"]),
    (dict(state=replace(S0, stage=3)), ["stage", "3"]),
    (dict(substeps=0), ["substeps", "0"]),
    (dict(cutoff_velocity_ft_s=math.nan), ["cutoff_velocity_ft_s", "nan"]),
])
def test_invalid_input_raises_value_error_naming_variable_and_value(kwargs, words):
    args = dict(state=S0, dt_s=0.5, alpha_rad=0.0, data=D)
    args.update(kwargs)
    with pytest.raises(ValueError) as exc:
        advance(**args)
    for w in words:
        assert w in str(exc.value)


def test_step_far_below_ground_refused():
    # Diving at -80 deg with a 30 s step: the RK4 step ends far below h = -1000 ft.
    s0 = replace(S0, gamma_rad=math.radians(-80.0))
    with pytest.raises(ValueError, match=r"h_ft = -[0-9.e+]+ \[ft\]: expected >= -1000.0 ft \(no further below the ground\)"):
        advance(s0, 30.0, 0.0, D)
    # The threshold is documented and adjustable: a short dive to about -300 ft is accepted.
    low = advance(replace(S0, h_ft=100.0, gamma_rad=math.radians(-80.0)), 0.6, 0.0, D)
    assert -integrate.MAX_BELOW_GROUND_FT < low.h_ft < 0.0
