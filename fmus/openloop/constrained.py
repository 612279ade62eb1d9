"""The minimum-time optimum under a dynamic-pressure limit q <= q_max: a touch point (Appendix C).

For a rocket that cannot throttle, the optimum touches the limit at a point
(report Appendix C, refs. 4 and 12). It is solved here as an interior-point
constraint by indirect shooting on the full model of :mod:`fmus.openloop.hamiltonian`
(the machinery of :mod:`fmus.openloop.shooting`):

    N(y(t1)) = q(h, V) - q_max = 0,   q = rho_s exp(-h/h_s) V^2 / 2        # Eq. (C.2)
    lambda(t1-) = lambda(t1+) + Pi N_y(y(t1)),  N_y = (-q/h_s, 2q/V, 0)     # Eq. (C.4)
    H(t1-) = H(t1+)          (t1 free; N has no explicit time)              # Eq. (C.5)

with lambda = d t_f / d y (minimum time, H(t_f) = -1). Unknowns z = (lambda_h,
lambda_V, lambda_gamma at t0; t1; Pi; t_f); conditions: h, V, gamma at t_f,
H(t_f) = -1, N(y(t1)) = 0 and the Hamiltonian continuity. The last one is
written divided by Pi,

    c_H = (H(t1-) - H(t1+)) / Pi = lambda(t1-).(f(t1-) - f(t1+)) / Pi + N_y f(t1+),

which tends to dq/dt at t1 as Pi -> 0 (the touch of an unconstrained peak), so
the Newton system stays regular at the start of the continuation; convergence
is still judged on |H(t1-) - H(t1+)| itself. The angle of attack jumps at t1
(the minimiser of H with the jumped lambda_V; N_gamma = 0, lambda_gamma is
continuous).

Continuation in q_max from the unconstrained optimum's peak (where Pi = 0,
t1 = the time of the peak) down to the requested limit, with a secant
predictor and step halving. A limit at or above the unconstrained peak is
*inactive* (the unconstrained optimum is returned); a limit the continuation
cannot reach is *infeasible* (status 2, the lowest limit reached is in the
message and in ``q_reached_lbf_ft2``; nothing is NaN but t_f of the failed case).

Sign of Pi: dt_f*/dq_max = -Pi (the multiplier is the sensitivity of the
optimal final time to the limit; tests/test_constrained.py checks it against
the continuation's own solutions). For the global feasibility of the answer
the solution is sampled densely and its largest q reported (it must be at
t1: one touch point).

Units: ft, s, slug, lb (weights), rad, lbf/ft^2; costates s/ft, s^2/ft, s/rad;
Pi in s/(lbf/ft^2).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from scipy.integrate import solve_ivp

from fmus.openloop import hamiltonian as ham
from fmus.openloop.hamiltonian import Dynamics, RhsCounter
from fmus.openloop.shooting import (MAX_T_F_STEP_S, STATUS_FAILED, STATUS_OK, ShootingOptions, ShootingProblem,
                                    ShootingResult, bounded_step_scale, newton_direction, solve_shooting)
from fmus.vehicle import model

__all__ = ["QLimitOptions", "TouchExtremal", "QLimitResult", "dynamic_pressure_constraint",
           "integrate_touch", "solve_q_limited", "STATUS_INACTIVE", "STATUS_OK", "STATUS_FAILED"]

#: Status: the limit is at or above the unconstrained peak, the unconstrained optimum is the answer.
STATUS_INACTIVE = 1

_CS = 1e-30


@dataclass(frozen=True)
class QLimitOptions:
    """Settings of the constrained shooting (the unconstrained ones are in ``shooting``).

    Attributes
    ----------
    shooting : ShootingOptions
        Integration tolerances, terminal tolerances, Newton iterations.
    tol_q_lbf_ft2 : float
        |q(t1) - q_max| below this, lbf/ft^2.
    tol_H_jump : float
        |H(t1-) - H(t1+)| below this.
    q_step_lbf_ft2 : float
        First continuation step in q_max, lbf/ft^2.
    q_step_min_lbf_ft2 : float
        Smallest continuation step before declaring the limit unreachable.
    t1_fd_step_s : float
        Forward-difference step of the t1 column, s.
    pi_fd_rel_step : float
        Forward-difference step of the Pi column relative to the Pi scale.
    max_t1_step_s : float
        Largest Newton step of t1, s.
    n_samples_per_arc : int
        Samples per integration piece of the converged solution.
    """

    shooting: ShootingOptions = field(default_factory=ShootingOptions)
    tol_q_lbf_ft2: float = 1e-7
    tol_H_jump: float = 1e-11
    q_step_lbf_ft2: float = 40.0
    q_step_min_lbf_ft2: float = 0.5
    t1_fd_step_s: float = 1e-6
    pi_fd_rel_step: float = 1e-7
    max_t1_step_s: float = 5.0
    n_samples_per_arc: int = 401


def dynamic_pressure_constraint(y, q_max_lbf_ft2: float, data) -> tuple[float, np.ndarray]:
    """N = q(h, V) - q_max and N_y = (dN/dh 1/ft * lbf/ft^2, dN/dV, dN/dgamma). Eq. (C.2).

    The gradient is a complex step through :func:`fmus.vehicle.model.dynamic_pressure_lbf_ft2`
    (the exponential atmosphere: N_y = (-q/h_s, 2q/V, 0)).
    """
    h, V = float(y[0]), float(y[1])
    q = float(model.dynamic_pressure_lbf_ft2(h, V, data))
    qh = float(np.imag(model.dynamic_pressure_lbf_ft2(complex(h, _CS), V, data)) / _CS)
    qV = float(np.imag(model.dynamic_pressure_lbf_ft2(h, complex(V, _CS), data)) / _CS)
    return q - q_max_lbf_ft2, np.array([qh, qV, 0.0])


# ----------------------------------------------------------------------
# One integration with the corner at t1

@dataclass
class TouchExtremal:
    """One integration t0 -> t1 (jump) -> t_f of the canonical equations.

    Attributes
    ----------
    y_f, lam_f : ndarray
        States and costates at t_f.
    H_f, dHdt_f : float
        H and dH/dt at t_f.
    f_f : ndarray
        State rates at t_f.
    y1 : ndarray
        State at t1.
    lam_minus, lam_plus : ndarray
        Costates at t1- and t1+ (lam_minus - lam_plus = Pi N_y).
    N_y : ndarray
        Constraint gradient at t1.
    N : float
        q(t1) - q_max, lbf/ft^2.
    H_minus, H_plus : float
        H at t1- and t1+ (each with its minimising alpha).
    alpha_minus_rad, alpha_plus_rad : float
        The angle of attack either side of t1.
    qdot_minus, qdot_plus : float
        dq/dt either side of t1, lbf/ft^2/s.
    c_H : float
        (H_minus - H_plus) / Pi (its limit dq/dt(t1+) at Pi = 0).
    nfev : int
    ok : bool
    message : str
    solutions, pieces : list
        solve_ivp solutions and (segment, t_a, t_b) per piece (dense runs).
    """

    y_f: np.ndarray
    lam_f: np.ndarray
    H_f: float
    dHdt_f: float
    f_f: np.ndarray
    y1: np.ndarray
    lam_minus: np.ndarray
    lam_plus: np.ndarray
    N_y: np.ndarray
    N: float
    H_minus: float
    H_plus: float
    alpha_minus_rad: float
    alpha_plus_rad: float
    qdot_minus: float
    qdot_plus: float
    c_H: float
    nfev: int
    ok: bool
    message: str
    solutions: list = field(default_factory=list)
    pieces: list = field(default_factory=list)


def _fail(msg, nfev=0) -> TouchExtremal:
    nan3 = np.full(3, math.nan)
    return TouchExtremal(nan3, nan3, math.nan, math.nan, nan3, nan3, nan3, nan3, nan3, math.nan, math.nan,
                         math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, nfev, False, msg)


def _pieces(problem: ShootingProblem, t1: float, t_f: float):
    """(segment, t_a, t_b, jump_at_end) from t0 to t_f, cut at staging and at t1."""
    out = []
    for seg in problem.segments():
        a, b = seg.t_start_s, min(seg.t_end_s, t_f)
        if b <= a:
            break
        if a < t1 < b:
            out.append((seg, a, t1, True))
            out.append((seg, t1, b, False))
        else:
            out.append((seg, a, b, t1 == b))
        if b >= t_f:
            break
    return out


def integrate_touch(problem: ShootingProblem, z, q_max_lbf_ft2: float, dyn: Dynamics,
                    options: ShootingOptions = ShootingOptions(), *, lam_scale=None,
                    dense: bool = False) -> TouchExtremal:
    """Integrate from t0 with the costate jump (C.4) at t1 to t_f; never raises.

    Parameters
    ----------
    problem : ShootingProblem
        Initial state, targets, vehicle.
    z : array_like, shape (6,)
        (lambda_h s/ft, lambda_V s^2/ft, lambda_gamma s/rad at t0, t1 s, Pi s/(lbf/ft^2), t_f s).
    q_max_lbf_ft2 : float
        The limit, lbf/ft^2.
    dyn : Dynamics
        Model (s = 1: the full problem).
    options : ShootingOptions
        Tolerances.
    lam_scale : array_like, optional
        Costate magnitudes for the absolute tolerances.
    dense : bool
        Keep dense outputs.
    """
    z = np.asarray(z, float)
    lam0, t1, Pi, t_f = z[:3], float(z[3]), float(z[4]), float(z[5])
    if not np.all(np.isfinite(z)):
        return _fail(f"invalid unknowns {z.tolist()}")
    if not (problem.t0_s < t1 < t_f):
        return _fail(f"t1 = {t1:.6g} s is not inside (t0 = {problem.t0_s:.6g} s, t_f = {t_f:.6g} s)")
    last = problem.segments()[-1]
    if not t_f < last.t_start_s + last.m_start_slug / last.flow_slug_s:
        return _fail(f"t_f = {t_f:.6g} s is beyond the zero-mass time")
    if lam_scale is None:
        lam_scale = np.maximum(np.abs(lam0), 1e-300)
    atol = options.rtol * np.concatenate((np.asarray(options.state_scales, float), np.abs(lam_scale)))
    counter = RhsCounter(max_nfev=options.max_rhs_per_integration)
    x = np.concatenate((problem.y0, lam0))
    sols, pcs = [], []
    corner = None
    seg = None
    for seg, a, b, jump in _pieces(problem, t1, t_f):
        try:
            sol = solve_ivp(ham.canonical_rhs, (a, b), x, method="DOP853", rtol=options.rtol, atol=atol,
                            args=(seg, dyn, counter), dense_output=dense)
        except (ValueError, ZeroDivisionError, OverflowError, FloatingPointError, ham.RhsBudgetExceeded) as exc:
            return _fail(f"integration raised {exc!r} on stage {seg.stage}", counter.nfev)
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])) or not sol.y[1, -1] > 0:
            return _fail(f"DOP853 failed on stage {seg.stage} at t = {sol.t[-1]:.6g} s: {sol.message}",
                         counter.nfev)
        x = sol.y[:, -1].copy()
        sols.append(sol)
        pcs.append((seg, a, b))
        if jump:
            y1, lm = x[:3].copy(), x[3:].copy()
            m1 = seg.mass_slug(t1)
            N, Ny = dynamic_pressure_constraint(y1, q_max_lbf_ft2, problem.data)
            lp = lm - Pi * Ny  # Eq. (C.4)
            am = ham.optimal_alpha(y1, lm, m1, seg.n_engines, dyn)
            ap = ham.optimal_alpha(y1, lp, m1, seg.n_engines, dyn, alpha_start_rad=am.alpha_rad)
            if not (am.converged and ap.converged):
                return _fail(f"alpha minimisation failed at t1 = {t1:.6g} s", counter.nfev)
            fm = ham.state_rates(y1, am.alpha_rad, m1, seg.n_engines, dyn)
            fp = ham.state_rates(y1, ap.alpha_rad, m1, seg.n_engines, dyn)
            Hm, Hp = float(lm @ fm), float(lp @ fp)
            c_H = (float(lm @ (fm - fp)) / Pi if Pi != 0.0 else 0.0) + float(Ny @ fp)
            corner = (y1, lm, lp, Ny, N, Hm, Hp, am.alpha_rad, ap.alpha_rad, float(Ny @ fm), float(Ny @ fp), c_H)
            x = np.concatenate((y1, lp))
    if corner is None:
        return _fail("t1 was not reached", counter.nfev)
    y, lam = x[:3], x[3:]
    m_f = seg.mass_slug(t_f)
    a = ham.optimal_alpha(y, lam, m_f, seg.n_engines, dyn)
    H_f = float(ham.hamiltonian(y, lam, a.alpha_rad, m_f, seg.n_engines, dyn))
    f_f = ham.state_rates(y, a.alpha_rad, m_f, seg.n_engines, dyn)
    dHdt = ham.hamiltonian_mass_derivative(y, lam, a.alpha_rad, m_f, seg.n_engines, dyn) * (-seg.flow_slug_s)
    ok = bool(a.converged) and counter.alpha_failures == 0
    msg = "ok" if ok else f"alpha minimisation failed ({counter.alpha_failures} right-hand-side calls)"
    return TouchExtremal(y, lam, H_f, dHdt, f_f, *corner, counter.nfev, ok, msg, sols, pcs)


# ----------------------------------------------------------------------
# Newton on the six conditions

def _residual(problem, e: TouchExtremal) -> np.ndarray:
    dy = e.y_f - problem.y_target
    return np.array([dy[0], dy[1], dy[2], e.H_f + 1.0, e.N, e.c_H])


def _scales(options: QLimitOptions) -> np.ndarray:
    s = options.shooting
    return np.array([*s.state_scales, 1.0, 1.0, 1.0])


def _converged(res, e: TouchExtremal, options: QLimitOptions) -> bool:
    s = options.shooting
    return (abs(res[0]) < s.tol_h_ft and abs(res[1]) < s.tol_V_ft_s and abs(math.degrees(res[2])) < s.tol_gamma_deg
            and abs(res[3]) < s.tol_H and abs(res[4]) < options.tol_q_lbf_ft2
            and abs(e.H_minus - e.H_plus) < options.tol_H_jump)


@dataclass
class _Outcome:
    z: np.ndarray
    ext: Optional[TouchExtremal]
    res: np.ndarray
    converged: bool
    iterations: int
    nfev: int
    message: str


def _newton(problem, z0, q_max, dyn, options: QLimitOptions, lam_scale, pi_scale) -> _Outcome:
    so = options.shooting
    z = np.asarray(z0, float).copy()
    sc = _scales(options)
    ext = integrate_touch(problem, z, q_max, dyn, so, lam_scale=lam_scale)
    nfev = ext.nfev
    if not ext.ok:
        return _Outcome(z, None, np.full(6, math.nan), False, 0, nfev, f"start: {ext.message}")
    res = _residual(problem, ext)
    F = res / sc
    # variable scales: costates, t1 (s), Pi, t_f (s)
    vs = np.array([*lam_scale, 1.0, pi_scale, 1.0])
    steps = np.array([so.fd_rel_step * lam_scale[0], so.fd_rel_step * lam_scale[1], so.fd_rel_step * lam_scale[2],
                      options.t1_fd_step_s, options.pi_fd_rel_step * pi_scale])
    for it in range(1, so.max_iter + 1):
        if _converged(res, ext, options):
            return _Outcome(z, ext, res, True, it - 1, nfev, "converged")
        J = np.empty((6, 6))
        for i in range(5):
            zp = z.copy()
            zp[i] += steps[i]
            e = integrate_touch(problem, zp, q_max, dyn, so, lam_scale=lam_scale)
            nfev += e.nfev
            if not e.ok:
                return _Outcome(z, ext, res, False, it, nfev, f"Jacobian column {i}: {e.message}")
            J[:, i] = (_residual(problem, e) / sc - F) / (steps[i] / vs[i])
        J[:, 5] = np.array([*ext.f_f, ext.dHdt_f, 0.0, 0.0]) / sc  # exact t_f column
        step, why = newton_direction(J, F)
        if step is None:
            return _Outcome(z, ext, res, False, it, nfev, why)
        scale = bounded_step_scale(step, 3, so.max_rel_step, ((3, options.max_t1_step_s), (5, MAX_T_F_STEP_S)))
        normF = np.linalg.norm(F)
        accepted = False
        for _ in range(12):
            z_new = z + scale * step * vs
            e = integrate_touch(problem, z_new, q_max, dyn, so, lam_scale=lam_scale)
            nfev += e.nfev
            if e.ok:
                r_new = _residual(problem, e)
                F_new = r_new / sc
                if np.linalg.norm(F_new) <= (1.0 - 1e-4 * scale) * normF or _converged(r_new, e, options):
                    accepted = True
                    break
            scale *= 0.5
        if not accepted:
            return _Outcome(z, ext, res, False, it, nfev, f"line search failed at iteration {it} (|F| = {normF:.3e})")
        z, ext, res, F = z_new, e, r_new, F_new
    if _converged(res, ext, options):
        return _Outcome(z, ext, res, True, so.max_iter, nfev, "converged")
    return _Outcome(z, ext, res, False, so.max_iter, nfev,
                    f"no convergence in {so.max_iter} iterations (|F| = {np.linalg.norm(F):.3e})")


# ----------------------------------------------------------------------
# Result

@dataclass
class QLimitResult:
    """The minimum-time optimum with q <= q_max touched at one point.

    Attributes
    ----------
    problem : ShootingProblem
    q_max_lbf_ft2 : float
        The requested limit.
    q_reached_lbf_ft2 : float
        The lowest limit the continuation solved (= q_max on success).
    lam0 : ndarray (3,)
        Costates at t0.
    t1_s, Pi, t_f_s, weight_f_lb : float
        Touch time (s), multiplier (s per lbf/ft^2), final time (s), final weight (lb).
    status : int
        0 converged (constraint active), 1 inactive (unconstrained optimum), 2 failed / infeasible.
    message : str
    iterations, nfev : int
    wall_time_s : float
    corner : dict
        At t1: y1, lam_minus, lam_plus, N_y, H_minus, H_plus, alpha_minus_deg, alpha_plus_deg,
        qdot_minus, qdot_plus (lbf/ft^2/s).
    residuals : dict
        dh_ft, dV_ft_s, dgamma_deg, dH, dq_lbf_ft2, dH_jump.
    path : list of dict
        Continuation record (q_max, converged, iterations, t1, Pi, t_f).
    t_s, states, costates, alpha_rad, H, q_lbf_ft2 : ndarray
        Samples (t1 appears on both sides).
    max_q_lbf_ft2, t_max_q_s : float
        Largest sampled q and its time.
    unconstrained : ShootingResult
        The unconstrained optimum the continuation started from.
    """

    problem: ShootingProblem
    q_max_lbf_ft2: float
    q_reached_lbf_ft2: float
    lam0: np.ndarray
    t1_s: float
    Pi: float
    t_f_s: float
    weight_f_lb: float
    status: int
    message: str
    iterations: int
    nfev: int
    wall_time_s: float
    corner: dict
    residuals: dict
    path: list
    t_s: np.ndarray
    states: np.ndarray
    costates: np.ndarray
    alpha_rad: np.ndarray
    H: np.ndarray
    q_lbf_ft2: np.ndarray
    max_q_lbf_ft2: float
    t_max_q_s: float
    unconstrained: Optional[ShootingResult] = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        return self.status in (STATUS_OK, STATUS_INACTIVE)

    def alpha(self, t_s):
        """The optimal alpha at ``t_s`` (linear interpolation of the samples; right side at t1), rad."""
        t = np.asarray(t_s, float)
        k = np.argsort(self.t_s, kind="stable")
        return np.interp(t, self.t_s[k], self.alpha_rad[k])

    def playback(self) -> ShootingResult:
        """This solution as a :class:`ShootingResult` for open-loop playback (the OpenLoop FMU).

        Each integration piece ([t0, t1], [t1, staging], [staging, t_f]; fewer if the limit is
        inactive) is one arc of the result's cubic splines, so alpha and the costates jump at t1
        and at staging and are smooth in between (``alpha_mean``, ``costates_at`` work as for the
        unconstrained optimum).
        """
        if self.status == STATUS_INACTIVE and self.unconstrained is not None:
            return self.unconstrained
        # _sample concatenates the pieces in time order; a new piece starts where t does not increase.
        piece = np.concatenate(([0], np.cumsum(np.diff(self.t_s) <= 0.0)))
        start = self.unconstrained.start if self.unconstrained is not None else None
        return ShootingResult(self.problem, np.asarray(self.lam0, float), float(self.t_f_s), float(self.weight_f_lb),
                              STATUS_OK if self.success else STATUS_FAILED, self.message, int(self.iterations),
                              int(self.nfev), dict(self.residuals), math.nan, float(self.wall_time_s), start,
                              list(self.path), np.asarray(self.t_s, float), piece.astype(int),
                              np.asarray(self.states, float), np.asarray(self.costates, float),
                              np.asarray(self.alpha_rad, float), np.asarray(self.H, float))


def _sample(problem, z, q_max, dyn, options: QLimitOptions, lam_scale):
    e = integrate_touch(problem, z, q_max, dyn, options.shooting, lam_scale=lam_scale, dense=True)
    ts, X, A, Hs = [], [], [], []
    for sol, (seg, a, b) in zip(e.solutions, e.pieces):
        t = np.linspace(a, b, options.n_samples_per_arc)
        x = sol.sol(t)
        x[:, 0], x[:, -1] = sol.y[:, 0], sol.y[:, -1]
        for k in range(t.size):
            y, lam = x[:3, k], x[3:, k]
            m = seg.mass_slug(t[k])
            al = ham.optimal_alpha(y, lam, m, seg.n_engines, dyn)
            A.append(al.alpha_rad)
            Hs.append(float(ham.hamiltonian(y, lam, al.alpha_rad, m, seg.n_engines, dyn)))
        ts.append(t)
        X.append(x.T)
    X = np.concatenate(X)
    t = np.concatenate(ts)
    q = np.asarray(model.dynamic_pressure_lbf_ft2(X[:, 0], X[:, 1], problem.data), float)
    return e, t, X, np.array(A), np.array(Hs), q


def _from_unconstrained(unc: ShootingResult, q_max, status, message, wall0, path) -> QLimitResult:
    q = np.asarray(model.dynamic_pressure_lbf_ft2(unc.states[:, 0], unc.states[:, 1], unc.problem.data), float)
    k = int(np.argmax(q)) if q.size else 0
    return QLimitResult(unc.problem, q_max, q_max, np.asarray(unc.lam0), math.nan, 0.0, unc.t_f_s, unc.weight_f_lb,
                        status, message, unc.iterations, unc.nfev, time.perf_counter() - wall0, {},
                        dict(unc.residuals), path, unc.t_s, unc.states, unc.costates, unc.alpha_rad, unc.H, q,
                        float(q[k]) if q.size else math.nan, float(unc.t_s[k]) if q.size else math.nan, unc)


def solve_q_limited(problem: ShootingProblem, q_max_lbf_ft2: float, options: QLimitOptions = QLimitOptions(),
                    unconstrained: Optional[ShootingResult] = None) -> QLimitResult:
    """The optimum with q <= ``q_max_lbf_ft2`` touched at one point; never raises on non-convergence.

    Parameters
    ----------
    problem : ShootingProblem
        The case.
    q_max_lbf_ft2 : float
        The limit, lbf/ft^2 (> 0).
    options : QLimitOptions
        Settings.
    unconstrained : ShootingResult, optional
        The unconstrained optimum of ``problem`` (solved if not given).

    Returns
    -------
    QLimitResult
        Status 0 (touch point), 1 (limit inactive: the unconstrained optimum), 2 (failed or
        infeasible: the message names the lowest limit reached).
    """
    wall0 = time.perf_counter()
    q_max = float(q_max_lbf_ft2)
    if not (math.isfinite(q_max) and q_max > 0.0):
        raise ValueError(f"q_max_lbf_ft2 = {q_max_lbf_ft2!r}: expected a finite number > 0")
    unc = unconstrained if unconstrained is not None else solve_shooting(problem, options=options.shooting)
    path: list = []
    if not unc.success:
        r = _from_unconstrained(unc, q_max, STATUS_FAILED, f"no unconstrained optimum to start from: {unc.message}",
                                wall0, path)
        return r
    q = np.asarray(model.dynamic_pressure_lbf_ft2(unc.states[:, 0], unc.states[:, 1], problem.data), float)
    k = int(np.argmax(q))
    q_peak, t_peak = float(q[k]), float(unc.t_s[k])
    if q_max >= q_peak:
        return _from_unconstrained(unc, q_max, STATUS_INACTIVE,
                                   f"limit inactive: the unconstrained optimum peaks at {q_peak:.6g} lbf/ft^2 "
                                   f"<= q_max = {q_max:.6g}", wall0, path)
    dyn = Dynamics(problem.data, 1.0)
    lam_scale = np.maximum(np.abs(np.asarray(unc.lam0, float)), 1e-12)
    # Pi scale: a costate jump of 10 % of lambda_V at the peak.
    pi_scale = 0.1 * abs(float(unc.costates[k, 1])) / max(2.0 * q_peak / float(unc.states[k, 1]), 1e-30)
    z_prev = np.array([*unc.lam0, t_peak, 0.0, unc.t_f_s])
    q_prev = q_peak
    z_old, q_old = None, None
    dq = options.q_step_lbf_ft2
    iters, nfev = unc.iterations, unc.nfev
    best = None
    while q_prev > q_max:
        q_new = max(q_max, q_prev - dq)
        if z_old is not None:
            pred = z_prev + (z_prev - z_old) * (q_new - q_prev) / (q_prev - q_old)
        else:
            pred = z_prev.copy()
            # first step: dq/dt(t1) = 0 stays, Pi starts from the linear estimate
            pred[4] = 0.0
        out = _newton(problem, pred, q_new, dyn, options, lam_scale, pi_scale)
        iters += out.iterations
        nfev += out.nfev
        path.append(dict(q_max_lbf_ft2=q_new, converged=out.converged, iterations=out.iterations,
                         t1_s=float(out.z[3]), Pi=float(out.z[4]), t_f_s=float(out.z[5]), message=out.message))
        if out.converged:
            z_old, q_old = z_prev, q_prev
            z_prev, q_prev = out.z, q_new
            best = out
            dq = min(2.0 * dq, 4.0 * options.q_step_lbf_ft2)
        else:
            dq *= 0.5
            if dq < options.q_step_min_lbf_ft2:
                break
    reached = q_prev
    if best is None or reached > q_max:
        msg = (f"infeasible or unreachable: the continuation in q_max stalled at {reached:.6g} lbf/ft^2 "
               f"(requested {q_max:.6g}): {path[-1]['message'] if path else ''}")
        z = z_prev
        st = STATUS_FAILED
        if best is None:
            r = _from_unconstrained(unc, q_max, STATUS_FAILED, msg, wall0, path)
            r.q_reached_lbf_ft2 = q_peak
            return r
    else:
        z, st, msg = best.z, STATUS_OK, "converged"
    e, t, X, A, Hs, qs = _sample(problem, z, reached, dyn, options, lam_scale)
    res = _residual(problem, e)
    kq = int(np.argmax(qs))
    corner = dict(t1_s=float(z[3]), y1=e.y1.tolist(), lam_minus=e.lam_minus.tolist(), lam_plus=e.lam_plus.tolist(),
                  N_y=e.N_y.tolist(), H_minus=e.H_minus, H_plus=e.H_plus,
                  alpha_minus_deg=math.degrees(e.alpha_minus_rad), alpha_plus_deg=math.degrees(e.alpha_plus_rad),
                  qdot_minus=e.qdot_minus, qdot_plus=e.qdot_plus)
    if st == STATUS_OK and qs[kq] > q_max * (1.0 + 1e-6):
        msg = (f"converged, but q = {qs[kq]:.6g} lbf/ft^2 at t = {t[kq]:.6g} s exceeds the limit away from "
               f"t1 = {z[3]:.6g} s (a second touch is needed)")
        st = STATUS_FAILED
    return QLimitResult(problem, q_max, reached, z[:3].copy(), float(z[3]), float(z[4]), float(z[5]),
                        problem.weight_at_lb(float(z[5])), st, msg, iters, nfev + e.nfev,
                        time.perf_counter() - wall0, corner,
                        dict(dh_ft=float(res[0]), dV_ft_s=float(res[1]), dgamma_deg=math.degrees(res[2]),
                             dH=float(res[3]), dq_lbf_ft2=float(res[4]), dH_jump=float(e.H_minus - e.H_plus)),
                        path, t, X[:, :3], X[:, 3:], A, Hs, qs, float(qs[kq]), float(t[kq]), unc)


def q_near_touch(result: QLimitResult, half_width_s: float = 1.0, n: int = 2001,
                 options: QLimitOptions = QLimitOptions()) -> dict:
    """q on a fine grid either side of t1 (dense re-integration): the micro-structure of the touch.

    The minimum principle with H continuous and Pi > 0 gives dq/dt(t1-) <= 0 <= dq/dt(t1+)
    (the alpha jump makes q dip at t1 itself), so q exceeds q_max very slightly just before
    and after t1 unless both rates vanish; this measures by how much.

    Returns
    -------
    dict
        max_q_lbf_ft2, t_max_q_s, excess_rel (max q / q_max - 1), qdot_minus, qdot_plus.
    """
    if result.status != STATUS_OK:
        return dict(max_q_lbf_ft2=result.max_q_lbf_ft2, t_max_q_s=result.t_max_q_s, excess_rel=math.nan,
                    qdot_minus=math.nan, qdot_plus=math.nan)
    p = result.problem
    z = np.array([*result.lam0, result.t1_s, result.Pi, result.t_f_s])
    lam_scale = np.maximum(np.abs(result.unconstrained.lam0), 1e-12)
    e = integrate_touch(p, z, result.q_reached_lbf_ft2, Dynamics(p.data, 1.0), options.shooting,
                        lam_scale=lam_scale, dense=True)
    best = (-math.inf, math.nan)
    for sol, (seg, a, b) in zip(e.solutions, e.pieces):
        lo, hi = max(a, result.t1_s - half_width_s), min(b, result.t1_s + half_width_s)
        if hi <= lo:
            continue
        t = np.linspace(lo, hi, n)
        x = sol.sol(t)
        q = np.asarray(model.dynamic_pressure_lbf_ft2(x[0], x[1], p.data), float)
        k = int(np.argmax(q))
        if q[k] > best[0]:
            best = (float(q[k]), float(t[k]))
    return dict(max_q_lbf_ft2=best[0], t_max_q_s=best[1], excess_rel=best[0] / result.q_max_lbf_ft2 - 1.0,
                qdot_minus=e.qdot_minus, qdot_plus=e.qdot_plus)
