"""The optional compiled chapter 8 kernel (fmus/guidance/kernels_ch8.py) against the numpy collocation path.

Reference: :func:`fmus.guidance.chapter8_collocation.first_order_multipliers_ch8_collocation` with
``ALS_GUIDANCE_JIT=0`` (the numpy path, itself checked against the DOP853 integration of chapter 8 and
the chapter 5 quadratures in test_chapter8*.py): the corrected multipliers, the first-order terms and
tau_1f to 1e-12 relative at states in stage 1, just before staging and in stage 2, vacuum, local and
body pulses; A(tau) and G(tau) node by node; the terminal pieces; the lambda rows of Phi, which the
collocation integrates exactly (lambda_w' = lambda_h, lambda_u' = lambda_h' = 0: Eqs. 4.26-4.28).
Skipped without numba (the ``[fast]`` extra); the switch tests run either way.
"""
from __future__ import annotations


import numpy as np
import pytest

from fmus.guidance import bvp, kernels
from fmus.guidance import chapter8 as c8
from fmus.guidance import chapter8_collocation as cc
from fmus.guidance import pulses as pu
from fmus.vehicle.model import VehicleData
from tests.conftest import needs_numba

D = VehicleData()
TARGETS = bvp.Targets()



def _problem(sol, frame):
    if frame == "vacuum":
        return sol, None
    if frame == "local":
        s, sched = pu.solve_with_pulses(sol.state, TARGETS, D, sol)
    else:
        s, sched = pu.solve_with_body_pulses(sol.state, TARGETS, D, sol)
    assert s.converged, s.message
    return s, sched


def _both(monkeypatch, sol, sched):
    c = c8.constants_from_bvp(sol)
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    ref = cc.first_order_multipliers_ch8_collocation(c, D, sol.path, sched)
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    got = cc.first_order_multipliers_ch8_collocation(c, D, sol.path, sched)
    return got, ref


@needs_numba
@pytest.mark.parametrize("frame", ["vacuum", "local", "body"])
@pytest.mark.parametrize("where", ["stage1", "near_staging", "stage2"])
def test_kernel_equals_the_numpy_collocation(monkeypatch, vacuum_bvp_states, where, frame):
    sol, sched = _problem(vacuum_bvp_states[where], frame)
    got, ref = _both(monkeypatch, sol, sched)
    assert got.status == ref.status == "ok", (got.message, ref.message)
    assert "(compiled)" in got.message and "(compiled)" not in ref.message
    for name in ("lambda_V", "lambda_gamma"):
        assert getattr(got, name) == pytest.approx(getattr(ref, name), rel=1e-12, abs=0.0), name
    # The first-order terms and tau_1f to 1e-12 of the multipliers they correct / of the horizon.
    assert got.lambda_V1 == pytest.approx(ref.lambda_V1, rel=0.0, abs=1e-12 * abs(ref.lambda_V))
    assert got.lambda_gamma1 == pytest.approx(ref.lambda_gamma1, rel=0.0, abs=1e-12 * abs(ref.lambda_gamma))
    assert got.tau_1f_s == pytest.approx(ref.tau_1f_s, rel=0.0, abs=1e-12 * (sol.t_f_s - sol.state.t0_s))
    assert got.H0_tf == pytest.approx(ref.H0_tf, rel=1e-14, abs=0.0)
    assert got.nfev == ref.nfev


def _nodes(sol, sched, n=60):
    c = c8.constants_from_bvp(sol)
    prob = c8._Problem(c, D, sched)
    brk = c8._breaks(c, D, sched)
    tau = np.concatenate([np.linspace(lo, hi, n + 2)[1:-1] for lo, hi in zip(brk[:-1], brk[1:])])
    st = sol.path.states(tau)
    z = np.stack([st.w_ft_s, st.u_ft_s, st.h_ft, c.C_w + c.lambda_h * (tau - c.t0_s), np.full_like(tau, c.C_u),
                  np.full_like(tau, c.lambda_h)])
    return prob, tau, z


@needs_numba
@pytest.mark.parametrize("frame", ["vacuum", "local", "body"])
def test_coefficients_node_by_node(vacuum_bvp_states, frame):
    """A(tau) and G(tau) (complex step through the compiled model) against the numpy pass at the same nodes:
    each entry within 1e-12 of the largest entry of its row (the complex-step round-off of the entries that
    vanish in exact arithmetic, e.g. d(du/dt)/dw ~ 1e-19, differs between the two)."""
    from fmus.guidance import kernels_ch8 as k8

    sol, sched = _problem(vacuum_bvp_states["stage1"], frame)
    prob, tau, z = _nodes(sol, sched)
    A0, G0 = cc._coefficients(prob, tau, z)
    n, T, m, fr, a1, a2, _ = cc._setup(prob, tau)
    A1, G1 = k8.coefficients(z, m, n, T, fr, a1, a2, D)
    row = np.max(np.abs(A0), axis=2, keepdims=True)
    assert np.all(np.abs(A1 - A0) <= 1e-12 * row)
    np.testing.assert_array_equal(A1[:, 3:, :], A0[:, 3:, :])  # the lambda rows: exact
    np.testing.assert_allclose(G1, G0, rtol=1e-12, atol=1e-12 * np.max(np.abs(G0)))


