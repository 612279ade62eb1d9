"""Closed-form zeroth-order burn arcs in three dimensions (vacuum, flat Earth), Appendix A, Eqs. (A.1)-(A.39).

The 3-D zeroth-order problem of Appendix A, in the Cartesian local-horizon
frame (X, Y horizontal, h up; velocity (u, v, w) with w positive **down**):

    X' = u, Y' = v, h' = -w,
    u' = (T cos(theta_p) cos(psi) + A_x)/m, v' = (T cos(theta_p) sin(psi) + A_y)/m,
    w' = (-T sin(theta_p) + A_z)/m + g_s,   m' = -sigma T                 # Eqs. (A.4)-(A.9), (6.5)

with thrust pitch theta_p and yaw psi (A.13)-(A.14, ERRATA 14), i.e. the
thrust along -lambda/|lambda|, lambda = (lambda_u, lambda_v, lambda_w). The
multipliers (A.15)-(A.16):

    lambda_X, lambda_Y, lambda_h constant,
    lambda(t) = C + K (t - t0),  C = (C_u, C_v, C_w),  K = (-lambda_X, -lambda_Y, lambda_h).

How the arcs are evaluated
--------------------------
lambda(t) moves on a straight line in the plane spanned by C and K, so the
thrust direction stays in that plane: with q = K/|K| and p the unit vector of
C - (C.q) q, lambda = a p + (b + |K| s) q, a = |C - (C.q) q| > 0, b = C.q.
In the basis (p, q) this is exactly the 2-D problem of chapter 4 with
lambda_u = a, lambda_w(s) = b + |K| s, lambda_h = |K| and no gravity: the 3-D
arc is the 2-D closed form :func:`fmus.guidance.zeroth_order.burn_arc`
(numerically stable, no division by lambda_h) turned into 3-D,

    dv = u2 p + w2 q + g_s tau e_z + (A/q_m) ln(m_a/m)
    dr = v_a tau + x2 p - h2 q + g_s tau^2/2 e_z + (A/q_m^2) L        (r = (X, Y, -h))

where (u2, w2, h2, x2) is the 2-D arc from a zero state (e_z: down). This is
Appendix A's (A.34)-(A.39) rewritten; :func:`report_arc` evaluates the report's
own formulas (complex-step safe) as the independent check and for the exact
partial derivatives (complex step) used by Newton and the first-order terms.

Staging: the multipliers are continuous in time (Appendix A, "Weierstrass-
Erdmann corner conditions"), the mass drops; the arcs are cut in time by
:func:`fmus.guidance.zeroth_order.make_arcs` (one source for the staging logic).

Units: ft, s, slug, lbf, rad; multipliers in the minimum-time normalisation
H(t_f) = -1 (ERRATA 4): lambda_X, lambda_Y, lambda_h s/ft; C s^2/ft.
No module-level mutable state.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from fmus.guidance.zeroth_order import BurnArc, _log_ratio_and_l, burn_arc, make_arcs
from fmus.guidance.zeroth_order import PulseSchedule as _ArcCuts
from fmus.vehicle.model import VehicleData

__all__ = ["Arc3D", "burn_arc_3d", "report_arc", "thrust_direction", "thrust_angles_rad",
           "PulseSchedule3D", "make_arcs_3d", "ZerothOrderPath3D", "Path3DSample"]

#: Unit vector of the w axis (down) in (u, v, w).
_EZ = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Arc3D:
    """States on a 3-D burn arc: r = (X, Y, h) in ft and vel = (u, v, w) in ft/s (w down), shape (..., 3)."""

    r_ft: np.ndarray
    vel_ft_s: np.ndarray

    @property
    def x_ft(self) -> np.ndarray:
        return self.r_ft[..., 0]

    @property
    def y_ft(self) -> np.ndarray:
        return self.r_ft[..., 1]

    @property
    def h_ft(self) -> np.ndarray:
        return self.r_ft[..., 2]

    @property
    def u_ft_s(self) -> np.ndarray:
        return self.vel_ft_s[..., 0]

    @property
    def v_ft_s(self) -> np.ndarray:
        return self.vel_ft_s[..., 1]

    @property
    def w_ft_s(self) -> np.ndarray:
        return self.vel_ft_s[..., 2]


def _plane_basis(c: np.ndarray, k: np.ndarray):
    """(p, q, a, b, |K|) with c = a p + b q, k = |K| q (shape (..., 3) inputs)."""
    kn = np.linalg.norm(k, axis=-1)
    # K = 0 (lambda constant): any q perpendicular to C; pick the one in the C-down plane.
    c_perp_z = _EZ - (np.sum(c * _EZ, axis=-1) / np.maximum(np.sum(c * c, axis=-1), 1e-300))[..., None] * c
    alt = c_perp_z / np.maximum(np.linalg.norm(c_perp_z, axis=-1), 1e-300)[..., None]
    q = np.where((kn > 0.0)[..., None], k / np.where(kn > 0.0, kn, 1.0)[..., None], alt)
    b = np.sum(c * q, axis=-1)
    pv = c - b[..., None] * q
    a = np.linalg.norm(pv, axis=-1)
    p = pv / np.where(a > 0.0, a, 1.0)[..., None]
    return p, q, a, b, kn


def burn_arc_3d(m_slug: ArrayLike, *, m0_slug: ArrayLike, thrust_lbf: ArrayLike, mass_flow_slug_s: ArrayLike,
                lambda_xyh: ArrayLike, c0: ArrayLike, r0_ft: ArrayLike = (0.0, 0.0, 0.0),
                vel0_ft_s: ArrayLike = (0.0, 0.0, 0.0), g_s_ft_s2: float,
                pulse_lbf: ArrayLike = (0.0, 0.0, 0.0)) -> Arc3D:
    """States on one 3-D zeroth-order arc at mass ``m_slug``. Eqs. (A.17)-(A.39), (6.10).

    Parameters
    ----------
    m_slug : array_like
        Mass(es), slug (m0 - m >= 0 inside the arc).
    m0_slug, thrust_lbf, mass_flow_slug_s : array_like
        Arc-start mass (slug), vacuum thrust (lbf), mass flow sigma T (slug/s).
    lambda_xyh : array_like, shape (..., 3)
        (lambda_X, lambda_Y, lambda_h), s/ft (constant, A.16).
    c0 : array_like, shape (..., 3)
        (lambda_u, lambda_v, lambda_w) at the arc start, s^2/ft.
    r0_ft, vel0_ft_s : array_like, shape (..., 3)
        (X, Y, h) in ft and (u, v, w) in ft/s at the arc start.
    g_s_ft_s2 : float
        Flat-Earth gravity, ft/s^2.
    pulse_lbf : array_like, shape (..., 3)
        Constant pulse force (A_x, A_y, A_z) (z down), lbf.

    Returns
    -------
    Arc3D
    """
    m = np.asarray(m_slug, dtype=float)
    m0 = np.asarray(m0_slug, dtype=float)
    q = np.asarray(mass_flow_slug_s, dtype=float)
    T = np.asarray(thrust_lbf, dtype=float)
    lxyh = np.asarray(lambda_xyh, dtype=float)
    c = np.asarray(c0, dtype=float)
    k = np.stack(np.broadcast_arrays(-lxyh[..., 0], -lxyh[..., 1], lxyh[..., 2]), axis=-1)
    p, qv, a, b, kn = _plane_basis(*np.broadcast_arrays(c, k))
    s2 = burn_arc(m, m0_slug=m0, thrust_lbf=T, mass_flow_slug_s=q, lambda_h=kn, c_u=a, lambda_w0=b,
                  u0_ft_s=0.0, w0_ft_s=0.0, h0_ft=0.0, x0_ft=0.0, g_s_ft_s2=0.0)
    tau = (m0 - m) / q
    m0b, mb = np.broadcast_arrays(m0, m)
    lnr, big_l = _log_ratio_and_l(m0b.astype(float), mb.astype(float))
    A = np.asarray(pulse_lbf, dtype=float)
    g = float(g_s_ft_s2)
    r0 = np.asarray(r0_ft, dtype=float)
    v0 = np.asarray(vel0_ft_s, dtype=float)
    tau3 = np.asarray(tau)[..., None]
    dv = (s2.u_ft_s[..., None] * p + s2.w_ft_s[..., None] * qv + g * tau3 * _EZ
          + A * (np.asarray(lnr) / q)[..., None])
    dz = (v0 * tau3 + s2.x_ft[..., None] * p - s2.h_ft[..., None] * qv + 0.5 * g * tau3 * tau3 * _EZ
          + A * (np.asarray(big_l) / (q * q))[..., None])  # (X, Y, Z down)
    r = r0 + dz * np.array([1.0, 1.0, -1.0])
    return Arc3D(np.asarray(r, dtype=float), np.asarray(v0 + dv, dtype=float))


def report_arc(m, *, m0, thrust, flow, lambda_x, lambda_y, lambda_h, c_u, c_v, c_w, x0, y0, h0, u0, v0, w0,
               g_s, a_x=0.0, a_y=0.0, a_z=0.0):
    """The report's closed form (A.17)-(A.39) as printed, plus constant pulses (6.10); complex-step safe.

    ``c_u, c_v, c_w`` are the multipliers at the arc start (the report's C at tau0);
    sigma = flow/thrust. Returns (X, Y, h, u, v, w). Subject to cancellation in the
    asinh differences for short arcs: use :func:`burn_arc_3d` for values, this for
    checks and (complex-step) derivatives.
    """
    q = flow
    T = thrust
    cbu = c_u - lambda_x * m0 / q  # Eq. (A.24)
    cbv = c_v - lambda_y * m0 / q  # Eq. (A.25)
    cbw = c_w + lambda_h * m0 / q  # Eq. (A.26)
    cc = (lambda_x * lambda_x + lambda_y * lambda_y + lambda_h * lambda_h) / (q * q)  # Eq. (A.21)
    bb = (2.0 / q) * (lambda_x * cbu + lambda_y * cbv - lambda_h * cbw)  # Eq. (A.22)
    aa = cbu * cbu + cbv * cbv + cbw * cbw  # Eq. (A.23)
    dd = 4.0 * aa * cc - bb * bb  # Delta, Eq. (A.33)
    sd, sc, sa = np.sqrt(dd), np.sqrt(cc), np.sqrt(aa)
    Ac = np.arcsinh((2.0 * cc * m + bb) / sd) - np.arcsinh((2.0 * cc * m0 + bb) / sd)
    Aa = np.arcsinh((2.0 * aa + bb * m) / (m * sd)) - np.arcsinh((2.0 * aa + bb * m0) / (m0 * sd))
    sq = np.sqrt(cc * m0 * m0 + bb * m0 + aa) - np.sqrt(cc * m * m + bb * m + aa)
    dm = m - m0
    lnr = np.log(m0 / m)
    L = m * np.log(m / m0) + m0 - m
    u = u0 + lambda_x * T / (q * q * sc) * Ac - cbu * T / (q * sa) * Aa + a_x / q * lnr  # Eq. (A.34)
    v = v0 + lambda_y * T / (q * q * sc) * Ac - cbv * T / (q * sa) * Aa + a_y / q * lnr  # Eq. (A.35)
    w = (w0 - g_s * dm / q - lambda_h * T / (q * q * sc) * Ac - cbw * T / (q * sa) * Aa
         + a_z / q * lnr)  # Eq. (A.36)
    mb = m + bb / (2.0 * cc)
    x = (x0 - dm / q * u0 - lambda_x * T / (q ** 3 * sc) * mb * Ac + m * cbu * T / (q * q * sa) * Aa
         + cbu * T / (q * q * sc) * Ac - lambda_x * T / (q ** 3 * cc) * sq + a_x / (q * q) * L)  # Eq. (A.37)
    y = (y0 - dm / q * v0 - lambda_y * T / (q ** 3 * sc) * mb * Ac + m * cbv * T / (q * q * sa) * Aa
         + cbv * T / (q * q * sc) * Ac - lambda_y * T / (q ** 3 * cc) * sq + a_y / (q * q) * L)  # Eq. (A.38)
    h = (h0 - g_s / (2.0 * q * q) * dm * dm + dm / q * w0 - lambda_h * T / (q ** 3 * sc) * mb * Ac
         - m * cbw * T / (q * q * sa) * Aa - cbw * T / (q * q * sc) * Ac - lambda_h * T / (q ** 3 * cc) * sq
         - a_z / (q * q) * L)  # Eq. (A.39)
    return x, y, h, u, v, w


def thrust_direction(lam_vel: ArrayLike) -> np.ndarray:
    """Unit thrust direction -lambda/|lambda| in (u, v, w) (w down). Eqs. (A.13)-(A.14), ERRATA 14."""
    lv = np.asarray(lam_vel, dtype=float)
    return -lv / np.linalg.norm(lv, axis=-1, keepdims=True)


def thrust_angles_rad(lam_vel: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Thrust pitch theta_p and yaw psi, rad, from (lambda_u, lambda_v, lambda_w). Eqs. (A.13)-(A.14).

    cos psi = -lambda_u/sqrt(lambda_u^2 + lambda_v^2), sin psi = -lambda_v/sqrt(...) (A.13);
    tan theta_p = lambda_w / sqrt(lambda_u^2 + lambda_v^2) (A.14, with lambda_u^2 + lambda_v^2
    in the denominator's square root: ERRATA 14). atan2 keeps the quadrants.
    """
    lv = np.asarray(lam_vel, dtype=float)
    horiz = np.hypot(lv[..., 0], lv[..., 1])
    return np.arctan2(lv[..., 2], horiz), np.arctan2(-lv[..., 1], -lv[..., 0])


# ----------------------------------------------------------------------
# Arcs of a flight and a chained path

@dataclass(frozen=True)
class PulseSchedule3D:
    """Piecewise-constant pulse forces (A_x, A_y, A_z) in lbf (z down) in time, section 6.1 in 3-D.

    ``boundaries_s`` (increasing) split the time axis into len + 1 intervals as
    :class:`fmus.guidance.zeroth_order.PulseSchedule`; ``forces_lbf[i]`` holds on interval i.
    """

    boundaries_s: tuple[float, ...] = ()
    forces_lbf: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)

    def __post_init__(self) -> None:
        f = np.asarray(self.forces_lbf, dtype=float)
        if f.shape != (len(self.boundaries_s) + 1, 3) or not np.all(np.isfinite(f)):
            raise ValueError(f"PulseSchedule3D: {len(self.boundaries_s)} boundaries need "
                             f"{len(self.boundaries_s) + 1} finite (A_x, A_y, A_z) triples [lbf], got {self.forces_lbf!r}")
        _ArcCuts(tuple(self.boundaries_s), (0.0,) * f.shape[0], (0.0,) * f.shape[0])  # validates the boundaries

    def at(self, t_s: ArrayLike) -> np.ndarray:
        """(A_x, A_y, A_z) at times ``t_s``, lbf, shape t.shape + (3,)."""
        i = np.searchsorted(np.asarray(self.boundaries_s, dtype=float), np.asarray(t_s, dtype=float), side="right")
        return np.asarray(self.forces_lbf, dtype=float)[i]


