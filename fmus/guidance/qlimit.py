"""Zeroth-order guidance with the dynamic-pressure point constraint, Appendix C (Eqs. C.2-C.12).

The zeroth-order problem (vacuum, flat Earth, optionally the constant pulse
forces of chapter 6) is split at the touch time t1 into two closed-form
subarcs of :mod:`fmus.guidance.zeroth_order` (the states are continuous, the
dynamics the same on both sides: "the analytic solution of the states ... is
still valid but with a change in the Lagrange multipliers"). Cartesian
states s = (u, w, h) (w positive down), multipliers (lambda_h, lambda_u = C_u,
lambda_w = C_w + lambda_h (t - t0)) on the first subarc, (lambda_h+, C_u+,
lambda_w+(t1) + lambda_h+ (t - t1)) on the second.

How q is evaluated on the zeroth-order path
-------------------------------------------
    N(s) = q(h, u, w) - q_max,  q = rho_s exp(-h/h_s) (u^2 + w^2) / 2       # Eq. (C.2)

with the model's exponential atmosphere (:func:`fmus.vehicle.model.dynamic_pressure_lbf_ft2`)
at the *predicted* altitude and speed of the zeroth-order path, although that
path is flown in vacuum. The limit is on the real dynamic pressure of the
real vehicle; the zeroth-order path is the guidance's prediction of where the
vehicle will be (the characteristic along which the first-order terms are
integrated, Appendix C), so the real atmosphere at the predicted state is
the prediction of q. The density cannot be "vacuum" (that would make q = 0
and the constraint void). The vacuum path flies lower and faster than the
real one (no drag), so it over-predicts q early on; with pulses (order
first_pulse) the drag is in the path and the prediction is closer; as the
vehicle nears the touch point the horizon shrinks and the prediction
becomes exact. The closed loop is judged on the plant's own q.

Corner conditions and the boundary-value problem
------------------------------------------------
    (lambda_h, C_u, lambda_w)(t1-) = (lambda_h, C_u, lambda_w)(t1+) + Pi (N_h, N_u, N_w)   # Eq. (C.9)
    H0(t1-) = H0(t1+)                                                                      # Eq. (C.12), i = 0

N_x = (-q/h_s, rho u, rho w). Unknowns p = (lambda_h, C_u, C_w, t_f, t1, Pi);
residuals r = (h_f - h_T, u_f - u_T, w_f - w_T, H_f + 1, N(s(t1)), c_H), with
the Hamiltonian continuity written as

    c_H = (H0(t1-) - H0(t1+)) / Pi
        = N_h (-w) + N_u A_x/m + N_w (A_z/m + g_s) - (T/m)(2 lambda-.n - Pi |n|^2)/(rho- + rho+),

n = (N_u, N_w), rho+- = |(C_u, lambda_w)(t1+-)|, which is exact (no cancellation)
and regular at Pi = 0 (there it is dq/dt at t1 on the unconstrained path:
the peak of q). The multipliers scale freely (the pitch law is homogeneous of
degree 0 in (lambda, Pi), H and Pi N_x of degree 1), so every evaluation is
projected onto H_f = -1 exactly, as in :mod:`fmus.guidance.bvp`.

Analytic partials: the Jacobian d r / d p and d r / d(h0, u0, w0) by the chain
rule through the corner: the closed-form arc partials of
:meth:`ZerothOrderPath.partials` / ``terminal`` on each subarc, the flow
property d s_f/d t1 |(s1, lambda1 fixed) = -(d s_f/d s1 . s_dot(t1+) + d s_f/d lambda_w1 . lambda_h+),
the Hessian of N, and the explicit local functions H_f and c_H (their own
partials by complex step, exact to rounding). tests/test_qlimit.py checks
them against finite differences of re-solved problems.

First-order corrections (C.6, C.7, C.10)
----------------------------------------
eps P1 = int_t0^t1- F dtau + int_t1+^tf F dtau along the split path, and

    eps P1x = int dF/dx + (F(t1-) - F(t1+)) dt1/dx + F(t_f) dt_f/dx          # Eq. (C.7), R1 = -F

with dp/dx from the implicit function theorem on the six residuals. The
first-order multiplier correction is one P1x at the current time: it is
continuous across the corner (C.10), the whole jump is in the zeroth-order
multipliers (C.9).

Units: ft, s, slug, lbf, rad, lbf/ft^2; multipliers in the minimum-time
normalisation (s/ft, s^2/ft); Pi in s/(lbf/ft^2) * (per unit of the
normalisation). No module-level mutable state.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from fmus.guidance.bvp import BVPState, Targets
from fmus.guidance.frames import cartesian_to_wind_multipliers, cartesian_to_wind_state
from fmus.guidance.zeroth_order import (PulseSchedule as ArcPulses, ZerothOrderPath, angle_of_attack_rad,
                                        make_arcs, pitch_angle_rad)
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

__all__ = ["QLimitSolution", "SplitPath", "split_residual", "solve_split", "predicted_peak_q",
           "first_order_split", "QLIMIT_STATUS"]

_CS = 1e-30

#: The constraint's state in the guidance (the Guidance FMU's ``q_limit_status`` output).
QLIMIT_STATUS = {"off": 0, "inactive": 1, "active": 2, "passed": 3, "infeasible": 4}


def _q_parts(h, u, w, data: VehicleData):
    """q, N_x in (u, w, h) order and its Hessian (3, 3) in (u, w, h): exponential atmosphere."""
    rho = data.rho_s_slug_ft3 * math.exp(-h / data.h_s_ft)
    hs = data.h_s_ft
    q = 0.5 * rho * (u * u + w * w)
    n = np.array([rho * u, rho * w, -q / hs])
    Hn = np.array([[rho, 0.0, -rho * u / hs],
                   [0.0, rho, -rho * w / hs],
                   [-rho * u / hs, -rho * w / hs, q / hs ** 2]])
    return q, n, Hn


def _c_H(u, w, h, cu, lwm, Pi, m, T, ax, az, g, rho_s, hs):
    """(H0(t1-) - H0(t1+))/Pi, complex-step safe (see the module docstring)."""
    rho = rho_s * np.exp(-h / hs)
    q = 0.5 * rho * (u * u + w * w)
    nu, nw, nh = rho * u, rho * w, -q / hs
    lup, lwp = cu - Pi * nu, lwm - Pi * nw
    rm = np.sqrt(cu * cu + lwm * lwm)
    rp = np.sqrt(lup * lup + lwp * lwp)
    return (nh * (-w) + nu * ax / m + nw * (az / m + g)
            - (T / m) * (2.0 * (cu * nu + lwm * nw) - Pi * (nu * nu + nw * nw)) / (rm + rp))


def _H_f(lh, cu, lw1, t1, tf, wf, m, T, ax, az, g):
    """H0 at t_f on the second subarc (4.23, 6.7), complex-step safe."""
    lw = lw1 + lh * (tf - t1)
    rho = np.sqrt(cu * cu + lw * lw)
    return -lh * wf - T * rho / m + (cu * ax + lw * az) / m + lw * g


def _cs_grad(f, args, idx):
    out = np.empty(len(idx))
    for k, i in enumerate(idx):
        a = list(args)
        a[i] = a[i] + 1j * _CS
        out[k] = np.imag(f(*a)) / _CS
    return out


# ----------------------------------------------------------------------
# The split path

class SplitPath:
    """The zeroth-order path with the corner at t1: ``pre`` on [t0, t1], ``post`` on [t1, t_f].

    Attributes
    ----------
    pre, post : ZerothOrderPath
    t0_s, t1_s, t_f_s : float
    Pi : float
    q_max_lbf_ft2 : float
    """

    def __init__(self, pre: ZerothOrderPath, post: ZerothOrderPath, Pi: float, q_max_lbf_ft2: float,
                 data: VehicleData) -> None:
        self.pre, self.post, self.Pi, self.q_max_lbf_ft2, self.data = pre, post, float(Pi), float(q_max_lbf_ft2), data
        self.t0_s, self.t1_s, self.t_f_s = pre.t0_s, pre.t_f_s, post.t_f_s
        self.arcs = tuple(pre.arcs) + tuple(post.arcs)

    @property
    def m_f_slug(self) -> float:
        return self.post.m_f_slug

    def _side(self, t):
        t = np.asarray(t, float)
        return t < self.t1_s

    def evaluate(self, t_s):
        """PathSample-like dict of arrays at ``t_s`` (before t1 on ``pre``, from t1 on ``post``)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        a, b = self.pre.evaluate(np.minimum(t, self.t1_s)), self.post.evaluate(np.maximum(t, self.t1_s))
        k = t < self.t1_s
        return {f: np.where(k, getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__}

    def q_lbf_ft2(self, t_s) -> np.ndarray:
        """Dynamic pressure of the real atmosphere at the predicted states, lbf/ft^2."""
        s = self.evaluate(t_s)
        return np.asarray(model.dynamic_pressure_lbf_ft2(s["h_ft"], s["V_ft_s"], self.data), float)


def _path(state: BVPState, lh, cu, cw, t_end, data, pulses, t_start=None, s0=None, m0=None, stage=None):
    t_a = state.t0_s if t_start is None else t_start
    m_a = state.m0_slug if m0 is None else m0
    st = state.stage if stage is None else stage
    arcs = make_arcs(t_a, m_a, t_end, data, pulses, st)
    u0, w0, h0 = (state.u0_ft_s, state.w0_ft_s, state.h0_ft) if s0 is None else s0
    return ZerothOrderPath(arcs, u0, w0, h0, lh, cu, cw, data.g_s_ft_s2)


@dataclass
class SplitEval:
    """One evaluation of the split problem (residuals, analytic Jacobians, the corner's pieces)."""

    r: np.ndarray
    J: Optional[np.ndarray]
    Jx: Optional[np.ndarray]
    path: SplitPath
    pieces: dict = field(default_factory=dict)


P_PERM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # (u, w, h) -> (h, u, w)


def split_residual(p, state: BVPState, targets: Targets, data: VehicleData, q_max_lbf_ft2: float,
                   pulses: Optional[ArcPulses] = None, jacobian: bool = True) -> SplitEval:
    """Residuals of the split boundary-value problem and their analytic Jacobians.

    Parameters
    ----------
    p : array_like (6,)
        (lambda_h s/ft, C_u s^2/ft, C_w s^2/ft at t0, t_f s, t1 s, Pi).
    state, targets, data
        As in :func:`fmus.guidance.bvp.solve`.
    q_max_lbf_ft2 : float
        The limit.
    pulses : zeroth_order.PulseSchedule, optional
        Pulse forces of the path.
    jacobian : bool
        Also the Jacobians.

    Returns
    -------
    SplitEval
        ``r`` (6,) = (h_f - h_T ft, u_f - u_T ft/s, w_f - w_T ft/s, H_f + 1, q(t1) - q_max lbf/ft^2,
        c_H lbf/ft^2/s); ``J`` (6, 6) = dr/dp; ``Jx`` (6, 3) = dr/d(h0, u0, w0).

    Raises
    ------
    ValueError
        If the times are out of order or a mass is not positive (from :func:`make_arcs`).
    """
    lh, cu, cw, tf, t1, Pi = (float(v) for v in p)
    t0 = state.t0_s
    if not t0 < t1 < tf:
        raise ValueError(f"split_residual: need t0 < t1 < t_f, got {t0!r}, {t1!r}, {tf!r} s")
    pre = _path(state, lh, cu, cw, t1, data, pulses)
    s1_state, pu, pw, ph = pre.terminal()
    u1, w1, h1 = float(s1_state.u_ft_s), float(s1_state.w_ft_s), float(s1_state.h_ft)
    m1 = pre.m_f_slug
    st1 = pre.arcs[-1].stage
    q1, n, Hn = _q_parts(h1, u1, w1, data)
    lw1m = cw + lh * (t1 - t0)
    bvec = np.array([lh, cu, lw1m]) - Pi * (P_PERM @ n)  # Eq. (C.9)
    post = _path(state, bvec[0], bvec[1], bvec[2], tf, data, pulses, t_start=t1, s0=(u1, w1, h1), m0=m1, stage=st1)
    sf, Bu, Bw, Bh = post.terminal()
    uf, wf, hf = float(sf.u_ft_s), float(sf.w_ft_s), float(sf.h_ft)
    last = post.arcs[-1]
    mf = post.m_f_slug
    g = data.g_s_ft_s2
    Hf = float(_H_f(bvec[0], bvec[1], bvec[2], t1, tf, wf, mf, last.thrust_lbf, last.ax_lbf, last.az_lbf, g))
    arc1 = pre.arcs[-1]
    cH_args = (u1, w1, h1, cu, lw1m, Pi, m1, arc1.thrust_lbf, arc1.ax_lbf, arc1.az_lbf, g,
               data.rho_s_slug_ft3, data.h_s_ft)
    cH = float(_c_H(*cH_args))
    r = np.array([hf - targets.h_f_ft, uf - targets.u_f_ft_s, wf - targets.w_f_ft_s, Hf + 1.0,
                  q1 - q_max_lbf_ft2, cH])
    sp = SplitPath(pre, post, Pi, q_max_lbf_ft2, data)
    if not jacobian:
        return SplitEval(r, None, None, sp)
    A1 = np.vstack([pu, pw, ph])  # d(u1, w1, h1)/d(lh, cu, cw)
    r1m = pre.terminal_rates()
    sd1m = np.array(r1m[:3])  # (du, dw, dh)/dt at t1-
    r1p = post.rates(np.array([t1]))
    sd1p = np.array([float(r1p[0][0]), float(r1p[1][0]), float(r1p[2][0])])
    B = np.vstack([Bu, Bw, Bh])  # d(uf, wf, hf)/d(b)
    D = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -(tf - t1), 1.0]])  # d s_f / d s1
    dSf_dt1_fixed = -(D @ sd1p + B @ np.array([0.0, 0.0, bvec[0]]))
    rf = post.terminal_rates()
    sdf = np.array(rf[:3])
    # state at t1: derivatives wrt (lh, cu, cw, tf, t1, Pi) and (h0, u0, w0)
    ds1 = np.zeros((3, 6))
    ds1[:, 0:3] = A1
    ds1[:, 4] = sd1m
    ds1x = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, -(t1 - t0)]])  # (u1,w1,h1) / (h0,u0,w0)
    E = np.zeros((3, 6))
    E[0, 0] = 1.0
    E[1, 1] = 1.0
    E[2, 0] = t1 - t0
    E[2, 2] = 1.0
    E[2, 4] = lh
    db = E - Pi * (P_PERM @ Hn @ ds1)
    db[:, 5] -= P_PERM @ n
    dbx = -Pi * (P_PERM @ Hn @ ds1x)
    dSf = D @ ds1 + B @ db
    dSf[:, 4] += dSf_dt1_fixed
    dSf[:, 3] += sdf
    dSfx = D @ ds1x + B @ dbx
    J = np.zeros((6, 6))
    Jx = np.zeros((6, 3))
    J[0], J[1], J[2] = dSf[2], dSf[0], dSf[1]
    Jx[0], Jx[1], Jx[2] = dSfx[2], dSfx[0], dSfx[1]
    # H_f(b, t1, tf, wf): local partials by complex step
    hf_args = (bvec[0], bvec[1], bvec[2], t1, tf, wf, mf, last.thrust_lbf, last.ax_lbf, last.az_lbf, g)
    gH = _cs_grad(_H_f, hf_args, (0, 1, 2, 3, 5))  # lh+, cu+, lw1+, t1, wf
    J[3] = gH[:3] @ db + gH[4] * dSf[1]
    J[3, 4] += gH[3]
    J[3, 3] = float(post.hamiltonian_rate(np.array([tf]))[0])  # total dH_f/dt_f along the path
    Jx[3] = gH[:3] @ dbx + gH[4] * dSfx[1]
    # N(s1)
    J[4] = n @ ds1
    Jx[4] = n @ ds1x
    # c_H(u1, w1, h1, cu, lw1m, Pi, m1)
    gc = _cs_grad(_c_H, cH_args, (0, 1, 2, 3, 4, 5, 6))
    dlw = np.array([t1 - t0, 0.0, 1.0, 0.0, lh, 0.0])
    dcu = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    dPi = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0])
    dm1 = np.array([0.0, 0.0, 0.0, 0.0, -arc1.mass_flow_slug_s, 0.0])
    J[5] = gc[:3] @ ds1 + gc[3] * dcu + gc[4] * dlw + gc[5] * dPi + gc[6] * dm1
    Jx[5] = gc[:3] @ ds1x
    pieces = dict(A1=A1, B=B, D=D, sd1m=sd1m, sd1p=sd1p, ds1=ds1, ds1x=ds1x, db=db, dbx=dbx, n=n, Hn=Hn,
                  bvec=bvec, s1=np.array([u1, w1, h1]), q1=q1)
    return SplitEval(r, J, Jx, sp, pieces)


