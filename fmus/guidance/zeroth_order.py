"""Closed-form zeroth-order burn arcs (vacuum, flat Earth), Eqs. (4.18)-(4.59), pulses (6.5)-(6.11).

The zeroth-order problem of chapter 4 is solved in the Cartesian frame of
section 4.2 (``w`` positive **down**, see :mod:`fmus.guidance.frames`):

    X' = u,  h' = -w,  u' = (T cos(theta_p) + A_x) / m,
    w' = (-T sin(theta_p) + A_z) / m + g_s,  m' = -sigma T      # Eqs. (4.18)-(4.22), (6.5)

with constant pulse forces ``A_x``, ``A_z`` (lbf) per arc (section 6.1; zero
for the vacuum problem). The multipliers are lambda_X = 0, lambda_h constant,
lambda_u = C_u constant and lambda_w linear in time (4.26)-(4.28), continuous
across staging (4.44)-(4.50); the pitch law is (4.25) with atan2 (ERRATA 15):
(cos theta_p, sin theta_p) = (-lambda_u, lambda_w) / sqrt(lambda_u^2 + lambda_w^2).

Arc function
------------
:func:`burn_arc` is the one closed form of every arc (stage 1, stage 2, pulse
sub-arcs): the states at any mass of an arc of constant thrust ``T``, mass
flow ``q = sigma T`` and pulse forces, from the state and lambda_w at the arc
start. It is the report's (4.41)-(4.43) and (6.10) (with ERRATA 10 and 11)
rewritten with four basic integrals over the arc time s in [0, tau],
tau = (m_a - m)/q, lambda_w(s) = lambda_w0 + lambda_h s, rho = |(C_u, lambda_w)|:

    G0 = int ds/rho            (asinh terms of 4.42, 4.43, stable divided difference)
    G1 = int lambda_w/rho ds   (= (rho(tau) - rho(0))/lambda_h, the square roots of 4.43)
    F1 = int ds/(m rho)        (the asinh((2a + b m)/(m sqrt(Delta))) terms of 4.41)
    F2 = int lambda_w/(m rho) ds = Cbar F1 - (lambda_h/q) G0   (4.42, Cbar of 4.35)

    u = u_a - T C_u F1 + (A_x/q) ln(m_a/m)                               # Eqs. (4.41), (6.10)
    w = w_a - T F2 + (A_z/q) ln(m_a/m) + g_s tau                          # Eqs. (4.42), (6.10)
    h = h_a - w_a tau + (T/q)(G1 - m F2) - (A_z/q^2) L - g_s tau^2/2      # Eqs. (4.43), (6.10)
    X = X_a + u_a tau - (T C_u/q)(G0 - m F1) + (A_x/q^2) L                # Eq. (4.43), X line
    L = m ln(m/m_a) + m_a - m

(h and X by parts: int_0^tau F ds = (1/q) int (m(s) - m(tau)) F'(s) ds.) The
differences of inverse hyperbolic sines are evaluated without cancellation:
asinh x2 - asinh x1 = asinh(x2 sqrt(1+x1^2) - x1 sqrt(1+x2^2)), and
F1 = ln[m_a N(tau) / (m N(0))] / (q rho_bar) with N = rho_bar rho + p_bar.p,
p_bar = (C_u, Cbar), which is the report's asinh form with the common factor
|lambda_h C_u| / q cancelled analytically (no division by lambda_h anywhere:
the arc stays accurate for lambda_h -> 0 and for tiny arcs).

:func:`burn_arc_partials` adds the exact partial derivatives of u, w, h with
respect to (lambda_h, C_u, lambda_w0), by differentiating these closed forms
(used for the Newton Jacobian of :mod:`fmus.guidance.bvp` and for the
first-order quadratures of chapter 5).

Paths
-----
:func:`make_arcs` splits the flight from the current (t0, m0) to t_f into arcs
(stage-1 remainder, the mass drop at ``data.t_stage_s``, stage 2 to t_f; and
any pulse sub-arcs of a :class:`~fmus.guidance.pulse_schedule.PulseSchedule`, local frame). :class:`ZerothOrderPath`
chains :func:`burn_arc` over them with continuous multipliers
(4.44)-(4.59), vectorised over arcs, and evaluates states, multipliers, pitch,
Hamiltonian and partials at arrays of times.

Units: ft, s, slug, lbf, rad. Multipliers in the minimum-time normalisation
H(t_f) = -1 (ERRATA 4): lambda_h s/ft, lambda_u = C_u and lambda_w s^2/ft.
No module-level mutable state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike

from fmus.guidance.frames import cartesian_to_wind_multipliers, cartesian_to_wind_state
from fmus.guidance.pulse_schedule import PulseSchedule
from fmus.vehicle.model import VehicleData

__all__ = [
    "ArcState", "ArcPartials", "burn_arc", "burn_arc_partials", "burn_arc_rates",
    "pitch_angle_rad", "angle_of_attack_rad",
    "BurnArc", "PulseSchedule", "stage_at", "make_arcs",
    "PathSample", "ZerothOrderPath",
]

#: Half-width of the window around the staging time inside which the stage is
#: decided from the mass rather than from the time, s.
STAGE_TIME_TOL_S = 1e-6


# ----------------------------------------------------------------------
# Private helpers (vectorised, exact up to rounding)

def _asinh_over(z: np.ndarray) -> np.ndarray:
    """asinh(z)/z, 1 at z = 0 (series for |z| < 1e-4)."""
    z = np.asarray(z, dtype=float)
    small = np.abs(z) < 1e-4
    if not small.any():  # the common case: the quotient everywhere (the same values as below)
        return np.arcsinh(z) / z
    zs = np.where(small, 1.0, z)
    z2 = z * z
    return np.where(small, 1.0 - z2 / 6.0 + 0.075 * z2 * z2, np.arcsinh(zs) / zs)


def _wn(l1: np.ndarray, l2: np.ndarray, cu2: np.ndarray, r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Wn = (l2 r1 - l1 r2) / ((l2 - l1) cu^2) without cancellation, r = sqrt(cu^2 + l^2).

    Equals (l1 + l2)/(l2 r1 + l1 r2) when l1 l2 > 0, the direct quotient when the
    signs differ, and 1/|cu| when l1 = l2 = 0. Wn / (r1 r2) is the divided
    difference of (l/rho)/cu^2 over [l1, l2] (d(l/rho)/dl = cu^2/rho^3), so
    int_0^tau ds/rho^3 = tau Wn/(r1 r2), and asinh(l2/|cu|) - asinh(l1/|cu|) = asinh((l2 - l1) Wn).
    """
    same = l1 * l2 > 0.0
    w = (l1 + l2) / np.where(same, l2 * r1 + l1 * r2, 1.0)
    if same.all():  # ndarray/np.bool_ method: numpy's np.all wrapper costs more than the test
        return w
    both0 = (l1 == 0.0) & (l2 == 0.0)
    den = np.where(same | both0, 1.0, (l2 - l1) * cu2)
    return np.where(same, w, np.where(both0, 1.0 / np.sqrt(cu2), (l2 * r1 - l1 * r2) / den))


def _log_n(cu: np.ndarray, cbar: np.ndarray, rhob: np.ndarray, lam: np.ndarray, rho: np.ndarray,
           partials: bool):
    """ln N, N = rho_bar rho + p_bar.p, and its partials in (C_u, Cbar, lambda).

    For p_bar.p < 0 (the multiplier vector turned by more than 90 deg from its
    value at m = 0) N is evaluated as C_u^2 (Cbar - lambda)^2 / (rho_bar rho - p_bar.p)
    to avoid cancellation.
    """
    cu2 = cu * cu
    dot = cu2 + cbar * lam
    std = dot >= 0.0
    all_std = bool(std.all())
    n_std = rhob * rho + np.where(std, dot, 0.0) if not all_std else rhob * rho + dot
    ln = np.log(n_std)
    if not all_std:
        m_alt = rhob * rho - dot
        dl = cbar - lam
        with np.errstate(divide="ignore", invalid="ignore"):
            ln = np.where(std, ln, np.log(cu2) + 2.0 * np.log(np.abs(dl)) - np.log(m_alt))
    if not partials:
        return ln, None
    a = cu * rho / rhob + rhob * cu / rho  # d(rho_bar rho)/dC_u
    b = cbar * rho / rhob  # d(rho_bar rho)/dCbar
    c = rhob * lam / rho  # d(rho_bar rho)/dlambda
    d_cu = (a + 2.0 * cu) / n_std
    d_cb = (b + lam) / n_std
    d_l = (c + cbar) / n_std
    if not all_std:
        with np.errstate(divide="ignore", invalid="ignore"):
            d_cu = np.where(std, d_cu, 2.0 / cu - (a - 2.0 * cu) / m_alt)
            d_cb = np.where(std, d_cb, 2.0 / dl - (b - lam) / m_alt)
            d_l = np.where(std, d_l, -2.0 / dl - (c - cbar) / m_alt)
    return ln, (d_cu, d_cb, d_l)


