"""Indirect shooting optimum of the full launch problem (report chapters 4.1, 7; ERRATA 1-5, 7, 17).

Minimum final time from (t0, h0, V0, gamma0, weight0) to (h_f, V_f, gamma_f)
on the full 2-D model of :mod:`fmus.vehicle.model` (see
:mod:`fmus.openloop.hamiltonian` for the Hamiltonian, the control and the
costate equations). Unknowns: lambda_h, lambda_V, lambda_gamma at t0 and
t_f; conditions: h, V, gamma at t_f and H(t_f) = -1. Costates are continuous
across staging (4.44); the states are integrated with DOP853 split at the
staging time. Newton with a line search; the Jacobian's costate columns are
forward differences of the shooting function, its t_f column is exact
(d y(t_f)/d t_f = f(t_f), d H(t_f)/d t_f = H_m dm/dt).

Start: the zeroth-order solution (the closed form of :mod:`fmus.guidance.bvp`;
its multipliers transformed to wind axes by (4.12)-(4.13)), else (if that
fails) a linear-tangent guess solved on the zeroth-order problem (s = 0) by
this code. If Newton from the start fails on the full problem, a
continuation f_s = f_vac + s (f_full - f_vac), s: 0 -> 1, is run.

Units: ft, s, slug, lb (weights), rad; costates s/ft, s^2/ft, s/rad.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np
from scipy.integrate import solve_ivp

from fmus.openloop import hamiltonian as ham
from fmus.openloop.arc_splines import ArcSplines
from fmus.openloop.hamiltonian import Dynamics, RhsCounter, Segment
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

#: Status codes (shared with the FMU's ``status`` output).
STATUS_OK = 0
STATUS_FAILED = 2


# ----------------------------------------------------------------------
# Problem, options, guesses

@dataclass(frozen=True)
class ShootingProblem:
    """One case: initial state at ``t0_s``, terminal targets, vehicle data.

    Defaults: chapter 7 with ERRATA 1 (h0 and V0 swapped back).
    """

    t0_s: float = 35.0
    h0_ft: float = 9406.0
    V0_ft_s: float = 660.0
    gamma0_rad: float = math.radians(58.0)
    weight0_lb: float = 3021107.44
    h_f_ft: float = 486080.0
    V_f_ft_s: float = 25770.0
    gamma_f_rad: float = 0.0
    data: VehicleData = field(default_factory=VehicleData)

    def replace(self, **changes) -> "ShootingProblem":
        """A copy with some fields changed."""
        return replace(self, **changes)

    @property
    def y0(self) -> np.ndarray:
        """(h0 ft, V0 ft/s, gamma0 rad)."""
        return np.array([self.h0_ft, self.V0_ft_s, self.gamma0_rad])

    @property
    def y_target(self) -> np.ndarray:
        """(h_f ft, V_f ft/s, gamma_f rad)."""
        return np.array([self.h_f_ft, self.V_f_ft_s, self.gamma_f_rad])

    def segments(self) -> tuple[Segment, ...]:
        """Burn arcs from t0 (see :func:`fmus.openloop.hamiltonian.burn_segments`)."""
        return ham.burn_segments(self.t0_s, self.weight0_lb, self.data)

    def weight_at_lb(self, t_s: float) -> float:
        """Weight at ``t_s`` on the burn, lb (model.mass_slug: staging drop at t_stage)."""
        m0 = model.mass_from_weight_slug(self.weight0_lb, self.data)
        return float(model.weight_lb(model.mass_slug(t_s, self.t0_s, m0, self.data), self.data))

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first impossible datum."""
        for name in ("t0_s", "h0_ft", "V0_ft_s", "gamma0_rad", "weight0_lb", "h_f_ft",
                     "V_f_ft_s", "gamma_f_rad"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name} = {v!r}: expected a finite number")
        for name in ("V0_ft_s", "weight0_lb", "V_f_ft_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} = {getattr(self, name)!r}: expected > 0")
        if not self.h_f_ft > self.h0_ft:
            raise ValueError(f"h_f_ft = {self.h_f_ft!r}: expected above h0_ft = {self.h0_ft!r}")
        for seg in self.segments():
            if not seg.m_start_slug > 0:
                raise ValueError(f"weight0_lb = {self.weight0_lb!r}: leaves no mass at the start of stage "
                                 f"{seg.stage} (t = {seg.t_start_s:.6g} s, after the staging drop)")


