"""The zeroth-order two-point boundary-value problem: Newton on (lambda_h, C_u, C_w, t_f). Eqs. (4.41)-(4.59), (5.29)-(5.38).

Unknowns
--------
``lambda_h`` (s/ft), ``C_u`` = lambda_u (s^2/ft), ``C_w`` = lambda_w at the
current time t0 (s^2/ft) and the final time ``t_f`` (s). The report uses m_f
(section 4.3); we use t_f because staging is at a fixed *time*, the arcs are
cut in time, the master sizes its stage-2 steps from the predicted t_f
(DESIGN.md), and m_f follows linearly (m_f = m_stage2 - sigma T_2 (t_f - t_stage)).

Equations (all at t_f, from the closed form of :mod:`fmus.guidance.zeroth_order`):

    r = (h_f - h_target, u_f - u_target, w_f - w_target, H_f + 1) = 0     # (4.43), (4.41), (4.42), (5.29)

with u_target = V_f cos(gamma_f), w_target = -V_f sin(gamma_f) (4.11) and
H_f = -lambda_h w_f - T rho_f/m_f + (C_u A_x + lambda_w,f A_z)/m_f + lambda_w,f g_s
(5.29, w_f the path's own value). H(t_f) = -1 is the minimum-time normalisation
(ERRATA 4): the multipliers are d t_f / d state.

Newton
------
Analytic Jacobian (:meth:`fmus.guidance.zeroth_order.ZerothOrderPath.partials`:
exact derivatives of the closed forms; t_f column from the rates at t_f and
dH/dt = -q dH/dm). The iteration runs in scaled, nearly linear variables
zeta = (ln rho_0, theta_0, theta_f, t_f): the norm of (C_u, C_w), the pitch at
t0 and the pitch at t_f of the linear-tangent law tan(theta_p) = lambda_w/(-C_u)
(a smooth change of variables; its Jacobian is analytic too). After every
evaluation the multiplier scale is projected exactly onto H_f = -1 (the states
do not depend on it: the pitch law is homogeneous of degree 0, H of degree 1),
so Newton effectively solves for (theta_0, theta_f, t_f). Residuals are weighted
by a speed and a distance scale; step cap (pitch angles by at most 0.5 rad per
iteration, the time-to-go shrinks at most by half, t_f stays before 98 % of the
stage-2 mass is burnt) and Armijo backtracking on the weighted residual.
Convergence: every residual under its tolerance (:class:`Tolerances`).
Failures are a status, never an exception.

Cold start (no guess)
---------------------
The pitch law depends only on the direction of (lambda_h, C_u, C_w): with
C_u = -1, tan(theta_p) = C_w + lambda_h (t - t0) is a linear-tangent law fixed by
its pitch angles theta_a at t0 and theta_b at t_f. On a grid of
(theta_a, theta_b) (every 5 deg, theta_a in [-30, 85], theta_b in [-80, 85]),
t_f is bracketed and bisected (vectorised) so that u_f = u_target (u grows
monotonically with t_f while cos(theta_p) > 0); the candidates are ranked by
their h and w misses, the multipliers are scaled so that H_f = -1 (homogeneity
of the state equations in the multipliers), and Newton starts from the best
ones in turn (up to :data:`COLD_CANDIDATES`). No hand-tuned numbers of the
launch problem enter.

Warm start: the previous solution's constants, with C_w moved to the new t0
along lambda_w(t) = C_w + lambda_h (t - t0) (:meth:`Unknowns.at`); several
guesses may be given (tried in order), e.g. the predictor :func:`extrapolate`
(earlier solutions extrapolated in ln(time-to-go)) and then the last solution.
If every warm start fails, the cold start is tried (``cold_fallback``).
"""
from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field
from typing import Optional, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

from fmus.guidance import kernels
from fmus.guidance.zeroth_order import (PathSample, PulseSchedule, ZerothOrderPath, _arc_u, burn_arc,
                                        make_arcs, stage_at)
from fmus.vehicle.model import VehicleData, weight_lb

__all__ = ["Targets", "BVPState", "Unknowns", "Tolerances", "BVPResult", "solve", "residual_and_jacobian",
           "cold_guess", "extrapolate", "COLD_CANDIDATES"]

#: How many of the best grid candidates the cold start tries Newton from.
COLD_CANDIDATES = 6
#: Fraction of the stage-2 start mass left at the latest admissible t_f.
_MIN_MASS_FRACTION = 0.02


@dataclass(frozen=True)
class Targets:
    """Terminal constraints (chapter 7): h_f = 486,080 ft, V_f = 25,770 ft/s, gamma_f = 0 deg."""

    h_f_ft: float = 486080.0
    V_f_ft_s: float = 25770.0
    gamma_f_rad: float = 0.0

    @property
    def u_f_ft_s(self) -> float:
        """Target horizontal speed V_f cos(gamma_f), ft/s. Eq. (4.11)."""
        return self.V_f_ft_s * math.cos(self.gamma_f_rad)

    @property
    def w_f_ft_s(self) -> float:
        """Target vertical speed -V_f sin(gamma_f) (positive down), ft/s. Eq. (4.11)."""
        return -self.V_f_ft_s * math.sin(self.gamma_f_rad)


@dataclass(frozen=True)
class BVPState:
    """The current (initial) state of the boundary-value problem.

    Attributes
    ----------
    t0_s : float
        Time from lift-off, s.
    h0_ft : float
        Altitude, ft.
    V0_ft_s : float
        Speed, ft/s.
    gamma0_rad : float
        Flight-path angle, rad.
    m0_slug : float
        Mass, slug.
    stage : int or None
        Stage (None: :func:`fmus.guidance.zeroth_order.stage_at`).
    """

    t0_s: float
    h0_ft: float
    V0_ft_s: float
    gamma0_rad: float
    m0_slug: float
    stage: Optional[int] = None

    @property
    def u0_ft_s(self) -> float:
        return self.V0_ft_s * math.cos(self.gamma0_rad)  # Eq. (4.11)

    @property
    def w0_ft_s(self) -> float:
        return -self.V0_ft_s * math.sin(self.gamma0_rad)  # Eq. (4.11)

    def problem(self) -> Optional[str]:
        """None if the state is usable, else a message naming the bad value."""
        for name, unit in (("t0_s", "s"), ("h0_ft", "ft"), ("V0_ft_s", "ft/s"), ("gamma0_rad", "rad"),
                           ("m0_slug", "slug")):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                return f"{name} = {v!r} [{unit}] is not a finite number"
        if not self.m0_slug > 0.0:
            return f"m0_slug = {self.m0_slug!r} [slug] must be > 0"
        if not self.V0_ft_s > 0.0:
            return f"V0_ft_s = {self.V0_ft_s!r} [ft/s] must be > 0"
        if self.stage is not None and self.stage not in (1, 2):
            return f"stage = {self.stage!r} must be 1 or 2"
        return None