def _log_ratio(m0: np.ndarray, m: np.ndarray):
    """e = (m0 - m)/m0 and ln(m0/m) = -ln(1 - e) (:func:`_log_ratio_and_l` without L)."""
    e = (m0 - m) / m0
    return e, -np.log1p(-e)


def _log_ratio_and_l(m0: np.ndarray, m: np.ndarray):
    """ln(m0/m) and L = m ln(m/m0) + m0 - m, accurate for tiny arcs."""
    e, lnr = _log_ratio(m0, m)
    small = np.abs(e) < 1e-2
    direct = (1.0 - e) * np.log1p(-np.where(small, 0.0, e)) + e
    if not small.any():
        return lnr, m0 * direct
    # L/m0 = (1 - e) ln(1 - e) + e = sum_{n>=2} e^n / (n (n - 1)), summed where |e| is small only
    # (elementwise: the same values as the sum over every element, then selected).
    if e.ndim == 0:
        out = _l_series(float(e))
    else:
        out = np.array(direct, dtype=float, copy=True)
        idx = np.flatnonzero(small)
        if idx.size <= 8:  # a few nodes near an arc start: the series in floats (the same operations)
            flat = out.reshape(-1)
            ef = e.reshape(-1)
            for j in idx.tolist():
                flat[j] = _l_series(float(ef[j]))
        else:
            es = e[small]
            series = np.zeros_like(es)
            p = es * es
            for n in range(2, 12):
                series = series + p / (n * (n - 1))
                p = p * es
            out[small] = series
    return lnr, m0 * out


def _l_series(e: float) -> float:
    """sum_{n=2}^{11} e^n / (n (n - 1)) for one float (the loop of :func:`_log_ratio_and_l`)."""
    series = 0.0
    p = e * e
    for n in range(2, 12):
        series = series + p / (n * (n - 1))
        p = p * e
    return series


# ----------------------------------------------------------------------
# The arc function

@dataclass(frozen=True)
class ArcState:
    """States on a burn arc (arrays broadcast from the inputs).

    Attributes
    ----------
    u_ft_s, w_ft_s : ndarray
        Horizontal speed and vertical speed (positive down), ft/s.
    h_ft : ndarray
        Altitude, ft.
    x_ft : ndarray
        Downrange X, ft.
    """

    u_ft_s: np.ndarray
    w_ft_s: np.ndarray
    h_ft: np.ndarray
    x_ft: np.ndarray


@dataclass(frozen=True)
class ArcPartials:
    """States on a burn arc and their partials.

    Attributes
    ----------
    state : ArcState
        The states.
    d_u, d_w, d_h : ndarray, shape (..., 3)
        Partial derivatives of u (ft/s), w (ft/s), h (ft) with respect to
        (lambda_h [s/ft], C_u [s^2/ft], lambda_w0 [s^2/ft]) at fixed arc-start
        state and mass. (The start-state partials are trivial: du/du_a = 1,
        dw/dw_a = 1, dh/dh_a = 1, dh/dw_a = -tau.)
    tau_s : ndarray
        Time from the arc start, s.
    """

    state: ArcState
    d_u: np.ndarray
    d_w: np.ndarray
    d_h: np.ndarray
    tau_s: np.ndarray


def _arc_head(m, m0, q, lh, cu, l1):
    """The first quantities of :func:`_arc` (what u needs and the rest builds on)."""
    tau = (m0 - m) / q  # s, from m = m_a - q tau (4.22)
    l2 = l1 + lh * tau  # Eq. (4.28)/(4.30)
    cu2 = cu * cu
    r1 = np.sqrt(cu2 + l1 * l1)
    r2 = np.sqrt(cu2 + l2 * l2)  # Eq. (4.31): lambda_u^2 + lambda_w^2 = c m^2 + b m + a
    k = lh / q
    cbar = l1 + k * m0  # Eq. (4.35): lambda_w extrapolated to m = 0
    rhob = np.sqrt(cu2 + cbar * cbar)  # sqrt(a), Eq. (4.34)
    return tau, l2, cu2, r1, r2, k, cbar, rhob


def _log_n_ratio(lh, tau, cu2, cbar, rhob, l1, l2, r1, r2, ln_pair):
    """ln(N2/N1) (the second part of Lambda) without cancellation for short arcs: N2 - N1 = lambda_h tau
    (rho_bar (l1 + l2)/(r1 + r2) + Cbar); where p_bar.p < 0 at either end, ln N2 - ln N1 of ``ln_pair()``
    (:func:`_log_n` at both ends, called only then)."""
    std = (cu2 + cbar * l1 >= 0.0) & (cu2 + cbar * l2 >= 0.0)
    n1 = np.where(std, rhob * r1 + cu2 + cbar * l1, 1.0)
    dln = np.log1p(lh * tau * (rhob * (l1 + l2) / (r1 + r2) + cbar) / n1)
    if not std.all():
        ln1, ln2 = ln_pair()
        dln = np.where(std, dln, ln2 - ln1)
    return dln


def _u_of(u0, T, cu, f1, ax, q, lnr):
    """u at the arc's point from f1 = Lambda/(q rho_bar) and ln(m0/m)."""
    return u0 - T * cu * f1 + (ax / q) * lnr  # Eqs. (4.41), (6.10) with A_x (ERRATA 10)


def _arc_u(m, m0, T, q, lh, cu, l1, u0, ax):
    """u of :func:`_arc` alone (``partials=False``), bit for bit: the same operations on the same values
    (:func:`_arc_head`, :func:`_log_ratio`, :func:`_log_n_ratio`, :func:`_u_of`), without w, h, X (about
    half the work). The cold start's bisection for t_f (:func:`fmus.guidance.bvp._grid_candidates`) needs
    u alone."""
    m, m0, T, q, lh, cu, l1, ax = (np.asarray(v, dtype=float) for v in (m, m0, T, q, lh, cu, l1, ax))
    tau, l2, cu2, r1, r2, k, cbar, rhob = _arc_head(m, m0, q, lh, cu, l1)
    _, lnr = _log_ratio(m0, m)
    lam = lnr + _log_n_ratio(lh, tau, cu2, cbar, rhob, l1, l2, r1, r2,
                             lambda: (_log_n(cu, cbar, rhob, l1, r1, False)[0],
                                      _log_n(cu, cbar, rhob, l2, r2, False)[0]))
    f1 = lam / (q * rhob)
    return np.asarray(_u_of(u0, T, cu, f1, ax, q, lnr), dtype=float)


def _arc(m_slug, m0_slug, thrust_lbf, mass_flow_slug_s, lambda_h, c_u, lambda_w0, u0_ft_s, w0_ft_s,
         h0_ft, x0_ft, g_s_ft_s2, ax_lbf, az_lbf, partials: bool):
    m = np.asarray(m_slug, dtype=float)
    m0 = np.asarray(m0_slug, dtype=float)
    T = np.asarray(thrust_lbf, dtype=float)
    q = np.asarray(mass_flow_slug_s, dtype=float)
    lh = np.asarray(lambda_h, dtype=float)
    cu = np.asarray(c_u, dtype=float)
    l1 = np.asarray(lambda_w0, dtype=float)
    ax = np.asarray(ax_lbf, dtype=float)
    az = np.asarray(az_lbf, dtype=float)
    g = float(g_s_ft_s2)

    tau, l2, cu2, r1, r2, k, cbar, rhob = _arc_head(m, m0, q, lh, cu, l1)
    wn = _wn(l1, l2, cu2, r1, r2)
    g0 = tau * wn * _asinh_over(lh * tau * wn)  # int ds/rho
    g1 = tau * (l1 + l2) / (r1 + r2)  # int lambda_w/rho ds
    ln1, d1 = _log_n(cu, cbar, rhob, l1, r1, partials)
    ln2, d2 = _log_n(cu, cbar, rhob, l2, r2, partials)
    lnr, big_l = _log_ratio_and_l(m0, m)
    lam = lnr + _log_n_ratio(lh, tau, cu2, cbar, rhob, l1, l2, r1, r2, lambda: (ln1, ln2))
    f1 = lam / (q * rhob)  # int ds/(m rho): the asinh S2 terms of (4.41)
    f2 = cbar * f1 - k * g0  # int lambda_w/(m rho) ds: (4.42)

    u = _u_of(u0_ft_s, T, cu, f1, ax, q, lnr)
    w = w0_ft_s - T * f2 + (az / q) * lnr + g * tau  # Eqs. (4.42), (6.10)
    h = h0_ft - w0_ft_s * tau + (T / q) * (g1 - m * f2) - (az / (q * q)) * big_l - 0.5 * g * tau * tau  # (4.43), (6.10)
    x = x0_ft + u0_ft_s * tau - (T * cu / q) * (g0 - m * f1) + (ax / (q * q)) * big_l  # Eq. (4.43), X
    state = ArcState(np.asarray(u, dtype=float), np.asarray(w, dtype=float), np.asarray(h, dtype=float),
                     np.asarray(x, dtype=float))
    if not partials:
        return state
    d1_cu, d1_cb, d1_l = d1
    d2_cu, d2_cb, d2_l = d2
    dcb_dlh = m0 / q
    # Partials of Lambda = ln(m0/m) + ln N2 - ln N1 in (lambda_h, C_u, lambda_w0).
    dlam_cu = d2_cu - d1_cu
    dlam_l0 = (d2_cb - d1_cb) + d2_l - d1_l
    dlam_lh = (d2_cb - d1_cb) * dcb_dlh + d2_l * tau
    qr = q * rhob
    df1_cu = -(cu / (rhob * rhob)) * f1 + dlam_cu / qr
    df1_l0 = -(cbar / (rhob * rhob)) * f1 + dlam_l0 / qr
    df1_lh = -(cbar / (rhob * rhob)) * dcb_dlh * f1 + dlam_lh / qr
    p0 = tau * wn / (r1 * r2)  # int ds/rho^3
    q0 = tau * (l1 + l2) / ((r1 + r2) * r1 * r2)  # int lambda_w/rho^3 ds
    df2_cu = cbar * df1_cu + k * cu * p0
    df2_l0 = f1 + cbar * df1_l0 + k * q0
    df2_lh = dcb_dlh * f1 + cbar * df1_lh - tau / (q * r2)
    dg1_cu = -cu * q0
    dg1_l0 = cu2 * p0
    dg1_lh = tau * tau * cu2 * wn / (r2 * (r1 + r2))  # int s C_u^2/rho^3 ds
    d_u = _stack3(-T * cu * df1_lh, -T * f1 - T * cu * df1_cu, -T * cu * df1_l0)
    d_w = _stack3(-T * df2_lh, -T * df2_cu, -T * df2_l0)
    d_h = _stack3((T / q) * (dg1_lh - m * df2_lh), (T / q) * (dg1_cu - m * df2_cu), (T / q) * (dg1_l0 - m * df2_l0))
    return ArcPartials(state, d_u, d_w, d_h, np.asarray(tau, dtype=float))


