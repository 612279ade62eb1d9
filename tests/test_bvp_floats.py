"""The plain-float building blocks of the BVP Newton (fmus/guidance/bvp.py) against numpy.

References: :func:`numpy.linalg.solve` (LAPACK dgesv) for the unrolled 4 x 4 solve
``bvp._solve4`` on random well- and ill-conditioned and on exactly singular matrices (the
same answer to rounding, the same LinAlgError); the numpy matrix product for the written-out
product of the Newton matrix; ``residual_and_jacobian`` (arrays) against its float core.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.guidance import bvp
from fmus.vehicle import model

RNG_SEED = 20261215


def _np_solve(A, b):
    return np.linalg.solve(np.array(A, dtype=float), np.array(b, dtype=float))


@pytest.mark.parametrize("seed", range(40))
def test_solve4_matches_numpy_on_random_well_conditioned_matrices(seed):
    rng = np.random.default_rng(RNG_SEED + seed)
    A = rng.normal(size=(4, 4)) * 10.0 ** rng.uniform(-6, 6, size=(4, 1))  # rows of very different scales
    b = rng.normal(size=4)
    x = np.array(bvp._solve4(A.tolist(), b.tolist()))
    ref = _np_solve(A, b)
    cond = np.linalg.cond(A)
    assert np.all(np.abs(x - ref) <= 1e-13 * cond * np.max(np.abs(ref))), (x, ref, cond)
    # and the residual is at rounding level
    assert np.max(np.abs(A @ x - b)) <= 1e-13 * cond * np.max(np.abs(b))


@pytest.mark.parametrize("seed", range(20))
def test_solve4_matches_numpy_on_ill_conditioned_matrices(seed):
    rng = np.random.default_rng(RNG_SEED + 100 + seed)
    U, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    V, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    s = np.array([1.0, 1e-3, 1e-7, 10.0 ** -rng.uniform(9, 13)])
    A = U @ np.diag(s) @ V.T
    b = rng.normal(size=4)
    x = np.array(bvp._solve4(A.tolist(), b.tolist()))
    ref = _np_solve(A, b)
    cond = s[0] / s[-1]
    # both are backward stable: their answers agree to ~ cond * eps relative to |x|
    assert np.max(np.abs(x - ref)) <= 1e-13 * cond * np.max(np.abs(ref)), (x, ref, cond)


def test_solve4_permutation_and_pivoting():
    # a zero leading entry needs a row exchange at every column (no pivoting would divide by 0)
    A = [[0.0, 0.0, 0.0, 2.0], [0.0, 0.0, 3.0, 1.0], [0.0, 4.0, 1.0, 1.0], [5.0, 1.0, 1.0, 1.0]]
    b = [2.0, 4.0, 6.0, 8.0]
    x = bvp._solve4(A, b)
    assert np.allclose(x, _np_solve(A, b), rtol=0, atol=1e-15)
    # a tiny pivot: partial pivoting keeps full accuracy where naive elimination loses it
    A = [[1e-20, 1.0, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
    b = [1.0, 2.0, 3.0, 4.0]
    assert np.allclose(bvp._solve4(A, b), _np_solve(A, b), rtol=1e-15, atol=0)


SINGULAR = {
    "zeros": np.zeros((4, 4)),
    "zero_row": np.array([[1.0, 2, 3, 4], [0, 0, 0, 0], [5, 6, 7, 8], [9, 1, 2, 3]]),
    "zero_column": np.array([[1.0, 0, 3, 4], [2, 0, 1, 1], [5, 0, 7, 8], [9, 0, 2, 3]]),
    "equal_rows": np.array([[1.0, 2, 3, 4], [1, 2, 3, 4], [5, 6, 7, 8], [9, 1, 2, 3]]),
    "rank_2_integers": np.array([[1.0, 2, 3, 4], [2, 4, 6, 8], [1, 1, 1, 1], [3, 3, 3, 3]]),
    "last_pivot_zero": np.array([[2.0, 0, 0, 1], [0, 3, 0, 1], [0, 0, 4, 1], [2, 3, 4, 3]]),
}


@pytest.mark.parametrize("name", sorted(SINGULAR))
def test_solve4_singular_raises_like_numpy(name):
    A = SINGULAR[name]
    b = [1.0, 2.0, 3.0, 4.0]
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.solve(A, np.array(b))
    with pytest.raises(np.linalg.LinAlgError, match="Singular matrix"):
        bvp._solve4(A.tolist(), b)


def test_solve4_non_finite_entries_give_non_finite_results_without_exception():
    A = np.eye(4)
    A[1, 2] = math.nan
    b = [1.0, 1.0, 1.0, 1.0]
    x = bvp._solve4(A.tolist(), b)
    assert not all(map(math.isfinite, x))
    assert not np.all(np.isfinite(_np_solve(A, b)))  # numpy: no exception either
    A = np.where(np.eye(4) > 0.0, math.inf, 0.0)
    assert list(bvp._solve4(A.tolist(), b)) == _np_solve(A, b).tolist() == [0.0] * 4  # 1/inf


def test_from_angles_round_trip_and_jacobian_against_finite_differences():
    t0 = 100.0
    zeta = (math.log(0.0021), 0.3, -0.2, 370.0)
    z, M = bvp._from_angles(zeta, t0)
    assert bvp._z_of_angles(zeta, t0) == z
    back = bvp._to_angles(z, t0)
    assert np.allclose(back, zeta, rtol=1e-14, atol=1e-14)
    h = np.array([1e-6, 1e-6, 1e-6, 1e-4])
    fd = np.empty((4, 4))
    for j in range(4):
        zp = list(zeta)
        zm = list(zeta)
        zp[j] += h[j]
        zm[j] -= h[j]
        fd[:, j] = (np.array(bvp._z_of_angles(zp, t0)) - np.array(bvp._z_of_angles(zm, t0))) / (2 * h[j])
    assert np.allclose(np.array(M), fd, rtol=1e-7, atol=1e-12 * np.max(np.abs(fd)))


def test_written_out_newton_matrix_equals_the_numpy_product():
    """The Newton loop forms diag(w) J M diag(1, 1, 1, ttg) from the zeros of M; numpy's product agrees."""
    data = model.VehicleData()
    state = bvp.BVPState(100.0, 1.5e5, 6000.0, math.radians(20.0), 2.0e6 / data.g_s_ft_s2)
    sol = bvp.solve(state)
    assert sol.converged, sol.message
    z = (sol.lambda_h, sol.c_u, sol.c_w, sol.t_f_s + 3.0)
    r, J, _ = bvp.residual_and_jacobian(np.array(z), state, bvp.Targets(), data)
    rf, Jf, _ = bvp._residual_and_jacobian_floats(z, state, bvp.Targets(), data, None)
    assert np.array_equal(r, np.array(rf)) and np.array_equal(J, np.array(Jf))
    zeta = bvp._to_angles(z, state.t0_s)
    _, M = bvp._from_angles(zeta, state.t0_s)
    ttg = zeta[3] - state.t0_s
    w = bvp._weights(state, bvp.Targets(), ttg)
    ref = (np.array(w)[:, None] * (J @ np.array(M))) * np.array([1.0, 1.0, 1.0, ttg])[None, :]
    m0, m1, m2, _ = M
    mine = np.array([(wi * (a * m0[0] + b * m1[0] + c * m2[0]), wi * (a * m0[1] + b * m1[1] + c * m2[1]),
                      wi * (a * m0[2]), wi * (a * m0[3] + e) * ttg) for wi, (a, b, c, e) in zip(w, Jf)])
    assert np.allclose(mine, ref, rtol=1e-14, atol=1e-14 * np.max(np.abs(ref)))  # column 0 cancels (scale)