@dataclass(frozen=True)
class Unknowns:
    """The BVP unknowns: lambda_h (s/ft), C_u (s^2/ft), C_w = lambda_w(t0_s) (s^2/ft), t_f (s)."""

    lambda_h: float
    c_u: float
    c_w: float
    t_f_s: float
    t0_s: float

    def at(self, t0_s: float) -> "Unknowns":
        """The same multiplier functions referred to another current time (C_w moved along lambda_w(t))."""
        return Unknowns(self.lambda_h, self.c_u, self.c_w + self.lambda_h * (t0_s - self.t0_s), self.t_f_s, t0_s)

    def vector(self) -> np.ndarray:
        return np.array([self.lambda_h, self.c_u, self.c_w, self.t_f_s])


@dataclass(frozen=True)
class Tolerances:
    """Convergence: every |residual| below its tolerance.

    Attributes
    ----------
    h_ft : float
        |h_f - h_target|, ft.
    v_ft_s : float
        |u_f - u_target| and |w_f - w_target|, ft/s.
    hamiltonian : float
        |H_f + 1| (dimensionless).
    """

    h_ft: float = 1e-7
    v_ft_s: float = 1e-9
    hamiltonian: float = 1e-11

    def vector(self) -> np.ndarray:
        return np.array([self.h_ft, self.v_ft_s, self.v_ft_s, self.hamiltonian])


@dataclass(frozen=True)
class BVPResult:
    """Outcome of :func:`solve`.

    Attributes
    ----------
    lambda_h, c_u, c_w : float
        Multiplier constants (s/ft, s^2/ft, s^2/ft); c_w = lambda_w at ``t0_s``.
    t_f_s : float
        Final (cut-off) time, s.
    m_f_slug, weight_f_lb : float
        Final mass (slug) and sea-level weight (lb).
    status : str
        ``"converged"`` or ``"failed"``.
    message : str
        What happened (the reason of a failure).
    iterations : int
        Newton iterations (Jacobian evaluations with a step), all attempts included.
    residual : ndarray, shape (4,)
        (h_f - h_target ft, u_f - u_target ft/s, w_f - w_target ft/s, H_f + 1) at the returned unknowns.
    residual_norm : float
        max_i |residual_i| / tolerance_i (< 1 when converged).
    nfev : int
        Closed-form path evaluations.
    wall_time_s : float
        Wall time, s.
    t0_s : float
        Current time of the problem, s.
    cold_start : bool
        True if the cold start was used.
    path : ZerothOrderPath or None
        The path of the returned unknowns (None if it could not be built).
    jacobian : ndarray or None, shape (4, 4)
        d residual / d (lambda_h, C_u, C_w, t_f) at the returned unknowns.
    state : BVPState or None
        The problem's initial state.
    """

    lambda_h: float
    c_u: float
    c_w: float
    t_f_s: float
    m_f_slug: float
    weight_f_lb: float
    status: str
    message: str
    iterations: int
    residual: np.ndarray
    residual_norm: float
    nfev: int
    wall_time_s: float
    t0_s: float
    cold_start: bool = False
    path: Optional[ZerothOrderPath] = field(default=None, repr=False)
    jacobian: Optional[np.ndarray] = field(default=None, repr=False)
    state: Optional[BVPState] = field(default=None, repr=False)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    def unknowns(self) -> Unknowns:
        return Unknowns(self.lambda_h, self.c_u, self.c_w, self.t_f_s, self.t0_s)

    def _need_path(self) -> ZerothOrderPath:
        if self.path is None:
            raise ValueError(f"BVPResult has no path (status {self.status!r}: {self.message})")
        return self.path

    def evaluate(self, t_s: ArrayLike) -> PathSample:
        """States, multipliers (Cartesian and wind axes), theta_p, alpha and H at times ``t_s``."""
        return self._need_path().evaluate(t_s)

    def theta_p_rad(self, t_s: ArrayLike) -> np.ndarray:
        """Pitch angle of the zeroth-order law (4.25) at times ``t_s``, rad."""
        return self.evaluate(t_s).theta_p_rad

    def alpha_rad(self, t_s: ArrayLike) -> np.ndarray:
        """Angle of attack theta_p - gamma along the zeroth-order path at times ``t_s``, rad."""
        return self.evaluate(t_s).alpha_rad

    def sensitivity(self) -> np.ndarray:
        """d(lambda_h, C_u, C_w, t_f)/d(h0, u0, w0) at the solution (implicit function theorem).

        The (4, 3) matrix solves J dz/dx0 = -dr/dx0 with dr/dh0 = (1, 0, 0, 0),
        dr/du0 = (0, 1, 0, 0), dr/dw0 = (-(t_f - t0), 0, 1, -lambda_h): the
        linear system (5.31) of the report, used by the first-order corrections.
        """
        if self.jacobian is None:
            raise ValueError(f"BVPResult has no Jacobian (status {self.status!r}: {self.message})")
        drdx = np.array([[1.0, 0.0, -(self.t_f_s - self.t0_s)],
                         [0.0, 1.0, 0.0],
                         [0.0, 0.0, 1.0],
                         [0.0, 0.0, -self.lambda_h]])
        return -np.linalg.solve(self.jacobian, drdx)


# ----------------------------------------------------------------------
# Residual and Jacobian

def residual_and_jacobian(z: Union[Unknowns, ArrayLike], state: BVPState, targets: Targets,
                          data: VehicleData, pulses: Optional[PulseSchedule] = None,
                          jacobian: bool = True):
    """Residuals (5.29) and h, u, w at t_f, and their analytic Jacobian.

    Parameters
    ----------
    z : Unknowns or array_like
        (lambda_h s/ft, C_u s^2/ft, C_w s^2/ft, t_f s), C_w at ``state.t0_s``.
    state, targets, data, pulses
        The problem.
    jacobian : bool, optional
        Also return the Jacobian.

    Returns
    -------
    r : ndarray, shape (4,)
        (h_f - h_target ft, u_f - u_target ft/s, w_f - w_target ft/s, H_f + 1).
    J : ndarray, shape (4, 4) or None
        d r / d (lambda_h, C_u, C_w, t_f).
    path : ZerothOrderPath

    Raises
    ------
    ValueError
        If the path cannot be built (t_f <= t0, mass not positive).
    """
    zz = z.at(state.t0_s).vector() if isinstance(z, Unknowns) else np.asarray(z, dtype=float)
    r, J, path = _residual_and_jacobian_floats(zz, state, targets, data, pulses, jacobian)
    return np.array(r), (None if J is None else np.array(J)), path


