"""Chapter 8's linear boundary-value problem by Gauss-Legendre collocation on fixed steps (the fast path).

The same equations as :func:`fmus.guidance.chapter8.first_order_multipliers_ch8`
(Eqs. 8.19-8.30: the state-transition matrix Phi of the perturbed Euler-Lagrange
equations, its particular solution, the 4x4 terminal system of 8.27-8.28), solved
differently, for the closed-loop orders ``first_ch8`` and ``first_pulse_ch8``:

* the zeroth-order path z0(tau) = (w, u, h, lambda_w, lambda_u, lambda_h) is the
  closed form of the converged boundary-value problem (:class:`~fmus.guidance.zeroth_order.ZerothOrderPath`,
  which agrees with chapter 8's numerically integrated path to about 1e-10);
* the system d/dtau [y1; lambda1] = A(tau) [y1; lambda1] + G(tau) is linear, and A and G
  depend on z0 only: they are evaluated at every collocation node of every step in one
  vectorised pass (complex step through :func:`fmus.vehicle.model.equations_of_motion`,
  exactly as chapter 8's right-hand side does node by node);
* each step's propagator comes from the s-stage Gauss-Legendre collocation method
  (order 2s, A-stable), all steps solved at once (one batched linear solve), and the
  steps are chained: Phi_{k+1} = P_k Phi_k, z_p,k+1 = P_k z_p,k + q_k. The lambda rows of A
  are exactly (0 0 0 0 0 1; 0; 0) (Eqs. 4.26-4.28), so the lambda stage values are explicit
  and only the y stages are solved (a 3s x 3s system per step, better conditioned than the
  full 6s x 6s one, which lost ~1e-11 relative).
* with numba installed (the ``[fast]`` extra) and ``ALS_GUIDANCE_JIT`` not ``0``, all of it
  runs as one compiled loop (:mod:`fmus.guidance.kernels_ch8`: the same steps, equal to this
  numpy path to round-off, tests/test_kernels_ch8.py); a non-finite result falls back on numpy.

Steps are uniform within each piece between staging and pulse edges (where A and G jump).
With the defaults (5 stages, steps of at most :data:`DEFAULT_MAX_STEP_S`) the multipliers
equal the reference integration (DOP853, rtol 1e-12) to about 1e-10 relative
(tests/test_chapter8_collocation.py). No module-level mutable state.
"""
from __future__ import annotations

import math
import time
from typing import Optional

import numpy as np

from fmus.guidance.chapter8 import (Chapter8Result, ZerothConstants, _FD_THETA, _CS, _Problem, _breaks,
                                    multipliers_to_wind, optimal_pitch, solve_terminal_conditions)
from fmus.guidance import kernels, kernels_ch8
from fmus.guidance.perturbation import engines_at
from fmus.guidance.pulse_schedule import PulseSchedule
from fmus.guidance.zeroth_order import ZerothOrderPath
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

__all__ = ["DEFAULT_STAGES", "DEFAULT_MAX_STEP_S", "gauss_collocation_tableau",
           "first_order_multipliers_ch8_collocation"]

#: Collocation stages per step (order 2 s = 10).
DEFAULT_STAGES = 5

#: Longest step, s. Measured against DOP853 at rtol 1e-12 at seven states of the first_pulse loop
#: (35 s to 366 s, vacuum and pulse problems): corrected multipliers within 1.4e-10 relative
#: (5 stages, 8 s; the worst at 35 s), where chapter 8's closed-loop default (DOP853, rtol 1e-8)
#: is within 2e-9.
DEFAULT_MAX_STEP_S = 8.0