@dataclass(frozen=True)
class ShootingOptions:
    """Solver settings.

    Attributes
    ----------
    rtol : float
        DOP853 relative tolerance; absolute tolerances are ``rtol`` times
        ``state_scales`` / the costate scales.
    max_iter : int
        Newton iterations per solve (per continuation step).
    fd_rel_step : float
        Forward-difference step of the costate columns, relative to the
        costate scales.
    tol_h_ft, tol_V_ft_s, tol_gamma_deg, tol_H : float
        Convergence: all terminal residuals below these.
    continuation : bool
        Fall back to the s: 0 -> 1 continuation if the direct start fails.
    ds_initial, ds_min : float
        Continuation step in s: first try, smallest before giving up.
    n_samples_per_stage : int
        Samples of the converged solution per burn arc (for the interpolants).
    state_scales : tuple of float
        Scales of the terminal residuals (ft, ft/s, rad) in the Newton norm
        and of the states in the absolute tolerances.
    max_rel_step : float
        Largest Newton step of a costate relative to its scale (before the
        line search).
    jacobian : str
        ``"broyden"`` (default): forward differences at the start and whenever a step
        fails, Broyden updates in between; ``"fd"``: forward differences at every
        iteration (:func:`_newton`).
    loose_rtol : float or None
        The direct start first converges with this DOP853 tolerance and the convergence
        tolerances times ``loose_tol_factor`` (the iterations far from the optimum do not
        need rtol 1e-12), then Newton continues from there with ``rtol`` and the full
        tolerances: the answer meets the same tolerances. None: one phase at ``rtol``.
        Measured on the chapter 7 case: 15,500 right-hand sides instead of 47,200, the same
        t_f to 1e-13 s.
    coarse_rtol : float or None
        Before the loose phase, the direct start first converges with this DOP853 tolerance,
        the convergence tolerances times ``coarse_tol_factor`` and forward differences of
        ``coarse_fd_rel_step`` (larger than ``fd_rel_step``: the differences must stand above
        the coarse integration error); the loose phase then continues from there with that
        phase's Broyden matrix. The far iterations (the residual norm from 1.6e3 down to 1e-3 on
        the chapter 7 case) need no more; measured there: 7,400 right-hand sides before the
        sampling instead of 13,400, t_f the same to 1e-10 s. If the coarse phase does not
        converge, the loose phase starts from the guess as before. None: no coarse phase.
    max_rhs_per_integration : int
        An integration needing more right-hand-side calls fails (a runaway
        trajectory, e.g. diving into the dense atmosphere).
    min_altitude_ft : float
        An integration fails when h falls below this (no ground in the model;
        below it the density grows without bound).
    """

    rtol: float = 1e-12
    max_iter: int = 25
    fd_rel_step: float = 1e-7
    tol_h_ft: float = 1e-5
    tol_V_ft_s: float = 1e-7
    tol_gamma_deg: float = 1e-9
    tol_H: float = 1e-11
    continuation: bool = True
    ds_initial: float = 0.25
    ds_min: float = 1.0 / 64.0
    n_samples_per_stage: int = 801
    max_rhs_per_integration: int = 100_000
    min_altitude_ft: float = -50000.0
    state_scales: tuple[float, float, float] = (1e3, 1e2, 1e-2)
    max_rel_step: float = 4.0
    jacobian: str = "broyden"
    loose_rtol: Optional[float] = 1e-8
    loose_tol_factor: float = 1e3
    coarse_rtol: Optional[float] = 1e-4
    coarse_tol_factor: float = 1e6
    coarse_fd_rel_step: float = 1e-4


@dataclass(frozen=True)
class ShootingGuess:
    """Initial costates (s/ft, s^2/ft, s/rad) and final time (s), and where they came from."""

    lam0: tuple[float, float, float]
    t_f_s: float
    source: str = "given"


# ----------------------------------------------------------------------
# Integration of an extremal

@dataclass
class Extremal:
    """One integration of the canonical equations from t0 to t_f."""

    y_f: np.ndarray
    lam_f: np.ndarray
    H_f: float
    dHdt_f: float
    f_f: np.ndarray
    nfev: int
    alpha_failures: int
    ok: bool
    message: str
    solutions: list = field(default_factory=list)
    segments: list = field(default_factory=list)


def _atol(options: ShootingOptions, lam_scale) -> np.ndarray:
    return options.rtol * np.concatenate((np.asarray(options.state_scales, float),
                                          np.abs(np.asarray(lam_scale, float))))