def _residual_and_jacobian_floats(zz, state: BVPState, targets: Targets, data: VehicleData,
                                  pulses: Optional[PulseSchedule], jacobian: bool = True,
                                  speeds: Optional[tuple] = None):
    """:func:`residual_and_jacobian` in plain floats: (r 4-tuple, J 4 rows of 4 floats or None, path).

    ``speeds``: (u0, w0, u_target, w_target) in ft/s (:func:`_speeds`) if the caller has them."""
    u0, w0, u_t, w_t = _speeds(state, targets) if speeds is None else speeds
    arcs = make_arcs(state.t0_s, state.m0_slug, float(zz[3]), data, pulses, state.stage)
    path = ZerothOrderPath(arcs, u0, w0, state.h0_ft, float(zz[0]), float(zz[1]), float(zz[2]), data.g_s_ft_s2)
    lh, cu = path.lambda_h, path.c_u
    u_f, w_f, h_f, _, du, dw, dh = path.terminal_floats()
    # H_f (5.29), the rates at t_f and dH/dt = -q dH/dm along the extremal, each term once
    # (the values of path.terminal_hamiltonian(w_f), terminal_rates(), terminal_hamiltonian_rate()).
    H_f, (du_dt, dw_dt, dh_dt, _), H_dot, lw_f, rho_f, m_f = path.terminal_terms()
    r = (h_f - targets.h_f_ft, u_f - u_t, w_f - w_t, H_f + 1.0)
    if not jacobian:
        return r, None, path
    last = path.arcs[-1]
    ttg = path.t_f_s - path.t0_s
    dH_dlw = -last.thrust_lbf * lw_f / (rho_f * m_f) + last.az_lbf / m_f + data.g_s_ft_s2
    dH_dcu = -last.thrust_lbf * cu / (rho_f * m_f) + last.ax_lbf / m_f
    J = ((dh[0], dh[1], dh[2], dh_dt),
         (du[0], du[1], du[2], du_dt),
         (dw[0], dw[1], dw[2], dw_dt),
         (-w_f - lh * dw[0] + ttg * dH_dlw,  # (5.32) plus -lambda_h dw_f/dlambda_h
          -lh * dw[1] + dH_dcu,  # (5.33)
          -lh * dw[2] + dH_dlw,  # (5.34)
          H_dot))  # dH/dt = -q dH/dm along the extremal
    return r, J, path


# ----------------------------------------------------------------------
# Newton (plain floats: the unknowns, residuals and 4 x 4 matrices are tuples)

def _to_angles(z, t0: float) -> tuple:
    """(lambda_h, C_u, C_w, t_f) -> zeta = (ln rho_0, theta_0, theta_f, t_f), floats.

    rho_0 = |(C_u, C_w)|; theta_0 = atan2(C_w, -C_u) is the pitch (4.25) at t0;
    theta_f = atan(lambda_w(t_f) / -C_u) the pitch at t_f (the linear-tangent law).
    """
    lh, cu, cw, tf = z
    return (math.log(math.hypot(cu, cw)), math.atan2(cw, -cu), math.atan((cw + lh * (tf - t0)) / -cu), tf)


def _z_of_angles(zeta, t0: float) -> tuple:
    """The z part of :func:`_from_angles` (the same operations, no Jacobian matrix)."""
    s, a, b, tf = zeta
    rho = math.exp(s)
    ttg = tf - t0
    ca, sa, tb = math.cos(a), math.sin(a), math.tan(b)
    return (rho * (ca * tb - sa) / ttg, -rho * ca, rho * sa, tf)


def _from_angles(zeta, t0: float) -> tuple[tuple, tuple]:
    """zeta -> z = (lambda_h, C_u, C_w, t_f) and dz/dzeta (4 rows of 4 floats)."""
    s, a, b, tf = zeta
    rho = math.exp(s)
    ttg = tf - t0
    ca, sa, tb = math.cos(a), math.sin(a), math.tan(b)
    cu, cw = -rho * ca, rho * sa
    lh = rho * (ca * tb - sa) / ttg  # lambda_w(t_f) = -C_u tan(theta_f)
    M = ((lh, rho * (-sa * tb - ca) / ttg, rho * ca * (1.0 + tb * tb) / ttg, -lh / ttg),
         (cu, rho * sa, 0.0, 0.0),
         (cw, rho * ca, 0.0, 0.0),
         (0.0, 0.0, 0.0, 1.0))
    return (lh, cu, cw, tf), M


def _speeds(state: BVPState, targets: Targets) -> tuple:
    """(u0, w0, u_target, w_target), ft/s: the trigonometric properties of the problem, once. Eq. (4.11)."""
    return state.u0_ft_s, state.w0_ft_s, targets.u_f_ft_s, targets.w_f_ft_s


def _speed_scale(state: BVPState, targets: Targets, speeds: Optional[tuple] = None) -> float:
    """The speed scale of :func:`_weights`, ft/s (``speeds``: :func:`_speeds` if known)."""
    u0, w0, u_t, w_t = _speeds(state, targets) if speeds is None else speeds
    return math.hypot(u_t - u0, w_t - w0) + 1.0


def _weights(state: BVPState, targets: Targets, ttg: float, v_s: Optional[float] = None) -> tuple:
    """Residual weights: 1/distance, 1/speed, 1/speed, 1 (``v_s``: :func:`_speed_scale` if known)."""
    if v_s is None:
        v_s = _speed_scale(state, targets)
    h_s = 0.5 * v_s * max(ttg, 1e-6) + 1.0
    return (1.0 / h_s, 1.0 / v_s, 1.0 / v_s, 1.0)


def _singular():
    return np.linalg.LinAlgError("Singular matrix")