def make_arcs_3d(t0_s: float, m0_slug: float, t_f_s: float, data: VehicleData,
                 pulses: Optional[PulseSchedule3D] = None, stage: Optional[int] = None):
    """Arcs from (t0, m0) to t_f (staging, pulse edges) and their pulse forces, shape (n_arcs, 3) lbf."""
    cuts = None
    if pulses is not None and pulses.boundaries_s:
        n = len(pulses.boundaries_s) + 1
        cuts = _ArcCuts(tuple(pulses.boundaries_s), (0.0,) * n, (0.0,) * n)
    arcs = make_arcs(t0_s, m0_slug, t_f_s, data, cuts, stage)
    forces = np.zeros((len(arcs), 3)) if pulses is None else np.array(
        [pulses.at(0.5 * (a.t_start_s + a.t_end_s)) for a in arcs])
    return arcs, forces


@dataclass(frozen=True)
class Path3DSample:
    """A 3-D zeroth-order path at an array of times: t, m, r = (X, Y, h), vel = (u, v, w), lambda = (l_u, l_v, l_w)."""

    t_s: np.ndarray
    m_slug: np.ndarray
    r_ft: np.ndarray
    vel_ft_s: np.ndarray
    lam_vel: np.ndarray
    thrust_dir: np.ndarray
    hamiltonian: np.ndarray