def gauss_collocation_tableau(stages: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Butcher tableau (a, b, c) of the ``stages``-stage Gauss-Legendre collocation method on [0, 1].

    c: the Gauss-Legendre nodes, b: their weights, a_ij = int_0^{c_i} l_j(s) ds with l_j the
    Lagrange basis polynomials of the nodes.
    """
    x, w = np.polynomial.legendre.leggauss(int(stages))
    c = 0.5 * (x + 1.0)
    b = 0.5 * w
    s = len(c)
    a = np.empty((s, s))
    for j in range(s):
        others = np.delete(c, j)
        lj = np.polynomial.Polynomial.fromroots(others) / np.prod(c[j] - others)
        Lj = lj.integ()
        a[:, j] = Lj(c) - Lj(0.0)
    return a, b, c


def _tableau_read_only(stages: int):
    a, b, c = gauss_collocation_tableau(stages)
    for x in (a, b, c):
        x.setflags(write=False)
    return a, b, c


#: Tableaus computed once at import (read-only arrays: no mutable module state).
_TABLEAUS = {s: _tableau_read_only(s) for s in range(2, 9)}


def _terminal_pieces(prob: _Problem, z: np.ndarray):
    """:meth:`chapter8._Problem.terminal_pieces` with the complex-step directions in one evaluation."""
    tau = prob.c.t_f_s
    n, T, frame, a1, a2, kw = prob.setup(tau)
    m = prob.mass(tau)
    y, lam = z[:3], z[3:]
    theta = float(optimal_pitch(z[3], z[4], T, frame, a1, a2))
    f0 = prob.f0(y, theta, m, n, kw)
    g0 = prob.g(y, theta, m, n, kw)
    # Columns: y + i h e_j (j = 0, 1, 2), then m + i h m.
    yc = y[:, None] + np.concatenate([1j * _CS * np.eye(3), np.zeros((3, 1))], axis=1)
    mc = m + np.array([0.0, 0.0, 0.0, 1.0]) * (1j * _CS * m)
    fc = np.imag(prob.f0(yc, theta, mc, n, kw))
    lam_f0y = lam @ (fc[:, :3] / _CS)
    mdot = -prob.data.mass_flow_slug_s(1 if n == prob.data.engines_stage1 else 2)
    dH_dm = lam @ (fc[:, 3] / (_CS * m))
    return f0, g0, lam_f0y, dH_dm * mdot, float(lam @ f0)


def _setup(prob: _Problem, tau: np.ndarray):
    """Vectorised :meth:`chapter8._Problem.setup` and mass at node times (all strictly inside pieces)."""
    d = prob.data
    n = engines_at(tau, d)
    T = np.where(n == d.engines_stage1, d.thrust_vac_lbf(1), d.thrust_vac_lbf(2))
    m = np.asarray(model.mass_slug(tau, prob.c.t0_s, prob.c.m0_slug, d), dtype=float)
    if prob.pulses is None:
        zero = np.zeros_like(tau)
        return n, T, m, "local", zero, zero, None
    a1, a2 = prob.pulses.values(tau)
    return n, T, m, prob.pulses.frame, np.asarray(a1, dtype=float), np.asarray(a2, dtype=float), \
        prob.pulses.kwargs(tau)


def _tile(x, k: int):
    return None if x is None else np.tile(x, k)


def _tile_kw(kw, k: int):
    return None if kw is None else {key: np.tile(v, k) for key, v in kw.items()}


def _coefficients(prob: _Problem, tau: np.ndarray, z: np.ndarray):
    """A(tau) (K, 6, 6) and G(tau) (K, 6) at the nodes, z (6, K) the zeroth-order path there.

    The same complex-step derivatives as :meth:`chapter8._Problem.rhs` and
    :meth:`~chapter8._Problem.forcing`, every node and direction in one evaluation each.
    """
    K = tau.size
    n, T, m, frame, a1, a2, kw = _setup(prob, tau)
    eye6 = 1j * _CS * np.eye(6)
    # A: the six complex-step directions of the canonical field, shape (6 directions x K nodes).
    zc = (z[:, None, :] + eye6[:, :, None]).reshape(6, 6 * K)
    Fc = prob.field(None, zc, _tile(m, 6), _tile(n, 6), _tile(T, 6), frame, _tile(a1, 6), _tile(a2, 6),
                    _tile_kw(kw, 6))
    A = np.imag(Fc).reshape(6, 6, K) / _CS  # [row, direction j, node]
    A = np.transpose(A, (2, 0, 1))  # (K, 6, 6): A[k, i, j] = d field_i / d z_j
    # G = [g + f_theta theta_eps; -g_y^T lambda0] (Eq. 8.30 with f_uy = 0).
    y, lam = z[:3], z[3:]
    theta = optimal_pitch(z[3], z[4], T, frame, a1, a2)
    g0 = prob.g(y, theta, m, n, kw)
    th3 = np.concatenate([theta, theta + _FD_THETA, theta - _FD_THETA]) + 1j * _CS
    f3 = np.imag(prob.f0(np.tile(y, 3), th3, _tile(m, 3), _tile(n, 3), _tile_kw(kw, 3))) / _CS
    f_th = f3[:, :K]
    h_p = np.sum(lam * f3[:, K:2 * K], axis=0)
    h_m = np.sum(lam * f3[:, 2 * K:], axis=0)
    h_thth = (h_p - h_m) / (2 * _FD_THETA)
    # g at (y, theta + i h) and at (y + i h e_j, theta), j = 0, 1, 2.
    eye3 = 1j * _CS * np.eye(3)
    yc = np.concatenate([y.astype(complex)] + [y + eye3[:, j][:, None] for j in range(3)], axis=1)
    thc = np.concatenate([theta + 1j * _CS, theta, theta, theta])
    gc = np.imag(prob.g(yc, thc, _tile(m, 4), _tile(n, 4), _tile_kw(kw, 4))) / _CS
    g_th = gc[:, :K]
    theta_eps = -np.sum(lam * g_th, axis=0) / h_thth
    g_y = gc[:, K:].reshape(3, 3, K)  # [component i, direction j, node]
    G = np.concatenate([g0 + f_th * theta_eps, -np.einsum("ijk,ik->jk", g_y, lam)]).T  # (K, 6)
    return A, G


def first_order_multipliers_ch8_collocation(c: ZerothConstants, data: VehicleData, path: ZerothOrderPath,
                                            pulses: Optional[PulseSchedule] = None,
                                            targets: Optional[tuple[float, float, float]] = None, *,
                                            stages: int = DEFAULT_STAGES,
                                            max_step_s: float = DEFAULT_MAX_STEP_S) -> Chapter8Result:
    """First-order multipliers at t0 by the expanded Euler-Lagrange equations, collocation. Eqs. (8.19)-(8.30).

    Parameters
    ----------
    c : ZerothConstants
        The zeroth-order solution from the current state.
    data : VehicleData
        The full problem.
    path : ZerothOrderPath
        The closed form of the same solution (``BVPResult.path``): z0 at the nodes.
    pulses : PulseSchedule, optional
        The pulses the zeroth-order problem carries.
    targets : (h_f ft, V_f ft/s, gamma_f rad), optional
        Only to report the terminal error of the zeroth-order path.
    stages : int
        Gauss-Legendre collocation stages per step (order 2 stages).
    max_step_s : float
        Longest step, s.

    Returns
    -------
    Chapter8Result
        As :func:`fmus.guidance.chapter8.first_order_multipliers_ch8` (no profile, no
        magnitude scale); ``nfev`` counts the nodes at which A and G were evaluated.
    """
    t_wall = time.perf_counter()
    if not (math.isfinite(max_step_s) and max_step_s > 0.0):
        raise ValueError(f"max_step_s = {max_step_s!r} s: expected a finite number > 0")
    prob = _Problem(c, data, pulses)
    a, b, cn = _TABLEAUS[stages] if stages in _TABLEAUS else gauss_collocation_tableau(stages)
    s = len(cn)
    breaks = _breaks(c, data, pulses)
    starts, hs = [], []
    for lo, hi in zip(breaks[:-1], breaks[1:]):
        k = max(1, int(math.ceil((hi - lo) / max_step_s)))
        h = (hi - lo) / k
        starts.extend(lo + h * np.arange(k))
        hs.extend([h] * k)
    t_k = np.asarray(starts)
    h_k = np.asarray(hs)
    N = len(t_k)
    tau = (t_k[:, None] + h_k[:, None] * cn[None, :]).ravel()  # (N s,) nodes, step-major
    sf = path.terminal()[0]
    zf = np.array([float(sf.w_ft_s), float(sf.u_ft_s), float(sf.h_ft), c.C_w + c.lambda_h * (c.t_f_s - c.t0_s),
                   c.C_u, c.lambda_h])
    if kernels.available():  # the compiled loop (optional, numba): the same steps, to round-off
        Y = kernels_ch8.collocation(path, data, tau, h_k, a, b, pulses)
        out, mdot = _terminal_pieces_compiled(prob, zf)
        if np.isfinite(Y).all() and np.isfinite(out).all():
            return _result(c, Y[:, :3], Y[:, 3], zf, out[0:3], out[3:6], out[6:9], float(out[9]) * mdot,
                           float(out[10]), targets, s, N, t_wall, " (compiled)")
        # not finite: the numpy path decides what is wrong
    Phi, zp = _propagate(prob, path, c, tau, t_k, h_k, a, b)
    return _result(c, Phi, zp, zf, *_terminal_pieces(prob, zf), targets, s, N, t_wall, "")


def _terminal_pieces_compiled(prob: _Problem, zf: np.ndarray):
    """:func:`_terminal_pieces` by :func:`fmus.guidance.kernels_ch8.terminal_pieces`: its array (f0, g0,
    lambda0^T f0_y, dH0/dm, H0) and dm/dt (slug/s) at t_f."""
    tau = prob.c.t_f_s
    n, T, frame, a1, a2, _ = prob.setup(tau)
    m = prob.mass(tau)
    pul = prob.pulses is not None
    out = kernels_ch8.terminal_pieces(zf, m, n, T, frame, a1 if pul else None, a2 if pul else None, prob.data)
    return out, -prob.data.mass_flow_slug_s(1 if n == prob.data.engines_stage1 else 2)


def _propagate(prob: _Problem, path: ZerothOrderPath, c: ZerothConstants, tau, t_k, h_k, a, b):
    """[Phi | z_p] at t_f by the numpy path: A and G at every node in one pass, the step systems in one
    batched solve, the steps chained."""
    N = len(t_k)
    s = len(b)
    st = path.states(tau)
    lw = c.C_w + c.lambda_h * (tau - c.t0_s)
    z = np.stack([st.w_ft_s, st.u_ft_s, st.h_ft, lw, np.full_like(tau, c.C_u), np.full_like(tau, c.lambda_h)])
    A, G = _coefficients(prob, tau, z)
    A = A.reshape(N, s, 6, 6)
    G = G.reshape(N, s, 6)
    # Collocation: X_i = x_k + h sum_j a_ij (A_j X_j + G_j), for the seven columns [I | 0] (x_k = e_c)
    # and [0 | 1] (x_k = 0, with G). The lambda rows of A are exactly (0 0 0 0 0 1; 0; 0) (the field's
    # lambda equations, Eqs. 4.26-4.28), so the lambda stages are explicit and only the y stages need a
    # solve, (I - h a x A_yy) Y = x_y + h a (A_yl Lam + G_y): a 3s x 3s system per step (the full 6s x 6s
    # one mixed the lambda rows with the y rows of h A_yl, ~1e4 larger, and lost ~1e-11 relative).
    hh = h_k[:, None]
    Lam = np.zeros((N, s, 3, 7))  # lambda stage values (w, u, h) per column
    Lam[:, :, 0, 3] = 1.0
    Lam[:, :, 1, 4] = 1.0
    Lam[:, :, 2, 5] = 1.0
    Lam[:, :, 0, 5] = hh * (a @ np.ones(s))  # lambda_w = lambda_w,k + (tau - t_k) lambda_h,k
    Lam[:, :, 1, 6] = hh * (G[:, :, 4] @ a.T)  # h sum_j a_ij G_u,j
    Lam[:, :, 2, 6] = hh * (G[:, :, 5] @ a.T)
    Lam[:, :, 0, 6] = hh * ((Lam[:, :, 2, 6] + G[:, :, 3]) @ a.T)
    Ayy, Ayl = A[:, :, :3, :3], A[:, :, :3, 3:]
    F = Ayl @ Lam  # (N, s, 3, 7)
    F[:, :, :, 6] += G[:, :, :3]
    rhs = h_k[:, None, None, None] * np.einsum("ij,njrc->nirc", a, F)
    for r in range(3):
        rhs[:, :, r, r] += 1.0
    hAyy = h_k[:, None, None, None] * Ayy  # (N, s, 3, 3)
    M = (-a)[None, :, None, :, None] * hAyy.transpose(0, 2, 1, 3)[:, None, :, :, :]  # (N, s, 3, s, 3)
    for i in range(s):
        M[:, i, :, i, :] += np.eye(3)
    Ys = np.linalg.solve(M.reshape(N, 3 * s, 3 * s), rhs.reshape(N, 3 * s, 7)).reshape(N, s, 3, 7)
    # x_{k+1} = x_k + h sum_i b_i (A_i X_i + G_i): the step as a 7 x 7 affine map [P q; 0 1].
    step = np.zeros((N, 6, 7))
    step[:, :3] = h_k[:, None, None] * np.tensordot(b, Ayy @ Ys + F, axes=(0, 1))
    dl = np.zeros((N, s, 3, 7))
    dl[:, :, 0] = Lam[:, :, 2]  # L Lam: lambda_w' = lambda_h
    dl[:, :, :, 6] += G[:, :, 3:]
    step[:, 3:] = h_k[:, None, None] * np.tensordot(b, dl, axes=(0, 1))
    step[:, :, :6] += np.eye(6)
    # Chain the steps: Y <- [P q] [Y; 1], Y = [Phi (6 x 3) | zp] from [0; I | 0].
    Y = np.zeros((7, 4))
    Y[3:6, :3] = np.eye(3)
    Y[6, 3] = 1.0
    for k in range(N):
        Y[:6] = step[k] @ Y
    return Y[:6, :3], Y[:6, 3]


def _result(c: ZerothConstants, Phi, zp, zf, f0, g0, lam_f0y, Hdot, H0f, targets, s: int, N: int, t_wall: float,
            how: str) -> Chapter8Result:
    """The terminal conditions (8.27)-(8.28) and the result."""
    lamf = zf[3:]
    qv, resid = solve_terminal_conditions(Phi, zp, f0, g0, lam_f0y, Hdot, lamf)  # Eqs. (8.27)-(8.28)
    lam1 = qv[:3]
    lamV1, lamg1 = multipliers_to_wind(lam1[0], lam1[1], c.V0_ft_s, c.gamma0_rad)
    lamV0, lamg0 = multipliers_to_wind(c.C_w, c.C_u, c.V0_ft_s, c.gamma0_rad)
    if targets is not None:
        hf, Vf, gf = targets
        err = zf[:3] - np.array([-Vf * math.sin(gf), Vf * math.cos(gf), hf])
    else:
        err = np.full(3, np.nan)
    ok = bool(np.all(np.isfinite(qv))) and resid < 1e-8
    return Chapter8Result(lambda1_cartesian=lam1, lambda_V1=float(lamV1), lambda_gamma1=float(lamg1),
                          lambda_V0=float(lamV0), lambda_gamma0=float(lamg0), tau_1f_s=float(qv[3]),
                          status="ok" if ok else "failed",
                          message=(f"collocation ({s} stages, {N} steps){how}; 4x4 solve residual {resid:.2e}; "
                                   f"H0(t_f) = {H0f:.12f}"),
                          residual=resid, nfev=int(N * s), wall_time_s=time.perf_counter() - t_wall,
                          H0_tf=H0f, terminal_state_error=err, profile=None, magnitude_scale=None)