def _solve4(A, b) -> tuple:
    """x with A x = b for a 4 x 4 ``A`` (4 rows of 4 floats) and 4 floats ``b``, in plain floats.

    Gaussian elimination with partial pivoting (the row of the largest |pivot|), the algorithm
    of LAPACK's dgesv behind :func:`numpy.linalg.solve` (the rows below a pivot may be kept in
    another order, which changes nothing but the choice between exactly equal pivots), unrolled:
    a few times cheaper than numpy on a 4 x 4 system; its rounding may differ from LAPACK's in
    the last bits. Raises
    :class:`numpy.linalg.LinAlgError` ("Singular matrix") on an exactly zero pivot, as
    :func:`numpy.linalg.solve` does; non-finite entries give non-finite results, no exception.
    """
    r0 = [*A[0], b[0]]
    r1 = [*A[1], b[1]]
    r2 = [*A[2], b[2]]
    r3 = [*A[3], b[3]]
    # column 0
    a0, a1, a2, a3 = abs(r0[0]), abs(r1[0]), abs(r2[0]), abs(r3[0])
    if a1 > a0:
        r0, r1, a0 = r1, r0, a1
    if a2 > a0:
        r0, r2, a0 = r2, r0, a2
    if a3 > a0:
        r0, r3, a0 = r3, r0, a3
    if a0 == 0.0:
        raise _singular()
    p, p1, p2, p3, p4 = r0
    f = r1[0] / p
    r1 = (r1[1] - f * p1, r1[2] - f * p2, r1[3] - f * p3, r1[4] - f * p4)
    f = r2[0] / p
    r2 = (r2[1] - f * p1, r2[2] - f * p2, r2[3] - f * p3, r2[4] - f * p4)
    f = r3[0] / p
    r3 = (r3[1] - f * p1, r3[2] - f * p2, r3[3] - f * p3, r3[4] - f * p4)
    # column 1 (rows now start at column 1)
    a1, a2, a3 = abs(r1[0]), abs(r2[0]), abs(r3[0])
    if a2 > a1:
        r1, r2, a1 = r2, r1, a2
    if a3 > a1:
        r1, r3, a1 = r3, r1, a3
    if a1 == 0.0:
        raise _singular()
    p, p2, p3, p4 = r1
    f = r2[0] / p
    r2 = (r2[1] - f * p2, r2[2] - f * p3, r2[3] - f * p4)
    f = r3[0] / p
    r3 = (r3[1] - f * p2, r3[2] - f * p3, r3[3] - f * p4)
    # column 2
    if abs(r3[0]) > abs(r2[0]):
        r2, r3 = r3, r2
    if r2[0] == 0.0:
        raise _singular()
    f = r3[0] / r2[0]
    u33 = r3[1] - f * r2[1]
    y3 = r3[2] - f * r2[2]
    if u33 == 0.0:
        raise _singular()
    # back substitution
    x3 = y3 / u33
    x2 = (r2[2] - r2[1] * x3) / r2[0]
    x1 = (r1[3] - r1[1] * x2 - r1[2] * x3) / r1[0]
    x0 = (r0[4] - r0[1] * x1 - r0[2] * x2 - r0[3] * x3) / r0[0]
    return (x0, x1, x2, x3)


def _t_max(state: BVPState, data: VehicleData) -> float:
    """Latest admissible t_f: the stage-2 mass down to a small fraction."""
    st = stage_at(state.t0_s, state.m0_slug, data) if state.stage is None else state.stage
    q2 = data.mass_flow_slug_s(2)
    if st == 1 and state.t0_s < data.t_stage_s:
        m2 = state.m0_slug - data.mass_flow_slug_s(1) * (data.t_stage_s - state.t0_s) - data.staging_drop_mass_slug
        t2 = data.t_stage_s
    else:
        m2 = state.m0_slug - (data.staging_drop_mass_slug if st == 1 else 0.0)
        t2 = state.t0_s
    return t2 + (1.0 - _MIN_MASS_FRACTION) * m2 / q2


def _project_scale(z, r, J, path: ZerothOrderPath, w_f_ft_s: float):
    """Rescale the multipliers so that H_f = -1; r, J and the path follow analytically.

    The states do not depend on the scale of (lambda_h, C_u, C_w) (the pitch law
    (4.25) is homogeneous of degree 0) and H is homogeneous of degree 1, so with
    kappa = -1/H_f: z_mult -> kappa z_mult, r[3] -> kappa H_f + 1 (0 up to
    rounding), d(h, u, w)/d z_mult -> /kappa, dH/dt_f -> * kappa, dH/dz_mult
    unchanged. Returns (z, r, J, path) as float tuples; unchanged if H_f >= 0 (wrong branch).
    """
    z, r, J, lazy = _project_scale_lazy(z, r, J, path, w_f_ft_s)
    return z, r, J, _materialise(lazy)


def _project_scale_lazy(z, r, J, path: ZerothOrderPath, w_f_ft_s: float):
    """:func:`_project_scale` with the rescaled path left for later: returns (z, r, J, (path, kappa))
    (kappa None: not rescaled); :func:`_materialise` builds the rescaled path (the same one
    :func:`_project_scale` returns). A Newton iteration needs only z, r and J, so the path is
    rescaled once per solve instead of once per evaluation. z, r (4 floats) and J (4 rows of
    4 floats) come back as tuples."""
    H = r[3] - 1.0
    if not (math.isfinite(H) and H < 0.0):
        return tuple(z), tuple(r), tuple(tuple(row) for row in J), (path, None)
    kappa = -1.0 / H
    z = (kappa * z[0], kappa * z[1], kappa * z[2], z[3])
    # Eq. (5.29) with the rescaled multipliers (the same products as path.rescaled(kappa) forms).
    r = (r[0], r[1], r[2], path.terminal_hamiltonian(float(w_f_ft_s), (kappa * path.lambda_h, kappa * path.c_u,
                                                                      kappa * path.c_w)) + 1.0)
    j0, j1, j2, j3 = J
    J = ((j0[0] / kappa, j0[1] / kappa, j0[2] / kappa, j0[3]),
         (j1[0] / kappa, j1[1] / kappa, j1[2] / kappa, j1[3]),
         (j2[0] / kappa, j2[1] / kappa, j2[2] / kappa, j2[3]),
         (j3[0], j3[1], j3[2], j3[3] * kappa))
    return z, r, J, (path, kappa)


def _materialise(lazy):
    """The path of a :func:`_project_scale_lazy` result (None stays None)."""
    if lazy is None:
        return None
    path, kappa = lazy
    return path if kappa is None else path.rescaled(kappa)


def _newton(z0: np.ndarray, state: BVPState, targets: Targets, data: VehicleData,
            pulses: Optional[PulseSchedule], tol: Tolerances, max_iter: int, counters: dict):
    """Damped Newton from z0; returns (z, r, J, path, ok, message, iterations). See :func:`_newton_lazy`.

    With the compiled kernels on (:func:`fmus.guidance.kernels.available`) the iteration runs compiled
    (:mod:`fmus.guidance.kernels_law`, the same iteration); if it does not converge, the Python iteration
    runs from the same start (its messages and failure handling); ``counters["compiled"]`` False: the Python
    iteration only (:func:`solve`'s ``compiled``)."""
    if counters["compiled"]:
        res = _newton_compiled(z0, state, targets, data, pulses, tol, max_iter, counters)
        if res is not None:
            return res
    z, r, J, lazy, ok, msg, it = _newton_lazy(z0, state, targets, data, pulses, tol, max_iter, counters)
    return z, r, J, _materialise(lazy), ok, msg, it


@functools.lru_cache(maxsize=16)
def _vehicle_floats(data: VehicleData) -> tuple:
    """(t_stage s, staging drop slug, T_vac stage 1 and 2 lbf, mass flow stage 1 and 2 slug/s, g_s ft/s^2) of
    ``data`` for the compiled Newton (memoised: VehicleData is frozen)."""
    return (float(data.t_stage_s), float(data.staging_drop_mass_slug), float(data.thrust_vac_lbf(1)),
            float(data.thrust_vac_lbf(2)), float(data.mass_flow_slug_s(1)), float(data.mass_flow_slug_s(2)),
            float(data.g_s_ft_s2))