class ZerothOrderPath3D:
    """A 3-D zeroth-order extremal: the arcs of :func:`make_arcs_3d` chained with continuous multipliers.

    Parameters
    ----------
    arcs : sequence of BurnArc
        Contiguous arcs (times, masses, thrust, flow).
    forces_lbf : array (n_arcs, 3)
        Pulse force per arc, lbf.
    r0_ft, vel0_ft_s : array (3,)
        (X, Y, h) and (u, v, w) at t0.
    lambda_xyh : array (3,)
        (lambda_X, lambda_Y, lambda_h), s/ft.
    c0 : array (3,)
        (lambda_u, lambda_v, lambda_w) at t0, s^2/ft.
    g_s_ft_s2 : float
    """

    def __init__(self, arcs: Sequence[BurnArc], forces_lbf: ArrayLike, r0_ft: ArrayLike, vel0_ft_s: ArrayLike,
                 lambda_xyh: ArrayLike, c0: ArrayLike, g_s_ft_s2: float) -> None:
        if not arcs:
            raise ValueError("ZerothOrderPath3D: no arcs")
        self.arcs = tuple(arcs)
        self.forces = np.asarray(forces_lbf, dtype=float).reshape(len(arcs), 3)
        self.t0_s = float(arcs[0].t_start_s)
        self.t_f_s = float(arcs[-1].t_end_s)
        self.r0 = np.asarray(r0_ft, dtype=float)
        self.v0 = np.asarray(vel0_ft_s, dtype=float)
        self.lxyh = np.asarray(lambda_xyh, dtype=float)
        self.c0 = np.asarray(c0, dtype=float)
        self.k = np.array([-self.lxyh[0], -self.lxyh[1], self.lxyh[2]])  # d lambda_vel / dt, Eq. (A.15)
        self.g = float(g_s_ft_s2)
        a = self.arcs
        self._t_start = np.array([x.t_start_s for x in a])
        self._tau = np.array([x.t_end_s - x.t_start_s for x in a])
        self._m_start = np.array([x.m_start_slug for x in a])
        self._thrust = np.array([x.thrust_lbf for x in a])
        self._flow = np.array([x.mass_flow_slug_s for x in a])
        self._m_end = self._m_start - self._flow * self._tau
        self._c_start = self.c0 + (self._t_start - self.t0_s)[:, None] * self.k  # continuous multipliers
        inc = burn_arc_3d(self._m_end, m0_slug=self._m_start, thrust_lbf=self._thrust, mass_flow_slug_s=self._flow,
                          lambda_xyh=self.lxyh, c0=self._c_start, g_s_ft_s2=self.g, pulse_lbf=self.forces)
        dv = inc.vel_ft_s
        v_s = self.v0 + np.concatenate((np.zeros((1, 3)), np.cumsum(dv, axis=0)[:-1]))
        sign = np.array([1.0, 1.0, -1.0])
        dr = inc.r_ft + sign * v_s * self._tau[:, None]  # r increment with the arc-start velocity
        r_s = self.r0 + np.concatenate((np.zeros((1, 3)), np.cumsum(dr, axis=0)[:-1]))
        self._r_s, self._v_s = r_s, v_s
        self._r_f, self._v_f = r_s[-1] + dr[-1], v_s[-1] + dv[-1]

    @property
    def m_f_slug(self) -> float:
        return float(self._m_end[-1])

    def _index(self, t: np.ndarray) -> np.ndarray:
        return np.clip(np.searchsorted(self._t_start, t, side="right") - 1, 0, len(self.arcs) - 1)

    def mass_slug(self, t_s: ArrayLike) -> np.ndarray:
        t = np.asarray(t_s, dtype=float)
        i = self._index(t)
        return self._m_start[i] - self._flow[i] * (t - self._t_start[i])

    def lam_vel(self, t_s: ArrayLike) -> np.ndarray:
        """(lambda_u, lambda_v, lambda_w) at times t, s^2/ft. Eq. (A.16)."""
        t = np.asarray(t_s, dtype=float)
        return self.c0 + (t - self.t0_s)[..., None] * self.k

    def states(self, t_s: ArrayLike) -> Arc3D:
        t = np.asarray(t_s, dtype=float)
        i = self._index(t)
        m = self._m_start[i] - self._flow[i] * (t - self._t_start[i])
        return burn_arc_3d(m, m0_slug=self._m_start[i], thrust_lbf=self._thrust[i], mass_flow_slug_s=self._flow[i],
                           lambda_xyh=self.lxyh, c0=self._c_start[i], r0_ft=self._r_s[i], vel0_ft_s=self._v_s[i],
                           g_s_ft_s2=self.g, pulse_lbf=self.forces[i])

    def final_state(self) -> Arc3D:
        """(X, Y, h), (u, v, w) at t_f (from the chaining, no new evaluation)."""
        return Arc3D(self._r_f.copy(), self._v_f.copy())

    def hamiltonian(self, t_s: ArrayLike, vel_ft_s: Optional[ArrayLike] = None) -> np.ndarray:
        """H of (A.10) minimised over the thrust direction, with pulses (6.7). Dimensionless."""
        t = np.asarray(t_s, dtype=float)
        i = self._index(t)
        vel = self.states(t).vel_ft_s if vel_ft_s is None else np.asarray(vel_ft_s, dtype=float)
        lv = self.lam_vel(t)
        m = self.mass_slug(t)
        lx, ly, lh = self.lxyh
        return (lx * vel[..., 0] + ly * vel[..., 1] - lh * vel[..., 2]
                - self._thrust[i] * np.linalg.norm(lv, axis=-1) / m + np.sum(lv * self.forces[i], axis=-1) / m
                + lv[..., 2] * self.g)  # Eq. (A.10)

    def rates(self, t_s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(dr/dt, dvel/dt) at times t: ((u, v, -w), acceleration), Eqs. (A.4)-(A.9)."""
        t = np.asarray(t_s, dtype=float)
        i = self._index(t)
        s = self.states(t)
        m = self.mass_slug(t)
        acc = (self._thrust[i][..., None] * thrust_direction(self.lam_vel(t)) + self.forces[i]) / m[..., None] \
            + self.g * _EZ
        return s.vel_ft_s * np.array([1.0, 1.0, -1.0]), acc

    def hamiltonian_rate(self, t_s: ArrayLike) -> np.ndarray:
        """dH/dt along the extremal (explicit mass dependence only), 1/s."""
        t = np.asarray(t_s, dtype=float)
        i = self._index(t)
        m = self.mass_slug(t)
        lv = self.lam_vel(t)
        return self._flow[i] * (-self._thrust[i] * np.linalg.norm(lv, axis=-1)
                                + np.sum(lv * self.forces[i], axis=-1)) / (m * m)

    def evaluate(self, t_s: ArrayLike) -> Path3DSample:
        t = np.asarray(t_s, dtype=float)
        s = self.states(t)
        lv = self.lam_vel(t)
        return Path3DSample(t, self.mass_slug(t), s.r_ft, s.vel_ft_s, lv, thrust_direction(lv),
                            self.hamiltonian(t, s.vel_ft_s))


def path_from_unknowns(t0_s: float, m0_slug: float, r0_ft, vel0_ft_s, lambda_xyh, c0, t_f_s: float,
                       data: VehicleData, pulses: Optional[PulseSchedule3D] = None,
                       stage: Optional[int] = None) -> ZerothOrderPath3D:
    """Build the 3-D path from the current state and the constants (lambda_X, lambda_Y, lambda_h, C, t_f)."""
    arcs, forces = make_arcs_3d(t0_s, m0_slug, t_f_s, data, pulses, stage)
    return ZerothOrderPath3D(arcs, forces, r0_ft, vel0_ft_s, lambda_xyh, c0, data.g_s_ft_s2)


def report_path_final(t0_s: float, m0_slug: float, r0, vel0, lambda_xyh, c0, t_f_s: float, data: VehicleData,
                      pulses: Optional[PulseSchedule3D] = None, stage: Optional[int] = None):
    """(X, Y, h, u, v, w) at t_f by chaining the report's formulas :func:`report_arc` (complex-step safe in
    r0, vel0, lambda_xyh, c0; t_f enters through the arc lengths as a real number)."""
    arcs, forces = make_arcs_3d(t0_s, m0_slug, float(np.real(t_f_s)), data, pulses, stage)
    lx, ly, lh = lambda_xyh
    k = (-lx, -ly, lh)
    x, y, h = r0
    u, v, w = vel0
    for arc, f in zip(arcs, forces):
        dt = arc.t_start_s - t0_s
        c = [c0[j] + k[j] * dt for j in range(3)]
        m_end = arc.m_start_slug - arc.mass_flow_slug_s * (arc.t_end_s - arc.t_start_s)
        x, y, h, u, v, w = report_arc(m_end, m0=arc.m_start_slug, thrust=arc.thrust_lbf, flow=arc.mass_flow_slug_s,
                                      lambda_x=lx, lambda_y=ly, lambda_h=lh, c_u=c[0], c_v=c[1], c_w=c[2],
                                      x0=x, y0=y, h0=h, u0=u, v0=v, w0=w, g_s=data.g_s_ft_s2,
                                      a_x=f[0], a_y=f[1], a_z=f[2])
    return x, y, h, u, v, w
