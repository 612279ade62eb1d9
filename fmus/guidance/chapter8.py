"""Chapter 8 cross-check: first-order multipliers from the expanded Euler-Lagrange equations.

Independent of chapter 5's quadratures: the first-order multipliers
lambda_1(t) come from the linear two-point boundary-value problem of the
perturbed Euler-Lagrange equations (Eqs. 8.13-8.30),

    d/dtau [y1; lambda1] = A(tau) [y1; lambda1] + G(tau),    y1(t) = 0,        # Eqs. (8.19)-(8.22)
    [y1; lambda1](tau_0f) = Phi(tau_0f, t) [0; lambda1(t)] + int Phi(tau_0f, tau) G dtau   # Eq. (8.30)

with the terminal conditions of section 8.3 (all of h, u, w fixed at the
perturbed final time tau_0f + tau_1f, Eq. 8.27, and the first-order
transversality condition H_1(t_f) = 0 of the minimum-time problem, Eq. 8.28,
H(t_f) = -1 at every order). Cartesian coordinates of section 8.6,
y = (w, u, h) (w down), lambda = (lambda_w, lambda_u, lambda_h), control the
pitch angle theta_p. The four unknowns lambda1(t) and tau_1f solve a 4x4
linear system. tau_1f is the first-order change of the optimal final time,
i.e. eps P1 of chapter 5 (an extra check), and lambda1(t) is P1x.

Everything is integrated numerically (scipy ``solve_ivp``, DOP853): the
zeroth-order path itself (from the zeroth-order constants lambda_h, C_u, C_w
and t0; not the closed form), the state-transition matrix Phi (its lambda
columns) and the particular solution. A(tau) is the complex-step Jacobian of
the zeroth-order canonical vector field (control eliminated); the forcing

    G = [ g + f_theta theta_eps ;  -g_y^T lambda0 ],  theta_eps = -(lambda0^T g_theta)/(lambda0^T f_theta_theta)

(Eq. 8.30's G with f_uy = 0) uses the perturbation g = f_full - f_zeroth
computed from :func:`fmus.vehicle.model.equations_of_motion` (full model minus
its vacuum flat-Earth limit, minus the pulses), differentiated by complex step.

The analytic Phi of section 8.6 is not used (ERRATA.md item 16: its entries
have typos); the report's A-matrix entries a_14, a_15, a_25 are checked against
the complex-step A in the tests.

:func:`solve_zeroth_numerically` is an independent numerical solution of the
zeroth-order boundary-value problem (shooting on the same ODE), used to
cross-check the closed-form BVP of :mod:`fmus.guidance.bvp`.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np

from fmus.guidance.perturbation import _pulse_wind, _zeroth_wind_rates, engines_at
from fmus.guidance.pulses import PulseSchedule
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

_CS = 1e-30        # complex-step size
_FD_THETA = 1e-4   # central-difference step for H_theta_theta, rad


@dataclass(frozen=True)
class ZerothConstants:
    """A zeroth-order solution: initial state and the constants of the closed form (chapter 4).

    Multipliers (minimum-time normalisation, H(t_f) = -1, ERRATA.md item 15):
    lambda_h constant, lambda_u = C_u, lambda_w = C_w + lambda_h (tau - t0).

    Attributes
    ----------
    t0_s, h0_ft, V0_ft_s, gamma0_rad, m0_slug : float
        Initial time (s from lift-off), altitude, speed, flight-path angle, mass
        (a stage-2 mass if t0 >= t_stage).
    lambda_h : float
        s/ft.
    C_u, C_w : float
        s/(ft/s).
    t_f_s : float
        Zeroth-order final time, s.
    """

    t0_s: float
    h0_ft: float
    V0_ft_s: float
    gamma0_rad: float
    m0_slug: float
    lambda_h: float
    C_u: float
    C_w: float
    t_f_s: float


def constants_from_bvp(bvp) -> ZerothConstants:
    """The :class:`ZerothConstants` of a converged :class:`fmus.guidance.bvp.BVPResult`."""
    st = bvp.state
    return ZerothConstants(st.t0_s, st.h0_ft, st.V0_ft_s, st.gamma0_rad, st.m0_slug, bvp.lambda_h, bvp.c_u,
                           bvp.c_w, bvp.t_f_s)


@dataclass(frozen=True)
class Chapter8Result:
    """Result of :func:`first_order_multipliers_ch8`.

    Attributes
    ----------
    lambda1_cartesian : ndarray, shape (3,)
        (lambda_w1, lambda_u1, lambda_h1) at t0 (s/(ft/s), s/(ft/s), s/ft).
    lambda_V1, lambda_gamma1 : float
        First-order multipliers in wind axes at t0, s/(ft/s) and s/rad (= eps P1x).
    lambda_V0, lambda_gamma0 : float
        Zeroth-order multipliers in wind axes at t0.
    tau_1f_s : float
        First-order change of the final time, s (= eps P1 of chapter 5).
    status : str
        ``"ok"`` or ``"failed"``.
    message : str
    residual : float
        Relative residual of the 4x4 linear system.
    nfev : int
        Right-hand-side evaluations of the integration.
    wall_time_s : float
    H0_tf : float
        Zeroth-order Hamiltonian at t_f on the integrated path (should be -1).
    terminal_state_error : ndarray, shape (3,)
        (w, u, h) of the integrated zeroth-order path at t_f minus the targets,
        when targets were given (else nan).
    profile : dict or None
        With ``profile_times_s``: the open-loop first-order solution along the path
        (Figs. 8.2-8.3): ``t_s``; ``z0``, ``z1`` (6 x N: w, u, h, lambda_w, lambda_u,
        lambda_h, zeroth order and first-order term at fixed time); wind-axes
        ``lambda_V0``, ``lambda_gamma0`` (zeroth order) and ``lambda_V``,
        ``lambda_gamma`` (zeroth order plus the first-order term, the wind-axes
        transformation linearised along z1); ``h_ft`` of y0 + y1 and ``V_ft_s``,
        ``gamma_rad`` to first order likewise.
    magnitude_scale : ndarray, shape (30,) or None
        The magnitudes of the integrated 30-vector (path, Phi's lambda columns,
        particular solution) that set the absolute tolerances ``rtol * 1e-2 * scale``;
        can be passed back as ``magnitude_scale`` to skip the loose first pass.
    """

    lambda1_cartesian: np.ndarray
    lambda_V1: float
    lambda_gamma1: float
    lambda_V0: float
    lambda_gamma0: float
    tau_1f_s: float
    status: str
    message: str
    residual: float
    nfev: int
    wall_time_s: float
    H0_tf: float
    terminal_state_error: np.ndarray
    profile: Optional[dict] = None
    magnitude_scale: Optional[np.ndarray] = None

    @property
    def lambda_V(self) -> float:
        """Corrected lambda_V = lambda_V0 + lambda_V1, s/(ft/s)."""
        return self.lambda_V0 + self.lambda_V1

    @property
    def lambda_gamma(self) -> float:
        """Corrected lambda_gamma = lambda_gamma0 + lambda_gamma1, s/rad."""
        return self.lambda_gamma0 + self.lambda_gamma1


# ----------------------------------------------------------------------
# Cartesian dynamics from the vehicle model

def wind_from_cartesian(w, u):
    """(V ft/s, gamma rad) of (w, u), Eqs. (4.16)-(4.17); complex-step safe (u > 0)."""
    return np.sqrt(u * u + w * w), np.arctan(-w / u)


def multipliers_to_wind(lam_w, lam_u, V, gamma):
    """(lambda_V, lambda_gamma) of Cartesian multipliers. Eqs. (4.12)-(4.13)."""
    return (lam_u * np.cos(gamma) - lam_w * np.sin(gamma),  # Eq. (4.12)
            -V * (lam_u * np.sin(gamma) + lam_w * np.cos(gamma)))  # Eq. (4.13)


def cartesian_rates(y, theta_p, m, n, data: VehicleData, pulse_kw: Optional[dict] = None):
    """(dw/dt, du/dt, dh/dt) of the model ``data`` plus optional pulse forces.

    The wind-axes rates of :func:`fmus.vehicle.model.equations_of_motion` with
    alpha = theta_p - gamma, transformed by u = V cos g, w = -V sin g (Eq. 4.11):
    du/dt = V' cos g - V g' sin g, dw/dt = -V' sin g - V g' cos g.
    """
    w, u, h = y
    V, g = wind_from_cartesian(w, u)
    alpha = theta_p - g
    # V and gamma come from numpy (wind_from_cartesian), so np.sin/np.cos are the model's own functions
    # for them: the sines and cosines are computed once and shared (the same values).
    sg, cg = np.sin(g), np.cos(g)
    trig = (sg, cg, np.sin(alpha), np.cos(alpha))
    if not (data.atmosphere or data.back_pressure or data.spherical_earth):
        # The vacuum, flat-Earth model (the zeroth-order f0): the model's rates without its vanishing
        # terms (fmus.guidance.perturbation._zeroth_wind_rates: bit for bit the model's values).
        Vd, gd = _zeroth_wind_rates(h, V, g, m, alpha, n, data, trig=trig)
        hd = V * sg  # Eq. (3.1)
    else:
        hd, Vd, gd, _, _ = model.equations_of_motion(h, V, g, m, alpha, n, data)
    if pulse_kw:
        pV, pg = _pulse_wind(V, g, m, alpha, pulse_kw.get("A_x_lbf", 0.0), pulse_kw.get("A_z_lbf", 0.0),
                             pulse_kw.get("A_A_lbf", 0.0), pulse_kw.get("A_N_lbf", 0.0), trig=trig)
        Vd, gd = Vd + pV, gd + pg
    return np.array([-Vd * sg - V * gd * cg, Vd * cg - V * gd * sg, hd])


def optimal_pitch(lam_w, lam_u, thrust_lbf, frame: str, A1, A2):
    """Zeroth-order pitch law theta_p, rad. Eq. (4.25); body-axes pulses Eq. (6.16).

    Local horizon: cos theta = -lambda_u/n, sin theta = lambda_w/n (ERRATA 15;
    lambda_u < 0 on these paths, so arctan keeps the quadrant). Body axes: the
    thrust plus (A_A, A_N) is a fixed vector in the body at the angle
    delta = atan(A_N/(T + A_A)) from the axis, so the effective force direction
    follows (4.25) and theta_p = theta_eff - delta (Eq. 6.16).
    """
    theta_eff = np.arctan(-lam_w / lam_u)
    if frame == "body":
        return theta_eff - np.arctan(A2 / (thrust_lbf + A1))
    return theta_eff


class _Problem:
    """The zeroth-order canonical system and the first-order forcing (no mutable module state)."""

    def __init__(self, c: ZerothConstants, data: VehicleData, pulses: Optional[PulseSchedule]):
        self.c, self.data, self.vac = c, data, data.vacuum_flat_earth()
        self.pulses = pulses
        self.nfev = 0

    def mass(self, tau):
        return float(model.mass_slug(tau, self.c.t0_s, self.c.m0_slug, self.data))

    def setup(self, tau):
        n = int(engines_at(tau, self.data))
        T = self.data.thrust_vac_lbf(1 if n == self.data.engines_stage1 else 2)
        if self.pulses is None:
            return n, T, "local", 0.0, 0.0, None
        a1, a2 = self.pulses.values(tau)
        a1, a2 = float(a1), float(a2)
        return n, T, self.pulses.frame, a1, a2, self.pulses.kwargs(tau)

    def pulse_kw(self, frame, a1, a2):
        return {"A_x_lbf": a1, "A_z_lbf": a2} if frame == "local" else {"A_A_lbf": a1, "A_N_lbf": a2}

    def f0(self, y, theta, m, n, kw):
        return cartesian_rates(y, theta, m, n, self.vac, kw)

    def g(self, y, theta, m, n, kw):
        return cartesian_rates(y, theta, m, n, self.data) - cartesian_rates(y, theta, m, n, self.vac, kw)

    def field(self, tau, z, m, n, T, frame, a1, a2, kw):
        """Zeroth-order canonical field: y' = f0(y, theta*(lambda)), lambda' = (lambda_h, 0, 0)."""
        theta = optimal_pitch(z[3], z[4], T, frame, a1, a2)
        yd = self.f0(z[:3], theta, m, n, kw)
        # Eqs. (4.26)-(4.28): lambda_w' = lambda_h, lambda_u' = lambda_h' = 0 (only h' = -w
        # depends on the state in the zeroth-order problem; checked in the tests).
        return np.concatenate([yd, [z[5], 0.0 * z[5], 0.0 * z[5]]])

    def rhs(self, tau, s):
        self.nfev += 1
        n, T, frame, a1, a2, kw = self.setup(tau)
        m = self.mass(tau)
        z = s[:6]
        F = self.field(tau, z, m, n, T, frame, a1, a2, kw)
        A = np.empty((6, 6))
        for j in range(6):
            dz = z.astype(complex)
            dz[j] += 1j * _CS
            A[:, j] = np.imag(self.field(tau, dz, m, n, T, frame, a1, a2, kw)) / _CS
        G = self.forcing(z, m, n, T, frame, a1, a2, kw)
        Phi = s[6:24].reshape(6, 3)
        zp = s[24:30]
        return np.concatenate([F, (A @ Phi).ravel(), A @ zp + G])

    def forcing(self, z, m, n, T, frame, a1, a2, kw):
        """G(tau) of Eq. (8.30) with f_uy = 0."""
        y, lam = z[:3], z[3:]
        theta = float(optimal_pitch(z[3], z[4], T, frame, a1, a2))
        g0 = self.g(y, theta, m, n, kw)
        g_th = np.imag(self.g(y, theta + 1j * _CS, m, n, kw)) / _CS
        f_th = np.imag(self.f0(y, theta + 1j * _CS, m, n, kw)) / _CS

        def h_th(th):
            return float(lam @ (np.imag(self.f0(y, th + 1j * _CS, m, n, kw)) / _CS))

        h_thth = (h_th(theta + _FD_THETA) - h_th(theta - _FD_THETA)) / (2 * _FD_THETA)
        theta_eps = -float(lam @ g_th) / h_thth
        g_y = np.empty((3, 3))
        for j in range(3):
            dy = y.astype(complex)
            dy[j] += 1j * _CS
            g_y[:, j] = np.imag(self.g(dy, theta, m, n, kw)) / _CS
        return np.concatenate([g0 + f_th * theta_eps, -g_y.T @ lam])

    def terminal_pieces(self, z):
        """f0, g, lambda0^T f0_y, dH0/dtau (explicit, through the mass) at t_f."""
        tau = self.c.t_f_s
        n, T, frame, a1, a2, kw = self.setup(tau)
        m = self.mass(tau)
        y, lam = z[:3], z[3:]
        theta = float(optimal_pitch(z[3], z[4], T, frame, a1, a2))
        f0 = self.f0(y, theta, m, n, kw)
        g0 = self.g(y, theta, m, n, kw)
        lam_f0y = np.empty(3)
        for j in range(3):
            dy = y.astype(complex)
            dy[j] += 1j * _CS
            lam_f0y[j] = lam @ (np.imag(self.f0(dy, theta, m, n, kw)) / _CS)
        mdot = -self.data.mass_flow_slug_s(1 if n == self.data.engines_stage1 else 2)
        dH_dm = lam @ (np.imag(self.f0(y, theta, m + 1j * _CS * m, n, kw)) / (_CS * m))
        return f0, g0, lam_f0y, dH_dm * mdot, float(lam @ f0)


def canonical_jacobian(c: ZerothConstants, data: VehicleData, tau_s: float, z: np.ndarray,
                       pulses: Optional[PulseSchedule] = None) -> np.ndarray:
    """A(tau) of Eqs. (8.19)-(8.22): complex-step Jacobian of the zeroth-order canonical field.

    ``z`` = (w, u, h, lambda_w, lambda_u, lambda_h) on the zeroth-order path at
    ``tau_s``. Returns the 6x6 matrix (section 8.6 ordering).
    """
    prob = _Problem(c, data, pulses)
    n, T, frame, a1, a2, kw = prob.setup(tau_s)
    m = prob.mass(tau_s)
    A = np.empty((6, 6))
    for j in range(6):
        dz = np.asarray(z, dtype=complex).copy()
        dz[j] += 1j * _CS
        A[:, j] = np.imag(prob.field(tau_s, dz, m, n, T, frame, a1, a2, kw)) / _CS
    return A


def zeroth_state_jacobian(c: ZerothConstants, data: VehicleData, tau_s: float, z: np.ndarray,
                          pulses: Optional[PulseSchedule] = None) -> np.ndarray:
    """d f0 / d y (3x3) of the zeroth-order model at fixed pitch, by complex step through the model.

    Only dh/dt = -w depends on the state (Eq. 4.19), which is what the canonical
    field's lambda equations (4.26)-(4.28) assume; the tests check it.
    """
    prob = _Problem(c, data, pulses)
    n, T, frame, a1, a2, kw = prob.setup(tau_s)
    m = prob.mass(tau_s)
    theta = float(optimal_pitch(z[3], z[4], T, frame, a1, a2))
    J = np.empty((3, 3))
    for j in range(3):
        dy = np.asarray(z[:3], dtype=complex).copy()
        dy[j] += 1j * _CS
        J[:, j] = np.imag(prob.f0(dy, theta, m, n, kw)) / _CS
    return J


def _breaks(c: ZerothConstants, data: VehicleData, pulses: Optional[PulseSchedule]) -> list[float]:
    pts = {c.t0_s, c.t_f_s}
    if c.t0_s < data.t_stage_s < c.t_f_s:
        pts.add(data.t_stage_s)
    if pulses is not None:
        pts.update(pulses.breakpoints(c.t0_s, c.t_f_s))
    return sorted(pts)


def _integrate(prob: _Problem, s0: np.ndarray, breaks: list[float], rtol: float, atol,
               t_eval: Optional[np.ndarray] = None):
    """Integrate the 30-vector over the pieces; with ``t_eval`` also return its values there."""
    # scipy is imported where it is used: at module level it cost every process that loads the
    # guidance (through the order registry) about 0.4 s.
    from scipy.integrate import solve_ivp

    s = s0.copy()
    out = None if t_eval is None else np.full((30, len(t_eval)), np.nan)
    for a, b in zip(breaks[:-1], breaks[1:]):
        sol = solve_ivp(prob.rhs, (a, b), s, method="DOP853", rtol=rtol, atol=atol,
                        dense_output=t_eval is not None)
        if not sol.success:
            raise RuntimeError(f"chapter 8 integration failed on [{a}, {b}] s: {sol.message}")
        if t_eval is not None:
            inside = (t_eval >= a) & (t_eval <= b)
            if np.any(inside):
                out[:, inside] = sol.sol(t_eval[inside])
        # Staging (fixed time) and pulse edges: states and multipliers continuous (4.44);
        # the mass jump is in model.mass_slug.
        s = sol.y[:, -1]
    return s if t_eval is None else (s, out)



def solve_terminal_conditions(Phi, zp, f0, g0, lam_f0y, Hdot, lamf):
    """(lambda1_w, lambda1_u, lambda1_h, tau_1f) from the terminal conditions, Eqs. (8.27)-(8.28).

    ``Phi`` (6 x 3) and ``zp`` (6,) give the first-order state and multipliers at t_f as
    ``Phi lambda1(t) + zp``; ``f0``, ``g0``, ``lam_f0y``, ``Hdot`` are the zeroth-order terminal pieces
    and ``lamf`` the zeroth-order multipliers at t_f. Returns the solution and its relative residual
    (the 4 x 4 system solved with row scaling).
    """
    M = np.zeros((4, 4))
    rhs = np.zeros(4)
    M[:3, :3] = Phi[:3, :]           # y1(t_f) = Phi_yl lambda1(t) + zp_y
    M[:3, 3] = f0                    # + y0'(t_f) tau_1f = 0          Eq. (8.27)
    rhs[:3] = -zp[:3]
    # H1(t_f) = lambda1^T f0 + lambda0^T f0_y y1 + lambda0^T g + dH0/dtau tau_1f = 0   Eq. (8.28)
    M[3, :3] = f0 @ Phi[3:, :] + lam_f0y @ Phi[:3, :]
    M[3, 3] = Hdot
    rhs[3] = -(f0 @ zp[3:] + lam_f0y @ zp[:3] + lamf @ g0)
    rs = np.max(np.abs(M), axis=1)  # row scaling for the solve
    q = np.linalg.solve(M / rs[:, None], rhs / rs)
    return q, float(np.linalg.norm(M @ q - rhs) / max(np.linalg.norm(rhs), 1e-300))


def first_order_multipliers_ch8(c: ZerothConstants, data: VehicleData,
                                pulses: Optional[PulseSchedule] = None,
                                targets: Optional[tuple[float, float, float]] = None,
                                rtol: float = 1e-11,
                                profile_times_s: Optional[np.ndarray] = None,
                                magnitude_scale: Optional[np.ndarray] = None) -> Chapter8Result:
    """First-order multipliers at t0 by the expanded Euler-Lagrange equations. Eqs. (8.19)-(8.30).

    Parameters
    ----------
    c : ZerothConstants
        The zeroth-order solution from the current state (vacuum, or with the
        pulses ``pulses``).
    data : VehicleData
        The full problem (its vacuum flat-Earth limit is the zeroth order).
    pulses : PulseSchedule, optional
        Constant aerodynamic forces carried by the zeroth-order problem.
    targets : (h_f ft, V_f ft/s, gamma_f rad), optional
        Only to report the terminal error of the integrated zeroth-order path.
    rtol : float
        Relative tolerance of the integration.
    profile_times_s : array_like, optional
        Times (s, clipped to [t0, t_f]) at which to return the open-loop first-order
        solution y1(tau), lambda1(tau) (``Chapter8Result.profile``).
    magnitude_scale : array_like, shape (30,), optional
        Magnitudes of the 30-vector for the absolute tolerances, e.g. the
        ``magnitude_scale`` of a result from a nearby state (a closed loop's last
        update); skips the loose first pass (about 40% of the cost). Default: the
        loose pass.

    Returns
    -------
    Chapter8Result
    """
    t_wall = time.perf_counter()
    prob = _Problem(c, data, pulses)
    u0 = c.V0_ft_s * math.cos(c.gamma0_rad)
    w0 = -c.V0_ft_s * math.sin(c.gamma0_rad)
    s0 = np.zeros(30)
    s0[:6] = [w0, u0, c.h0_ft, c.C_w, c.C_u, c.lambda_h]
    Phi0 = np.zeros((6, 3))
    Phi0[3:, :] = np.eye(3)
    s0[6:24] = Phi0.ravel()
    breaks = _breaks(c, data, pulses)
    # Pass 1 (loose) for the magnitudes, pass 2 with absolute tolerances scaled to them.
    if magnitude_scale is None:
        s_loose = _integrate(prob, s0, breaks, 1e-6, 1e-12 * np.maximum(np.abs(s0), 1e-12) + 1e-30)
        scale = np.maximum(np.abs(s_loose), np.abs(s0))
    else:
        given = np.asarray(magnitude_scale, dtype=float)
        if given.shape != (30,) or not np.all(np.isfinite(given)):
            raise ValueError(f"magnitude_scale: expected 30 finite numbers, got shape {given.shape}")
        scale = np.maximum(np.abs(given), np.abs(s0))
    scale = np.where(scale > 0, scale, 1.0)
    te = None if profile_times_s is None else np.clip(np.asarray(profile_times_s, dtype=float), c.t0_s, c.t_f_s)
    if te is None:
        sf = _integrate(prob, s0, breaks, rtol, rtol * 1e-2 * scale)
    else:
        sf, dense = _integrate(prob, s0, breaks, rtol, rtol * 1e-2 * scale, t_eval=te)
    zf = sf[:6]
    Phi = sf[6:24].reshape(6, 3)
    zp = sf[24:30]
    f0, g0, lam_f0y, Hdot, H0f = prob.terminal_pieces(zf)
    lamf = zf[3:]
    q, resid = solve_terminal_conditions(Phi, zp, f0, g0, lam_f0y, Hdot, lamf)
    lam1 = q[:3]
    lamV1, lamg1 = multipliers_to_wind(lam1[0], lam1[1], c.V0_ft_s, c.gamma0_rad)
    lamV0, lamg0 = multipliers_to_wind(c.C_w, c.C_u, c.V0_ft_s, c.gamma0_rad)
    if targets is not None:
        hf, Vf, gf = targets
        err = zf[:3] - np.array([-Vf * math.sin(gf), Vf * math.cos(gf), hf])
    else:
        err = np.full(3, np.nan)
    ok = np.all(np.isfinite(q)) and resid < 1e-8
    profile = None
    if te is not None:
        z0 = dense[:6]
        Phs = dense[6:24].reshape(6, 3, -1)
        z1 = np.einsum("ijk,j->ik", Phs, lam1) + dense[24:30]
        # First-order path and multipliers in wind axes, expanded to first order
        # like the Cartesian ones (y0 + y1, lambda0 + lambda1): the wind-axes values
        # of z0 plus the derivative of the transformation (4.12)-(4.17) along z1
        # (complex step: exact to round-off, as 5.9-5.12). Transforming z0 + z1
        # itself is not first-order consistent: early in the flight y1 is thousands
        # of ft/s, u0 + u1 crosses zero and gamma jumps through +-90 deg, flipping
        # the sign of lambda_V.
        step = 1e-30
        zs = z0 + 1j * step * z1
        Vs, gs = wind_from_cartesian(zs[0], zs[1])
        lVs, lgs = multipliers_to_wind(zs[3], zs[4], Vs, gs)
        V0p, g0p, lV0p, lg0p = Vs.real, gs.real, lVs.real, lgs.real
        Vc, gc = V0p + Vs.imag / step, g0p + gs.imag / step
        lVc, lgc = lV0p + lVs.imag / step, lg0p + lgs.imag / step
        zc = z0 + z1
        profile = {"t_s": te, "z0": z0, "z1": z1, "lambda_V0": lV0p, "lambda_gamma0": lg0p,
                   "lambda_V": lVc, "lambda_gamma": lgc, "h_ft": zc[2], "V_ft_s": Vc, "gamma_rad": gc}
    return Chapter8Result(lambda1_cartesian=lam1, lambda_V1=float(lamV1), lambda_gamma1=float(lamg1),
                          lambda_V0=float(lamV0), lambda_gamma0=float(lamg0), tau_1f_s=float(q[3]),
                          status="ok" if ok else "failed",
                          message=f"4x4 solve residual {resid:.2e}; H0(t_f) = {H0f:.12f}",
                          residual=resid, nfev=prob.nfev, wall_time_s=time.perf_counter() - t_wall,
                          H0_tf=H0f, terminal_state_error=err, profile=profile, magnitude_scale=scale)


# ----------------------------------------------------------------------
# Independent numerical zeroth-order BVP (cross-check of the closed form)

@dataclass(frozen=True)
class NumericalZerothResult:
    """Result of :func:`solve_zeroth_numerically`.

    Attributes
    ----------
    constants : ZerothConstants
    status : str
        ``"converged"`` or ``"failed"``.
    message : str
    iterations : int
        nfev of the root finder (scipy ``hybr`` does not count iterations).
    residual_norm : float
        Norm of the scaled residual (h ft/1e4, u, w ft/s /1e3, H + 1).
    nfev : int
    wall_time_s : float
    """

    constants: ZerothConstants
    status: str
    message: str
    iterations: int
    residual_norm: float
    nfev: int
    wall_time_s: float


def integrate_zeroth_path(c: ZerothConstants, data: VehicleData, pulses: Optional[PulseSchedule] = None,
                          t_eval: Optional[np.ndarray] = None, rtol: float = 1e-12):
    """Integrate the zeroth-order canonical system numerically from t0 to t_f.

    Returns ``(z_f, sol_t, sol_z)``: z = (w, u, h, lambda_w, lambda_u, lambda_h) at t_f,
    and, if ``t_eval`` is given (sorted, inside [t0, t_f]), the times and states there.
    """
    from scipy.integrate import solve_ivp  # here, not at module level (see _integrate)

    prob = _Problem(c, data, pulses)

    def rhs(tau, z):
        n, T, frame, a1, a2, kw = prob.setup(tau)
        return prob.field(tau, z, prob.mass(tau), n, T, frame, a1, a2, kw)

    u0 = c.V0_ft_s * math.cos(c.gamma0_rad)
    w0 = -c.V0_ft_s * math.sin(c.gamma0_rad)
    z = np.array([w0, u0, c.h0_ft, c.C_w, c.C_u, c.lambda_h])
    atol = np.array([1e-9, 1e-9, 1e-8, 1e-18, 1e-18, 1e-21])
    ts, zs = [], []
    breaks = _breaks(c, data, pulses)
    for a, b in zip(breaks[:-1], breaks[1:]):
        te = None
        if t_eval is not None:
            te = t_eval[(t_eval >= a) & (t_eval <= b) & ~np.isin(t_eval, ts[-1] if ts else [])]
        grid = None if te is None else np.unique(np.concatenate([te, [b]]))
        sol = solve_ivp(rhs, (a, b), z, method="DOP853", rtol=rtol, atol=atol, t_eval=grid)
        if not sol.success:
            raise RuntimeError(f"zeroth-order integration failed on [{a}, {b}] s: {sol.message}")
        z = sol.y[:, -1]
        if te is not None and len(te):
            keep = np.isin(sol.t, te)
            ts.append(sol.t[keep])
            zs.append(sol.y[:, keep])
    if t_eval is not None:
        return z, np.concatenate(ts) if ts else np.array([]), np.hstack(zs) if zs else np.zeros((6, 0))
    return z, None, None


def solve_zeroth_numerically(t0_s: float, h0_ft: float, V0_ft_s: float, gamma0_rad: float, m0_slug: float,
                             targets: tuple[float, float, float], data: VehicleData,
                             guess: tuple[float, float, float, float],
                             pulses: Optional[PulseSchedule] = None) -> NumericalZerothResult:
    """Zeroth-order BVP by shooting on the integrated canonical system (scipy ``root``, hybr).

    Unknowns (lambda_h s/ft, C_u, C_w s/(ft/s), t_f s); conditions h, u, w at t_f
    and H0(t_f) = -1 (Eq. 5.29). ``guess`` is the starting point. Note: with
    default pulses, the pulse intervals are fixed in time (the last one is
    extended to the final time).
    """
    from scipy.optimize import root  # here, not at module level (see _integrate)

    t_wall = time.perf_counter()
    hf, Vf, gf = targets
    target = np.array([-Vf * math.sin(gf), Vf * math.cos(gf), hf])
    scale_y = np.array([1e3, 1e3, 1e4])
    nfev = 0

    def consts(p):
        return ZerothConstants(t0_s, h0_ft, V0_ft_s, gamma0_rad, m0_slug, p[0] * 1e-5, p[1] * 1e-3,
                               p[2] * 1e-3, p[3] * 100.0)

    def resid(p):
        nonlocal nfev
        nfev += 1
        c = consts(p)
        zf, _, _ = integrate_zeroth_path(c, data, pulses, rtol=1e-12)
        prob = _Problem(c, data, pulses)
        _, _, _, _, H0f = prob.terminal_pieces(zf)
        return np.concatenate([(zf[:3] - target) / scale_y, [H0f + 1.0]])

    p0 = np.array([guess[0] * 1e5, guess[1] * 1e3, guess[2] * 1e3, guess[3] / 100.0])
    sol = root(resid, p0, method="hybr", options={"xtol": 1e-13})
    r = resid(sol.x)
    rn = float(np.linalg.norm(r))
    ok = bool(sol.success) and rn < 1e-8
    return NumericalZerothResult(constants=consts(sol.x), status="converged" if ok else "failed",
                                 message=str(sol.message), iterations=int(sol.nfev), residual_norm=rn,
                                 nfev=nfev, wall_time_s=time.perf_counter() - t_wall)