def _newton_compiled(z0, state: BVPState, targets: Targets, data: VehicleData, pulses: Optional[PulseSchedule],
                     tol: Tolerances, max_iter: int, counters: dict):
    """:func:`_newton` by the compiled kernel (:func:`fmus.guidance.kernels_law.newton`): its result if it
    converged (the path built once, at the answer), else None (the caller runs the Python iteration)."""
    from fmus.guidance import kernels_law

    if pulses is not None and pulses.frame != "local":
        return None
    ans = _kernel_newton(kernels_law.newton, z0, state, targets, data, tol, False, pulses, max_iter)
    if ans is None:
        return None
    z, r, J, path, it, nfev = ans
    counters["nfev"] += nfev
    return z, r, J, path, True, f"converged in {it} iterations", it


def _kernel_newton(entry, z0, state: BVPState, targets: Targets, data: VehicleData, tol: Tolerances, body: bool,
                   pulses: Optional[PulseSchedule], max_iter: int):
    """One compiled Newton ``entry`` (:func:`fmus.guidance.kernels_law.newton` or ``body_newton``) from ``z0``:
    (z, r, J, path, iterations, nfev) of :func:`_kernel_answer` if it converged, else None (the problem is not
    one the kernel takes, the kernel failed, or it did not converge: the caller runs the Python iteration)."""
    from fmus.guidance import kernels_law

    kp = _kernel_params(z0, state, targets, data, tol, body)
    if kp is None:
        return None
    zz, p = kp
    res = kernels.call(entry, zz, p, pulses, max_iter)
    if res is None or res[0][0] != kernels_law.NEWTON_CONVERGED:
        return None
    return _kernel_answer(res, state, p, data)


def _kernel_params(z0, state: BVPState, targets: Targets, data: VehicleData, tol: Tolerances, body: bool):
    """(z0 as 4 floats, the 22 floats ``p`` of :func:`fmus.guidance.kernels_law._newton_loop`), or None if the
    problem is not one the kernel takes (then the Python iteration runs and says what is wrong)."""
    try:
        zz = z0 if type(z0) is tuple and len(z0) == 4 else tuple(np.asarray(z0, dtype=float).ravel().tolist())
        if len(zz) != 4:
            return None
        zz = (float(zz[0]), float(zz[1]), float(zz[2]), float(zz[3]))
        t0, m0 = state.t0_s, state.m0_slug
        st = stage_at(t0, m0, data) if state.stage is None else int(state.stage)
        if st not in (1, 2):
            return None
        speeds = _speeds(state, targets)
        p = ((float(t0), float(state.h0_ft), float(speeds[0]), float(speeds[1]), float(m0), float(st))
             + _vehicle_floats(data)
             + (float(targets.h_f_ft), float(speeds[2]), float(speeds[3]), float(tol.h_ft),
                float(tol.v_ft_s), float(tol.hamiltonian), float(_t_max(state, data)),
                float(_speed_scale(state, targets, speeds)), 1.0 if body else 0.0))
    except (ValueError, TypeError, ZeroDivisionError, OverflowError):
        return None
    return zz, p


def _kernel_answer(res, state: BVPState, p: tuple, data: VehicleData):
    """(z, r, J as arrays, the path, iterations, nfev) of a converged kernel Newton's output ``res``: the path
    of its last evaluation (its arcs and chain, :meth:`ZerothOrderPath._from_chain`), rescaled as
    :func:`_project_scale_lazy` left it."""
    out, rows, tf = res
    zp, kappa = out[7:11], out[11]
    path = ZerothOrderPath._from_chain(rows, tf, p[2], p[3], state.h0_ft, zp[0], zp[1], zp[2], data.g_s_ft_s2)
    if kappa == kappa:  # not NaN: rescaled
        path = path.rescaled(kappa)
    J = out[16:32]
    return (np.array(out[3:7]), np.array(out[12:16]), np.array([J[0:4], J[4:8], J[8:12], J[12:16]]), path,
            int(out[1]), int(out[2]))


def _newton_lazy(z0: np.ndarray, state: BVPState, targets: Targets, data: VehicleData,
                 pulses: Optional[PulseSchedule], tol: Tolerances, max_iter: int, counters: dict):
    """Damped Newton from z0; returns (z, r, J, (path, kappa), ok, message, iterations)
    (z, r ndarray (4,), J ndarray (4, 4) or None; the path as :func:`_project_scale_lazy`
    leaves it, ``None`` if the guess is unusable).

    The iteration runs in zeta = (ln rho_0, theta_0, theta_f, t_f) (:func:`_to_angles`),
    a change of variables in which the final states depend almost linearly on
    the unknowns even when the pitch program swings by tens of degrees between
    two updates (the last seconds of flight); the Jacobian is the analytic one
    times dz/dzeta. After every evaluation the multiplier scale is projected
    onto H_f = -1 exactly (:func:`_project_scale`), so Newton effectively works
    on (theta_0, theta_f, t_f). Step cap: |d theta| <= 0.5 rad, the time-to-go
    shrinks at most by half, t_f stays before the propellant limit; then Armijo
    backtracking on the weighted residual. Inside, everything is plain floats
    (tuples; the 4 x 4 Newton system by :func:`_solve4`): numpy's per-call cost
    dominates arrays this small.
    """
    tl0, tl1, tl3 = tol.h_ft, tol.v_ft_s, tol.hamiltonian
    t0 = state.t0_s
    speeds = _speeds(state, targets)
    w_target = speeds[3]
    v_s = _speed_scale(state, targets, speeds)
    isfinite = math.isfinite

    def converged(r) -> bool:  # np.all(np.abs(r) < tol.vector()) on four floats (False for NaN)
        return abs(r[0]) < tl0 and abs(r[1]) < tl1 and abs(r[2]) < tl1 and abs(r[3]) < tl3

    def finite(r, J) -> bool:  # np.all(np.isfinite(r)) and np.all(np.isfinite(J))
        return (all(map(isfinite, r)) and all(map(isfinite, J[0])) and all(map(isfinite, J[1]))
                and all(map(isfinite, J[2])) and all(map(isfinite, J[3])))

    def evaluate(z):
        r, J, path = _residual_and_jacobian_floats(z, state, targets, data, pulses, True, speeds)
        counters["nfev"] += 1
        return _project_scale_lazy(z, r, J, path, r[2] + w_target)

    def out(z, r, J, path, ok, msg, it):
        return np.array(z), np.array(r), np.array(J), path, ok, msg, it

    t_max = _t_max(state, data)
    try:
        z, r, J, path = evaluate(z0 if type(z0) is tuple and len(z0) == 4 and all(type(v) is float for v in z0)
                                 else tuple(np.asarray(z0, dtype=float).ravel().tolist()))
        zeta = _to_angles(z, t0)
        _, M = _from_angles(zeta, t0)
    except (ValueError, ZeroDivisionError, OverflowError) as exc:
        return np.asarray(z0, dtype=float), np.full(4, np.nan), None, None, False, f"initial guess unusable: {exc}", 0
    it = 0
    while True:
        if not finite(r, J):
            return out(z, r, J, path, False, "non-finite residual or Jacobian", it)
        if converged(r):
            return out(z, r, J, path, True, f"converged in {it} iterations", it)
        if it >= max_iter:
            return out(z, r, J, path, False, f"no convergence in {max_iter} iterations", it)
        ttg = zeta[3] - t0
        w = _weights(state, targets, ttg, v_s)
        # Js = diag(w) (J M) diag(1, 1, 1, ttg); M = dz/dzeta has the zeros of _from_angles
        # (rows 1-2 end in 0, 0; row 3 is (0, 0, 0, 1)), so the products are written out.
        m0, m1, m2, _ = M
        Js = []
        for wi, (a, b, c, e) in zip(w, J):
            Js.append((wi * (a * m0[0] + b * m1[0] + c * m2[0]), wi * (a * m0[1] + b * m1[1] + c * m2[1]),
                       wi * (a * m0[2]), wi * (a * m0[3] + e) * ttg))
        rs = (w[0] * r[0], w[1] * r[1], w[2] * r[2], w[3] * r[3])
        try:
            x = _solve4(Js, (-rs[0], -rs[1], -rs[2], -rs[3]))
        except np.linalg.LinAlgError:
            return out(z, r, J, path, False, "singular Jacobian", it)
        step = (x[0], x[1], x[2], ttg * x[3])
        if not all(map(isfinite, step)):
            return out(z, r, J, path, False, "singular Jacobian (non-finite Newton step)", it)
        it += 1
        s1, s2 = abs(step[1]), abs(step[2])
        lam = min(1.0, 0.5 / max(s1 if s1 >= s2 else s2, 1e-300))
        if step[3] < 0.0:
            lam = min(lam, 0.5 * ttg / -step[3])
        if step[3] > 0.0 and zeta[3] + lam * step[3] > t_max:
            lam = min(lam, 0.5 * (t_max - zeta[3]) / step[3])
        phi0 = 0.5 * (rs[0] * rs[0] + rs[1] * rs[1] + rs[2] * rs[2] + rs[3] * rs[3])
        accepted = False
        for _ in range(40):
            try:
                zt = _z_of_angles((zeta[0] + lam * step[0], zeta[1] + lam * step[1], zeta[2] + lam * step[2],
                                   zeta[3] + lam * step[3]), t0)
                zt, rt, Jt, pt = evaluate(zt)
                zetat = _to_angles(zt, t0)
                _, Mt = _from_angles(zetat, t0)
            except (ValueError, ZeroDivisionError, OverflowError):
                lam *= 0.5
                continue
            rst = (w[0] * rt[0], w[1] * rt[1], w[2] * rt[2], w[3] * rt[3])
            phit = 0.5 * (rst[0] * rst[0] + rst[1] * rst[1] + rst[2] * rst[2] + rst[3] * rst[3])
            if finite(rt, Jt) and (phit <= (1.0 - 1e-4 * lam) * phi0 or converged(rt)):
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            return out(z, r, J, path, False, f"line search failed at iteration {it}", it)
        zeta, z, M, r, J, path = zetat, zt, Mt, rt, Jt, pt