def _stack3(a, b, c) -> np.ndarray:
    """np.stack(np.broadcast_arrays(a, b, c), axis=-1) (float), without the intermediate copies."""
    shape = np.broadcast_shapes(np.shape(a), np.shape(b), np.shape(c))
    out = np.empty(shape + (3,))
    out[..., 0] = a
    out[..., 1] = b
    out[..., 2] = c
    return out


_ARITH_ERRORS = (ValueError, ZeroDivisionError, OverflowError)


def _arc_increment_scalar(m, m0, T, q, lh, cu, l1, g, ax, az):
    """:func:`_arc` with ``partials=True`` from a zero start state, for one arc, in plain floats.

    The same expressions in the same order as :func:`_arc` (and :func:`_wn`, :func:`_log_n`,
    :func:`_asinh_over`, :func:`_log_ratio_and_l`), on Python floats with :mod:`math`:
    about ten times cheaper than numpy on the two to four arcs of a path. Raises
    ``ValueError``/``ZeroDivisionError``/``OverflowError`` where numpy would return a
    non-finite value; :meth:`ZerothOrderPath._chain` then falls back to the vectorised code.
    Returns (u, w, h, x, d_u, d_w, d_h) with d_* tuples in (lambda_h, C_u, lambda_w0).
    """
    sqrt, log1p = math.sqrt, math.log1p
    tau = (m0 - m) / q
    l2 = l1 + lh * tau
    cu2 = cu * cu
    r1 = sqrt(cu2 + l1 * l1)
    r2 = sqrt(cu2 + l2 * l2)
    k = lh / q
    cbar = l1 + k * m0
    rhob = sqrt(cu2 + cbar * cbar)
    if l1 * l2 > 0.0:  # _wn
        wn = (l1 + l2) / (l2 * r1 + l1 * r2)
    elif l1 == 0.0 and l2 == 0.0:
        wn = 1.0 / sqrt(cu2)
    else:
        wn = (l2 * r1 - l1 * r2) / ((l2 - l1) * cu2)
    z = lh * tau * wn  # _asinh_over
    if abs(z) < 1e-4:
        z2 = z * z
        aso = 1.0 - z2 / 6.0 + 0.075 * z2 * z2
    else:
        aso = math.asinh(z) / z
    g0 = tau * wn * aso
    g1 = tau * (l1 + l2) / (r1 + r2)
    ln1, d1_cu, d1_cb, d1_l = _log_n_scalar(cu, cbar, rhob, l1, r1)
    ln2, d2_cu, d2_cb, d2_l = _log_n_scalar(cu, cbar, rhob, l2, r2)
    e = (m0 - m) / m0  # _log_ratio_and_l
    lnr = -log1p(-e)
    if abs(e) < 1e-2:
        series = 0.0
        p = e * e
        for n in range(2, 12):
            series = series + p / (n * (n - 1))
            p = p * e
        big_l = m0 * series
    else:
        big_l = m0 * ((1.0 - e) * log1p(-e) + e)
    if cu2 + cbar * l1 >= 0.0 and cu2 + cbar * l2 >= 0.0:
        n1 = rhob * r1 + cu2 + cbar * l1
        dln = log1p(lh * tau * (rhob * (l1 + l2) / (r1 + r2) + cbar) / n1)
    else:
        dln = ln2 - ln1
    lam = lnr + dln
    f1 = lam / (q * rhob)
    f2 = cbar * f1 - k * g0
    zero = 0.0
    u = zero - T * cu * f1 + (ax / q) * lnr  # Eqs. (4.41), (6.10)
    w = zero - T * f2 + (az / q) * lnr + g * tau  # Eqs. (4.42), (6.10)
    h = zero - zero * tau + (T / q) * (g1 - m * f2) - (az / (q * q)) * big_l - 0.5 * g * tau * tau  # (4.43)
    x = zero + zero * tau - (T * cu / q) * (g0 - m * f1) + (ax / (q * q)) * big_l  # Eq. (4.43), X
    dcb_dlh = m0 / q
    dlam_cu = d2_cu - d1_cu
    dlam_l0 = (d2_cb - d1_cb) + d2_l - d1_l
    dlam_lh = (d2_cb - d1_cb) * dcb_dlh + d2_l * tau
    qr = q * rhob
    df1_cu = -(cu / (rhob * rhob)) * f1 + dlam_cu / qr
    df1_l0 = -(cbar / (rhob * rhob)) * f1 + dlam_l0 / qr
    df1_lh = -(cbar / (rhob * rhob)) * dcb_dlh * f1 + dlam_lh / qr
    p0 = tau * wn / (r1 * r2)
    q0 = tau * (l1 + l2) / ((r1 + r2) * r1 * r2)
    df2_cu = cbar * df1_cu + k * cu * p0
    df2_l0 = f1 + cbar * df1_l0 + k * q0
    df2_lh = dcb_dlh * f1 + cbar * df1_lh - tau / (q * r2)
    dg1_cu = -cu * q0
    dg1_l0 = cu2 * p0
    dg1_lh = tau * tau * cu2 * wn / (r2 * (r1 + r2))
    d_u = (-T * cu * df1_lh, -T * f1 - T * cu * df1_cu, -T * cu * df1_l0)
    d_w = (-T * df2_lh, -T * df2_cu, -T * df2_l0)
    d_h = ((T / q) * (dg1_lh - m * df2_lh), (T / q) * (dg1_cu - m * df2_cu), (T / q) * (dg1_l0 - m * df2_l0))
    return u, w, h, x, d_u, d_w, d_h


def _log_n_scalar(cu, cbar, rhob, lam, rho):
    """:func:`_log_n` with partials for floats: (ln N, d/dC_u, d/dCbar, d/dlambda)."""
    cu2 = cu * cu
    dot = cu2 + cbar * lam
    a = cu * rho / rhob + rhob * cu / rho
    b = cbar * rho / rhob
    c = rhob * lam / rho
    if dot >= 0.0:
        n_std = rhob * rho + dot
        return math.log(n_std), (a + 2.0 * cu) / n_std, (b + lam) / n_std, (c + cbar) / n_std
    m_alt = rhob * rho - dot
    dl = cbar - lam
    ln = math.log(cu2) + 2.0 * math.log(abs(dl)) - math.log(m_alt)
    return ln, 2.0 / cu - (a - 2.0 * cu) / m_alt, 2.0 / dl - (b - lam) / m_alt, -2.0 / dl - (c - cbar) / m_alt


