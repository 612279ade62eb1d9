"""The collocation solve of chapter 8 (fmus/guidance/chapter8_collocation.py) against the reference DOP853
integration of fmus/guidance/chapter8.py: two methods that must agree (Eqs. 8.19-8.30)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.guidance import bvp, pulses
from fmus.guidance import chapter8 as c8
from fmus.guidance import chapter8_collocation as cc
from fmus.vehicle.model import VehicleData

D = VehicleData()


def _problems(t0, h0, V0, gamma0_deg, weight_lb, stage=None):
    st = bvp.BVPState(t0, h0, V0, math.radians(gamma0_deg), weight_lb / D.g_s_ft_s2, stage)
    vac = bvp.solve(st, data=D)
    sol, sch = pulses.solve_with_pulses(st, bvp.Targets(), D, vac)
    return [(vac, None), (sol, sch)]


@pytest.mark.parametrize("point", ["chapter 7 start (35 s)", "stage 2 (250 s)"])
def test_collocation_equals_dop853_vacuum_and_pulses(point):
    if point.startswith("chapter 7"):
        probs = _problems(35.0, 9406.0, 660.0, 58.0, 3021107.44)
    else:  # a state near the first_pulse loop at 250 s
        probs = _problems(250.0, 370000.0, 11600.0, 4.5, 640000.0, stage=2)
    for sol, sch in probs:
        assert sol.converged
        c = c8.constants_from_bvp(sol)
        ref = c8.first_order_multipliers_ch8(c, D, pulses=sch, rtol=1e-12)
        got = cc.first_order_multipliers_ch8_collocation(c, D, sol.path, sch)
        assert got.status == "ok", got.message
        # The corrected multipliers (what the guidance flies) to 5e-10 relative; the first-order
        # terms themselves and the final-time change to the same absolute accuracy.
        assert got.lambda_V == pytest.approx(ref.lambda_V, rel=5e-10)
        assert got.lambda_gamma == pytest.approx(ref.lambda_gamma, rel=5e-10)
        assert got.lambda_V1 == pytest.approx(ref.lambda_V1, abs=5e-10 * abs(ref.lambda_V))
        assert got.lambda_gamma1 == pytest.approx(ref.lambda_gamma1, abs=5e-10 * abs(ref.lambda_gamma))
        assert got.tau_1f_s == pytest.approx(ref.tau_1f_s, abs=1e-8)
        assert got.H0_tf == pytest.approx(-1.0, abs=1e-12)


def test_collocation_converges_with_the_step():
    """Order 2s: halving the step cuts the error (against a fine-step solution) by far more than 2x."""
    (sol, _), _ = _problems(35.0, 9406.0, 660.0, 58.0, 3021107.44)
    c = c8.constants_from_bvp(sol)
    fine = cc.first_order_multipliers_ch8_collocation(c, D, sol.path, stages=6, max_step_s=2.0)
    e = [abs(cc.first_order_multipliers_ch8_collocation(c, D, sol.path, stages=3, max_step_s=h).lambda_gamma1
             - fine.lambda_gamma1) for h in (20.0, 10.0)]
    assert e[1] < e[0] / 16.0


def test_gauss_tableau_is_the_collocation_method():
    """a integrates the Lagrange basis: sum_j a_ij c_j^(k-1) = c_i^k / k (order conditions C(s))."""
    for s in (2, 4, 5):
        a, b, c = cc.gauss_collocation_tableau(s)
        for k in range(1, s + 1):
            np.testing.assert_allclose(a @ c ** (k - 1), c ** k / k, atol=1e-14)
            assert b @ c ** (k - 1) == pytest.approx(1.0 / k, abs=1e-14)


def test_bad_step_is_refused():
    (sol, _), _ = _problems(35.0, 9406.0, 660.0, 58.0, 3021107.44)
    with pytest.raises(ValueError, match="max_step_s"):
        cc.first_order_multipliers_ch8_collocation(c8.constants_from_bvp(sol), D, sol.path, max_step_s=0.0)