def _grid_candidates(state: BVPState, targets: Targets, data: VehicleData,
                     pulses: Optional[PulseSchedule]) -> list[np.ndarray]:
    """Cold-start candidates (see the module docstring), best first, scaled to H_f = -1."""
    t0 = state.t0_s
    t_max = _t_max(state, data)
    if not t_max > t0:
        return []
    arcs = make_arcs(t0, state.m0_slug, t_max, data, pulses, state.stage)
    ta = np.radians(np.arange(-30.0, 85.1, 5.0))
    tb = np.radians(np.arange(-80.0, 85.1, 5.0))
    A, B = np.meshgrid(np.tan(ta), np.tan(tb), indexing="ij")
    A, B = A.ravel(), B.ravel()
    n = A.size
    cu = -np.ones(n)
    a_t0 = np.array([a.t_start_s for a in arcs])
    a_len = np.array([a.t_end_s - a.t_start_s for a in arcs])
    a_m = np.array([a.m_start_slug for a in arcs])
    a_T = np.array([a.thrust_lbf for a in arcs])
    a_q = np.array([a.mass_flow_slug_s for a in arcs])
    a_ax = np.array([a.ax_lbf for a in arcs])
    a_az = np.array([a.az_lbf for a in arcs])
    g = data.g_s_ft_s2

    def arcs_at(tf: np.ndarray):  # each candidate's lambda_h, its time on each arc and lambda_w at the arc starts
        lh = (B - A) / (tf - t0)
        tau = np.clip(tf[:, None] - a_t0[None, :], 0.0, a_len[None, :])
        return lh, tau, A[:, None] + lh[:, None] * (a_t0[None, :] - t0)

    def final(tf: np.ndarray):
        lh, tau, l0 = arcs_at(tf)
        s = burn_arc(a_m[None, :] - a_q[None, :] * tau, m0_slug=a_m[None, :], thrust_lbf=a_T[None, :],
                     mass_flow_slug_s=a_q[None, :], lambda_h=lh[:, None], c_u=cu[:, None], lambda_w0=l0,
                     u0_ft_s=0.0, w0_ft_s=0.0, h0_ft=0.0, x0_ft=0.0, g_s_ft_s2=g, ax_lbf=a_ax[None, :],
                     az_lbf=a_az[None, :])
        w_start = state.w0_ft_s + np.concatenate((np.zeros((n, 1)), np.cumsum(s.w_ft_s, axis=1)[:, :-1]), axis=1)
        u_f = state.u0_ft_s + s.u_ft_s.sum(axis=1)
        w_f = state.w0_ft_s + s.w_ft_s.sum(axis=1)
        h_f = state.h0_ft + (s.h_ft - w_start * tau).sum(axis=1)
        return u_f, w_f, h_f, lh

    def final_u(tf: np.ndarray) -> np.ndarray:  # final(tf)[0] bit for bit (zeroth_order._arc_u): u alone
        lh, tau, l0 = arcs_at(tf)
        u = _arc_u(a_m[None, :] - a_q[None, :] * tau, a_m[None, :], a_T[None, :], a_q[None, :], lh[:, None],
                   cu[:, None], l0, 0.0, a_ax[None, :])
        return state.u0_ft_s + u.sum(axis=1)

    with np.errstate(all="ignore"):
        lo = np.full(n, t0 + 1e-3 * (t_max - t0))
        hi = np.full(n, t_max)
        ok = (final_u(lo) < targets.u_f_ft_s) & (final_u(hi) > targets.u_f_ft_s)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            up = final_u(mid) > targets.u_f_ft_s
            hi = np.where(up, mid, hi)
            lo = np.where(up, lo, mid)
        tf = 0.5 * (lo + hi)
        u_f, w_f, h_f, lh = final(tf)
        v_s = math.hypot(targets.u_f_ft_s - state.u0_ft_s, targets.w_f_ft_s - state.w0_ft_s) + 1.0
        h_s = 0.5 * v_s * (tf - t0) + 1.0
        miss = ((h_f - targets.h_f_ft) / h_s) ** 2 + ((w_f - targets.w_f_ft_s) / v_s) ** 2
        miss = np.where(ok & np.isfinite(miss), miss, np.inf)
    order = np.argsort(miss)
    out = []
    for i in order[: 4 * COLD_CANDIDATES]:
        if not np.isfinite(miss[i]):
            break
        z = np.array([lh[i], -1.0, A[i], tf[i]])
        try:
            r, _, _ = residual_and_jacobian(z, state, targets, data, pulses, jacobian=False)
        except ValueError:
            continue
        H_unit = r[3] - 1.0  # H_f of the unnormalised direction
        if not (np.isfinite(H_unit) and H_unit < 0.0):
            continue
        kappa = -1.0 / H_unit  # H is homogeneous of degree 1 in the multipliers
        out.append(np.array([kappa * lh[i], -kappa, kappa * A[i], tf[i]]))
        if len(out) >= COLD_CANDIDATES:
            break
    return out


