"""Wind <-> Cartesian transformations, Eqs. (4.11)-(4.17), against independent references.

References: finite differences of the state map (the multipliers transform with
its transposed Jacobian), the invariance of the Hamiltonian under the canonical
transformation (4.9)-(4.10), and the wind-axis control law (4.8) against the
Cartesian pitch law (4.25).
"""
from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fmus.guidance import frames
from fmus.guidance.zeroth_order import angle_of_attack_rad, pitch_angle_rad

speeds = st.floats(1.0, 30000.0)
angles = st.floats(-1.5, 1.5)
mults = st.floats(-1.0, 1.0).filter(lambda x: abs(x) > 1e-6)


@settings(max_examples=200, deadline=None)
@given(V=speeds, g=angles)
def test_eq_4_11_and_4_16_4_17_round_trip(V, g):
    u, w = frames.wind_to_cartesian_state(V, g)
    assert math.isclose(float(w), -V * math.sin(g), rel_tol=1e-15, abs_tol=1e-12)  # w positive down
    V2, g2 = frames.cartesian_to_wind_state(u, w)
    assert math.isclose(float(V2), V, rel_tol=1e-14)
    assert abs(float(g2) - g) < 1e-14
    assert math.isclose(-float(w) / float(V2), math.sin(g), rel_tol=1e-12, abs_tol=1e-14)  # Eq. (4.17)


@settings(max_examples=200, deadline=None)
@given(V=speeds, g=angles, lu=mults, lw=mults)
def test_eq_4_12_4_13_is_the_gradient_of_lambda_dot_state_by_finite_differences(V, g, lu, lw):
    """lambda_V, lambda_gamma = d/d(V, gamma) of lambda_u u(V, gamma) + lambda_w w(V, gamma) (canonical map)."""
    def f(V_, g_):
        u, w = frames.wind_to_cartesian_state(V_, g_)
        return lu * float(u) + lw * float(w)

    hV, hg = 1e-4 * V, 1e-6
    dV = (f(V + hV, g) - f(V - hV, g)) / (2 * hV)
    dg = (f(V, g + hg) - f(V, g - hg)) / (2 * hg)
    lV, lg = frames.cartesian_to_wind_multipliers(lu, lw, V, g)
    scale = abs(lu) + abs(lw)
    assert abs(float(lV) - dV) < 1e-7 * scale
    assert abs(float(lg) - dg) < 1e-6 * scale * V


@settings(max_examples=200, deadline=None)
@given(V=speeds, g=angles, lu=mults, lw=mults)
def test_multiplier_inverse_round_trip(V, g, lu, lw):
    lV, lg = frames.cartesian_to_wind_multipliers(lu, lw, V, g)
    lu2, lw2 = frames.wind_to_cartesian_multipliers(lV, lg, V, g)
    assert abs(float(lu2) - lu) < 1e-13 * (abs(lu) + abs(lw))
    assert abs(float(lw2) - lw) < 1e-13 * (abs(lu) + abs(lw))


def test_eq_4_9_4_10_hamiltonian_is_invariant():
    """lambda_u u' + lambda_w w' = lambda_V V' + lambda_gamma gamma' for any motion (canonical transformation)."""
    rng = np.random.default_rng(1)
    V = rng.uniform(100.0, 25000.0, 50)
    g = rng.uniform(-1.4, 1.4, 50)
    Vd = rng.normal(0.0, 50.0, 50)
    gd = rng.normal(0.0, 0.01, 50)
    lu, lw = rng.normal(size=50), rng.normal(size=50)
    # u' and w' from the chain rule of (4.11), independently of the multiplier formulas
    ud = Vd * np.cos(g) - V * np.sin(g) * gd
    wd = -Vd * np.sin(g) - V * np.cos(g) * gd
    lV, lg = frames.cartesian_to_wind_multipliers(lu, lw, V, g)
    np.testing.assert_allclose(lu * ud + lw * wd, lV * Vd + lg * gd, rtol=1e-10, atol=1e-9)


@settings(max_examples=300, deadline=None)
@given(V=speeds, g=angles, lu=mults, lw=mults)
def test_eq_4_8_wind_law_equals_eq_4_25_pitch_law_minus_gamma(V, g, lu, lw):
    """alpha of (4.8) (cos a = -V lambda_V / n, sin a = -lambda_gamma / n) = theta_p(4.25) - gamma (ERRATA 15)."""
    lV, lg = frames.cartesian_to_wind_multipliers(lu, lw, V, g)
    n = math.hypot(V * float(lV), float(lg))
    alpha_48 = math.atan2(-float(lg) / n, -V * float(lV) / n)
    alpha = float(angle_of_attack_rad(pitch_angle_rad(lu, lw), g))
    assert abs(math.remainder(alpha - alpha_48, 2 * math.pi)) < 1e-9


def test_pitch_law_minimises_the_thrust_term_of_eq_4_23():
    """(4.25) minimises lambda_u cos(theta) - lambda_w sin(theta) over a fine grid (strengthened Legendre-Clebsch)."""
    rng = np.random.default_rng(2)
    grid = np.linspace(-np.pi, np.pi, 200001)
    for lu, lw in rng.normal(size=(20, 2)):
        th = float(pitch_angle_rad(lu, lw))
        vals = lu * np.cos(grid) - lw * np.sin(grid)
        assert lu * math.cos(th) - lw * math.sin(th) <= vals.min() + 1e-12
        assert abs(math.remainder(th - grid[np.argmin(vals)], 2 * math.pi)) < 1e-4


def test_vectorised_shapes():
    V = np.full((3, 4), 1000.0)
    g = np.linspace(-1, 1, 4)
    u, w = frames.wind_to_cartesian_state(V, g)
    assert u.shape == w.shape == (3, 4)
    lV, lg = frames.cartesian_to_wind_multipliers(np.ones(4), np.zeros((3, 1)), V, g)
    assert lV.shape == lg.shape == (3, 4)