def integrate_extremal(problem: ShootingProblem, lam0, t_f_s: float, dyn: Dynamics,
                       options: ShootingOptions = ShootingOptions(), *, dense: bool = False,
                       lam_scale=None) -> Extremal:
    """Integrate states and costates from t0 to ``t_f_s`` (DOP853, split at staging).

    Parameters
    ----------
    problem : ShootingProblem
        Initial state and vehicle.
    lam0 : array_like, shape (3,)
        Costates at t0 (s/ft, s^2/ft, s/rad).
    t_f_s : float
        Final time, s (after t0).
    dyn : Dynamics
        Model and homotopy parameter.
    options : ShootingOptions
        Tolerances.
    dense : bool
        Keep the solve_ivp dense outputs (for sampling).
    lam_scale : array_like, optional
        Costate magnitudes for the absolute tolerances (default |lam0|).

    Returns
    -------
    Extremal
        ``ok`` is False (with a message) if the integration failed, a state
        became non-finite or the speed non-positive; nothing raises.
    """
    lam0 = np.asarray(lam0, float)
    if lam_scale is None:
        lam_scale = np.maximum(np.abs(lam0), 1e-300)
    atol = _atol(options, lam_scale)
    x = np.concatenate((problem.y0, lam0))
    counter = RhsCounter(max_nfev=options.max_rhs_per_integration)
    sols, segs_used = [], []
    if not (math.isfinite(t_f_s) and t_f_s > problem.t0_s) or not np.all(np.isfinite(x)):
        return Extremal(x[:3], x[3:], math.nan, math.nan, np.full(3, math.nan), 0, 0, False,
                        f"invalid unknowns: t_f = {t_f_s!r} s, lambda0 = {lam0.tolist()}")
    last = problem.segments()[-1]
    t_empty = last.t_start_s + last.m_start_slug / last.flow_slug_s
    if not t_f_s < t_empty:
        return Extremal(x[:3], x[3:], math.nan, math.nan, np.full(3, math.nan), 0, 0, False,
                        f"t_f = {t_f_s:.6g} s is beyond the zero-mass time {t_empty:.6g} s")

    def ground(t, xx, *args):
        return xx[0] - options.min_altitude_ft
    ground.terminal = True
    seg = None
    for seg in problem.segments():
        t_a = seg.t_start_s
        t_b = min(seg.t_end_s, t_f_s)
        if t_b <= t_a:
            break
        try:
            sol = solve_ivp(ham.canonical_rhs, (t_a, t_b), x, method="DOP853", rtol=options.rtol,
                            atol=atol, args=(seg, dyn, counter), dense_output=dense, events=ground)
        except (ValueError, ZeroDivisionError, OverflowError, FloatingPointError,
                ham.RhsBudgetExceeded) as exc:
            return Extremal(x[:3], x[3:], math.nan, math.nan, np.full(3, math.nan), counter.nfev,
                            counter.alpha_failures, False, f"integration raised {exc!r} on stage {seg.stage}")
        if sol.status == 1:
            return Extremal(x[:3], x[3:], math.nan, math.nan, np.full(3, math.nan), counter.nfev,
                            counter.alpha_failures, False,
                            f"altitude fell below {options.min_altitude_ft} ft on stage {seg.stage} "
                            f"at t = {sol.t[-1]:.6g} s")
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            return Extremal(x[:3], x[3:], math.nan, math.nan, np.full(3, math.nan), counter.nfev,
                            counter.alpha_failures, False,
                            f"DOP853 failed on stage {seg.stage} at t = {sol.t[-1]:.6g} s: {sol.message}")
        x = sol.y[:, -1].copy()
        if not x[1] > 0:
            return Extremal(x[:3], x[3:], math.nan, math.nan, np.full(3, math.nan), counter.nfev,
                            counter.alpha_failures, False, f"speed became non-positive on stage {seg.stage}")
        sols.append(sol)
        segs_used.append(seg)
        if t_b >= t_f_s:
            break
    seg = segs_used[-1]
    y, lam = x[:3], x[3:]
    m_f = seg.mass_slug(t_f_s)
    a = ham.optimal_alpha(y, lam, m_f, seg.n_engines, dyn)
    H_f = float(ham.hamiltonian(y, lam, a.alpha_rad, m_f, seg.n_engines, dyn))
    f_f = ham.state_rates(y, a.alpha_rad, m_f, seg.n_engines, dyn)
    dHdt = ham.hamiltonian_mass_derivative(y, lam, a.alpha_rad, m_f, seg.n_engines, dyn) * (-seg.flow_slug_s)
    ok = bool(a.converged) and counter.alpha_failures == 0
    msg = "ok" if ok else (f"alpha minimisation failed at {counter.alpha_failures} right-hand-side calls"
                           if counter.alpha_failures else "alpha minimisation failed at t_f")
    return Extremal(y, lam, H_f, dHdt, f_f, counter.nfev, counter.alpha_failures, ok, msg, sols, segs_used)


# ----------------------------------------------------------------------
# Result

