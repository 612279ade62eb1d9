"""alpha minimising the full Hamiltonian (chapter 7) against the vacuum closed form and brute force."""
import math

import numpy as np
import pytest

from fmus.guidance.hamiltonian_control import (hamiltonian_alpha_part, minimize_hamiltonian,
                                               vacuum_alpha_rad)
from fmus.vehicle.model import VehicleData

D = VehicleData()
# A first-stage point (35 s) and a second-stage point, with first-order-sized multipliers.
CASES = [
    (-0.0101, -1.11, 9406.0, 660.0, math.radians(58.0), 93899.0, 10),
    (-0.0178, -6.50, 60000.0, 3500.0, math.radians(25.0), 60000.0, 10),
    (-0.0065, -6.80, 250000.0, 9000.0, math.radians(5.0), 35000.0, 3),
]


@pytest.mark.parametrize("case", CASES)
def test_vacuum_limit_is_eq_4_8(case):
    lV, lg, h, V, g, m, n = case
    r = minimize_hamiltonian(lV, lg, h, V, g, m, n, D.vacuum_flat_earth(), alpha_start_rad=0.0)
    assert r.converged, r.message
    assert r.alpha_rad == pytest.approx(vacuum_alpha_rad(lV, lg, V), abs=1e-12)
    # (4.8): tan alpha = lambda_gamma / (V lambda_V)
    assert math.tan(r.alpha_rad) == pytest.approx(lg / (V * lV), rel=1e-10)


@pytest.mark.parametrize("case", CASES)
def test_full_minimum_against_a_brute_force_grid(case):
    lV, lg, h, V, g, m, n = case
    r = minimize_hamiltonian(lV, lg, h, V, g, m, n, D)
    assert r.converged, r.message
    assert r.H_alpha_alpha > 0.0
    a0 = vacuum_alpha_rad(lV, lg, V)
    grid = np.linspace(a0 - 0.3, a0 + 0.3, 600001)
    Hg = hamiltonian_alpha_part(grid, lV, lg, h, V, g, m, n, D)
    assert r.alpha_rad == pytest.approx(grid[np.argmin(Hg)], abs=2e-6)
    # H_alpha = 0 by a central difference of H (independent of the complex step).
    e = 1e-5
    Hp = hamiltonian_alpha_part(r.alpha_rad + e, lV, lg, h, V, g, m, n, D)
    Hm = hamiltonian_alpha_part(r.alpha_rad - e, lV, lg, h, V, g, m, n, D)
    H0 = hamiltonian_alpha_part(r.alpha_rad, lV, lg, h, V, g, m, n, D)
    scale = abs(lV) * 3e6 / m
    assert abs((Hp - Hm) / (2 * e)) < 1e-7 * scale
    assert (Hp - 2 * H0 + Hm) / e ** 2 == pytest.approx(r.H_alpha_alpha, rel=1e-4)


def test_local_minimum_from_a_far_start_errata_5():
    """Large lambda_gamma: the vacuum law (44.7 deg) is far from the full minimum (33.7 deg on a grid)."""
    lV, lg, h, V, g, m, n = -0.0101, -15.0, 20000.0, 1500.0, math.radians(45.0), 85000.0, 10
    r = minimize_hamiltonian(lV, lg, h, V, g, m, n, D)
    assert r.converged, r.message
    grid = np.radians(np.linspace(0.0, 60.0, 600001))
    Hg = hamiltonian_alpha_part(grid, lV, lg, h, V, g, m, n, D)
    assert r.alpha_rad == pytest.approx(grid[np.argmin(Hg)], abs=1e-6)
    assert math.degrees(vacuum_alpha_rad(lV, lg, V)) - math.degrees(r.alpha_rad) > 10.0


def test_no_minimum_nearby_is_reported_not_hidden_errata_5():
    """lambda_gamma so large that H(alpha) has no local minimum in |alpha| < 90 deg: not 'converged'."""
    lV, lg, h, V, g, m, n = -0.0101, -30.0, 20000.0, 1500.0, math.radians(45.0), 85000.0, 10
    grid = np.radians(np.linspace(-90.0, 90.0, 3601))
    Hg = hamiltonian_alpha_part(grid, lV, lg, h, V, g, m, n, D)
    assert np.all(np.diff(Hg) < 0.0)  # monotone: no minimum
    r = minimize_hamiltonian(lV, lg, h, V, g, m, n, D)
    assert not r.converged
    assert r.status == "no_local_minimum"
    assert abs(r.alpha_rad - vacuum_alpha_rad(lV, lg, V)) <= math.radians(32.0)


def test_warm_start_converges_fast():
    lV, lg, h, V, g, m, n = CASES[1]
    r1 = minimize_hamiltonian(lV, lg, h, V, g, m, n, D)
    r2 = minimize_hamiltonian(lV * 1.001, lg, h, V, g, m, n, D, alpha_start_rad=r1.alpha_rad)
    assert r2.converged and r2.iterations <= 4