def _lagrange(x, y, x0: float) -> np.ndarray:
    """The interpolation polynomial through (x_i, y_i) (rows of y) evaluated at x0 (plain floats inside)."""
    xs = [float(v) for v in x]
    rows = [[float(v) for v in np.ravel(r)] for r in y]
    out = [0.0] * len(rows[0])
    for i in range(len(xs)):
        li = 1.0
        for j in range(len(xs)):
            if j != i:
                li *= (x0 - xs[j]) / (xs[i] - xs[j])
        out = [o + li * r for o, r in zip(out, rows[i])]
    return np.array(out).reshape(np.shape(y)[1:])


def _lagrange_floats(xs: Sequence[float], ys: Sequence[float], x0: float) -> float:
    """:func:`_lagrange` of one column of plain floats (the same operations in the same order)."""
    out = 0.0
    n = len(xs)
    for i in range(n):
        li = 1.0
        xi = xs[i]
        for j in range(n):
            if j != i:
                li *= (x0 - xs[j]) / (xi - xs[j])
        out = out + li * ys[i]
    return out


def _lagrange_weights(xs: Sequence[float], x0: float) -> list[float]:
    """The Lagrange basis values l_i(x0) of :func:`_lagrange_floats` (the same products in the same order)."""
    n = len(xs)
    out = []
    for i in range(n):
        li = 1.0
        xi = xs[i]
        for j in range(n):
            if j != i:
                li *= (x0 - xs[j]) / (xi - xs[j])
        out.append(li)
    return out


def _lagrange_combine(weights: Sequence[float], ys: Sequence[float]) -> float:
    """sum_i l_i y_i summed as :func:`_lagrange_floats` does: ``_lagrange_floats(xs, ys, x0) ==
    _lagrange_combine(_lagrange_weights(xs, x0), ys)`` bit for bit."""
    out = 0.0
    for li, y in zip(weights, ys):
        out = out + li * y
    return out


def _zeta_of(sol: BVPResult) -> tuple:
    """:func:`_to_angles` of a solution at its own t0, as floats, computed once per solution."""
    z = sol.__dict__.get("_zeta")
    if z is None:
        lh, cu, cw, tf = float(sol.lambda_h), float(sol.c_u), float(sol.c_w), float(sol.t_f_s)
        t0 = sol.t0_s
        z = (math.log(math.hypot(cu, cw)), math.atan2(cw, -cu), math.atan((cw + lh * (tf - t0)) / -cu), tf)
        object.__setattr__(sol, "_zeta", z)  # a cache of a pure function of the frozen fields
    return z


def extrapolate(history: Sequence[BVPResult], t0_s: float, degree: int = 2) -> Optional[Unknowns]:
    """Predictor for a warm start: the unknowns extrapolated from earlier solutions.

    Uses the last ``degree + 1`` converged solutions of ``history`` (fewer if
    fewer are given). t_f is extrapolated in time; the other unknowns, as
    zeta = (ln rho_0, theta_0, theta_f) at each solution's own t0
    (:func:`_to_angles`), are extrapolated in ln(time-to-go). Along a closed
    loop the solutions change smoothly, and the corrections the law makes grow
    like a power of 1/time-to-go in the last seconds (the pitch program then
    swings by 10 deg or more per step: theta_f reaches 85 deg one second before
    cut-off in the full-model loop), which the logarithm absorbs: measured on
    the last three updates of that loop, the predictor's pitch error is 0.5-1.3
    deg with ln(time-to-go) against 2.7-4 deg with time. None if ``history`` is
    empty, a value is not finite or the times are not increasing.
    """
    hist = [h for h in history if h.converged][-(degree + 1):]
    if not hist:
        return None
    if len(hist) == 1:
        return hist[-1].unknowns().at(t0_s)
    ts = [h.t0_s for h in hist]
    if any(b <= a for a, b in zip(ts[:-1], ts[1:])) or not t0_s > ts[-1]:
        return hist[-1].unknowns().at(t0_s)
    zs = [_zeta_of(h) for h in hist]
    t_f = _lagrange_floats(ts, [z[3] for z in zs], t0_s)
    if not (math.isfinite(t_f) and t_f > t0_s):
        return None
    try:
        s_hist = [math.log(z[3] - t) for z, t in zip(zs, ts)]
    except ValueError:  # a history entry with t_f <= t0 (numpy: nan, then the checks below)
        return None
    s_new = math.log(t_f - t0_s)
    if any(b == a for a, b in zip(s_hist[:-1], s_hist[1:])):
        return hist[-1].unknowns().at(t0_s)
    lw = _lagrange_weights(s_hist, s_new)  # the same basis values for the three columns
    zeta = [_lagrange_combine(lw, [z[j] for z in zs]) for j in range(3)] + [t_f]
    if not all(math.isfinite(v) for v in zeta) or abs(zeta[2]) >= 0.5 * math.pi:
        return None
    try:  # the z part of _from_angles (the same operations, no Jacobian matrix)
        s_, a, b, tf = zeta
        rho = math.exp(s_)
        ca, sa, tb = math.cos(a), math.sin(a), math.tan(b)
        lh = rho * (ca * tb - sa) / (tf - t0_s)
        cu, cw = -rho * ca, rho * sa
    except (ValueError, ZeroDivisionError, OverflowError):
        return None
    return Unknowns(float(lh), float(cu), float(cw), float(tf), float(t0_s))


def cold_guess(state: BVPState, targets: Targets, data: VehicleData,
               pulses: Optional[PulseSchedule] = None) -> Optional[Unknowns]:
    """The best cold-start candidate (see the module docstring), or None if there is none."""
    c = _grid_candidates(state, targets, data, pulses)
    if not c:
        return None
    z = c[0]
    return Unknowns(float(z[0]), float(z[1]), float(z[2]), float(z[3]), state.t0_s)