@dataclass
class ShootingResult:
    """The shooting optimum (or the last iterate, with status and message, if it failed).

    Attributes
    ----------
    problem : ShootingProblem
        The case.
    lam0 : ndarray, shape (3,)
        Costates at t0: (lambda_h s/ft, lambda_V s^2/ft, lambda_gamma s/rad)
        = d t_f / d (h0, V0, gamma0).
    t_f_s : float
        Optimal final (cut-off) time, s.
    weight_f_lb : float
        Final weight, lb.
    status : int
        0 converged, 2 failed.
    message : str
    iterations : int
        Newton iterations, all continuation steps included.
    nfev : int
        Right-hand-side evaluations of the canonical equations.
    residuals : dict
        Terminal residuals dh_ft, dV_ft_s, dgamma_deg, dH (= H(t_f) + 1).
    residual_norm : float
        Scaled 2-norm of the shooting function.
    wall_time_s : float
    start : ShootingGuess
        The start used.
    path : list of dict
        Continuation record: s, iterations, converged, residual_norm.
    t_s, stage, states, costates, alpha_rad, H, H_alpha, H_alpha_alpha : ndarray
        Samples of the solution, per arc (the staging instant appears on
        both arcs).
    """

    problem: ShootingProblem
    lam0: np.ndarray
    t_f_s: float
    weight_f_lb: float
    status: int
    message: str
    iterations: int
    nfev: int
    residuals: dict
    residual_norm: float
    wall_time_s: float
    start: ShootingGuess
    path: list = field(default_factory=list)
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stage: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    states: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    costates: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    alpha_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    H: np.ndarray = field(default_factory=lambda: np.zeros(0))
    H_alpha: np.ndarray = field(default_factory=lambda: np.zeros(0))
    H_alpha_alpha: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _splines: Optional[ArcSplines] = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return self.status == STATUS_OK

    @property
    def guess(self) -> ShootingGuess:
        """This solution as a start for a nearby case (warm start)."""
        return ShootingGuess(tuple(float(v) for v in self.lam0), float(self.t_f_s), "warm")

    # -- interpolants ---------------------------------------------------
    def _arcs(self) -> ArcSplines:
        if self._splines is None:
            self._splines = ArcSplines(self.t_s, self.stage,
                                       np.column_stack((self.states, self.costates, self.alpha_rad)))
        return self._splines

    def _eval(self, t_s, col):
        return self._arcs().eval(t_s, col)

    def alpha(self, t_s):
        """Optimal angle of attack at ``t_s`` (s), rad (held at its end values outside [t0, t_f])."""
        return self._eval(t_s, 6)

    def states_at(self, t_s):
        """(h ft, V ft/s, gamma rad) at ``t_s``."""
        return self._eval(t_s, slice(0, 3))

    def costates_at(self, t_s):
        """(lambda_h s/ft, lambda_V s^2/ft, lambda_gamma s/rad) at ``t_s``."""
        return self._eval(t_s, slice(3, 6))

    def alpha_integral(self, t_a: float, t_b: float) -> float:
        """Exact integral of the alpha interpolant over [t_a, t_b], rad s.

        Outside [t0, t_f] alpha is held at its end values; the arcs are
        integrated separately across staging.
        """
        if t_b < t_a:
            return -self.alpha_integral(t_b, t_a)
        return self._arcs().integral(t_a, t_b, 6)

    def alpha_mean(self, t_a: float, t_b: float) -> float:
        """Mean optimal alpha over [t_a, t_b], rad (alpha at t_a if the interval is empty)."""
        if t_b == t_a:
            return float(self.alpha(t_a))
        return self.alpha_integral(t_a, t_b) / (t_b - t_a)


# ----------------------------------------------------------------------
# Guesses

def cartesian_to_wind_costates(V_ft_s: float, gamma_rad: float, lam_u: float, lam_w: float):
    """(lambda_V, lambda_gamma) from (lambda_u, lambda_w), w positive down. Eqs. (4.12)-(4.13).

    Delegates to :func:`fmus.guidance.frames.cartesian_to_wind_multipliers`.
    """
    from fmus.guidance.frames import cartesian_to_wind_multipliers

    lam_V, lam_g = cartesian_to_wind_multipliers(lam_u, lam_w, V_ft_s, gamma_rad)
    return float(lam_V), float(lam_g)


def linear_tangent_guess(problem: ShootingProblem, pitch0_deg: float = 62.0,
                         pitch_f_deg: float = -8.0, t_f_s: float = 366.0) -> ShootingGuess:
    """A crude vacuum start: tan(theta_p) linear in time, Eqs. (4.25)-(4.28), to wind axes (4.12)-(4.13).

    lambda_u = -1, lambda_w = tan(theta_p0) + lambda_h (t - t0) with lambda_h
    from the final pitch; the scale is fixed later by H(t_f) = -1.
    """
    lam_u = -1.0
    C_w = math.tan(math.radians(pitch0_deg))
    lam_h = (math.tan(math.radians(pitch_f_deg)) - C_w) / (t_f_s - problem.t0_s)
    lam_V, lam_g = cartesian_to_wind_costates(problem.V0_ft_s, problem.gamma0_rad, lam_u, C_w)
    return ShootingGuess((lam_h, lam_V, lam_g), t_f_s, "linear tangent")


def zeroth_order_solution(problem: ShootingProblem):
    """The colleague's closed-form zeroth-order BVP solution (:func:`fmus.guidance.bvp.solve`) of the case.

    Returns
    -------
    fmus.guidance.bvp.BVPResult
        Its status says whether it converged (never raises for a bad case).
    """
    from fmus.guidance import bvp

    m0 = float(model.mass_from_weight_slug(problem.weight0_lb, problem.data))
    state = bvp.BVPState(problem.t0_s, problem.h0_ft, problem.V0_ft_s, problem.gamma0_rad, m0)
    targets = bvp.Targets(problem.h_f_ft, problem.V_f_ft_s, problem.gamma_f_rad)
    # One solve: the Python Newton (the compiled one would make this process import numba and load the
    # kernels, about 0.6-1 s of a 0.6 s cold start, to save about a millisecond).
    return bvp.solve(state, targets, problem.data, compiled=False)


def zeroth_order_guess(problem: ShootingProblem) -> tuple[Optional[ShootingGuess], str]:
    """The zeroth-order closed-form solution as a start: (guess or None, message).

    Its multipliers (lambda_h, C_u, C_w = lambda_w(t0)), minimum-time
    normalised, go to wind axes by (4.12)-(4.13) (w positive down, ERRATA 15).
    """
    try:
        r = zeroth_order_solution(problem)
    except Exception as exc:  # noqa: BLE001 (a colleague's module: any failure means "no start from it")
        return None, f"zeroth-order closed form raised {type(exc).__name__}: {exc}"
    if not r.converged:
        return None, f"zeroth-order closed form: {r.message}"
    lam_V, lam_g = cartesian_to_wind_costates(problem.V0_ft_s, problem.gamma0_rad, r.c_u, r.c_w)
    return ShootingGuess((float(r.lambda_h), lam_V, lam_g), float(r.t_f_s), "zeroth-order closed form"), r.message