def burn_arc(m_slug: ArrayLike, *, m0_slug: ArrayLike, thrust_lbf: ArrayLike, mass_flow_slug_s: ArrayLike,
             lambda_h: ArrayLike, c_u: ArrayLike, lambda_w0: ArrayLike, u0_ft_s: ArrayLike,
             w0_ft_s: ArrayLike, h0_ft: ArrayLike, x0_ft: ArrayLike = 0.0, g_s_ft_s2: float,
             ax_lbf: ArrayLike = 0.0, az_lbf: ArrayLike = 0.0) -> ArcState:
    """States on one zeroth-order burn arc at mass ``m_slug``. Eqs. (4.29)-(4.43), (6.10)-(6.11).

    The independent variable is the mass: m = m0 - q (t - t_a) on the arc.
    Every argument broadcasts (numpy), so one call evaluates many masses, or
    many arcs at once.

    Parameters
    ----------
    m_slug : array_like
        Mass(es) at which to evaluate, slug (m0 - m >= 0 inside the arc; other
        values extrapolate the closed form).
    m0_slug : array_like
        Mass at the arc start, slug.
    thrust_lbf : array_like
        Constant thrust T of the arc (the stage's vacuum thrust), lbf.
    mass_flow_slug_s : array_like
        Mass flow q = sigma T, slug/s (> 0).
    lambda_h : array_like
        Altitude multiplier (constant), s/ft.
    c_u : array_like
        Horizontal-speed multiplier lambda_u = C_u (constant, nonzero), s^2/ft.
    lambda_w0 : array_like
        Vertical-speed multiplier at the arc start, s^2/ft (lambda_w grows
        by lambda_h per second, Eq. 4.28).
    u0_ft_s, w0_ft_s, h0_ft, x0_ft : array_like
        State at the arc start: u, w (positive down) in ft/s; h, X in ft.
    g_s_ft_s2 : float
        Flat-Earth gravity g_s, ft/s^2 (``VehicleData.g_s_ft_s2``).
    ax_lbf, az_lbf : array_like, optional
        Constant pulse forces along X and Z (down), lbf (section 6.1; 0: vacuum).

    Returns
    -------
    ArcState
        u, w, h, X at ``m_slug``.
    """
    return _arc(m_slug, m0_slug, thrust_lbf, mass_flow_slug_s, lambda_h, c_u, lambda_w0, u0_ft_s,
                w0_ft_s, h0_ft, x0_ft, g_s_ft_s2, ax_lbf, az_lbf, partials=False)


def burn_arc_partials(m_slug: ArrayLike, *, m0_slug: ArrayLike, thrust_lbf: ArrayLike,
                      mass_flow_slug_s: ArrayLike, lambda_h: ArrayLike, c_u: ArrayLike,
                      lambda_w0: ArrayLike, u0_ft_s: ArrayLike, w0_ft_s: ArrayLike, h0_ft: ArrayLike,
                      x0_ft: ArrayLike = 0.0, g_s_ft_s2: float, ax_lbf: ArrayLike = 0.0,
                      az_lbf: ArrayLike = 0.0) -> ArcPartials:
    """:func:`burn_arc` plus the analytic partials of u, w, h in (lambda_h, C_u, lambda_w0).

    The partials are the exact derivatives of the closed forms (the report's
    (5.24)-(5.26) and (5.36)-(5.38) are the same quantities written with the
    asinh arguments; ERRATA 16: those are not used). Same parameters as
    :func:`burn_arc`; returns :class:`ArcPartials`.
    """
    return _arc(m_slug, m0_slug, thrust_lbf, mass_flow_slug_s, lambda_h, c_u, lambda_w0, u0_ft_s,
                w0_ft_s, h0_ft, x0_ft, g_s_ft_s2, ax_lbf, az_lbf, partials=True)