@needs_numba
@pytest.mark.parametrize("frame", ["vacuum", "local"])
def test_terminal_pieces(vacuum_bvp_states, frame):
    sol, sched = _problem(vacuum_bvp_states["near_staging"], frame)
    c = c8.constants_from_bvp(sol)
    prob = c8._Problem(c, D, sched)
    zf = np.array([*(float(x) for x in (sol.path.terminal()[0].w_ft_s, sol.path.terminal()[0].u_ft_s,
                                        sol.path.terminal()[0].h_ft)),
                   c.C_w + c.lambda_h * (c.t_f_s - c.t0_s), c.C_u, c.lambda_h])
    ref = cc._terminal_pieces(prob, zf)
    out, mdot = cc._terminal_pieces_compiled(prob, zf)
    got = (out[0:3], out[3:6], out[6:9], out[9] * mdot, out[10])
    for r, g in zip(ref, got):
        r, g = np.atleast_1d(r), np.atleast_1d(g)
        np.testing.assert_allclose(g, r, rtol=1e-12, atol=1e-12 * np.max(np.abs(r)))


@pytest.mark.parametrize("jit", ["0", "1"])
def test_lambda_rows_of_phi_are_exact(monkeypatch, vacuum_bvp_states, jit):
    """lambda1(t_f) = Phi_lambda lambda1(t) + ...: Phi's lambda rows are [[1, 0, t_f - t], [0, 1, 0], [0, 0, 1]]
    (Eqs. 4.26-4.28), which the collocation integrates exactly; both paths keep them to round-off (the earlier
    6s x 6s stage solve lost 3e-9 absolute on t_f - t)."""
    if jit == "1" and not kernels._numba_installed():
        pytest.skip("numba (the [fast] extra) not installed")
    monkeypatch.setenv(kernels.ENV_SWITCH, jit)
    sol = vacuum_bvp_states["stage1"]
    c = c8.constants_from_bvp(sol)
    captured = {}
    real = cc._result

    def spy(c_, Phi, zp, *args):
        captured["Phi"] = Phi.copy()
        return real(c_, Phi, zp, *args)

    monkeypatch.setattr(cc, "_result", spy)
    cc.first_order_multipliers_ch8_collocation(c, D, sol.path)
    exact = np.array([[1.0, 0.0, c.t_f_s - c.t0_s], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(captured["Phi"][3:], exact, rtol=0.0, atol=1e-12)


def test_switch_off_or_no_numba_runs_the_numpy_path(monkeypatch, vacuum_bvp_states):
    """ALS_GUIDANCE_JIT=0 (or numba absent): no "(compiled)" in the message, numba never asked for."""
    from fmus.guidance import kernels_ch8 as k8

    sol = vacuum_bvp_states["stage2"]
    c = c8.constants_from_bvp(sol)

    def boom(*args, **kwargs):
        raise AssertionError("the compiled kernel ran")

    monkeypatch.setattr(k8, "collocation", boom)
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    r = cc.first_order_multipliers_ch8_collocation(c, D, sol.path)
    assert r.status == "ok" and "(compiled)" not in r.message
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    monkeypatch.setattr(kernels, "_numba_installed", lambda: False)
    r = cc.first_order_multipliers_ch8_collocation(c, D, sol.path)
    assert r.status == "ok" and "(compiled)" not in r.message


@needs_numba
def test_a_non_finite_kernel_result_falls_back_on_the_numpy_path(monkeypatch, vacuum_bvp_states):
    from fmus.guidance import kernels_ch8 as k8

    sol = vacuum_bvp_states["stage2"]
    c = c8.constants_from_bvp(sol)
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    monkeypatch.setattr(k8, "collocation", lambda *a, **k: np.full((6, 4), np.nan))
    r = cc.first_order_multipliers_ch8_collocation(c, D, sol.path)
    assert r.status == "ok" and "(compiled)" not in r.message


@needs_numba
def test_path_u_equals_the_closed_form_states(vacuum_bvp_states):
    """The u > 0 check of chapter8_law (33 points of the path) by the kernel: the path's own states to 1e-12."""
    from fmus.guidance import kernels_ch8 as k8

    for sol in vacuum_bvp_states.values():
        for s, _ in (_problem(sol, "vacuum"), _problem(sol, "local")):
            t = np.linspace(s.state.t0_s, s.t_f_s, 33)
            np.testing.assert_allclose(k8.path_u(s.path, t), s.path.states(t).u_ft_s, rtol=1e-12, atol=0.0)


@pytest.mark.parametrize("frame", ["vacuum", "local"])
def test_lambda_rows_of_the_numpy_coefficients_are_exact(vacuum_bvp_states, frame):
    """The block stage solve of both paths takes A's lambda rows as exactly (0 0 0 0 0 1; 0; 0) (Eqs. 4.26-4.28):
    the complex-step A of the numpy pass has exactly these (no numba needed)."""
    sol, sched = _problem(vacuum_bvp_states["near_staging"], frame)
    prob, tau, z = _nodes(sol, sched)
    A, _ = cc._coefficients(prob, tau, z)
    exact = np.zeros((3, 6))
    exact[0, 5] = 1.0
    assert np.array_equal(A[:, 3:, :], np.broadcast_to(exact, (tau.size, 3, 6)))