def own_zeroth_order_start(problem: ShootingProblem, options: ShootingOptions = ShootingOptions()):
    """The zeroth-order problem (s = 0) solved by this shooting code from a linear-tangent guess.

    Independent of the closed form (a fallback when it fails, and its check).

    Returns
    -------
    (ShootingGuess or None, nfev, iterations, path)
    """
    lt = linear_tangent_guess(problem)
    dyn0 = Dynamics(problem.data, 0.0)
    lam0, nf = _normalise(problem, lt.lam0, lt.t_f_s, dyn0, options)
    scale = np.maximum(np.abs(lam0), 1e-12)
    out = _newton(problem, lam0, lt.t_f_s, dyn0, options, scale)
    path = [dict(s=0.0, iterations=out.iterations, converged=out.converged,
                 residual_norm=float(np.linalg.norm(_scaled(out.res, options))),
                 message=out.message, start=lt.source)]
    if not out.converged:
        return None, nf + out.nfev, out.iterations, path
    return (ShootingGuess(tuple(float(v) for v in out.lam0), out.t_f_s, "zeroth-order shooting (s = 0)"),
            nf + out.nfev, out.iterations, path)


# ----------------------------------------------------------------------
# Newton

def _terminal_residual(problem, ext: Extremal):
    dy = ext.y_f - problem.y_target
    return np.array([dy[0], dy[1], dy[2], ext.H_f + 1.0])


def _scaled(res, options: ShootingOptions):
    sc = np.array([*options.state_scales, 1.0])
    return res / sc


def _converged(res, options: ShootingOptions) -> bool:
    return (abs(res[0]) < options.tol_h_ft and abs(res[1]) < options.tol_V_ft_s
            and abs(math.degrees(res[2])) < options.tol_gamma_deg and abs(res[3]) < options.tol_H)


@dataclass
class _NewtonOutcome:
    lam0: np.ndarray
    t_f_s: float
    res: np.ndarray
    converged: bool
    iterations: int
    nfev: int
    message: str
    jacobian: Optional[np.ndarray] = None


def _fd_jacobian(problem, lam, tf, ext, F, dyn, options, lam_scale):
    """(J, nfev, message): forward differences in the costates, the exact t_f column."""
    J = np.empty((4, 4))
    nfev = 0
    for i in range(3):
        d = options.fd_rel_step * lam_scale[i]
        lp = lam.copy()
        lp[i] += d
        e = integrate_extremal(problem, lp, tf, dyn, options, lam_scale=lam_scale)
        nfev += e.nfev
        if not e.ok:
            return None, nfev, f"Jacobian column {i}: {e.message}"
        J[:, i] = (_scaled(_terminal_residual(problem, e), options) - F) / (d / lam_scale[i])
    J[:, 3] = _scaled(np.array([*ext.f_f, ext.dHdt_f]), options)
    return J, nfev, ""



#: Largest change of t_f in one damped Newton step of the shooting methods, s.
MAX_T_F_STEP_S = 20.0


def newton_direction(J: np.ndarray, F: np.ndarray):
    """The Newton step -J^-1 F of a shooting function, or (None, why) if J is singular or the step not finite."""
    try:
        step = -np.linalg.solve(J, F)
    except np.linalg.LinAlgError:
        return None, "singular shooting Jacobian"
    if not np.all(np.isfinite(step)):
        return None, "non-finite Newton step"
    return step, ""


def bounded_step_scale(step: np.ndarray, n_rel: int, max_rel_step: float, caps=()) -> float:
    """The damping factor of a Newton step of the shooting methods (before backtracking).

    The first ``n_rel`` components (costates relative to their scales) move by at most
    ``max_rel_step``; each ``(index, cap)`` of ``caps`` bounds ``|step[index]|`` (e.g. t_f, s),
    in that order.
    """
    scale = 1.0
    max_rel = np.max(np.abs(step[:n_rel]))
    if max_rel > max_rel_step:
        scale = max_rel_step / max_rel
    for i, cap in caps:
        if abs(step[i]) * scale > cap:
            scale = cap / abs(step[i])
    return scale