# ----------------------------------------------------------------------
# Result and solver

@dataclass(frozen=True)
class QLimitSolution:
    """A converged split zeroth-order solution (duck-types :class:`fmus.guidance.bvp.BVPResult` for the law).

    Attributes
    ----------
    lambda_h, c_u, c_w : float
        Multipliers of the first subarc (c_w at ``t0_s``).
    lambda_h_plus, c_u_plus, lambda_w1_plus : float
        Multipliers of the second subarc (lambda_w at t1).
    t_f_s, t1_s, Pi : float
    m_f_slug, weight_f_lb : float
    q_max_lbf_ft2 : float
    status, message : str
    iterations, nfev : int
    residual : ndarray (6,)
    residual_norm : float
    wall_time_s, t0_s : float
    path : SplitPath
    jacobian, jacobian_x : ndarray
        dr/dp (6, 6), dr/d(h0, u0, w0) (6, 3).
    state : BVPState
    pulses : zeroth_order.PulseSchedule or None
    cold_start : bool
        Solved by continuation from an unconstrained solution.
    """

    lambda_h: float
    c_u: float
    c_w: float
    lambda_h_plus: float
    c_u_plus: float
    lambda_w1_plus: float
    t_f_s: float
    t1_s: float
    Pi: float
    m_f_slug: float
    weight_f_lb: float
    q_max_lbf_ft2: float
    status: str
    message: str
    iterations: int
    nfev: int
    residual: np.ndarray
    residual_norm: float
    wall_time_s: float
    t0_s: float
    path: SplitPath = field(repr=False)
    jacobian: np.ndarray = field(repr=False)
    jacobian_x: np.ndarray = field(repr=False)
    state: BVPState = field(repr=False)
    pulses: Optional[ArcPulses] = field(default=None, repr=False)
    cold_start: bool = False
    targets: Optional[Targets] = field(default=None, repr=False)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def p(self) -> np.ndarray:
        return np.array([self.lambda_h, self.c_u, self.c_w, self.t_f_s, self.t1_s, self.Pi])

    def sensitivity(self) -> np.ndarray:
        """d(lambda_h, C_u, C_w, t_f, t1, Pi)/d(h0, u0, w0): J dp/dx0 = -dr/dx0 (implicit function theorem)."""
        return -np.linalg.solve(self.jacobian, self.jacobian_x)

    def multipliers_at(self, t_s: float) -> tuple[float, float, float]:
        """(lambda_h, lambda_u, lambda_w) at ``t_s``: first subarc before t1, second from t1 on."""
        if t_s < self.t1_s:
            return self.lambda_h, self.c_u, self.c_w + self.lambda_h * (t_s - self.t0_s)
        return self.lambda_h_plus, self.c_u_plus, self.lambda_w1_plus + self.lambda_h_plus * (t_s - self.t1_s)

    def evaluate(self, t_s):
        return self.path.evaluate(t_s)


