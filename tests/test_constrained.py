"""The q-limited optimum (Appendix C, Eqs. C.2, C.4, C.5) by shooting, against an independent direct method.

References: the direct method of fmus.openloop.direct_qlimit (no costates, no touch-point
assumption: q <= q_max imposed at every RK4 step point), the multiplier's meaning
dt_f*/dq_max = -Pi (central difference of two re-solved optima), and the minimum principle
(the jump and the Hamiltonian continuity at t1 recomputed from the samples).
"""
import math

import numpy as np
import pytest

from fmus.openloop.constrained import (STATUS_INACTIVE, STATUS_OK, QLimitOptions, q_near_touch,
                                       solve_q_limited)
from fmus.openloop.direct_qlimit import QDirectOptions, active_set, solve_direct_q_limited
from fmus.openloop.shooting import ShootingProblem

P = ShootingProblem()
Q_MAX = 750.0


# The session fixtures ``unconstrained`` and ``touch`` (the optimum at Q_MAX) are in conftest.py.


def test_peak_q_at_one_touch_point_within_1e_4_of_the_limit(touch):
    assert abs(touch.max_q_lbf_ft2 / Q_MAX - 1.0) < 1e-4
    assert abs(touch.t_max_q_s - touch.t1_s) < 0.2
    fine = q_near_touch(touch, half_width_s=1.0, n=2001)
    assert fine["excess_rel"] < 1e-4
    # everywhere else well below the limit: q at least 1 % under it more than 5 s from t1
    far = np.abs(touch.t_s - touch.t1_s) > 5.0
    assert np.max(touch.q_lbf_ft2[far]) < 0.99 * Q_MAX


def test_corner_conditions_costate_jump_and_hamiltonian_continuity(touch):
    c = touch.corner
    jump = np.array(c["lam_minus"]) - np.array(c["lam_plus"])
    assert np.allclose(jump, touch.Pi * np.array(c["N_y"]), rtol=1e-12, atol=0.0)  # Eq. (C.4)
    assert jump[2] == 0.0  # N does not depend on gamma: lambda_gamma continuous
    assert abs(c["H_minus"] - c["H_plus"]) < 1e-10  # Eq. (C.5)
    assert abs(touch.residuals["dH"]) < 1e-10  # H(t_f) = -1
    # N_y of the exponential atmosphere: (-q/h_s, 2q/V, 0)
    h, V = c["y1"][0], c["y1"][1]
    assert c["N_y"][0] == pytest.approx(-Q_MAX / P.data.h_s_ft, rel=1e-9)
    assert c["N_y"][1] == pytest.approx(2 * Q_MAX / V, rel=1e-9)
    # the minimum principle with H continuous: Pi qdot(t1-) <= 0 <= Pi qdot(t1+)
    assert touch.Pi > 0.0
    assert c["qdot_minus"] <= 0.0 <= c["qdot_plus"]
    # the samples: H continuous through t1 too (t1 appears on both sides)
    k = np.flatnonzero(touch.t_s == touch.t1_s)
    assert k.size == 2 and abs(touch.H[k[0]] - touch.H[k[1]]) < 1e-9


def test_multiplier_is_minus_the_sensitivity_of_t_f_to_the_limit(touch, unconstrained):
    dq = 5.0
    hi = solve_q_limited(P, Q_MAX + dq, unconstrained=unconstrained)
    assert hi.status == STATUS_OK
    # trapezoid: t_f(q + dq) - t_f(q) = -int Pi dq (second-order accurate)
    assert (hi.t_f_s - touch.t_f_s) / dq == pytest.approx(-0.5 * (touch.Pi + hi.Pi), rel=2e-3)


def test_limit_above_the_unconstrained_peak_is_inactive(unconstrained):
    r = solve_q_limited(P, 1000.0, unconstrained=unconstrained)
    assert r.status == STATUS_INACTIVE
    assert r.t_f_s == unconstrained.t_f_s and r.weight_f_lb == unconstrained.weight_f_lb


def test_direct_method_with_path_constraint_agrees_and_shows_one_touch_point(touch):
    opt = QDirectOptions(intervals=(30, 10), substeps=4, maxiter=200)
    d = solve_direct_q_limited(P, Q_MAX, touch.alpha, touch.t_f_s, opt, constrain_before_s=120.0)
    assert d.status == STATUS_OK, d.message
    assert abs(d.t_f_s - touch.t_f_s) < 0.01
    assert abs(d.weight_f_lb - touch.weight_f_lb) < 5.0
    assert d.max_q_lbf_ft2 <= Q_MAX * (1 + 1e-6)
    _, runs = active_set(d, Q_MAX, rel_tol=1e-6)
    assert len(runs) == 1 and runs[0][2] <= 2, runs  # one touch point, not an arc
    assert abs(runs[0][0] - touch.t1_s) < 1.0