def test_lagrange_weights_and_combine_equal_lagrange_floats_bit_for_bit():
    rng = np.random.default_rng(RNG_SEED + 7)
    for n in (2, 3, 4):
        for _ in range(200):
            xs = sorted(rng.uniform(0.0, 6.0, size=n).tolist())
            ys = rng.normal(size=n).tolist()
            x0 = float(rng.uniform(-1.0, 7.0))
            assert bvp._lagrange_combine(bvp._lagrange_weights(xs, x0), ys) == bvp._lagrange_floats(xs, ys, x0)
            # and both are the interpolating polynomial (numpy.polyfit through the n points)
            ref = np.polyval(np.polyfit(xs, ys, n - 1), x0)
            assert abs(bvp._lagrange_floats(xs, ys, x0) - ref) <= 1e-6 * (1.0 + abs(ref))


def test_result_object_is_the_dataclass_with_every_field():
    import dataclasses

    data = model.VehicleData()
    state = bvp.BVPState(100.0, 1.5e5, 6000.0, math.radians(20.0), 2.0e6 / data.g_s_ft_s2)
    sol = bvp.solve(state)
    assert sol.converged, sol.message
    names = [f.name for f in dataclasses.fields(bvp.BVPResult)]
    assert list(sol.__dict__) == names
    ref = bvp.BVPResult(**{k: getattr(sol, k) for k in names})
    assert repr(ref) == repr(sol)
    with pytest.raises(dataclasses.FrozenInstanceError):
        sol.t_f_s = 1.0
    # residual_norm is max |r_i| / tol_i, as numpy computes it
    assert sol.residual_norm == float(np.max(np.abs(sol.residual) / bvp.Tolerances().vector()))
    assert sol.residual.dtype == float and sol.residual.shape == (4,)
    assert sol.jacobian.shape == (4, 4)