def _newton(problem: ShootingProblem, lam0, t_f_s: float, dyn: Dynamics, options: ShootingOptions,
            lam_scale, J0: Optional[np.ndarray] = None) -> _NewtonOutcome:
    """Damped Newton on the 4 shooting conditions; never raises.

    ``options.jacobian == "fd"``: forward-difference costate columns at every iteration (three
    extra integrations each). ``"broyden"`` (default): the same forward differences at the start,
    then Broyden's rank-one updates of the costate columns from the steps taken (no extra
    integration), the t_f column exact at every iterate; whenever a Broyden step is not accepted
    by the line search at full or half length, the forward differences are recomputed there and
    the step is retried (so the iteration never does worse than the "fd" one). The converged
    point satisfies the same tolerances either way.
    """
    lam = np.asarray(lam0, float).copy()
    tf = float(t_f_s)
    nfev = 0
    broyden = options.jacobian == "broyden"
    max_iter = options.max_iter
    ext = integrate_extremal(problem, lam, tf, dyn, options, lam_scale=lam_scale)
    nfev += ext.nfev
    if not ext.ok:
        return _NewtonOutcome(lam, tf, np.full(4, math.nan), False, 0, nfev,
                              f"start: {ext.message}")
    res = _terminal_residual(problem, ext)
    F = _scaled(res, options)
    J = None
    if broyden and J0 is not None:  # e.g. the loose phase's Broyden matrix; the t_f column exact here
        J = np.array(J0, dtype=float)
        J[:, 3] = _scaled(np.array([*ext.f_f, ext.dHdt_f]), options)
    fresh = False
    for it in range(1, max_iter + 1):
        if _converged(res, options):
            return _NewtonOutcome(lam, tf, res, True, it - 1, nfev, "converged", J)
        while True:
            if J is None:
                J, nf, msg = _fd_jacobian(problem, lam, tf, ext, F, dyn, options, lam_scale)
                nfev += nf
                if J is None:
                    return _NewtonOutcome(lam, tf, res, False, it, nfev, msg)
                fresh = True
            step, why = newton_direction(J, F)
            if step is None:
                if not fresh:
                    J = None
                    continue
                return _NewtonOutcome(lam, tf, res, False, it, nfev, why)
            # Keep t_f steps and relative costate steps bounded, then backtrack.
            scale = bounded_step_scale(step, 3, options.max_rel_step, ((3, MAX_T_F_STEP_S),))
            normF = np.linalg.norm(F)
            accepted = False
            for k in range(12 if fresh else 2):
                lam_new = lam + scale * step[:3] * lam_scale
                tf_new = tf + scale * step[3]
                e = integrate_extremal(problem, lam_new, tf_new, dyn, options, lam_scale=lam_scale)
                nfev += e.nfev
                if e.ok:
                    r_new = _terminal_residual(problem, e)
                    F_new = _scaled(r_new, options)
                    if np.linalg.norm(F_new) <= (1.0 - 1e-4 * scale) * normF or _converged(r_new, options):
                        accepted = True
                        break
                scale *= 0.5
            if accepted or fresh:
                break
            J = None  # a Broyden step the line search does not take: fresh differences, retry
        if not accepted:
            return _NewtonOutcome(lam, tf, res, False, it, nfev,
                                  f"line search failed at iteration {it} (|F| = {normF:.3e})")
        if broyden:
            dx = scale * step
            J = J + np.outer(F_new - F - J @ dx, dx) / float(dx @ dx)  # Broyden's (good) update
            J[:, 3] = _scaled(np.array([*e.f_f, e.dHdt_f]), options)  # exact t_f column
            fresh = False
        else:
            J = None
        lam, tf, ext, res, F = lam_new, tf_new, e, r_new, F_new
    if _converged(res, options):
        return _NewtonOutcome(lam, tf, res, True, max_iter, nfev, "converged")
    return _NewtonOutcome(lam, tf, res, False, max_iter, nfev,
                          f"no convergence in {max_iter} iterations (|F| = {np.linalg.norm(F):.3e})")


def _normalise(problem, lam0, t_f_s, dyn, options):
    """Scale lam0 so that H(t_f) = -1 (the trajectory does not change under a positive scale)."""
    ext = integrate_extremal(problem, lam0, t_f_s, dyn, options)
    if not ext.ok or not ext.H_f < 0:
        return np.asarray(lam0, float), ext.nfev
    return np.asarray(lam0, float) * (-1.0 / ext.H_f), ext.nfev


# ----------------------------------------------------------------------
# Public solver

