"""The optional compiled BVP Newton iteration and Hamiltonian minimisation (fmus/guidance/kernels_law.py)
against the numpy path.

Reference: :func:`fmus.guidance.bvp.solve` and :func:`fmus.guidance.hamiltonian_control.minimize_hamiltonian`
with ``ALS_GUIDANCE_JIT=0`` (the Python iterations, checked in test_bvp*.py and test_hamiltonian_control.py).
The compiled iteration must give the same unknowns, residuals, Jacobian, path and iteration count to
round-off (1e-12 relative) in stage 1, just before staging and in stage 2, vacuum and with local pulses,
from a warm start and from the cold start (several iterations with line search); and on anything but
convergence hand over to the Python iteration (the same message). Skipped without numba.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.guidance import bvp, hamiltonian_control, kernels, kernels_law
from fmus.guidance import pulses as pu
from fmus.guidance.strategy import zeroth_order_control
from fmus.vehicle.model import VehicleData
from tests.conftest import needs_numba

D = VehicleData()
TARGETS = bvp.Targets()
REL = 1e-12


def _close(a, b, rel=REL, abs_=0.0):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.maximum(np.abs(b), 1e-300)
    assert np.all(np.abs(a - b) <= rel * scale + abs_), (a, b)


def _solve_both(monkeypatch, *args, **kw):
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    ref = bvp.solve(*args, **kw)
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    got = bvp.solve(*args, **kw)
    return got, ref


@needs_numba
@pytest.mark.parametrize("where", ["stage1", "near_staging", "stage2"])
@pytest.mark.parametrize("pulsed", [False, True])
def test_compiled_newton_equals_the_python_newton(monkeypatch, vacuum_bvp_states, where, pulsed):
    sol = vacuum_bvp_states[where]
    st = sol.state
    sched = pu.solve_with_pulses(st, TARGETS, D, sol)[1] if pulsed else None
    # A warm start 2 s later (the closed loop's case, one or two iterations) and the cold start (many, line search).
    s = sol.evaluate(np.array([st.t0_s + 2.0]))
    later = bvp.BVPState(st.t0_s + 2.0, float(s.h_ft[0]), float(s.V_ft_s[0]), float(s.gamma_rad[0]),
                         float(s.m_slug[0]))
    codes = []
    newton = kernels_law.newton

    def recording(*a):
        out = newton(*a)
        codes.append(out[0][0])
        return out

    monkeypatch.setattr(kernels_law, "newton", recording)
    for state, guess in ((later, sol), (st, None)):
        codes.clear()
        got, ref = _solve_both(monkeypatch, state, TARGETS, D, guess=guess, pulses=sched)
        assert codes and codes[-1] == kernels_law.NEWTON_CONVERGED  # the compiled iteration gave the answer
        assert ref.converged and got.converged, (ref.message, got.message)
        assert got.message == ref.message and got.iterations == ref.iterations and got.nfev == ref.nfev
        assert got.cold_start == ref.cold_start
        _close([got.lambda_h, got.c_u, got.c_w, got.t_f_s, got.weight_f_lb],
               [ref.lambda_h, ref.c_u, ref.c_w, ref.t_f_s, ref.weight_f_lb])
        _close(got.jacobian, ref.jacobian, abs_=1e-12 * np.max(np.abs(ref.jacobian)))
        # the residuals are round-off at convergence: compare them on the tolerances' scale
        assert np.all(np.abs(got.residual - ref.residual) <= 1e-6 * bvp.Tolerances().vector())
        # the path built from the kernel's arcs and chain (ZerothOrderPath._from_chain) is the Python one
        gp, rp = got.path, ref.path
        assert [a.stage for a in gp.arcs] == [a.stage for a in rp.arcs]
        for k in rp._lists:
            _close(np.ravel(getattr(gp, k)), np.ravel(getattr(rp, k)), abs_=1e-9)
        _close(np.concatenate([np.ravel(v) for v in gp.terminal_floats()]),
               np.concatenate([np.ravel(v) for v in rp.terminal_floats()]), abs_=1e-12)
        t = np.linspace(state.t0_s, ref.t_f_s, 7)
        a, b = got.evaluate(t), ref.evaluate(t)
        for k in ("h_ft", "V_ft_s", "gamma_rad", "m_slug", "lambda_w", "theta_p_rad"):
            _close(getattr(a, k), getattr(b, k), abs_=1e-12)


@needs_numba
def test_compiled_newton_hands_a_failure_to_the_python_iteration(monkeypatch, vacuum_bvp_states):
    sol = vacuum_bvp_states["stage1"]
    far = bvp.Unknowns(sol.lambda_h, sol.c_u, sol.c_w * 3.0, sol.t_f_s + 60.0, sol.t0_s)
    got, ref = _solve_both(monkeypatch, sol.state, TARGETS, D, guess=far, max_iter=1, cold_fallback=False)
    assert not ref.converged and not got.converged
    assert got.message == ref.message and got.iterations == ref.iterations
    z0 = (far.lambda_h, far.c_u, far.c_w, far.t_f_s)
    assert bvp._newton_compiled(z0, sol.state, TARGETS, D, None, bvp.Tolerances(), 1, {"nfev": 0}) is None


def test_solve4_source_equals_bvp_solve4():
    """The kernel's elimination (its Python source, which numba compiles) against bvp._solve4: the same pivots
    and operations, bit for bit; an exactly zero pivot is reported (bvp._solve4 raises)."""
    rng = np.random.default_rng(12)
    mats = [rng.normal(size=(4, 4)), np.diag([1e-9, 1.0, 1e9, 3.0]) + 1e-3 * rng.normal(size=(4, 4)),
            np.array([[0.0, 2.0, 1.0, 0.0], [1.0, 0.0, 0.0, 3.0], [0.0, 0.0, 4.0, 1.0], [5.0, 1.0, 0.0, 0.0]])]
    for A in mats:
        b = rng.normal(size=4)
        x = np.empty(4)
        assert kernels_law._solve4(A, *b, x)
        assert tuple(x) == bvp._solve4(tuple(map(tuple, A)), tuple(b))
    S = np.ones((4, 4))
    assert not kernels_law._solve4(S, 1.0, 2.0, 3.0, 4.0, np.empty(4))
    with pytest.raises(np.linalg.LinAlgError):
        bvp._solve4(tuple(map(tuple, S)), (1.0, 2.0, 3.0, 4.0))


@needs_numba
@pytest.mark.parametrize("where", ["stage1", "stage2"])
def test_compiled_minimisation_equals_numpy(monkeypatch, vacuum_bvp_states, where):
    sol = vacuum_bvp_states[where]
    st = sol.state
    n = D.engines(1 if where == "stage1" else 2)
    _, _, lV, lg = zeroth_order_control(sol.c_u, sol.c_w, st.V0_ft_s, st.gamma0_rad)
    cases = [dict(), dict(alpha_start_rad=math.radians(3.0)),
             dict(alpha_start_rad=0.0, max_excursion_rad=1e-4),  # no_local_minimum
             dict(max_iterations=1)]  # max_iterations
    for kw in cases:
        args = (1.02 * lV, 0.97 * lg, st.h0_ft, st.V0_ft_s, st.gamma0_rad, st.m0_slug, n, D)
        monkeypatch.setenv(kernels.ENV_SWITCH, "0")
        ref = hamiltonian_control.minimize_hamiltonian(*args, **kw)
        monkeypatch.setenv(kernels.ENV_SWITCH, "1")
        got = hamiltonian_control.minimize_hamiltonian(*args, **kw)
        assert (got.status, got.iterations, got.nfev) == (ref.status, ref.iterations, ref.nfev), (got, ref)
        _close(got.alpha_rad, ref.alpha_rad)
        _close(got.H_alpha_alpha, ref.H_alpha_alpha, rel=1e-6)
        assert abs(got.residual - ref.residual) <= 1e-9 * max(abs(lV) * 1e3, 1e-30) + 1e-6 * ref.residual
        if ref.status != "converged":
            assert got.message == ref.message


@pytest.mark.parametrize("where", ["stage1", "near_staging", "stage2"])
def test_float_sensitivities_equal_numpy(vacuum_bvp_states, where):
    """The kernel path's d(lambda_h, C_u, C_w, t_f)/d(V0, gamma0) (two float 4 x 4 solves) against
    first_order.constant_sensitivities (numpy's solve), to round-off."""
    from fmus.guidance import first_order as fo

    sol = vacuum_bvp_states[where]
    ref = fo.constant_sensitivities(sol)
    got = fo._sensitivities_floats(sol)
    assert np.all(np.abs(got - ref) <= 1e-11 * np.abs(ref).max(axis=0))


@needs_numba
@pytest.mark.parametrize("where", ["stage1", "near_staging", "stage2"])
def test_compiled_body_newton_equals_numpy(monkeypatch, vacuum_bvp_states, where):
    """pulses.solve_body_bvp (body-axes pulses, effective force T~, no scale projection) compiled against numpy:
    the same iterations and message, the unknowns, Jacobian and path to round-off."""
    sol = vacuum_bvp_states[where]
    st = sol.state
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    ref, sched = pu.solve_with_body_pulses(st, TARGETS, D, sol)
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    codes = []
    body = kernels_law.body_newton
    monkeypatch.setattr(kernels_law, "body_newton", lambda *a: codes.append(1) or body(*a))
    got = pu.solve_body_bvp(st, TARGETS, D, sched, sol)
    assert codes and ref.converged and got.converged
    assert (got.message, got.iterations, got.nfev) == (ref.message, ref.iterations, ref.nfev)
    _close([got.lambda_h, got.c_u, got.c_w, got.t_f_s, got.weight_f_lb],
           [ref.lambda_h, ref.c_u, ref.c_w, ref.t_f_s, ref.weight_f_lb])
    _close(got.jacobian, ref.jacobian, abs_=1e-12 * np.max(np.abs(ref.jacobian)))
    assert [a.thrust_lbf for a in got.path.arcs] == pytest.approx([a.thrust_lbf for a in ref.path.arcs], rel=1e-14)
    t = np.linspace(st.t0_s, ref.t_f_s, 5)
    _close(got.evaluate(t).h_ft, ref.evaluate(t).h_ft)
    _close(got.sensitivity(), ref.sensitivity(), abs_=1e-12 * np.max(np.abs(ref.sensitivity())))


@needs_numba
@pytest.mark.parametrize("inner", [3, 6])
@pytest.mark.parametrize("where", ["stage1", "stage2"])
def test_compiled_nested_corrections_equal_numpy(monkeypatch, vacuum_bvp_states, where, inner):
    """experimental.second_order_P2 (first_pulse_plus's eps^2 P2 with its nested corrections eps P1x from the
    points of the path on their shared tail rule) compiled in one call, against the numpy path
    (residual_and_jacobian, numpy solve, first_order_P1x_tails, perturbation_wind, first_order_integrand):
    coupling and control (which carry the nested P1x) and their near-cancelling sum to 1e-12 of their size."""
    from fmus.guidance import experimental as ex

    sol, sched = pu.solve_with_pulses(vacuum_bvp_states[where].state, TARGETS, D, vacuum_bvp_states[where])
    # the whole eps^2 P2 (outer nodes, eps g0, H0_aa, the complex-step P0 g_alpha, the sums) in one call
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    ref2 = ex.second_order_P2(sol, TARGETS, D, sched, 4, inner)
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    assert ex._second_order_P2_compiled([((sol.lambda_h, sol.c_u, sol.c_w, sol.t_f_s), sol.state)], TARGETS, D,
                                        sched, 4, inner) is not None
    got2 = ex.second_order_P2(sol, TARGETS, D, sched, 4, inner)
    assert (got2.status, got2.n_nodes, got2.message) == (ref2.status, ref2.n_nodes, ref2.message)
    scale = abs(ref2.coupling_s) + abs(ref2.control_s)  # P2 is their near-cancelling sum
    for a, b in ((got2.P2_s, ref2.P2_s), (got2.coupling_s, ref2.coupling_s), (got2.control_s, ref2.control_s)):
        assert abs(a - b) <= 1e-12 * scale


@needs_numba
def test_compiled_P2x_in_one_call_equals_numpy(monkeypatch, vacuum_bvp_states):
    """experimental.second_order_P2x with its three evaluations of eps^2 P2 in one compiled call
    (kernels_law.second_order_P2_many) against the numpy path one by one: P2 at the state to 1e-12, P2x
    (forward differences over 1e-4 ft/s and 4e-8 rad, which magnify the round-off of P2) to 1e-6."""
    from fmus.guidance import experimental as ex

    sol, sched = pu.solve_with_pulses(vacuum_bvp_states["stage1"].state, TARGETS, D, vacuum_bvp_states["stage1"])
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    ref, ref_P2, msg0 = ex.second_order_P2x(sol.state, TARGETS, D, sol, sched, n_nodes=4, inner_nodes=3)
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    cases = [((sol.lambda_h, sol.c_u, sol.c_w, sol.t_f_s), sol.state)]
    assert ex._second_order_P2_compiled(cases, TARGETS, D, sched, 4, 3) is not None
    got, got_P2, msg1 = ex.second_order_P2x(sol.state, TARGETS, D, sol, sched, n_nodes=4, inner_nodes=3)
    assert msg0 == msg1 == "ok"
    assert abs(got_P2 - ref_P2) <= 1e-12 * abs(ref_P2)
    np.testing.assert_allclose(got, ref, rtol=1e-6)


def test_one_off_solve_keeps_to_the_python_newton(monkeypatch):
    """``bvp.solve(..., compiled=False)`` and the shooting's zeroth-order start (one solve in a process that
    may never fly the law) do not reach the compiled Newton, and so never import numba for it; with the
    kernels on and ``compiled`` left at None the same solve does reach it (what makes this test able to fail)."""
    from fmus.openloop import shooting

    calls = []

    def sentinel(*args):
        calls.append(args)
        return None  # "not converged": the Python iteration runs, as after a kernel failure

    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    monkeypatch.setattr(kernels, "_numba_installed", lambda: True)
    monkeypatch.setattr(bvp, "_newton_compiled", sentinel)
    problem = shooting.ShootingProblem()
    r = shooting.zeroth_order_solution(problem)
    assert r.status == "converged" and calls == []
    again = bvp.solve(r.state, bvp.Targets(problem.h_f_ft, problem.V_f_ft_s, problem.gamma_f_rad), problem.data)
    assert calls, "with compiled=None and the kernels on, the solve should have tried the compiled Newton"
    assert again.status == "converged" and float(again.t_f_s) == float(r.t_f_s)