def burn_arc_rates(m_slug: ArrayLike, *, thrust_lbf: ArrayLike, c_u: ArrayLike, lambda_w: ArrayLike,
                   w_ft_s: ArrayLike, u_ft_s: ArrayLike, g_s_ft_s2: float, ax_lbf: ArrayLike = 0.0,
                   az_lbf: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Time derivatives (du/dt, dw/dt, dh/dt, dX/dt) under the pitch law (4.25). Eqs. (4.18)-(4.21), (6.5).

    Parameters
    ----------
    m_slug : array_like
        Mass, slug.
    thrust_lbf : array_like
        Thrust, lbf.
    c_u, lambda_w : array_like
        Multipliers lambda_u and lambda_w at that time, s^2/ft.
    w_ft_s, u_ft_s : array_like
        Vertical (down) and horizontal speeds, ft/s.
    g_s_ft_s2 : float
        Gravity, ft/s^2.
    ax_lbf, az_lbf : array_like, optional
        Pulse forces, lbf.

    Returns
    -------
    tuple of ndarray
        (ft/s^2, ft/s^2, ft/s, ft/s).
    """
    m = np.asarray(m_slug, dtype=float)
    rho = np.hypot(c_u, lambda_w)
    u_dot = (-thrust_lbf * np.asarray(c_u) / rho + ax_lbf) / m  # Eq. (4.20), cos = -lambda_u/rho
    w_dot = (-thrust_lbf * np.asarray(lambda_w) / rho + az_lbf) / m + g_s_ft_s2  # Eq. (4.21)
    return u_dot, w_dot, -np.asarray(w_ft_s, dtype=float), np.asarray(u_ft_s, dtype=float)  # (4.19), (4.18)


def pitch_angle_rad(lambda_u: ArrayLike, lambda_w: ArrayLike) -> np.ndarray:
    """Zeroth-order thrust pitch angle theta_p, rad. Eq. (4.25) with atan2 (ERRATA 15).

    (cos theta_p, sin theta_p) = (-lambda_u, lambda_w) / sqrt(lambda_u^2 + lambda_w^2),
    the minimiser of the Hamiltonian (4.23) with w positive down.
    """
    return np.arctan2(np.asarray(lambda_w, dtype=float), -np.asarray(lambda_u, dtype=float))


def angle_of_attack_rad(theta_p_rad: ArrayLike, gamma_rad: ArrayLike) -> np.ndarray:
    """alpha = theta_p - gamma, wrapped to [-pi, pi), rad (section 6.1.1: theta_p = alpha + gamma)."""
    a = np.asarray(theta_p_rad, dtype=float) - np.asarray(gamma_rad, dtype=float)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


# ----------------------------------------------------------------------
# Arcs of a flight

@dataclass(frozen=True)
class BurnArc:
    """One arc of constant thrust, mass flow and pulse forces.

    Attributes
    ----------
    stage : int
        1 or 2.
    t_start_s, t_end_s : float
        Arc start and end times from lift-off, s.
    m_start_slug : float
        Mass at the arc start (after any staging drop), slug.
    thrust_lbf : float
        Vacuum thrust of the stage, lbf.
    mass_flow_slug_s : float
        Mass flow sigma T, slug/s.
    ax_lbf, az_lbf : float
        Pulse forces along X and Z (down), lbf (0: vacuum).
    """

    stage: int
    t_start_s: float
    t_end_s: float
    m_start_slug: float
    thrust_lbf: float
    mass_flow_slug_s: float
    ax_lbf: float = 0.0
    az_lbf: float = 0.0

    @property
    def m_end_slug(self) -> float:
        """Mass at the arc end, slug."""
        return self.m_start_slug - self.mass_flow_slug_s * (self.t_end_s - self.t_start_s)


def stage_at(t_s: float, m_slug: float, data: VehicleData) -> int:
    """The stage at time ``t_s`` with mass ``m_slug`` (1 or 2).

    By time, except within :data:`STAGE_TIME_TOL_S` of ``data.t_stage_s``, where
    a state may be reported just before or just after the mass drop: there the
    mass decides (stage 2 if it is below the nominal stage-1 mass at staging
    minus half the drop).
    """
    ts = data.t_stage_s
    if t_s < ts - STAGE_TIME_TOL_S:
        return 1
    if t_s > ts + STAGE_TIME_TOL_S:
        return 2
    m_stage1 = data.liftoff_weight_lb / data.g_s_ft_s2 - data.mass_flow_slug_s(1) * ts
    return 2 if m_slug < m_stage1 - 0.5 * data.staging_drop_mass_slug else 1


def make_arcs(t0_s: float, m0_slug: float, t_f_s: float, data: VehicleData,
              pulses: Optional[PulseSchedule] = None, stage: Optional[int] = None) -> tuple[BurnArc, ...]:
    """The burn arcs from (t0, m0) to t_f: stage-1 remainder, staging, stage 2, pulse sub-arcs.

    Parameters
    ----------
    t0_s : float
        Current time from lift-off, s.
    m0_slug : float
        Current mass, slug (a stage-2 mass if ``stage`` is 2).
    t_f_s : float
        Final time, s (> t0_s).
    data : VehicleData
        Thrust, mass flow, staging time and drop (the vacuum thrust is used).
    pulses : PulseSchedule, optional
        Pulse forces; their boundaries inside (t0, t_f) split the arcs.
    stage : int, optional
        Current stage; default :func:`stage_at`. A stage-1 state at or after
        ``data.t_stage_s`` stages at once (its mass drops at t0).

    Returns
    -------
    tuple of BurnArc

    Raises
    ------
    ValueError
        If t_f <= t0, a mass is not positive, or a value is not finite.
    """
    if not (math.isfinite(t0_s) and math.isfinite(m0_slug) and math.isfinite(t_f_s)):
        for name, v in (("t0_s", t0_s), ("m0_slug", m0_slug), ("t_f_s", t_f_s)):
            if not math.isfinite(v):
                raise ValueError(f"make_arcs: {name} = {v!r} is not finite")
    if not t_f_s > t0_s:
        raise ValueError(f"make_arcs: t_f_s = {t_f_s!r} s must be after t0_s = {t0_s!r} s")
    if not m0_slug > 0.0:
        raise ValueError(f"make_arcs: m0_slug = {m0_slug!r} slug must be > 0")
    st = stage_at(t0_s, m0_slug, data) if stage is None else int(stage)
    if st not in (1, 2):
        raise ValueError(f"make_arcs: stage = {stage!r}: expected 1 or 2")
    m = float(m0_slug)
    if st == 1 and t0_s >= data.t_stage_s:
        st, m = 2, m - data.staging_drop_mass_slug
    cuts = {float(t0_s), float(t_f_s)}
    if st == 1 and t0_s < data.t_stage_s < t_f_s:
        cuts.add(float(data.t_stage_s))
    if pulses is not None:
        if pulses.frame != "local":
            raise ValueError(f"make_arcs: pulse frame {pulses.frame!r}; the closed-form arcs take local-horizon "
                             "A_x, A_z only (body axes: fmus.guidance.pulses.body_arcs)")
        cuts.update(float(b) for b in pulses.boundaries_s if t0_s < b < t_f_s)
    times = sorted(cuts)
    arcs = []
    for a, b in zip(times[:-1], times[1:]):
        if st == 1 and a >= data.t_stage_s:
            st, m = 2, m - data.staging_drop_mass_slug
        if not m > 0.0:
            raise ValueError(f"make_arcs: mass {m!r} slug at t = {a!r} s is not positive")
        if pulses is None:
            ax, az = 0.0, 0.0
        else:
            k = pulses.interval_at(0.5 * (a + b))
            ax, az = pulses.A1_lbf[k], pulses.A2_lbf[k]
        q = data.mass_flow_slug_s(st)
        arcs.append(BurnArc(st, a, b, m, data.thrust_vac_lbf(st), q, ax, az))
        m = m - q * (b - a)
    if not m > 0.0:
        raise ValueError(f"make_arcs: final mass {m!r} slug at t_f = {t_f_s!r} s is not positive")
    return tuple(arcs)


# ----------------------------------------------------------------------
# A chained path

@dataclass(frozen=True)
class PathSample:
    """A zeroth-order path evaluated at an array of times (all arrays of the shape of ``t_s``).

    Attributes
    ----------
    t_s, m_slug : ndarray
        Time (s) and mass (slug).
    u_ft_s, w_ft_s, h_ft, x_ft : ndarray
        Cartesian states (w positive down), ft/s and ft.
    V_ft_s, gamma_rad : ndarray
        Wind-axis states, Eqs. (4.16)-(4.17).
    lambda_u, lambda_w, lambda_h : ndarray
        Cartesian multipliers (s^2/ft, s^2/ft, s/ft), minimum-time normalisation.
    lambda_V, lambda_gamma : ndarray
        Wind-axis multipliers (s^2/ft, s/rad), Eqs. (4.12)-(4.13).
    theta_p_rad, alpha_rad : ndarray
        Pitch (4.25) and angle of attack theta_p - gamma, rad.
    hamiltonian : ndarray
        H of (4.23)/(6.7) (dimensionless; -1 at t_f when normalised).
    """

    t_s: np.ndarray
    m_slug: np.ndarray
    u_ft_s: np.ndarray
    w_ft_s: np.ndarray
    h_ft: np.ndarray
    x_ft: np.ndarray
    V_ft_s: np.ndarray
    gamma_rad: np.ndarray
    lambda_u: np.ndarray
    lambda_w: np.ndarray
    lambda_h: np.ndarray
    lambda_V: np.ndarray
    lambda_gamma: np.ndarray
    theta_p_rad: np.ndarray
    alpha_rad: np.ndarray
    hamiltonian: np.ndarray


class ZerothOrderPath:
    """A zeroth-order extremal: closed-form arcs chained with continuous multipliers. Eqs. (4.44)-(4.59).

    Parameters
    ----------
    arcs : sequence of BurnArc
        Contiguous arcs from t0 to t_f (see :func:`make_arcs`).
    u0_ft_s, w0_ft_s, h0_ft : float
        State at t0 = ``arcs[0].t_start_s`` (w positive down).
    lambda_h : float
        Altitude multiplier, s/ft.
    c_u : float
        lambda_u, s^2/ft (nonzero).
    c_w : float
        lambda_w at t0, s^2/ft; lambda_w(t) = c_w + lambda_h (t - t0) (4.45)-(4.46).
    g_s_ft_s2 : float
        Gravity, ft/s^2.
    x0_ft : float, optional
        Downrange at t0, ft.

    Notes
    -----
    Times outside [t0, t_f] are evaluated on the closed form of the first or
    last arc (an extrapolation of the open-loop law, used when the vehicle
    flies past the predicted cut-off). The instance is immutable.
    """

    def __init__(self, arcs: Sequence[BurnArc], u0_ft_s: float, w0_ft_s: float, h0_ft: float,
                 lambda_h: float, c_u: float, c_w: float, g_s_ft_s2: float, x0_ft: float = 0.0) -> None:
        if not arcs:
            raise ValueError("ZerothOrderPath: no arcs")
        self.arcs = a = tuple(arcs)
        self.t0_s = t0 = float(a[0].t_start_s)
        self.t_f_s = float(a[-1].t_end_s)
        self.u0_ft_s, self.w0_ft_s, self.h0_ft, self.x0_ft = float(u0_ft_s), float(w0_ft_s), float(h0_ft), float(x0_ft)
        self.lambda_h, self.c_u, self.c_w = lh, _, cw = float(lambda_h), float(c_u), float(c_w)
        self.g_s_ft_s2 = float(g_s_ft_s2)
        # Per-arc data as plain lists (one pass over the arcs); the numpy arrays of the vectorised
        # evaluations are built on first use (:meth:`__getattr__`): a Newton iteration of the BVP
        # needs none of them.
        t_start, t_end, m_start, thrust, flow, ax, az, tau, m_end, l0 = [], [], [], [], [], [], [], [], [], []
        for x in a:
            ts, te, ms, q = x.t_start_s, x.t_end_s, x.m_start_slug, x.mass_flow_slug_s
            ta = te - ts
            t_start.append(ts)
            t_end.append(te)
            m_start.append(ms)
            thrust.append(x.thrust_lbf)
            flow.append(q)
            ax.append(x.ax_lbf)
            az.append(x.az_lbf)
            tau.append(ta)
            m_end.append(ms - q * ta)
            l0.append(cw + lh * (ts - t0))  # Eqs. (4.45), (4.49)-(4.50)
        self._lists = {"_t_start": t_start, "_t_end": t_end, "_m_start": m_start, "_thrust": thrust,
                       "_flow": flow, "_ax": ax, "_az": az, "_tau": tau, "_m_end": m_end, "_l0": l0}
        self._m_f = m_end[-1]
        try:
            self._chain_scalar(m_end, m_start, flow, tau, l0)
        except _ARITH_ERRORS:
            self._chain()

    @classmethod
    def _from_chain(cls, rows, tf, u0_ft_s: float, w0_ft_s: float, h0_ft: float, lambda_h: float, c_u: float,
                    c_w: float, g_s_ft_s2: float) -> "ZerothOrderPath":
        """The path whose arcs and chained arc-start states were computed elsewhere: the compiled Newton of
        :mod:`fmus.guidance.kernels_law` (the same operations as :meth:`__init__` and :meth:`_chain_scalar`,
        to round-off), without evaluating the arcs again. ``rows``: per arc (stage, t_start, t_end, m_start,
        thrust, flow, A_x, A_z, u, w, h, X at the start, d(u, w, h)/d(lambda_h, C_u, C_w) at the start);
        ``tf``: u, w, h, X at t_f and their partials (13 floats). x0_ft is 0."""
        self = object.__new__(cls)
        d = self.__dict__
        arcs = tuple(BurnArc(int(r[0]), r[1], r[2], r[3], r[4], r[5], r[6], r[7]) for r in rows)
        lh, cw = float(lambda_h), float(c_w)
        t0 = rows[0][1]
        d.update(arcs=arcs, t0_s=t0, t_f_s=rows[-1][2], u0_ft_s=float(u0_ft_s), w0_ft_s=float(w0_ft_s),
                 h0_ft=float(h0_ft), x0_ft=0.0, lambda_h=lh, c_u=float(c_u), c_w=cw, g_s_ft_s2=float(g_s_ft_s2))
        tau = [r[2] - r[1] for r in rows]
        m_end = [r[3] - r[5] * ta for r, ta in zip(rows, tau)]
        d["_lists"] = {"_t_start": [r[1] for r in rows], "_t_end": [r[2] for r in rows],
                       "_m_start": [r[3] for r in rows], "_thrust": [r[4] for r in rows],
                       "_flow": [r[5] for r in rows], "_ax": [r[6] for r in rows], "_az": [r[7] for r in rows],
                       "_tau": tau, "_m_end": m_end, "_l0": [cw + lh * (r[1] - t0) for r in rows],  # (4.45)
                       "_u_s": [r[8] for r in rows], "_w_s": [r[9] for r in rows], "_h_s": [r[10] for r in rows],
                       "_x_s": [r[11] for r in rows], "_pu_s": [(r[12], r[13], r[14]) for r in rows],
                       "_pw_s": [(r[15], r[16], r[17]) for r in rows], "_ph_s": [(r[18], r[19], r[20]) for r in rows]}
        d["_m_f"] = m_end[-1]
        d["_tf"] = (tf[0], tf[1], tf[2], tf[3], (tf[4], tf[5], tf[6]), (tf[7], tf[8], tf[9]), (tf[10], tf[11], tf[12]))
        d["n_arcs"] = len(arcs)
        return self

    # ------------------------------------------------------------------
    def _chain_scalar(self, m_end, m_start, flow, tau, l0) -> None:
        """:meth:`_chain` in plain floats (:func:`_arc_increment_scalar`), the same sums in the same order."""
        lists = self._lists
        t_start, thrust, ax, az = lists["_t_start"], lists["_thrust"], lists["_ax"], lists["_az"]
        u_s, w_s, h_s, x_s = [], [], [], []
        pu_s, pw_s, ph_s = [], [], []
        su = sw = sh = sx = 0.0
        pu = pw = ph = (0.0, 0.0, 0.0)
        t0, lh, cu, g = self.t0_s, self.lambda_h, self.c_u, self.g_s_ft_s2
        u0, w0, h0, x0 = self.u0_ft_s, self.w0_ft_s, self.h0_ft, self.x0_ft
        last = len(m_end) - 1
        isfinite = math.isfinite
        ok = True
        for i in range(last + 1):
            du, dw, dh, dx, d_u, d_w, d_h = _arc_increment_scalar(
                m_end[i], m_start[i], thrust[i], flow[i], lh, cu, l0[i], g, ax[i], az[i])
            ui, wi, hi, xi = u0 + su, w0 + sw, h0 + sh, x0 + sx
            ok = ok and isfinite(ui) and isfinite(wi) and isfinite(hi) and isfinite(xi)
            ta = tau[i]
            u_s.append(ui)
            w_s.append(wi)
            h_s.append(hi)
            x_s.append(xi)
            dt = t_start[i] - t0
            gu0, gw0, gh0 = d_u[0] + dt * d_u[2], d_w[0] + dt * d_w[2], d_h[0] + dt * d_h[2]
            pu_s.append(pu)
            pw_s.append(pw)
            ph_s.append(ph)
            if i == last:  # floats; terminal() builds the arrays on demand
                tu = (pu[0] + gu0, pu[1] + d_u[1], pu[2] + d_u[2])
                tw = (pw[0] + gw0, pw[1] + d_w[1], pw[2] + d_w[2])
                self._tf = (ui + du, wi + dw, hi + dh - wi * ta, xi + dx + ui * ta, tu, tw,
                            (ph[0] + gh0 - ta * pw[0], ph[1] + d_h[1] - ta * pw[1], ph[2] + d_h[2] - ta * pw[2]))
                break
            su, sw = su + du, sw + dw
            sh, sx = sh + (dh - wi * ta), sx + (dx + ui * ta)
            ph = (ph[0] + (gh0 - pw[0] * ta), ph[1] + (d_h[1] - pw[1] * ta), ph[2] + (d_h[2] - pw[2] * ta))
            pu = (pu[0] + gu0, pu[1] + d_u[1], pu[2] + d_u[2])
            pw = (pw[0] + gw0, pw[1] + d_w[1], pw[2] + d_w[2])
        if not (ok and isfinite(tu[0]) and isfinite(tu[1]) and isfinite(tu[2]) and isfinite(tw[0])
                and isfinite(tw[1]) and isfinite(tw[2])):
            raise ValueError("non-finite arc value")
        lists.update({"_u_s": u_s, "_w_s": w_s, "_h_s": h_s, "_x_s": x_s, "_pu_s": pu_s, "_pw_s": pw_s,
                      "_ph_s": ph_s})
        self.n_arcs = last + 1

    def __getattr__(self, name: str):
        """The per-arc numpy arrays (``_t_start``, ``_u_s``, ``_pu_s``, ...), built from the lists on first use."""
        d = self.__dict__
        lists = d.get("_lists")
        if lists is None or name not in lists:
            raise AttributeError(f"{type(self).__name__!s} has no attribute {name!r}")
        # Every array not built yet in one numpy call per shape (an evaluation uses most of them):
        # the per-arc scalars as the rows of one (k, n_arcs) array, the partials as one (k, n_arcs, 3).
        todo = [k for k in lists if k not in d]
        flat = [k for k in todo if not (lists[k] and isinstance(lists[k][0], tuple))]
        rows = [k for k in todo if k not in flat]
        for names in (flat, rows):
            if names:
                block = np.array([lists[k] for k in names], dtype=float)
                for k, v in zip(names, block):
                    d[k] = v
        return d[name]

    def _chain(self) -> None:
        """Arc-start states and their partials in (lambda_h, C_u, C_w), vectorised over arcs."""
        inc = burn_arc_partials(self._m_end, m0_slug=self._m_start, thrust_lbf=self._thrust,
                                mass_flow_slug_s=self._flow, lambda_h=self.lambda_h, c_u=self.c_u,
                                lambda_w0=self._l0, u0_ft_s=0.0, w0_ft_s=0.0, h0_ft=0.0, x0_ft=0.0,
                                g_s_ft_s2=self.g_s_ft_s2, ax_lbf=self._ax, az_lbf=self._az)
        n = len(self.arcs)
        du, dw, dh, dx = inc.state.u_ft_s, inc.state.w_ft_s, inc.state.h_ft, inc.state.x_ft
        tau = self._tau
        u_s = self.u0_ft_s + np.concatenate(([0.0], np.cumsum(du)[:-1]))
        w_s = self.w0_ft_s + np.concatenate(([0.0], np.cumsum(dw)[:-1]))
        h_s = self.h0_ft + np.concatenate(([0.0], np.cumsum(dh - w_s * tau)[:-1]))
        x_s = self.x0_ft + np.concatenate(([0.0], np.cumsum(dx + u_s * tau)[:-1]))
        # Global partials: d/dlambda_h = d/dlambda_h|arc + (t_a - t0) d/dlambda_w0; d/dC_w = d/dlambda_w0.
        dt = (self._t_start - self.t0_s)[:, None]
        conv = lambda d: np.stack([d[:, 0] + dt[:, 0] * d[:, 2], d[:, 1], d[:, 2]], axis=-1)  # noqa: E731
        gu, gw, gh = conv(inc.d_u), conv(inc.d_w), conv(inc.d_h)
        z = np.zeros((1, 3))
        pu_s = np.concatenate((z, np.cumsum(gu, axis=0)[:-1]))
        pw_s = np.concatenate((z, np.cumsum(gw, axis=0)[:-1]))
        ph_s = np.concatenate((z, np.cumsum(gh - pw_s * tau[:, None], axis=0)[:-1]))
        self._u_s, self._w_s, self._h_s, self._x_s = u_s, w_s, h_s, x_s
        self._pu_s, self._pw_s, self._ph_s = pu_s, pw_s, ph_s
        # The state at t_f and its partials, from the same evaluation (the BVP needs nothing else).
        self._terminal = (ArcState(np.asarray(u_s[-1] + du[-1]), np.asarray(w_s[-1] + dw[-1]),
                                   np.asarray(h_s[-1] + dh[-1] - w_s[-1] * tau[-1]),
                                   np.asarray(x_s[-1] + dx[-1] + u_s[-1] * tau[-1])),
                          pu_s[-1] + gu[-1], pw_s[-1] + gw[-1], ph_s[-1] + gh[-1] - tau[-1] * pw_s[-1])
        st, pu, pw, ph = self._terminal
        self._tf = (float(st.u_ft_s), float(st.w_ft_s), float(st.h_ft), float(st.x_ft),
                    tuple(float(v) for v in pu), tuple(float(v) for v in pw), tuple(float(v) for v in ph))
        self.n_arcs = n

    def terminal(self) -> tuple[ArcState, np.ndarray, np.ndarray, np.ndarray]:
        """State at t_f and d(u, w, h)/d(lambda_h, C_u, C_w) there (as :meth:`partials` at t_f, no new evaluation)."""
        t = self.__dict__.get("_terminal")
        if t is None:
            u, w, h, x, pu, pw, ph = self._tf
            t = (ArcState(np.asarray(u), np.asarray(w), np.asarray(h), np.asarray(x)),
                 np.array(pu), np.array(pw), np.array(ph))
            self.__dict__["_terminal"] = t
        return t

    def terminal_floats(self) -> tuple:
        """:meth:`terminal` as floats: (u_f, w_f, h_f, X_f, du_f, dw_f, dh_f), the partials as 3-tuples."""
        return self._tf

    def terminal_terms(self) -> tuple:
        """What the BVP's residual and Jacobian take at t_f, each term computed once, in floats.

        Returns (H_f, (du/dt, dw/dt, dh/dt, dX/dt), dH/dt, lambda_w(t_f), rho(t_f), m_f): the values of
        :meth:`terminal_hamiltonian` (with the path's w_f), :meth:`terminal_rates` and
        :meth:`terminal_hamiltonian_rate`, by the same operations. Eqs. (4.18)-(4.23), (5.29).
        """
        u_f, w_f = self._tf[0], self._tf[1]
        last = self.arcs[-1]
        lh, cu = self.lambda_h, self.c_u
        T, q, ax, az, g = last.thrust_lbf, last.mass_flow_slug_s, last.ax_lbf, last.az_lbf, self.g_s_ft_s2
        lw = self.c_w + lh * (self.t_f_s - self.t0_s)
        m = last.m_start_slug - last.mass_flow_slug_s * (self.t_f_s - last.t_start_s)
        rho = math.hypot(cu, lw)
        H = -lh * w_f - T * rho / m + (cu * ax + lw * az) / m + lw * g  # Eqs. (4.23), (6.7), (5.29)
        rates = ((-T * cu / rho + ax) / m, (-T * lw / rho + az) / m + g, -w_f, u_f)  # (4.20), (4.21), (4.19), (4.18)
        H_dot = q * (-T * rho + cu * ax + lw * az) / (m * m)  # dH/dt = -q dH/dm along the extremal
        return H, rates, H_dot, lw, rho, m

    def terminal_rates(self) -> tuple[float, float, float, float]:
        """(du/dt, dw/dt, dh/dt, dX/dt) at t_f: ft/s^2, ft/s^2, ft/s, ft/s (:func:`burn_arc_rates`, in floats)."""
        u_f, w_f = self._tf[0], self._tf[1]
        last = self.arcs[-1]
        lw = self.c_w + self.lambda_h * (self.t_f_s - self.t0_s)
        m = self.m_f_slug
        rho = math.hypot(self.c_u, lw)
        u_dot = (-last.thrust_lbf * self.c_u / rho + last.ax_lbf) / m  # Eq. (4.20)
        w_dot = (-last.thrust_lbf * lw / rho + last.az_lbf) / m + self.g_s_ft_s2  # Eq. (4.21)
        return u_dot, w_dot, -w_f, u_f  # (4.19), (4.18)

    def terminal_hamiltonian(self, w_ft_s: float, multipliers: Optional[tuple[float, float, float]] = None) -> float:
        """:meth:`hamiltonian` at t_f with vertical speed ``w_ft_s``, in floats. Eqs. (4.23), (6.7), (5.29).

        ``multipliers``: (lambda_h, C_u, C_w) to use instead of the path's (e.g. the path's times a
        scale factor: the states do not depend on the scale, see :meth:`rescaled`)."""
        lh, cu, cw = (self.lambda_h, self.c_u, self.c_w) if multipliers is None else multipliers
        last = self.arcs[-1]
        lw = cw + lh * (self.t_f_s - self.t0_s)
        m = last.m_start_slug - last.mass_flow_slug_s * (self.t_f_s - last.t_start_s)
        rho = math.hypot(cu, lw)
        return (-lh * w_ft_s - last.thrust_lbf * rho / m + (cu * last.ax_lbf + lw * last.az_lbf) / m
                + lw * self.g_s_ft_s2)

    def terminal_hamiltonian_rate(self) -> float:
        """:meth:`hamiltonian_rate` at t_f, in floats, 1/s."""
        last = self.arcs[-1]
        lw = self.c_w + self.lambda_h * (self.t_f_s - self.t0_s)
        m = last.m_start_slug - last.mass_flow_slug_s * (self.t_f_s - last.t_start_s)
        rho = math.hypot(self.c_u, lw)
        return last.mass_flow_slug_s * (-last.thrust_lbf * rho + self.c_u * last.ax_lbf + lw * last.az_lbf) / (m * m)

    def rescaled(self, kappa: float) -> "ZerothOrderPath":
        """The same path with the multipliers times ``kappa`` > 0 (the states do not change).

        The pitch law (4.25) is homogeneous of degree 0 in (lambda_h, C_u, C_w)
        and H of degree 1, so this is exact and costs no arc evaluation.
        """
        if not (math.isfinite(kappa) and kappa > 0.0):
            raise ValueError(f"rescaled: kappa = {kappa!r} must be finite and > 0")
        new = object.__new__(type(self))  # copy.copy without its reduce protocol
        new.__dict__.update(self.__dict__)
        new.lambda_h, new.c_u, new.c_w = kappa * self.lambda_h, kappa * self.c_u, kappa * self.c_w
        lists = dict(self.__dict__.get("_lists", {}))
        for name in ("_l0", "_pu_s", "_pw_s", "_ph_s"):
            new.__dict__.pop(name, None)
        if "_l0" in lists:
            lists["_l0"] = [kappa * v for v in lists["_l0"]]
        else:
            new._l0 = kappa * self._l0
        if "_pu_s" in lists:
            for name in ("_pu_s", "_pw_s", "_ph_s"):
                lists[name] = [(a / kappa, b / kappa, c / kappa) for a, b, c in lists[name]]
        else:
            new._pu_s, new._pw_s, new._ph_s = self._pu_s / kappa, self._pw_s / kappa, self._ph_s / kappa
        new._lists = lists
        u, w, h, x, pu, pw, ph = self._tf
        new._tf = (u, w, h, x, (pu[0] / kappa, pu[1] / kappa, pu[2] / kappa),
                   (pw[0] / kappa, pw[1] / kappa, pw[2] / kappa), (ph[0] / kappa, ph[1] / kappa, ph[2] / kappa))
        new.__dict__.pop("_terminal", None)
        return new

    def _index(self, t: np.ndarray) -> np.ndarray:
        """The arc holding each time (int array of t's shape; times outside [t0, t_f]: the first or last arc)."""
        i = np.searchsorted(self._t_start, t, side="right") - 1
        return np.minimum(np.maximum(i, 0), len(self.arcs) - 1)  # np.clip(i, 0, n - 1), without its wrapper

    def _arc_index(self, t: np.ndarray):
        """:meth:`_index` for indexing per-arc data that is then combined with arrays of t's shape:
        the int 0 on a one-arc path (most of stage 2), so that the per-arc values are scalars
        that broadcast (the same values element by element, without the gathers)."""
        return 0 if len(self.arcs) == 1 else self._index(t)

    # ------------------------------------------------------------------
    @property
    def m_f_slug(self) -> float:
        """Mass at t_f, slug."""
        return float(self._m_f)

    def mass_slug(self, t_s: ArrayLike) -> np.ndarray:
        """Mass at times ``t_s`` (linear per arc, drop at staging), slug."""
        t = np.asarray(t_s, dtype=float)
        i = self._arc_index(t)
        return self._m_start[i] - self._flow[i] * (t - self._t_start[i])

    def lambda_w(self, t_s: ArrayLike) -> np.ndarray:
        """lambda_w(t) = C_w + lambda_h (t - t0), s^2/ft. Eqs. (4.28), (4.45)-(4.46)."""
        return self.c_w + self.lambda_h * (np.asarray(t_s, dtype=float) - self.t0_s)

    def states(self, t_s: ArrayLike) -> ArcState:
        """u, w, h, X at times ``t_s`` (vectorised)."""
        t = np.asarray(t_s, dtype=float)
        i = self._arc_index(t)
        m = self._m_start[i] - self._flow[i] * (t - self._t_start[i])
        return burn_arc(m, m0_slug=self._m_start[i], thrust_lbf=self._thrust[i], mass_flow_slug_s=self._flow[i],
                        lambda_h=self.lambda_h, c_u=self.c_u, lambda_w0=self._l0[i], u0_ft_s=self._u_s[i],
                        w0_ft_s=self._w_s[i], h0_ft=self._h_s[i], x0_ft=self._x_s[i],
                        g_s_ft_s2=self.g_s_ft_s2, ax_lbf=self._ax[i], az_lbf=self._az[i])

    def partials(self, t_s: ArrayLike) -> tuple[ArcState, np.ndarray, np.ndarray, np.ndarray]:
        """States and d(u, w, h)/d(lambda_h, C_u, C_w) at times ``t_s`` (initial state held).

        Returns
        -------
        state : ArcState
        d_u, d_w, d_h : ndarray, shape t_s.shape + (3,)
            Units ft/s, ft/s, ft per (s/ft, s^2/ft, s^2/ft).

        Notes
        -----
        The partials with respect to the initial state are du/du0 = 1,
        dw/dw0 = 1, dh/dh0 = 1, dh/dw0 = -(t - t0), all others 0.
        """
        t = np.asarray(t_s, dtype=float)
        i = self._arc_index(t)
        m = self._m_start[i] - self._flow[i] * (t - self._t_start[i])
        p = burn_arc_partials(m, m0_slug=self._m_start[i], thrust_lbf=self._thrust[i],
                              mass_flow_slug_s=self._flow[i], lambda_h=self.lambda_h, c_u=self.c_u,
                              lambda_w0=self._l0[i], u0_ft_s=self._u_s[i], w0_ft_s=self._w_s[i],
                              h0_ft=self._h_s[i], x0_ft=self._x_s[i], g_s_ft_s2=self.g_s_ft_s2,
                              ax_lbf=self._ax[i], az_lbf=self._az[i])
        dt = self._t_start[i] - self.t0_s
        # Global partials: d/dlambda_h = d/dlambda_h|arc + (t_a - t0) d/dlambda_w0 (in place: p's arrays are ours).
        for d in (p.d_u, p.d_w, p.d_h):
            d[..., 0] += dt * d[..., 2]
        tau = (t - self._t_start[i])[..., None]
        d_u = self._pu_s[i] + p.d_u
        d_w = self._pw_s[i] + p.d_w
        d_h = self._ph_s[i] - tau * self._pw_s[i] + p.d_h
        return p.state, d_u, d_w, d_h

    def rates(self, t_s: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(du/dt, dw/dt, dh/dt, dX/dt) at times ``t_s``: ft/s^2, ft/s^2, ft/s, ft/s."""
        t = np.asarray(t_s, dtype=float)
        i = self._arc_index(t)
        s = self.states(t)
        return burn_arc_rates(self.mass_slug(t), thrust_lbf=self._thrust[i], c_u=self.c_u,
                              lambda_w=self.lambda_w(t), w_ft_s=s.w_ft_s, u_ft_s=s.u_ft_s,
                              g_s_ft_s2=self.g_s_ft_s2, ax_lbf=self._ax[i], az_lbf=self._az[i])

    def hamiltonian(self, t_s: ArrayLike, w_ft_s: Optional[ArrayLike] = None) -> np.ndarray:
        """H = -lambda_h w - T rho/m + (C_u A_x + lambda_w A_z)/m + lambda_w g_s. Eqs. (4.23), (6.7), (5.29).

        Minimised over theta_p (rho = sqrt(lambda_u^2 + lambda_w^2)). ``w_ft_s``
        overrides the path's w (e.g. the target w_f).
        """
        t = np.asarray(t_s, dtype=float)
        i = self._arc_index(t)
        w = self.states(t).w_ft_s if w_ft_s is None else np.asarray(w_ft_s, dtype=float)
        lw = self.lambda_w(t)
        m = self.mass_slug(t)
        rho = np.hypot(self.c_u, lw)
        return (-self.lambda_h * w - self._thrust[i] * rho / m + (self.c_u * self._ax[i] + lw * self._az[i]) / m
                + lw * self.g_s_ft_s2)

    def hamiltonian_rate(self, t_s: ArrayLike) -> np.ndarray:
        """dH/dt along the path (= -q dH/dm: explicit mass dependence), 1/s."""
        t = np.asarray(t_s, dtype=float)
        i = self._arc_index(t)
        m = self.mass_slug(t)
        lw = self.lambda_w(t)
        rho = np.hypot(self.c_u, lw)
        q = self._flow[i]
        return q * (-self._thrust[i] * rho + self.c_u * self._ax[i] + lw * self._az[i]) / (m * m)

    def thrust_lbf(self, t_s: ArrayLike) -> np.ndarray:
        """Thrust of the arc holding each time, lbf."""
        return self._thrust[self._index(np.asarray(t_s, dtype=float))]

    def pulses_lbf(self, t_s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """(A_x, A_z) of the arc holding each time, lbf."""
        i = self._index(np.asarray(t_s, dtype=float))
        return self._ax[i], self._az[i]

    def evaluate(self, t_s: ArrayLike) -> PathSample:
        """Everything at times ``t_s``: states, multipliers (both frames), pitch, alpha, H."""
        t = np.asarray(t_s, dtype=float)
        s = self.states(t)
        V, gamma = cartesian_to_wind_state(s.u_ft_s, s.w_ft_s)
        lu = np.full_like(t, self.c_u)
        lw = self.lambda_w(t)
        lV, lg = cartesian_to_wind_multipliers(lu, lw, V, gamma)
        theta = pitch_angle_rad(lu, lw)
        return PathSample(t_s=t, m_slug=self.mass_slug(t), u_ft_s=s.u_ft_s, w_ft_s=s.w_ft_s, h_ft=s.h_ft,
                          x_ft=s.x_ft, V_ft_s=V, gamma_rad=gamma, lambda_u=lu, lambda_w=lw,
                          lambda_h=np.full_like(t, self.lambda_h), lambda_V=lV, lambda_gamma=lg,
                          theta_p_rad=theta, alpha_rad=angle_of_attack_rad(theta, gamma),
                          hamiltonian=self.hamiltonian(t, s.w_ft_s))

    def final_state(self) -> ArcState:
        """u, w, h, X at t_f."""
        return self.states(np.array(self.t_f_s))


def batch_partials(paths: Sequence["ZerothOrderPath"], t_s: Sequence[np.ndarray]):
    """:meth:`ZerothOrderPath.partials` of several paths, each at its own times, in one vectorised
    evaluation of the arcs (the same operations element by element as the paths one at a time).

    Parameters
    ----------
    paths : sequence of ZerothOrderPath
        Paths with the same gravity ``g_s_ft_s2``.
    t_s : sequence of ndarray
        ``t_s[k]``: the times of ``paths[k]`` (1-D).

    Returns
    -------
    state : ArcState
        u, w, h, X at the concatenated times.
    d_u, d_w, d_h : ndarray, shape (N, 3)
        As :meth:`ZerothOrderPath.partials`, rows in the order of the concatenated times.
    lambda_w, m_slug : ndarray, shape (N,)
        lambda_w(t) and the mass of each path at its times.
    owner : ndarray of int, shape (N,)
        Index of the path of each row.
    """
    g = {float(p.g_s_ft_s2) for p in paths}
    if len(g) != 1:
        raise ValueError(f"batch_partials: the paths have different g_s_ft_s2 {sorted(g)!r}")
    names = ("_m_start", "_flow", "_thrust", "_t_start", "_l0", "_u_s", "_w_s", "_h_s", "_x_s", "_ax", "_az")
    cols = {k: [] for k in names + ("_pu_s", "_pw_s", "_ph_s")}
    gi, owner, times = [], [], []
    off = 0
    for k, (p, t) in enumerate(zip(paths, t_s)):
        t = np.asarray(t, dtype=float)
        gi.append(p._index(t) + off)
        owner.append(np.full(t.shape, k))
        times.append(t)
        for name in cols:
            cols[name].append(getattr(p, name))
        off += len(p.arcs)
    i = np.concatenate(gi)
    own = np.concatenate(owner)
    t = np.concatenate(times)
    a = {k: np.concatenate(v)[i] for k, v in cols.items()}
    lh = np.array([p.lambda_h for p in paths])[own]
    cu = np.array([p.c_u for p in paths])[own]
    cw = np.array([p.c_w for p in paths])[own]
    t0 = np.array([p.t0_s for p in paths])[own]
    m = a["_m_start"] - a["_flow"] * (t - a["_t_start"])
    p = burn_arc_partials(m, m0_slug=a["_m_start"], thrust_lbf=a["_thrust"], mass_flow_slug_s=a["_flow"],
                          lambda_h=lh, c_u=cu, lambda_w0=a["_l0"], u0_ft_s=a["_u_s"], w0_ft_s=a["_w_s"],
                          h0_ft=a["_h_s"], x0_ft=a["_x_s"], g_s_ft_s2=g.pop(), ax_lbf=a["_ax"], az_lbf=a["_az"])
    dt = (a["_t_start"] - t0)[..., None]
    conv = lambda d: np.stack([d[..., 0] + dt[..., 0] * d[..., 2], d[..., 1], d[..., 2]], axis=-1)  # noqa: E731
    tau = (t - a["_t_start"])[..., None]
    d_u = a["_pu_s"] + conv(p.d_u)
    d_w = a["_pw_s"] + conv(p.d_w)
    d_h = a["_ph_s"] - tau * a["_pw_s"] + conv(p.d_h)
    return p.state, d_u, d_w, d_h, cw + lh * (t - t0), m, own