def solve_shooting(problem: ShootingProblem = ShootingProblem(), guess: Optional[ShootingGuess] = None,
                   options: ShootingOptions = ShootingOptions(), *, s: float = 1.0,
                   sample: bool = True) -> ShootingResult:
    """Solve the minimum-time shooting problem; never raises on non-convergence.

    Parameters
    ----------
    problem : ShootingProblem
        The case.
    guess : ShootingGuess, optional
        Start (costates at t0 and t_f). Default: the zeroth-order solution
        (colleague's closed form if available, else the s = 0 shooting
        solution from a linear-tangent guess), followed by the continuation
        in s if the direct start fails.
    options : ShootingOptions
        Solver settings.
    s : float
        Homotopy parameter of the target problem (1: full model; 0: the
        zeroth-order problem).
    sample : bool
        Sample the converged solution (states, costates, alpha) for the
        interpolants.

    Returns
    -------
    ShootingResult
    """
    t_start = time.perf_counter()
    try:
        problem.validate()
    except ValueError as exc:
        return _failed(problem, guess, f"invalid problem: {exc}", 0, 0, t_start)
    total_iter, total_nfev = 0, 0
    path: list[dict] = []
    if guess is None:
        guess, nf, it, path0 = _default_start(problem, options)
        total_nfev += nf
        total_iter += it
        path.extend(path0)
        if guess is None:
            why = path[-1]["message"] if path else "no zeroth-order solution"
            return _failed(problem, None, f"no start: the zeroth-order problem (s = 0) did not converge: {why}",
                           total_iter, total_nfev, t_start, path)
    lam_scale = np.maximum(np.abs(np.asarray(guess.lam0, float)), 1e-12)
    # 1. direct start on the target problem (first with loose integration tolerances, see
    # ShootingOptions.loose_rtol, then to the full tolerances from there).
    lam_start, tf_start, source = guess.lam0, guess.t_f_s, guess.source
    pre = None
    if options.loose_rtol is not None and options.loose_rtol > options.rtol:
        lam_loose, tf_loose, J_loose, src_loose = guess.lam0, guess.t_f_s, None, guess.source
        if options.coarse_rtol is not None and options.coarse_rtol > options.loose_rtol:
            # 0. the far iterations with coarse integrations (ShootingOptions.coarse_rtol)
            k = options.coarse_tol_factor
            coarse = replace(options, rtol=options.coarse_rtol, fd_rel_step=options.coarse_fd_rel_step,
                             tol_h_ft=k * options.tol_h_ft, tol_V_ft_s=k * options.tol_V_ft_s,
                             tol_gamma_deg=k * options.tol_gamma_deg, tol_H=k * options.tol_H)
            c = _newton(problem, guess.lam0, guess.t_f_s, Dynamics(problem.data, s), coarse, lam_scale)
            total_iter += c.iterations
            total_nfev += c.nfev
            path.append(dict(s=s, iterations=c.iterations, converged=c.converged,
                             residual_norm=float(np.linalg.norm(_scaled(c.res, options))),
                             message=f"coarse phase (rtol {options.coarse_rtol:g}): {c.message}",
                             start=guess.source))
            if c.converged:
                lam_loose, tf_loose, J_loose = c.lam0, c.t_f_s, c.jacobian
                src_loose = f"{guess.source}, coarse phase"
        k = options.loose_tol_factor
        loose = replace(options, rtol=options.loose_rtol, tol_h_ft=k * options.tol_h_ft,
                        tol_V_ft_s=k * options.tol_V_ft_s, tol_gamma_deg=k * options.tol_gamma_deg,
                        tol_H=k * options.tol_H)
        pre = _newton(problem, lam_loose, tf_loose, Dynamics(problem.data, s), loose, lam_scale, J0=J_loose)
        if not pre.converged and J_loose is not None:  # the coarse phase led astray: the loose one from the guess
            total_iter += pre.iterations
            total_nfev += pre.nfev
            path.append(dict(s=s, iterations=pre.iterations, converged=pre.converged,
                             residual_norm=float(np.linalg.norm(_scaled(pre.res, options))),
                             message=f"loose phase (rtol {options.loose_rtol:g}): {pre.message}", start=src_loose))
            src_loose = guess.source
            pre = _newton(problem, guess.lam0, guess.t_f_s, Dynamics(problem.data, s), loose, lam_scale)
        total_iter += pre.iterations
        total_nfev += pre.nfev
        path.append(dict(s=s, iterations=pre.iterations, converged=pre.converged,
                         residual_norm=float(np.linalg.norm(_scaled(pre.res, options))),
                         message=f"loose phase (rtol {options.loose_rtol:g}): {pre.message}", start=src_loose))
        if pre.converged:
            lam_start, tf_start, source = pre.lam0, pre.t_f_s, f"{src_loose}, loose phase"
    out = _newton(problem, lam_start, tf_start, Dynamics(problem.data, s), options, lam_scale,
                  J0=pre.jacobian if lam_start is not guess.lam0 else None)
    total_iter += out.iterations
    total_nfev += out.nfev
    path.append(dict(s=s, iterations=out.iterations, converged=out.converged,
                     residual_norm=float(np.linalg.norm(_scaled(out.res, options))),
                     message=out.message, start=source))
    if not out.converged and lam_start is not guess.lam0:  # the loose phase led astray: the plain start
        out = _newton(problem, guess.lam0, guess.t_f_s, Dynamics(problem.data, s), options, lam_scale)
        total_iter += out.iterations
        total_nfev += out.nfev
        path.append(dict(s=s, iterations=out.iterations, converged=out.converged,
                         residual_norm=float(np.linalg.norm(_scaled(out.res, options))),
                         message=out.message, start=guess.source))
    if not out.converged and options.continuation and s > 0.0:
        # 2. continuation from the zeroth-order problem.
        out, it, nf, cpath = _continuation(problem, guess, options, s, lam_scale)
        total_iter += it
        total_nfev += nf
        path.extend(cpath)
    res = out.res
    status = STATUS_OK if out.converged else STATUS_FAILED
    msg = out.message if out.converged else f"shooting failed: {out.message}"
    result = ShootingResult(
        problem=problem, lam0=out.lam0, t_f_s=out.t_f_s,
        weight_f_lb=problem.weight_at_lb(out.t_f_s) if math.isfinite(out.t_f_s) else math.nan,
        status=status, message=msg, iterations=total_iter, nfev=total_nfev,
        residuals=_residual_dict(res), residual_norm=float(np.linalg.norm(_scaled(res, options))),
        wall_time_s=0.0, start=guess, path=path)
    if sample and out.converged:
        nf = _sample(result, Dynamics(problem.data, s), options, lam_scale)
        result.nfev += nf
    result.wall_time_s = time.perf_counter() - t_start
    return result