def solve(state: BVPState, targets: Targets = Targets(), data: VehicleData = VehicleData(), *,
          guess: Union[None, Unknowns, BVPResult, Sequence[Union[Unknowns, BVPResult]]] = None,
          pulses: Optional[PulseSchedule] = None, tol: Tolerances = Tolerances(), max_iter: int = 30,
          cold_fallback: bool = True, compiled: Optional[bool] = None) -> BVPResult:
    """Solve the zeroth-order boundary-value problem from ``state``.

    Parameters
    ----------
    state : BVPState
        Current time and state.
    targets : Targets, optional
        Terminal constraints.
    data : VehicleData, optional
        Vehicle data (vacuum thrust, mass flow, staging, g_s are used).
    guess : Unknowns or BVPResult or sequence of them, optional
        Warm start(s), tried in order (each moved to ``state.t0_s``); None: cold start.
    pulses : PulseSchedule, optional
        Constant pulse forces per arc (section 6.1); None: vacuum.
    tol : Tolerances, optional
        Convergence tolerances.
    max_iter : int, optional
        Newton iterations per attempt.
    cold_fallback : bool, optional
        If the warm start fails, try the cold start.
    compiled : bool, optional
        Whether the Newton iteration may run compiled (:mod:`fmus.guidance.kernels_law`, the same
        iteration). None (default): where the kernels are available (:func:`fmus.guidance.kernels.available`).
        False: the Python iteration, for a one-off solve in a process that does not fly the law (e.g. the
        shooting's start), which would pay numba's import and the kernels' load (about 0.6-1 s) to save
        about a millisecond.

    Returns
    -------
    BVPResult
        Never raises for a non-converging or invalid problem: see ``status``
        and ``message``.
    """
    wall0 = time.perf_counter()
    counters = {"nfev": 0, "compiled": kernels.available() and (compiled is None or bool(compiled))}
    problem = state.problem()
    if problem is not None:
        return _failed(state, f"invalid state: {problem}", 0, counters, wall0)
    # Trial points far from a solution may overflow; non-finite values are detected and handled
    # (rejected steps, failed status), so numpy's warnings would only be noise.
    with np.errstate(all="ignore"):
        return _solve(state, targets, data, guess, pulses, tol, max_iter, cold_fallback, counters, wall0)


def _solve(state, targets, data, guess, pulses, tol, max_iter, cold_fallback, counters, wall0) -> BVPResult:
    iterations = 0
    messages = []
    attempts: list[tuple[np.ndarray, bool]] = []
    guesses = [] if guess is None else [guess] if isinstance(guess, (Unknowns, BVPResult)) else list(guess)
    t0 = state.t0_s
    for g in guesses:
        if isinstance(g, (BVPResult, Unknowns)):  # Unknowns.at in floats (the same operations)
            lh, cu, cw, tf = g.lambda_h, g.c_u, g.c_w + g.lambda_h * (t0 - g.t0_s), g.t_f_s
        else:
            u = g.at(t0)
            lh, cu, cw, tf = u.lambda_h, u.c_u, u.c_w, u.t_f_s
        zg = (float(lh), float(cu), float(cw), float(tf))
        if not all(map(math.isfinite, zg)):
            messages.append(f"warm start unusable: {Unknowns(lh, cu, cw, tf, t0)!r} is not finite")
        elif tf <= t0:
            messages.append(f"warm start unusable: t_f = {tf!r} s is not after t0 = {t0!r} s")
        else:
            attempts.append((zg, False))
    best = None
    tried_cold = False
    i = 0
    while True:
        if i >= len(attempts):
            if tried_cold or (guesses and not cold_fallback):
                break
            tried_cold = True
            cands = _grid_candidates(state, targets, data, pulses)
            counters["nfev"] += 1
            if not cands:
                messages.append("cold start: no grid candidate reaches the target speed")
                break
            attempts.extend((c, True) for c in cands)
            continue
        z0, cold = attempts[i]
        i += 1
        z, r, J, path, ok, msg, it = _newton(z0, state, targets, data, pulses, tol, max_iter, counters)
        iterations += it
        messages.append(("cold" if cold else "warm") + f" start: {msg}")
        if ok:
            return _result(state, data, z, r, J, path, "converged", "; ".join(messages), iterations, counters,
                           wall0, tol, cold)
        if path is not None and np.all(np.isfinite(r)):
            if best is None or np.max(np.abs(r) / tol.vector()) < np.max(np.abs(best[1]) / tol.vector()):
                best = (z, r, J, path, cold)
    if best is None:
        return _failed(state, "; ".join(messages) or "no attempt", iterations, counters, wall0)
    z, r, J, path, cold = best
    return _result(state, data, z, r, J, path, "failed", "; ".join(messages), iterations, counters, wall0, tol, cold)


def _result(state, data, z, r, J, path, status, message, iterations, counters, wall0, tol, cold) -> BVPResult:
    m_f = path.m_f_slug
    r = np.asarray(r, dtype=float)
    r0, r1, r2, r3 = r.tolist()
    if math.isfinite(r0) and math.isfinite(r1) and math.isfinite(r2) and math.isfinite(r3):
        # np.max(np.abs(r) / tol.vector()) in floats (the same quotients)
        norm = max(abs(r0) / tol.h_ft, abs(r1) / tol.v_ft_s, abs(r2) / tol.v_ft_s, abs(r3) / tol.hamiltonian)
    else:
        norm = float(np.max(np.abs(r) / tol.vector()))
    z0, z1, z2, z3 = (float(v) for v in z)
    return _new_result(lambda_h=z0, c_u=z1, c_w=z2, t_f_s=z3, m_f_slug=m_f, weight_f_lb=float(weight_lb(m_f, data)),
                       status=status, message=message, iterations=iterations, residual=r, residual_norm=norm,
                       nfev=counters["nfev"], wall_time_s=time.perf_counter() - wall0, t0_s=state.t0_s,
                       cold_start=cold, path=path, jacobian=J, state=state)


def _new_result(**fields) -> BVPResult:
    """``BVPResult(**fields)`` with every field given, without the frozen dataclass's per-field
    ``object.__setattr__`` (the same instance: a frozen dataclass keeps its fields in ``__dict__``)."""
    res = object.__new__(BVPResult)
    res.__dict__.update(fields)
    return res


def _failed(state, message, iterations, counters, wall0) -> BVPResult:
    nan = math.nan
    return BVPResult(lambda_h=nan, c_u=nan, c_w=nan, t_f_s=nan, m_f_slug=nan, weight_f_lb=nan,
                     status="failed", message=message, iterations=iterations, residual=np.full(4, nan),
                     residual_norm=nan, nfev=counters["nfev"], wall_time_s=time.perf_counter() - wall0,
                     t0_s=state.t0_s if isinstance(state.t0_s, float) else nan, state=state)