#: Residual tolerances (ft, ft/s, ft/s, -, lbf/ft^2, lbf/ft^2/s) of the split problem.
TOLERANCES = np.array([1e-4, 1e-6, 1e-6, 1e-10, 1e-6, 1e-6])
#: Weights of the Newton norm.
_WEIGHTS = np.array([1e-3, 1e-1, 1e-1, 1.0, 1e-1, 1e-1])


def _project(p: np.ndarray, ev: SplitEval) -> np.ndarray:
    """Scale the multipliers and Pi so that H_f = -1 (the states do not change)."""
    Hf = ev.r[3] - 1.0
    if not Hf < 0.0:
        return p
    k = -1.0 / Hf
    q = p.copy()
    q[[0, 1, 2, 5]] *= k
    return q


def _newton(p0, state, targets, data, q_max, pulses, max_iter=30):
    p = np.asarray(p0, float).copy()
    nfev = 0
    try:
        ev = split_residual(p, state, targets, data, q_max, pulses)
        nfev += 1
        p = _project(p, ev)
        ev = split_residual(p, state, targets, data, q_max, pulses)
        nfev += 1
    except (ValueError, FloatingPointError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
        return p, None, False, 0, nfev, f"start: {exc}"
    for it in range(1, max_iter + 1):
        if np.all(np.abs(ev.r) < TOLERANCES):
            return p, ev, True, it - 1, nfev, "converged"
        try:
            step = -np.linalg.solve(ev.J, ev.r)
        except np.linalg.LinAlgError:
            return p, ev, False, it, nfev, "singular Jacobian"
        if not np.all(np.isfinite(step)):
            return p, ev, False, it, nfev, "non-finite Newton step"
        ttg = p[3] - state.t0_s
        scale = 1.0
        lim = {4: 0.5 * (p[4] - state.t0_s) + 1e-3, 3: 0.5 * ttg}
        for i, L in lim.items():
            if abs(step[i]) * scale > L:
                scale = L / abs(step[i])
        rel = np.abs(step[:3]) / np.maximum(np.abs(p[:3]), 1e-30)
        if np.max(rel) * scale > 0.5:
            scale = 0.5 / np.max(rel)
        f0 = np.linalg.norm(ev.r * _WEIGHTS)
        accepted = False
        for _ in range(10):
            pn = p + scale * step
            try:
                en = split_residual(pn, state, targets, data, q_max, pulses)
                nfev += 1
                pn = _project(pn, en)
                en = split_residual(pn, state, targets, data, q_max, pulses)
                nfev += 1
                if np.all(np.isfinite(en.r)) and (np.linalg.norm(en.r * _WEIGHTS) < (1 - 1e-4 * scale) * f0
                                                  or np.all(np.abs(en.r) < TOLERANCES)):
                    accepted = True
                    break
            except (ValueError, FloatingPointError, ZeroDivisionError):
                pass
            scale *= 0.5
        if not accepted:
            return p, ev, False, it, nfev, f"line search failed at iteration {it}"
        p, ev = pn, en
    ok = bool(np.all(np.abs(ev.r) < TOLERANCES))
    return p, ev, ok, max_iter, nfev, "converged" if ok else f"no convergence in {max_iter} iterations"


def predicted_peak_q(path, t0_s: float, t_f_s: float, data: VehicleData, n: int = 400,
                     refine_levels: int = 3, golden_iterations: int = 16) -> tuple[float, float]:
    """(peak q lbf/ft^2, its time s) of the real atmosphere on a predicted path over [t0, t_f].

    A grid of ``n`` points; the bracket around the best point is narrowed by ``refine_levels``
    vectorised 17-point grids (1/8 each), then by ``golden_iterations`` of golden-section search
    (bracket ~ 2 (t_f - t0)/n 8^-3 0.618^16, ~1e-7 s: what 40 golden iterations gave, at about a
    third of the scalar path evaluations).
    ``path.evaluate(t)`` must return V_ft_s and h_ft (a :class:`ZerothOrderPath` or :class:`SplitPath`).
    """
    def q(t):
        s = path.evaluate(np.atleast_1d(np.asarray(t, float)))
        h = s["h_ft"] if isinstance(s, dict) else s.h_ft
        V = s["V_ft_s"] if isinstance(s, dict) else s.V_ft_s
        return np.asarray(model.dynamic_pressure_lbf_ft2(h, V, data), float)
    t = np.linspace(t0_s, t_f_s, n)
    qs = q(t)
    k = int(np.argmax(qs))
    a, b = t[max(k - 1, 0)], t[min(k + 1, n - 1)]
    best_q, best_t = float(qs[k]), float(t[k])
    for _ in range(refine_levels):  # vectorised bracket refinement: 1/8 of the bracket per level
        tt = np.linspace(a, b, 17)
        qq = q(tt)
        j = int(np.argmax(qq))
        if qq[j] > best_q:
            best_q, best_t = float(qq[j]), float(tt[j])
        a, b = tt[max(j - 1, 0)], tt[min(j + 1, 16)]
    gr = 0.5 * (math.sqrt(5.0) - 1.0)
    c, d = b - gr * (b - a), a + gr * (b - a)
    fc, fd = q(c)[0], q(d)[0]
    for _ in range(golden_iterations):
        if fc > fd:
            b, d, fd = d, c, fc
            c = b - gr * (b - a)
            fc = q(c)[0]
        else:
            a, c, fc = c, d, fd
            d = a + gr * (b - a)
            fd = q(d)[0]
    tm = 0.5 * (a + b)
    qm = float(q(tm)[0])
    if best_q > qm:
        return best_q, best_t
    return qm, float(tm)


def _solution(p, ev, state, data, q_max, pulses, status, message, it, nfev, wall0, cold) -> QLimitSolution:
    b = ev.pieces.get("bvec", np.full(3, math.nan)) if ev is not None else np.full(3, math.nan)
    mf = ev.path.m_f_slug if ev is not None else math.nan
    r = ev.r if ev is not None else np.full(6, math.nan)
    return QLimitSolution(float(p[0]), float(p[1]), float(p[2]), float(b[0]), float(b[1]), float(b[2]),
                          float(p[3]), float(p[4]), float(p[5]), mf, float(model.weight_lb(mf, data)),
                          float(q_max), status, message, it, nfev, r,
                          float(np.max(np.abs(r) / TOLERANCES)), time.perf_counter() - wall0, state.t0_s,
                          ev.path if ev is not None else None, ev.J if ev is not None else None,
                          ev.Jx if ev is not None else None, state, pulses, cold)


def solve_split(state: BVPState, targets: Targets, data: VehicleData, q_max_lbf_ft2: float, *,
                unconstrained=None, guess: Optional[QLimitSolution] = None, pulses: Optional[ArcPulses] = None,
                max_iter: int = 30, q_steps: int = 12, peak_rel_tol: float = 0.05) -> QLimitSolution:
    """Solve the split problem, then check the predicted peak (:func:`check_peak`). See :func:`_solve_split`."""
    sol = _solve_split(state, targets, data, q_max_lbf_ft2, unconstrained=unconstrained, guess=guess, pulses=pulses,
                       max_iter=max_iter, q_steps=q_steps)
    return check_peak(replace(sol, targets=targets), data, peak_rel_tol)


def _solve_split(state: BVPState, targets: Targets, data: VehicleData, q_max_lbf_ft2: float, *,
                 unconstrained=None, guess: Optional[QLimitSolution] = None, pulses: Optional[ArcPulses] = None,
                 max_iter: int = 30, q_steps: int = 12) -> QLimitSolution:
    """Solve the split zeroth-order boundary-value problem; failures are a status, never an exception.

    Parameters
    ----------
    state, targets, data
        The current state, the targets, the vehicle.
    q_max_lbf_ft2 : float
        The limit (> 0).
    unconstrained : BVPResult, optional
        The converged unconstrained solution from ``state`` (with the same pulses): the start of
        the continuation in q_max from its predicted peak (t1 = the time of the peak, Pi = 0).
    guess : QLimitSolution, optional
        A previous split solution (warm start: C_w moved to the new t0 along lambda_w).
    pulses : zeroth_order.PulseSchedule, optional
        Pulse forces (the same as the unconstrained solution's).
    max_iter : int
        Newton iterations per attempt.
    q_steps : int
        Largest number of continuation levels from the unconstrained peak to q_max (halved steps
        on failure).

    Returns
    -------
    QLimitSolution
        ``status`` "converged", "inactive" (the predicted peak is below the limit: no split needed;
        path None) or "failed" / "infeasible" (the message names the lowest limit reached).
    """
    wall0 = time.perf_counter()
    q_max = float(q_max_lbf_ft2)
    it_total, nf_total = 0, 0
    if guess is not None and guess.converged and guess.t1_s > state.t0_s:
        p0 = guess.p.copy()
        p0[2] = guess.c_w + guess.lambda_h * (state.t0_s - guess.t0_s)
        p, ev, ok, it, nf, msg = _newton(p0, state, targets, data, q_max, pulses, max_iter)
        it_total += it
        nf_total += nf
        if ok:
            return _solution(p, ev, state, data, q_max, pulses, "converged", msg, it_total, nf_total, wall0, False)
    if unconstrained is None or not unconstrained.converged:
        return _solution(np.full(6, math.nan), None, state, data, q_max, pulses, "failed",
                         "no unconstrained solution to start the continuation from", it_total, nf_total, wall0, True)
    q_pk, t_pk = predicted_peak_q(unconstrained.path, state.t0_s, unconstrained.t_f_s, data)
    if q_pk <= q_max:
        return _solution(np.full(6, math.nan), None, state, data, q_max, pulses, "inactive",
                         f"predicted peak q {q_pk:.6g} lbf/ft^2 <= q_max {q_max:.6g}", it_total, nf_total, wall0, True)
    p_prev = np.array([unconstrained.lambda_h, unconstrained.c_u, unconstrained.c_w, unconstrained.t_f_s, t_pk, 0.0])
    q_prev, p_old, q_old = q_pk, None, None
    dq = (q_pk - q_max) / max(q_steps // 3, 1)
    dq_min = (q_pk - q_max) / (q_steps * 16)
    best = None
    msg = ""
    while q_prev > q_max:
        q_new = max(q_max, q_prev - dq)
        pred = p_prev + ((p_prev - p_old) * (q_new - q_prev) / (q_prev - q_old) if p_old is not None else 0.0)
        if not (state.t0_s < pred[4] < pred[3]):
            pred = p_prev.copy()
        p, ev, ok, it, nf, msg = _newton(pred, state, targets, data, q_new, pulses, max_iter)
        it_total += it
        nf_total += nf
        if ok:
            p_old, q_old, p_prev, q_prev, best = p_prev, q_prev, p, q_new, (p, ev)
            dq *= 1.5
        else:
            dq *= 0.5
            if dq < dq_min:
                break
    if best is None or q_prev > q_max:
        m = (f"infeasible: the continuation in q_max stalled at {q_prev:.6g} lbf/ft^2 (requested {q_max:.6g}; "
             f"predicted unconstrained peak {q_pk:.6g}): {msg}")
        p, ev = best if best is not None else (p_prev, None)
        return _solution(p, ev, state, data, q_max, pulses, "infeasible", m, it_total, nf_total, wall0, True)
    p, ev = best
    return _solution(p, ev, state, data, q_max, pulses, "converged", "converged (continuation)", it_total, nf_total,
                     wall0, True)


def check_peak(sol: QLimitSolution, data: VehicleData, rel_tol: float = 0.05) -> QLimitSolution:
    """The split solution's largest predicted q over [t0, t_f]; a second peak above the limit is retried.

    The six conditions only fix q at t1; the predicted q may still exceed the limit elsewhere
    (on the vacuum path an earlier, second peak appears for low limits). One retry moves t1 to
    that peak; if the predicted peak still exceeds q_max by more than ``rel_tol`` (relative) the
    status becomes "infeasible" (a point touch cannot hold the limit on this path).
    """
    if not sol.converged:
        return sol
    q_pk, t_pk = predicted_peak_q(sol.path, sol.t0_s, sol.t_f_s, data)
    if q_pk <= sol.q_max_lbf_ft2 * (1.0 + 1e-3) or abs(t_pk - sol.t1_s) < 1e-2:
        return replace(sol, message=sol.message + f"; predicted peak q {q_pk:.6g} lbf/ft^2 at {t_pk:.6g} s")
    p0 = sol.p.copy()
    p0[4] = t_pk
    p, ev, ok, it, nf, msg = _newton(p0, sol.state, _targets_of(sol), data, sol.q_max_lbf_ft2, sol.pulses)
    best = sol
    if ok:
        alt = _solution(p, ev, sol.state, data, sol.q_max_lbf_ft2, sol.pulses, "converged", "converged (t1 moved "
                        "to the second peak)", sol.iterations + it, sol.nfev + nf, time.perf_counter(), sol.cold_start)
        q2, t2 = predicted_peak_q(alt.path, alt.t0_s, alt.t_f_s, data)
        if q2 < q_pk:
            best, q_pk, t_pk = alt, q2, t2
    msg = f"; predicted peak q {q_pk:.6g} lbf/ft^2 at {t_pk:.6g} s (t1 = {best.t1_s:.6g} s)"
    if q_pk > best.q_max_lbf_ft2 * (1.0 + rel_tol):
        return replace(best, status="infeasible", message="infeasible: " + best.message + msg)
    return replace(best, message=best.message + msg)


def _targets_of(sol: QLimitSolution) -> Targets:
    return sol.targets if getattr(sol, "targets", None) is not None else Targets()


# ----------------------------------------------------------------------
# First-order correction along the split path (C.6, C.7, C.10)

def first_order_split(sol: QLimitSolution, data: VehicleData, pulses=None, n_nodes: int = 24):
    """eps P1 and eps P1x at t0 along a split zeroth-order solution. Eqs. (C.6), (C.7), (C.10).

    Parameters
    ----------
    sol : QLimitSolution
        Converged split solution.
    data : VehicleData
        The full problem.
    pulses : fmus.guidance.pulses.PulseSchedule, optional
        The pulses the zeroth-order path carries (moved into the perturbation, Eq. 6.12).
    n_nodes : int
        Gauss-Legendre nodes per arc.

    Returns
    -------
    dict
        P1_s, P1x (2,), lambda0 (2,) (zeroth-order (lambda_V, lambda_gamma) at t0, first subarc),
        lambda_corrected (2,), corner_term (2,) = (F(t1-) - F(t1+)) dt1/dx, terminal_term (2,), dp_dx (6, 2).
    """
    from fmus.guidance.first_order import _integrand_gradient, initial_state_partials, integrand_cartesian
    from fmus.guidance.pulses import arc_nodes

    st = sol.state
    sp = sol.path
    pre, post = sp.pre, sp.post
    t0, t1, tf = sol.t0_s, sol.t1_s, sol.t_f_s
    dx0 = initial_state_partials(st.V0_ft_s, st.gamma0_rad)  # d(u0, w0)/d(V0, gamma0)
    dp = sol.sensitivity()[:, 1:3] @ dx0  # (6, 2): d(lh, cu, cw, tf, t1, Pi)/d(V0, gamma0)
    dlh, dcu, dcw, dtf, dt1, dPi = dp
    ev = split_residual(sol.p, st, Targets(), data, sol.q_max_lbf_ft2, sol.pulses)  # pieces (targets unused)
    pc = ev.pieces
    ds1_dx = pc["ds1"] @ dp + pc["ds1x"][:, 1:3] @ dx0  # (3, 2) total d(u1, w1, h1)/dx
    n, Hn, b = pc["n"], pc["Hn"], pc["bvec"]
    E = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [t1 - t0, 0.0, 1.0]])
    db_dx = (E @ dp[:3] + np.outer([0.0, 0.0, sol.lambda_h], dt1) - np.outer(P_PERM @ n, dPi)
             - sol.Pi * (P_PERM @ Hn @ ds1_dx))  # (3, 2)
    # first subarc
    t, wq = arc_nodes(pre.arcs, n_nodes)
    s, d_u, d_w, d_h = pre.partials(t)
    lu = np.full_like(t, pre.c_u)
    lw = pre.lambda_w(t)
    F_a, g_a = _integrand_gradient(t, s.h_ft, s.u_ft_s, s.w_ft_s, lu, lw, pre.mass_slug(t), data, pulses)
    tau = (t - t0)[:, None]
    du = dx0[0][None, :] + d_u @ dp[:3]
    dw = dx0[1][None, :] + d_w @ dp[:3]
    dh = -tau * dx0[1][None, :] + d_h @ dp[:3]
    dlu = np.broadcast_to(dcu[None, :], du.shape)
    dlw = dcw[None, :] + tau * dlh[None, :]
    dF_a = g_a[0][:, None] * dh + g_a[1][:, None] * du + g_a[2][:, None] * dw + g_a[3][:, None] * dlu + g_a[4][:, None] * dlw
    # second subarc
    tb, wb = arc_nodes(post.arcs, n_nodes)
    sb, e_u, e_w, e_h = post.partials(tb)
    lub = np.full_like(tb, post.c_u)
    lwb = post.lambda_w(tb)
    F_b, g_b = _integrand_gradient(tb, sb.h_ft, sb.u_ft_s, sb.w_ft_s, lub, lwb, post.mass_slug(tb), data, pulses)
    sig = (tb - t1)[:, None]
    sd1p = pc["sd1p"]
    # d state(t)/d s1: u <- u1, w <- w1, h <- h1 - (t - t1) w1; d/dt1 at fixed (s1, b): flow property
    fix_u = -(sd1p[0] + e_u[:, 2] * b[0])
    fix_w = -(sd1p[1] + e_w[:, 2] * b[0])
    fix_h = -(sd1p[2] - (tb - t1) * sd1p[1] + e_h[:, 2] * b[0])
    du_b = ds1_dx[0][None, :] + e_u @ db_dx + fix_u[:, None] * dt1[None, :]
    dw_b = ds1_dx[1][None, :] + e_w @ db_dx + fix_w[:, None] * dt1[None, :]
    dh_b = ds1_dx[2][None, :] - sig * ds1_dx[1][None, :] + e_h @ db_dx + fix_h[:, None] * dt1[None, :]
    dlu_b = np.broadcast_to(db_dx[1][None, :], du_b.shape)
    dlw_b = db_dx[2][None, :] + sig * db_dx[0][None, :] - b[0] * dt1[None, :]
    dF_b = (g_b[0][:, None] * dh_b + g_b[1][:, None] * du_b + g_b[2][:, None] * dw_b + g_b[3][:, None] * dlu_b
            + g_b[4][:, None] * dlw_b)

    def F_at(path, tt):
        tt = np.array([tt])
        ss = path.states(tt)
        return float(np.real(integrand_cartesian(tt, ss.h_ft, ss.u_ft_s, ss.w_ft_s, np.array([path.c_u]),
                                                 path.lambda_w(tt), path.mass_slug(tt), data, pulses))[0])
    F1m, F1p, Ff = F_at(pre, t1), F_at(post, t1), F_at(post, tf)
    P1 = float(np.sum(wq * F_a) + np.sum(wb * F_b))  # Eq. (C.6), R1 = -F
    corner = (F1m - F1p) * dt1
    terminal = Ff * dtf
    P1x = np.sum(wq[:, None] * dF_a, axis=0) + np.sum(wb[:, None] * dF_b, axis=0) + corner + terminal  # Eq. (C.7)
    s0 = pre.evaluate(np.array([t0]))
    lam0 = np.array([float(s0.lambda_V[0]), float(s0.lambda_gamma[0])])
    return dict(P1_s=P1, P1x=P1x, lambda0=lam0, lambda_corrected=lam0 + P1x, corner_term=corner,
                terminal_term=terminal, dp_dx=dp, status="ok" if np.all(np.isfinite(P1x)) else "failed")