def _residual_dict(res) -> dict:
    return dict(dh_ft=float(res[0]), dV_ft_s=float(res[1]), dgamma_deg=float(math.degrees(res[2])),
                dH=float(res[3]))


def _failed(problem, guess, msg, it, nfev, t_start, path=None) -> ShootingResult:
    return ShootingResult(problem=problem, lam0=np.full(3, math.nan), t_f_s=math.nan,
                          weight_f_lb=math.nan, status=STATUS_FAILED, message=f"shooting failed: {msg}",
                          iterations=it,
                          nfev=nfev, residuals=_residual_dict(np.full(4, math.nan)),
                          residual_norm=math.nan, wall_time_s=time.perf_counter() - t_start,
                          start=guess if guess is not None else ShootingGuess((math.nan,) * 3, math.nan, "none"),
                          path=path or [])


def _default_start(problem: ShootingProblem, options: ShootingOptions):
    """The zeroth-order start: (guess or None, nfev, iterations, path).

    The closed form first; if it fails, this code's own s = 0 solution.
    """
    g, msg = zeroth_order_guess(problem)
    if g is not None:
        return g, 0, 0, [dict(s=0.0, iterations=0, converged=True, residual_norm=0.0, message=msg,
                              start="zeroth-order closed form")]
    g, nf, it, path = own_zeroth_order_start(problem, options)
    path.insert(0, dict(s=0.0, iterations=0, converged=False, residual_norm=math.nan, message=msg,
                        start="zeroth-order closed form"))
    return g, nf, it, path


def _continuation(problem, guess, options, s_target, lam_scale):
    """Natural-parameter continuation s: 0 -> s_target with secant predictor and step halving."""
    it_total, nf_total = 0, 0
    path = []
    z_prev = None
    s_cur = 0.0
    dyn0 = Dynamics(problem.data, 0.0)
    out = _newton(problem, guess.lam0, guess.t_f_s, dyn0, options, lam_scale)
    it_total += out.iterations
    nf_total += out.nfev
    path.append(dict(s=0.0, iterations=out.iterations, converged=out.converged,
                     residual_norm=float(np.linalg.norm(_scaled(out.res, options))),
                     message=out.message, start="continuation"))
    if not out.converged:
        return out, it_total, nf_total, path
    z_cur = np.concatenate((out.lam0, [out.t_f_s]))
    ds = options.ds_initial
    last_good = out
    while s_cur < s_target:
        s_new = min(s_target, s_cur + ds)
        if z_prev is not None:
            pred = z_cur + (z_cur - z_prev[0]) * (s_new - s_cur) / (s_cur - z_prev[1])
        else:
            pred = z_cur
        out = _newton(problem, pred[:3], pred[3], Dynamics(problem.data, s_new), options, lam_scale)
        it_total += out.iterations
        nf_total += out.nfev
        path.append(dict(s=s_new, iterations=out.iterations, converged=out.converged,
                         residual_norm=float(np.linalg.norm(_scaled(out.res, options))),
                         message=out.message, start="continuation"))
        if out.converged:
            z_prev = (z_cur, s_cur)
            z_cur = np.concatenate((out.lam0, [out.t_f_s]))
            s_cur = s_new
            last_good = out
            ds = min(2 * ds, 1.0)
        else:
            ds *= 0.5
            if ds < options.ds_min:
                last_good.message = (f"continuation stalled at s = {s_cur:.6g} "
                                     f"(step {ds * 2:.3g} failed: {out.message})")
                last_good.converged = False
                return last_good, it_total, nf_total, path
    return out, it_total, nf_total, path


def _sample(result: ShootingResult, dyn: Dynamics, options: ShootingOptions, lam_scale) -> int:
    """Fill the result's samples from a dense re-integration of the converged extremal."""
    problem = result.problem
    ext = integrate_extremal(problem, result.lam0, result.t_f_s, dyn, options, dense=True,
                             lam_scale=lam_scale)
    ts, st, X, A, Hs, Ha, Haa = [], [], [], [], [], [], []
    for sol, seg in zip(ext.solutions, ext.segments):
        t = np.linspace(sol.t[0], sol.t[-1], options.n_samples_per_stage)
        x = sol.sol(t)
        x[:, 0] = sol.y[:, 0]
        x[:, -1] = sol.y[:, -1]
        for k in range(t.size):
            y, lam = x[:3, k], x[3:, k]
            m = seg.mass_slug(t[k])
            a = ham.optimal_alpha(y, lam, m, seg.n_engines, dyn)
            A.append(a.alpha_rad)
            Ha.append(a.H_alpha)
            Haa.append(a.H_alpha_alpha)
            Hs.append(float(ham.hamiltonian(y, lam, a.alpha_rad, m, seg.n_engines, dyn)))
        ts.append(t)
        st.append(np.full(t.size, seg.stage))
        X.append(x.T)
    result.t_s = np.concatenate(ts)
    result.stage = np.concatenate(st)
    Xc = np.concatenate(X)
    result.states = Xc[:, :3]
    result.costates = Xc[:, 3:]
    result.alpha_rad = np.array(A)
    result.H = np.array(Hs)
    result.H_alpha = np.array(Ha)
    result.H_alpha_alpha = np.array(Haa)
    result._splines = None
    return ext.nfev