def test_zeroth_order_control_equals_the_array_functions_bit_for_bit():
    from fmus.guidance.frames import cartesian_to_wind_multipliers
    from fmus.guidance.strategy import zeroth_order_control
    from fmus.guidance.zeroth_order import angle_of_attack_rad, pitch_angle_rad

    rng = np.random.default_rng(RNG_SEED + 11)
    for _ in range(3000):
        lu, lw = rng.normal(size=2) * 10.0 ** rng.uniform(-5, -1)
        V, g = float(rng.uniform(100.0, 26000.0)), float(rng.uniform(-3.2, 3.2))
        th = float(pitch_angle_rad(lu, lw))
        lV, lg = cartesian_to_wind_multipliers(lu, lw, V, g)
        expected = (th, float(angle_of_attack_rad(th, g)), float(lV), float(lg))
        assert zeroth_order_control(lu, lw, V, g) == expected


@pytest.mark.parametrize("t0_s", [100.0, 200.0])  # three arcs (staging) / one arc (stage 2)
def test_path_methods_on_one_arc_equal_the_gathered_per_arc_data_bit_for_bit(t0_s, monkeypatch):
    from fmus.guidance import zeroth_order as zo

    data = model.VehicleData()
    m0 = 2.0e6 / data.g_s_ft_s2 if t0_s < data.t_stage_s else 6.0e5 / data.g_s_ft_s2
    state = bvp.BVPState(t0_s, 2.0e5, 8000.0, math.radians(10.0), m0)
    sol = bvp.solve(state, pulses=zo.PulseSchedule((t0_s + 30.0,), (-2.0e5, -1.0e4), (6.0e4, 2.0e3))
                    if t0_s < data.t_stage_s else None)
    assert sol.converged, sol.message
    path = sol.path
    assert (len(path.arcs) == 1) == (t0_s > data.t_stage_s)
    t = np.linspace(t0_s - 1.0, path.t_f_s + 1.0, 37)
    calls = {
        "mass_slug": lambda p: (p.mass_slug(t),),
        "states": lambda p: tuple(vars(p.states(t)).values()),
        "partials": lambda p: (*vars(p.partials(t)[0]).values(), *p.partials(t)[1:]),
        "rates": lambda p: p.rates(t),
        "hamiltonian": lambda p: (p.hamiltonian(t),),
        "hamiltonian_rate": lambda p: (p.hamiltonian_rate(t),),
        "scalar": lambda p: (p.mass_slug(t0_s + 0.5), p.hamiltonian(t0_s + 0.5), *p.partials(t0_s + 0.5)[1:]),
    }
    fast = {k: [np.array(v, copy=True) for v in f(path)] for k, f in calls.items()}
    monkeypatch.setattr(zo.ZerothOrderPath, "_arc_index", lambda self, tt: self._index(tt))
    for k, f in calls.items():
        ref = f(path)
        assert len(ref) == len(fast[k])
        for a, b in zip(fast[k], ref):
            assert a.shape == np.shape(b) and np.array_equal(a, b), k


@pytest.mark.parametrize("pulsed", [False, True])
def test_terminal_terms_equal_the_separate_terminal_methods_bit_for_bit(pulsed):
    from fmus.guidance import zeroth_order as zo

    data = model.VehicleData()
    state = bvp.BVPState(60.0, 3.0e4, 1500.0, math.radians(40.0), 2.8e6 / data.g_s_ft_s2)
    pulses = zo.PulseSchedule((data.t_stage_s,), (-2.0e5, -1.0e4), (6.0e4, 2.0e3)) if pulsed else None
    sol = bvp.solve(state, pulses=pulses)
    assert sol.converged, sol.message
    p = sol.path
    H, rates, H_dot, lw, rho, m = p.terminal_terms()
    w_f = p.terminal_floats()[1]
    assert H == p.terminal_hamiltonian(w_f)
    assert rates == p.terminal_rates()
    assert H_dot == p.terminal_hamiltonian_rate()
    assert m == p.m_f_slug and lw == float(p.lambda_w(p.t_f_s)) and rho == math.hypot(p.c_u, lw)
    # and the array methods at t_f agree to rounding (independent code paths)
    assert np.isclose(H, float(p.hamiltonian(p.t_f_s)), rtol=1e-12, atol=1e-12)
    assert np.isclose(H_dot, float(p.hamiltonian_rate(p.t_f_s)), rtol=1e-12, atol=0.0)
