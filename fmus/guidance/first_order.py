"""First-order HJB correction of the multipliers, chapter 5 and section 6.1.2.

For the current state x = (V0, gamma0) (h0, m0, t0 held) the first-order term of
the optimal return function is the quadrature along the zeroth-order path
(Eqs. 2.26, 5.2, 6.12; sign of ERRATA.md item 17)

    eps P1(x) = int_t0^tf lambda0^T (f_full - f_zeroth) dtau = int F dtau,

and its gradient (Eqs. 2.39, 5.3, 6.13)

    eps P1x = int_t0^tf dF/dx dtau + F(t_f) dt_f/dx,

where dF/dx is the total derivative at fixed time: through the path states
(h, u, w) and multipliers (lambda_u = C_u, lambda_w = C_w + lambda_h (t - t0))
*and* through the variations of the zeroth-order constants p = (lambda_h, C_u,
C_w, t_f) that keep the terminal conditions and H(t_f) = -1 satisfied: the
linear system (5.31), here the implicit function theorem on the boundary-value
residual R(p, x) = (h_f - h_T, u_f - u_T, w_f - w_T, H_f + 1),
dp/dx = -R_p^{-1} R_x.

How the partials are obtained (all exact to round-off):

* path partials d(u, w, h)/d(lambda_h, C_u, C_w) at fixed time: the analytic
  derivatives of the closed-form arcs, :meth:`ZerothOrderPath.partials`
  (G0's :mod:`fmus.guidance.zeroth_order`); the initial-state partials are
  du/du0 = 1, dw/dw0 = 1, dh/dw0 = -(t - t0), with (5.27)-(5.28) for
  (u0, w0) in terms of (V0, gamma0);
* the integrand's gradient in (h, u, w, lambda_u, lambda_w): complex-step
  differentiation of :func:`fmus.guidance.perturbation.first_order_integrand`
  composed with the frame transformation (4.11)-(4.17) and the pitch law
  (4.25) (or 6.16 with body-axes pulses) -- the vehicle model is complex-step
  safe;
* R_p: G0's analytic Jacobian of the BVP residual (:func:`fmus.guidance.bvp.residual_and_jacobian`,
  (5.29)-(5.38)) and :meth:`fmus.guidance.bvp.BVPResult.sensitivity`; checked against
  re-solved boundary-value problems in the tests.

Quadrature: Gauss-Legendre with ``n_nodes`` per arc (the arcs split at staging
and at pulse edges, where the integrand has kinks); tests/test_first_order.py
shows the convergence in the node count. Pulses are held fixed when
differentiating (ERRATA.md, "What the report leaves open").

Units: multipliers in the minimum-time normalisation (H(t_f) = -1):
lambda_V in s/(ft/s) (s^2/ft), lambda_gamma in s/rad; P1 in s.

The guidance orders ``first``, ``first_pulse`` and ``first_pulse_body`` of
:class:`fmus.guidance.law.GuidanceLaw` are the strategy classes at the end of
this module (:class:`FirstOrderStrategy`, :class:`FirstPulseStrategy`,
:class:`FirstPulseBodyStrategy`).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from dataclasses import replace as dc_replace
from typing import Optional

import numpy as np

from fmus.guidance import bvp, kernels
from fmus.guidance.bvp import BVPResult
from fmus.guidance.hamiltonian_control import minimize_hamiltonian, vacuum_alpha_rad
from fmus.guidance.perturbation import engines_at, first_order_integrand
from fmus.guidance.pulses import PulseSchedule, arc_nodes, solve_with_body_pulses, solve_with_pulses
from fmus.guidance.strategy import Control
from fmus.guidance.frames import cartesian_to_wind_multipliers, cartesian_to_wind_state
from fmus.guidance.zeroth_order import ZerothOrderPath
from fmus.vehicle.model import VehicleData

_CS = 1e-30

#: Default Gauss-Legendre nodes per arc (measured at t0 = 35 s: P1x within 3e-14 of 96 nodes;
#: 8 nodes 6e-5, 12 nodes 1e-7, 16 nodes 8e-10).
DEFAULT_NODES = 24


@dataclass(frozen=True)
class FirstOrderResult:
    """Result of :func:`first_order_correction`.

    Attributes
    ----------
    P1_s : float
        eps P1, the first-order change of the optimal final time, s.
    P1x : ndarray, shape (2,)
        eps dP1/d(V0, gamma0): s/(ft/s), s/rad.
    lambda0 : ndarray, shape (2,)
        Zeroth-order multipliers (lambda_V, lambda_gamma) at t0 (P0x).
    lambda_corrected : ndarray, shape (2,)
        lambda0 + P1x.
    terminal_term : ndarray, shape (2,)
        F(t_f) dt_f/dx, the terminal part of P1x.
    dp_dx : ndarray, shape (4, 2)
        d(lambda_h, C_u, C_w, t_f)/d(V0, gamma0) from the linear system (5.31).
    t_f0_s : float
        Zeroth-order final time, s.
    n_nodes : int
        Gauss-Legendre nodes per arc.
    status : str
        ``"ok"`` or ``"failed"``.
    message : str
    nfev : int
        Vectorised integrand evaluations (1 real + 5 complex-step over all nodes, 1 at t_f).
    wall_time_s : float
    """

    P1_s: float
    P1x: np.ndarray
    lambda0: np.ndarray
    lambda_corrected: np.ndarray
    terminal_term: np.ndarray
    dp_dx: np.ndarray
    t_f0_s: float
    n_nodes: int
    status: str
    message: str
    nfev: int
    wall_time_s: float

    @property
    def lambda_V(self) -> float:
        """Corrected lambda_V = P0_V + eps P1_V, s/(ft/s)."""
        return float(self.lambda_corrected[0])

    @property
    def lambda_gamma(self) -> float:
        """Corrected lambda_gamma = P0_gamma + eps P1_gamma, s/rad."""
        return float(self.lambda_corrected[1])


# ----------------------------------------------------------------------
# The integrand as a function of the Cartesian path quantities (complex-step safe)

def integrand_cartesian(t_s, h_ft, u_ft_s, w_ft_s, lambda_u, lambda_w, m_slug, data: VehicleData,
                        pulses: Optional[PulseSchedule] = None):
    """F = lambda0^T eps g (5.2, 6.12, 6.20) from Cartesian states and multipliers at times ``t_s``.

    Frame transformation (4.11)-(4.17), pitch law (4.25) (cos, sin) = (-l_u, l_w)/rho
    written as arctan(-l_w/l_u) (valid for l_u < 0, u > 0, checked by the callers),
    body-axes pitch (6.16) theta_p = theta_eff - atan(A_N/(T + A_A)).
    Complex-step safe in every state and multiplier argument.
    """
    return _integrand(_IntegrandContext.at(t_s, data, pulses), h_ft, u_ft_s, w_ft_s, lambda_u, lambda_w, m_slug)


@dataclass(frozen=True)
class _IntegrandContext:
    """What the integrand needs at a set of times besides the states: engines, pulse forces, the
    zeroth-order model (built once per correction and shared by its real and complex-step passes)."""

    n: np.ndarray
    kw: dict
    body: bool
    data: VehicleData
    zeroth_data: Optional[VehicleData]  # None: data.vacuum_flat_earth() (perturbation_wind's default)

    @classmethod
    def at(cls, t_s, data: VehicleData, pulses: Optional[PulseSchedule], zeroth_data=None) -> "_IntegrandContext":
        kw = {} if pulses is None else pulses.kwargs(t_s)
        return cls(engines_at(t_s, data), kw, pulses is not None and pulses.frame == "body", data, zeroth_data)

    def take(self, sl) -> "_IntegrandContext":
        """The context at a subset (slice or index array) of its times."""
        return _IntegrandContext(self.n[sl], {k: v[sl] for k, v in self.kw.items()}, self.body, self.data,
                                 self.zeroth_data)


def _integrand(ctx: _IntegrandContext, h_ft, u_ft_s, w_ft_s, lambda_u, lambda_w, m_slug):
    """:func:`integrand_cartesian` with the time-dependent inputs of ``ctx`` (the same operations)."""
    data = ctx.data
    V = np.sqrt(u_ft_s * u_ft_s + w_ft_s * w_ft_s)  # Eq. (4.16)
    gamma = np.arctan(-w_ft_s / u_ft_s)  # Eq. (4.17), u > 0
    sg, cg = np.sin(gamma), np.cos(gamma)  # once for the frames, the zeroth-order model and the pulses
    lam_V = lambda_u * cg - lambda_w * sg  # Eq. (4.12)
    lam_g = -V * (lambda_u * sg + lambda_w * cg)  # Eq. (4.13)
    theta = np.arctan(-lambda_w / lambda_u)  # Eq. (4.25)
    n, kw = ctx.n, ctx.kw
    if ctx.body:
        T = n * data.thrust_vac_per_engine_lbf
        theta = theta - np.arctan(kw["A_N_lbf"] / (T + kw["A_A_lbf"]))  # Eq. (6.16)
    alpha = theta - gamma
    trig = None
    if isinstance(gamma, np.ndarray) and isinstance(alpha, np.ndarray):
        trig = (sg, cg, np.sin(alpha), np.cos(alpha))
    return first_order_integrand(lam_V, lam_g, h_ft, V, gamma, m_slug, alpha, n, data,
                                 zeroth_data=ctx.zeroth_data, trig=trig, **kw)


def _integrand_gradient(t, h, u, w, lu, lw, m, data, pulses, ctx: Optional[_IntegrandContext] = None,
                        F=None):
    """F and dF/d(h, u, w, lambda_u, lambda_w) at arrays of nodes, by complex step.

    ``ctx``: the :class:`_IntegrandContext` at ``t`` if the caller has it; ``F``: the real
    integrand at the nodes if the caller has computed it already (e.g. with more nodes).
    """
    if ctx is None:
        ctx = _IntegrandContext.at(t, data, pulses)
    args = [np.asarray(a, dtype=float) for a in (h, u, w, lu, lw)]
    if F is None:
        F = _integrand(ctx, *args, m)
    # The five complex-step directions in one vectorised evaluation: row j perturbs argument j.
    shape = (5,) + np.shape(F)
    eye = 1j * _CS * np.eye(5).reshape((5, 5) + (1,) * len(np.shape(F)))
    z = [np.broadcast_to(a, shape) + eye[:, j] for j, a in enumerate(args)]
    grad = np.imag(_integrand(ctx, *z, m)) / _CS
    return np.real(F), grad


# ----------------------------------------------------------------------
# Sensitivities of the zeroth-order constants: the linear system (5.31)

def initial_state_partials(V0_ft_s: float, gamma0_rad: float) -> np.ndarray:
    """d(u0, w0)/d(V0, gamma0), Eq. (5.28): [[cos g, -V sin g], [-sin g, -V cos g]]."""
    s, c = math.sin(gamma0_rad), math.cos(gamma0_rad)
    return np.array([[c, -V0_ft_s * s], [-s, -V0_ft_s * c]])  # Eq. (5.28)


def constant_sensitivities(bvp: BVPResult) -> np.ndarray:
    """d(lambda_h, C_u, C_w, t_f)/d(V0, gamma0): the linear system (5.31) on G0's BVP.

    :meth:`fmus.guidance.bvp.BVPResult.sensitivity` solves J dp/dx0 = -dr/dx0 with
    the analytic Jacobian J of the residual at the solution, x0 = (h0, u0, w0);
    the (u0, w0) columns are mapped to (V0, gamma0) by (5.28).
    """
    st = bvp.state
    return bvp.sensitivity()[:, 1:3] @ initial_state_partials(st.V0_ft_s, st.gamma0_rad)


# ----------------------------------------------------------------------
# The first-order correction

def _check_path(u_ft_s, lambda_u, where: str) -> None:
    if np.any(np.asarray(u_ft_s) <= 0.0):
        raise ValueError(f"first-order correction: u <= 0 on the zeroth-order path ({where}); "
                         "the complex-step frame map assumes u > 0")
    if np.any(np.asarray(lambda_u) >= 0.0):
        raise ValueError(f"first-order correction: lambda_u = C_u >= 0 ({where}); expected < 0 "
                         "(thrust with a forward component)")


def first_order_correction(path: ZerothOrderPath, data: VehicleData, V0_ft_s: float, gamma0_rad: float,
                           dp_dx: np.ndarray, pulses: Optional[PulseSchedule] = None,
                           n_nodes: int = DEFAULT_NODES) -> FirstOrderResult:
    """eps P1, eps P1x and the corrected multipliers at t0. Eqs. (2.26), (2.39), (5.2)-(5.38), (6.12)-(6.13).

    Parameters
    ----------
    path : ZerothOrderPath
        The zeroth-order solution from the current state (vacuum, or with the
        pulse forces of ``pulses``, which must be the same ones the path carries).
    data : VehicleData
        The full problem.
    V0_ft_s, gamma0_rad : float
        Current speed and flight-path angle (the path's initial state).
    dp_dx : ndarray (4, 2)
        d(lambda_h, C_u, C_w, t_f)/d(V0, gamma0), e.g. :func:`constant_sensitivities`.
    pulses : PulseSchedule, optional
        The pulses carried by the zeroth-order problem (held fixed).
    n_nodes : int
        Gauss-Legendre nodes per arc.

    Returns
    -------
    FirstOrderResult
    """
    t_wall = time.perf_counter()
    dp_dx = np.asarray(dp_dx, dtype=float)
    dx0 = initial_state_partials(V0_ft_s, gamma0_rad)  # rows u0, w0
    t0 = path.t0_s
    t, wq = arc_nodes(path.arcs, n_nodes)
    if kernels.available():  # the compiled loop (optional, numba): the same quantities, to round-off
        res = _first_order_compiled(path, data, t, wq, dx0, dp_dx, pulses, n_nodes, t_wall)
        if res is not None:
            return res
    nq = len(t)
    # The quadrature nodes, t_f and t0 in one evaluation of the path (the closed form per element).
    t_all = np.concatenate((t, [path.t_f_s, t0]))
    st_all, d_u, d_w, d_h = path.partials(t_all)
    h_all, u_all, w_all = st_all.h_ft, st_all.u_ft_s, st_all.w_ft_s
    lw_all = path.lambda_w(t_all)
    m_all = path.mass_slug(t_all)
    q = slice(0, nq)
    d_u, d_w, d_h = d_u[q], d_w[q], d_h[q]
    lw = lw_all[q]
    lu = np.full_like(t, path.c_u)
    _check_path(u_all[q], lu, "quadrature nodes")
    # The real integrand at the nodes and at t_f in one pass; the complex-step pass at the nodes.
    ctx = _IntegrandContext.at(t_all[:nq + 1], data, pulses)
    F_all = np.real(_integrand(ctx, h_all[:nq + 1], u_all[:nq + 1], w_all[:nq + 1], np.full(nq + 1, path.c_u),
                               lw_all[:nq + 1], m_all[:nq + 1]))
    F, grad = _integrand_gradient(t, h_all[q], u_all[q], w_all[q], lu, lw, m_all[q], data, pulses,
                                  ctx=ctx.take(q), F=F_all[q])
    dp3 = dp_dx[:3]  # (3, 2)
    s = (t - t0)[:, None]
    du = dx0[0][None, :] + d_u @ dp3
    dw = dx0[1][None, :] + d_w @ dp3
    dh = -s * dx0[1][None, :] + d_h @ dp3
    dlu = np.broadcast_to(dp_dx[1][None, :], du.shape)
    dlw = dp_dx[2][None, :] + s * dp_dx[0][None, :]
    dF = (grad[0][:, None] * dh + grad[1][:, None] * du + grad[2][:, None] * dw
          + grad[3][:, None] * dlu + grad[4][:, None] * dlw)  # (N, 2)
    P1 = float(np.sum(wq * F))  # Eq. (2.26), ERRATA 17
    integral = np.sum(wq[:, None] * dF, axis=0)  # Eq. (2.39)
    Ff = float(F_all[nq])
    terminal = Ff * dp_dx[3]  # + F(t_f) dt_f/dx (R1 = -F)
    P1x = integral + terminal  # Eq. (6.13)
    V0, g0 = cartesian_to_wind_state(u_all[nq + 1:], w_all[nq + 1:])  # the path at t0
    lV0, lg0 = cartesian_to_wind_multipliers(np.array([path.c_u]), lw_all[nq + 1:], V0, g0)
    lam0 = np.array([float(lV0[0]), float(lg0[0])])
    ok = bool(np.all(np.isfinite(P1x)) and math.isfinite(P1))
    return FirstOrderResult(P1_s=P1, P1x=P1x, lambda0=lam0, lambda_corrected=lam0 + P1x,
                            terminal_term=terminal, dp_dx=dp_dx, t_f0_s=path.t_f_s, n_nodes=int(n_nodes),
                            status="ok" if ok else "failed",
                            message=f"{len(path.arcs)} arcs x {n_nodes} nodes",
                            nfev=7, wall_time_s=time.perf_counter() - t_wall)


def _P1x_compiled(path: ZerothOrderPath, data: VehicleData, t, wq, dx0, dp_dx, pulses: Optional[PulseSchedule]):
    """(eps P1, eps P1x, the terminal part F(t_f) dt_f/dx) of one path by :func:`fmus.guidance.kernels.first_order_sums`
    at the nodes ``t`` (weights ``wq``); None if the kernel failed or a sum is not finite (the numpy path then
    decides what is wrong). Raises ValueError as :func:`_check_path` on the nodes."""
    r = kernels.call(kernels.first_order_sums, path, data, t, wq, dx0, dp_dx, pulses)
    if r is None or not all(math.isfinite(v) for v in r):
        return None
    P1, I0, I1, Ff, u_min = r
    if u_min <= 0.0 or path.c_u >= 0.0:  # _check_path on the floats (its messages)
        _check_path(u_min, path.c_u, "quadrature nodes")
    terminal = Ff * np.asarray(dp_dx)[3]  # + F(t_f) dt_f/dx (R1 = -F)
    return float(P1), np.array([I0, I1]) + terminal, terminal  # Eqs. (2.26), (2.39), (6.13)


def _first_order_compiled(path: ZerothOrderPath, data: VehicleData, t, wq, dx0, dp_dx,
                          pulses: Optional[PulseSchedule], n_nodes: int, t_wall: float) -> Optional[FirstOrderResult]:
    """:func:`first_order_correction` by the compiled kernel (:func:`_P1x_compiled`); None where it gives no answer."""
    r = _P1x_compiled(path, data, t, wq, dx0, dp_dx, pulses)
    if r is None:
        return None
    P1, P1x, terminal = r
    V0, g0 = cartesian_to_wind_state(path.u0_ft_s, path.w0_ft_s)  # the path at t0
    lV0, lg0 = cartesian_to_wind_multipliers(path.c_u, path.c_w, V0, g0)
    lam0 = np.array([float(lV0), float(lg0)])
    return FirstOrderResult(P1_s=P1, P1x=P1x, lambda0=lam0, lambda_corrected=lam0 + P1x,
                            terminal_term=terminal, dp_dx=dp_dx, t_f0_s=path.t_f_s, n_nodes=int(n_nodes),
                            status="ok", message=f"{len(path.arcs)} arcs x {n_nodes} nodes (compiled)",
                            nfev=7, wall_time_s=time.perf_counter() - t_wall)


def first_order_P1x_tails(base: ZerothOrderPath, paths, data: VehicleData, V0_ft_s, gamma0_rad, dp_dx,
                          pulses: Optional[PulseSchedule] = None, n_nodes: int = 3) -> np.ndarray:
    """eps P1x of :func:`first_order_correction` at points of one zeroth-order path, on one shared rule.

    ``paths[k]`` is the tail of ``base`` from its own start time t_k (its zeroth-order solution from
    that point of ``base``: the same states and multipliers, its own constants and partials), at
    (``V0_ft_s[k]``, ``gamma0_rad[k]``) with the sensitivities ``dp_dx[k]`` (4, 2); all carry the
    same ``pulses``: the nested corrections of :mod:`fmus.guidance.experimental`.

    The quadratures of Eq. (2.39) over the tails [t_k, t_f] share one composite Gauss-Legendre
    rule (:func:`fmus.guidance.pulses.tail_nodes`: ``n_nodes`` per segment between two
    consecutive t_k or arc boundaries). The integrand's gradient (the complex-step part, the
    cost) depends on the point of the path only, not on which tail it belongs to, so it is
    evaluated once per node of the shared rule on ``base``; only the path partials and the
    sensitivities are per tail. 3 nodes per segment: 27 gradient evaluations for 8 tails of a
    2-arc path, where 6 Gauss nodes per arc of each tail took 96, and more accurate
    (tests/test_experimental.py). Returns an array (K, 2).

    Raises
    ------
    ValueError
        As :func:`first_order_correction` (u <= 0 or lambda_u >= 0 at a node).
    """
    from fmus.guidance.pulses import tail_nodes
    from fmus.guidance.zeroth_order import batch_partials

    K = len(paths)
    t_k = np.array([p.t0_s for p in paths], dtype=float)
    ts, ws, seg = tail_nodes(base.arcs, t_k, n_nodes)
    t_all = np.append(ts, base.t_f_s)
    st, _, _, _, lw, m, _ = batch_partials([base], [t_all])  # base's states and lambda_w at the nodes and t_f
    lu = np.full(t_all.shape, float(base.c_u))
    q = slice(0, ts.size)
    _check_path(st.u_ft_s[q], lu[q], "quadrature nodes")
    ctx = _IntegrandContext.at(t_all, data, pulses)
    F_all = np.real(_integrand(ctx, st.h_ft, st.u_ft_s, st.w_ft_s, lu, lw, m))
    _, grad = _integrand_gradient(ts, st.h_ft[q], st.u_ft_s[q], st.w_ft_s[q], lu[q], lw[q], m[q], data, pulses,
                                  ctx=ctx.take(q), F=F_all[q])
    sel = [np.nonzero(seg >= t_k[k])[0] for k in range(K)]  # tail k: the segments from t_k on
    _, d_u, d_w, d_h, _, _, own = batch_partials(paths, [ts[s] for s in sel])  # each tail's own partials
    idx = np.concatenate(sel)
    dp = np.asarray(dp_dx, dtype=float).reshape(K, 4, 2)
    V0 = np.asarray(V0_ft_s, dtype=float).reshape(K)
    g0 = np.asarray(gamma0_rad, dtype=float).reshape(K)
    dx0 = np.stack([initial_state_partials(float(v), float(g)) for v, g in zip(V0, g0)])[own]  # (N, 2, 2)
    dpe = dp[own]  # (N, 4, 2)
    s = (ts[idx] - t_k[own])[:, None]
    dp3 = dpe[:, :3, :]
    du = dx0[:, 0, :] + np.einsum("ni,nij->nj", d_u, dp3)
    dw = dx0[:, 1, :] + np.einsum("ni,nij->nj", d_w, dp3)
    dh = -s * dx0[:, 1, :] + np.einsum("ni,nij->nj", d_h, dp3)
    dlu = dpe[:, 1, :]
    dlw = dpe[:, 2, :] + s * dpe[:, 0, :]
    g = grad[:, idx]
    dF = (g[0][:, None] * dh + g[1][:, None] * du + g[2][:, None] * dw
          + g[3][:, None] * dlu + g[4][:, None] * dlw)  # (N, 2)
    out = np.empty((K, 2))
    a = 0
    for k in range(K):  # Eq. (2.39) per tail, + F(t_f) dt_f/dx (6.13)
        b = a + sel[k].size
        out[k] = np.sum(ws[idx[a:b], None] * dF[a:b], axis=0) + float(F_all[-1]) * dp[k, 3]
        a = b
    return out


def first_order_from_bvp(bvp: BVPResult, data: VehicleData, pulses: Optional[PulseSchedule] = None,
                         n_nodes: int = DEFAULT_NODES) -> FirstOrderResult:
    """:func:`first_order_correction` on a converged G0 BVP solution (path, state and sensitivities).

    ``pulses`` must be the forces the BVP was solved with (``None`` for the vacuum problem).
    """
    if not bvp.converged:
        raise ValueError(f"first_order_from_bvp: the zeroth-order BVP did not converge ({bvp.message})")
    st = bvp.state
    dp_dx = _sensitivities_floats(bvp) if kernels.available() else None
    return first_order_correction(bvp.path, data, st.V0_ft_s, st.gamma0_rad,
                                  constant_sensitivities(bvp) if dp_dx is None else dp_dx,
                                  pulses=pulses, n_nodes=n_nodes)


def _sensitivities_floats(sol: BVPResult) -> Optional[np.ndarray]:
    """:func:`constant_sensitivities` in floats (two 4 x 4 solves by :func:`fmus.guidance.bvp._solve4`, the
    same system to round-off; the kernel path's, the numpy path keeps numpy's); None on a singular Jacobian."""
    from fmus.guidance.bvp import _solve4

    J = tuple(tuple(row) for row in sol.jacobian.tolist())
    st = sol.state
    try:  # -J^-1 dr/du0 and -J^-1 dr/dw0 (BVPResult.sensitivity's columns 1 and 2)
        a = _solve4(J, (0.0, -1.0, 0.0, 0.0))
        b = _solve4(J, (sol.t_f_s - sol.t0_s, 0.0, -1.0, sol.lambda_h))
    except np.linalg.LinAlgError:
        return None
    s, c = math.sin(st.gamma0_rad), math.cos(st.gamma0_rad)
    V = st.V0_ft_s
    # (5.28): d(u0, w0)/d(V0, gamma0) = [[c, -V s], [-s, -V c]]
    return np.array([[a[i] * c - b[i] * s, a[i] * (-V * s) + b[i] * (-V * c)] for i in range(4)])


def first_order_P1(path: ZerothOrderPath, data: VehicleData, pulses: Optional[PulseSchedule] = None,
                   n_nodes: int = DEFAULT_NODES) -> float:
    """eps P1 alone (the quadrature of Eq. 2.26 with the sign of ERRATA 17), s."""
    t, wq = arc_nodes(path.arcs, n_nodes)
    st = path.states(t)
    F = integrand_cartesian(t, st.h_ft, st.u_ft_s, st.w_ft_s, np.full_like(t, path.c_u), path.lambda_w(t),
                            path.mass_slug(t), data, pulses)
    return float(np.sum(wq * np.real(F)))


# ----------------------------------------------------------------------
# Guidance-law strategies (the extension point of fmus.guidance.law)

class FirstOrderStrategy:
    """Order ``"first"``: vacuum zeroth-order BVP, first-order multipliers P0x + eps P1x, and the
    alpha that minimises the full Hamiltonian with them (chapter 7).

    State kept on the instance (never at module level): the previous alpha (the
    warm start of the Hamiltonian minimisation, so that the control does not jump
    between minima, ERRATA 5), the last vacuum solution (the warm start of the
    vacuum BVP), and the first-order result of each solution handed to the law.
    On a fallback (the law flies an older solution) the last correction P1x is
    added to that solution's zeroth-order multipliers at the current state.

    Parameters
    ----------
    n_nodes : int
        Gauss-Legendre nodes per arc of the first-order quadrature.
    """

    name = "first"
    uses_pulses = False

    #: Converged solutions kept for the warm-start predictor (:func:`fmus.guidance.bvp.extrapolate`).
    HISTORY = 4
    #: Degree of the warm-start predictor (as :class:`fmus.guidance.strategy.ZerothOrderStrategy`);
    #: 0: warm starts from the last solution only.
    PREDICTOR_DEGREE = 3

    def __init__(self, n_nodes: int = DEFAULT_NODES, pulses_per_stage: int = 1, pulse_nodes: int = 48,
                 reaverage: int = 0, relaxation: float = 1.0, weighting: str = "time") -> None:
        self._vacuum_history: tuple = ()
        self._history: tuple = ()
        self.n_nodes = int(n_nodes)
        self.pulses_per_stage = int(pulses_per_stage)
        self.pulse_nodes = int(pulse_nodes)
        self.reaverage = int(reaverage)
        self.relaxation = float(relaxation)
        self.weighting = str(weighting)
        self._alpha: Optional[float] = None
        self._vacuum = None
        self._first: dict[int, FirstOrderResult] = {}
        self.last_first_order: Optional[FirstOrderResult] = None
        self.last_pulses: Optional[PulseSchedule] = None
        self.last_control_message = ""

    def reset(self) -> None:
        """Forget the warm starts."""
        self.__init__(self.n_nodes, self.pulses_per_stage, self.pulse_nodes, self.reaverage, self.relaxation,
                      self.weighting)

    # -- the zeroth-order problem and its first-order correction
    def _pulse_solve(self, state, targets, data, vacuum, guess, tol, max_iter):
        return vacuum, None

    def _warm_starts(self, history: tuple, last, t0_s: float):
        """Warm starts for a solve at ``t0_s``: the extrapolation of ``history`` (when it has two or
        more solutions), then ``last``; None without ``last`` (cold start)."""
        if last is None:
            return None
        if len(history) > 1 and self.PREDICTOR_DEGREE > 0:
            pred = bvp.extrapolate(history, t0_s, self.PREDICTOR_DEGREE)
            if pred is not None:
                return [pred, last]
        return [last]

    def solve(self, state, targets, data: VehicleData, guess, tol, max_iter: int):
        # Warm starts: each problem (vacuum, and the pulse problem) from the extrapolation of its own
        # last converged solutions, then from its last solution (one Newton iteration instead of two
        # along a closed loop).
        if self._vacuum is not None:
            if not self._vacuum_history or self._vacuum_history[-1] is not self._vacuum:
                self._vacuum_history = (self._vacuum,)
            vguess = self._warm_starts(self._vacuum_history, self._vacuum, state.t0_s)
        else:
            vguess = guess if not self.uses_pulses else None
        vac = bvp.solve(state, targets, data, guess=vguess, tol=tol, max_iter=max_iter)
        if not vac.converged:
            return vac
        self._vacuum = vac
        self._vacuum_history = (self._vacuum_history + (vac,))[-self.HISTORY:]
        if guess is None:
            self._history = ()
        elif not self._history or self._history[-1] is not guess:
            self._history = (guess,)
        pguess = self._warm_starts(self._history, guess, state.t0_s) if self.uses_pulses else guess
        sol, pulses = self._pulse_solve(state, targets, data, vac, pguess, tol, max_iter)
        if not sol.converged:
            return sol
        if self.uses_pulses:
            self._history = (self._history + (sol,))[-self.HISTORY:]
        try:
            res = self._first_order(sol, data, pulses)
        except ValueError as exc:  # e.g. u <= 0 on the path: report as a failed solve
            return dc_replace(sol, status="failed", message=f"first-order correction: {exc}")
        if res.status != "ok":
            return dc_replace(sol, status="failed", message=f"first-order correction: {res.message}")
        self._first = {id(sol): res}
        self.last_first_order, self.last_pulses = res, pulses
        return sol

    def _first_order(self, sol, data: VehicleData, pulses: Optional[PulseSchedule]) -> FirstOrderResult:
        """The first-order correction of a converged zeroth-order solution (chapter 5 quadratures).

        The hook of subclasses that obtain it otherwise (:mod:`fmus.guidance.chapter8_law`: chapter 8).
        """
        return first_order_from_bvp(sol, data, pulses=pulses, n_nodes=self.n_nodes)

    # -- the command
    def control(self, solution, t_s: float, h_ft: float, V_ft_s: float, gamma_rad: float, m_slug: float,
                data: VehicleData):
        res = self._first.get(id(solution), self.last_first_order)
        lw = solution.c_w + solution.lambda_h * (t_s - solution.t0_s)  # Eq. (4.28)
        sg, cg = math.sin(gamma_rad), math.cos(gamma_rad)
        lV0 = solution.c_u * cg - lw * sg  # Eq. (4.12)
        lg0 = -V_ft_s * (solution.c_u * sg + lw * cg)  # Eq. (4.13)
        if res is None:
            lV, lg = lV0, lg0
        elif solution.t0_s == t_s and id(solution) in self._first:
            lV, lg = res.lambda_V, res.lambda_gamma
        else:  # an older solution (fallback or frozen): hold the last correction
            lV, lg = lV0 + float(res.P1x[0]), lg0 + float(res.P1x[1])
        n = int(engines_at(t_s, data))
        r = minimize_hamiltonian(lV, lg, h_ft, V_ft_s, gamma_rad, m_slug, n, data, alpha_start_rad=self._alpha)
        if r.converged:
            alpha = r.alpha_rad
            self.last_control_message = r.message
        else:  # keep flying: the vacuum law of the corrected multipliers (4.8), said so
            alpha = vacuum_alpha_rad(lV, lg, V_ft_s)
            self.last_control_message = f"Hamiltonian minimisation {r.status}: {r.message}; vacuum law (4.8) used"
        self._alpha = alpha
        return Control(float(alpha), float(alpha + gamma_rad), float(solution.lambda_h), float(lV), float(lg))


class FirstPulseStrategy(FirstOrderStrategy):
    """Order ``"first_pulse"`` (the report's method, chapter 6): one local-horizon pulse per remaining
    stage (``pulses_per_stage``) averaged along the vacuum zeroth-order path (6.6, ERRATA 9), the
    zeroth-order problem re-solved with them (6.10)-(6.11), the pulses moved into the perturbation
    (6.12), first-order multipliers and full-Hamiltonian alpha as for ``"first"``. Pulses are
    re-averaged at every update."""

    name = "first_pulse"
    uses_pulses = True

    def _pulse_solve(self, state, targets, data, vacuum, guess, tol, max_iter):
        return solve_with_pulses(state, targets, data, vacuum, pulses_per_stage=self.pulses_per_stage,
                                 n_nodes=self.pulse_nodes, guess=guess, tol=tol, max_iter=max_iter,
                                 reaverage=self.reaverage, relaxation=self.relaxation,
                                 weighting=self.weighting)


class FirstPulseBodyStrategy(FirstOrderStrategy):
    """Order ``"first_pulse_body"`` (section 6.3): body-axes pulses (A_A, A_N) averaged along the vacuum
    path, the zeroth-order problem re-solved with the effective force T~ (6.14-6.18, ERRATA 13), the
    pulses moved into the perturbation with the zeroth-order pitch theta_eff - delta (6.16, 6.20-6.21);
    first-order multipliers and full-Hamiltonian alpha as for ``"first"``."""

    name = "first_pulse_body"
    uses_pulses = True

    def _pulse_solve(self, state, targets, data, vacuum, guess, tol, max_iter):
        return solve_with_body_pulses(state, targets, data, vacuum, pulses_per_stage=self.pulses_per_stage,
                                      n_nodes=self.pulse_nodes, guess=guess, tol=tol, max_iter=max_iter)
