"""Indirect shooting optimum of the 3-D launch over a rotating spherical Earth (CR-4568 ch. 9, App. A).

Minimum final time (= maximum final weight: the mass is a known function of
time, staging at a fixed time) on the 3-D model :mod:`fmus.vehicle.model3d`
from a given state at t0 to the orbit conditions

    psi(y_f) = (h - h_f, V_I - V_f, gamma_I - gamma_f, i - i_f) = 0

with V_I, gamma_I the **inertial** speed and flight-path angle (the orbit's:
V_f = 25,770 ft/s is the transfer orbit's perigee speed) and i the
inclination of the orbit plane, cos i = cos(lat) sin(chi_I)
(:func:`fmus.vehicle.model3d.orbit_quantities`).

Orbit plane: **inclination only; the ascending node is free.** The node is
set by the launch time within the launch window (the Earth turns under the
plane), which the report does not model; fixing it as well would make this
a launch-window problem. Equivalently the target is the inertial heading at
cut-off, chi_I,f = asin(cos i_f / cos lat_f), at whatever latitude the
optimum reaches (:func:`fmus.vehicle.model3d.launch_azimuth_rad`).

Necessary conditions (H = lambda . f, states y = (h, lat, V, gamma, chi);
the longitude is free and no rate depends on it, so lambda_lon = 0 and the
longitude is carried along only as an output):

* controls alpha, bank mu minimise H: the control-dependent part is
  lambda_V (T cos a - D)/m + F(a) (lambda_gamma cos mu + lambda_chi sin mu / cos gamma)/(m V),
  F = T sin a + L; so (cos mu, sin mu) = -(A, B)/rho with A = lambda_gamma,
  B = lambda_chi / cos gamma, rho = sqrt(A^2 + B^2) (for F > 0), and alpha
  minimises the 2-D Hamiltonian with lambda_gamma replaced by -rho: the
  2-D machinery (:func:`fmus.openloop.hamiltonian._optimal_alpha_core`,
  Newton from the vacuum law (4.8), H_alpha_alpha > 0) is reused;
* lambda_dot = -dH/dy (complex step through the model, one batched call);
* transversality: lambda(t_f) = nu^T psi_y (4 multipliers nu for 5 costates:
  one condition, written as n . (D lambda_f) / |n| = 0 with n the null vector
  of psi_y D, D the state scales, computed as the generalised cross product of
  the rows of psi_y D, so its sign is continuous) and H(t_f) = -1.

Unknowns: lambda(t0) (5) and t_f; conditions: psi (4), transversality (1),
H(t_f) = -1: six equations. Newton with a line search, forward-difference
Jacobian.

Start and continuation: the 2-D optimum (:func:`fmus.openloop.shooting.solve_shooting`)
embedded in 3-D: with no Earth rate the 3-D problem from any latitude and
heading to the inclination of the great circle through the launch point is
the 2-D problem in that plane (lambda_lat = lambda_chi = 0 by symmetry), so
the 2-D costates solve it exactly; a continuation in one parameter s moves
(Earth rate, initial heading, target inclination) linearly from that case
to the requested one (secant predictor, step halving).

Units: ft, s, slug, lb (weights), rad; costates s/ft, s/rad, s^2/ft, s/rad, s/rad.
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
from fmus.openloop.shooting import (MAX_T_F_STEP_S, STATUS_FAILED, STATUS_OK, ShootingProblem, ShootingResult,
                                    bounded_step_scale, newton_direction, solve_shooting)
from fmus.vehicle import model, model3d
from fmus.vehicle.model import VehicleData

_CS = 1e-30
#: Names of the costates, in order.
COSTATE_NAMES = ("lambda_h_s_ft", "lambda_lat_s_rad", "lambda_V_s2_ft", "lambda_gamma_s_rad", "lambda_chi_s_rad")


@dataclass(frozen=True)
class Problem3D:
    """One 3-D case: initial state at ``t0_s`` (Earth-relative), orbit targets, Earth rate, vehicle.

    Defaults: chapter 7's initial state (ERRATA 1) and targets, from 28.5 deg
    north (Cape Canaveral, 80.6 deg west), due east, into i = 28.5 deg, over
    the rotating Earth.
    """

    t0_s: float = 35.0
    h0_ft: float = 9406.0
    lat0_rad: float = math.radians(28.5)
    lon0_rad: float = math.radians(-80.6)
    V0_ft_s: float = 660.0
    gamma0_rad: float = math.radians(58.0)
    chi0_rad: float = math.radians(90.0)
    weight0_lb: float = 3021107.44
    h_f_ft: float = 486080.0
    V_f_ft_s: float = 25770.0  # inertial
    gamma_f_rad: float = 0.0  # inertial
    incl_f_rad: float = math.radians(28.5)
    omega_rad_s: float = model3d.EARTH_RATE_RAD_S
    data: VehicleData = field(default_factory=VehicleData)

    def replace(self, **changes) -> "Problem3D":
        """A copy with some fields changed."""
        return replace(self, **changes)

    @property
    def y0(self) -> np.ndarray:
        """(h ft, lat rad, V ft/s, gamma rad, chi rad) at t0."""
        return np.array([self.h0_ft, self.lat0_rad, self.V0_ft_s, self.gamma0_rad, self.chi0_rad])

    def segments(self) -> tuple[Segment, ...]:
        """Burn arcs from t0 (:func:`fmus.openloop.hamiltonian.burn_segments`)."""
        return ham.burn_segments(self.t0_s, self.weight0_lb, self.data)

    def weight_at_lb(self, t_s: float) -> float:
        """Weight at ``t_s`` on the burn, lb."""
        m0 = model.mass_from_weight_slug(self.weight0_lb, self.data)
        return float(model.weight_lb(model.mass_slug(t_s, self.t0_s, m0, self.data), self.data))

    def problem_2d(self) -> ShootingProblem:
        """The 2-D problem of the same initial state and (h, V, gamma) targets."""
        return ShootingProblem(t0_s=self.t0_s, h0_ft=self.h0_ft, V0_ft_s=self.V0_ft_s, gamma0_rad=self.gamma0_rad,
                               weight0_lb=self.weight0_lb, h_f_ft=self.h_f_ft, V_f_ft_s=self.V_f_ft_s,
                               gamma_f_rad=self.gamma_f_rad, data=self.data)

    def natural_inclination_rad(self) -> float:
        """Inclination of the great circle through the initial point with the initial heading, rad."""
        return float(model3d.inclination_rad(self.lat0_rad, self.chi0_rad))

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first impossible datum."""
        for name in ("t0_s", "h0_ft", "lat0_rad", "lon0_rad", "V0_ft_s", "gamma0_rad", "chi0_rad", "weight0_lb",
                     "h_f_ft", "V_f_ft_s", "gamma_f_rad", "incl_f_rad", "omega_rad_s"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name} = {v!r}: expected a finite number")
        if not abs(self.lat0_rad) < 0.5 * math.pi:
            raise ValueError(f"lat0_rad = {self.lat0_rad!r}: expected |lat| < pi/2")
        if not 0.0 < self.incl_f_rad < math.pi:
            raise ValueError(f"incl_f_rad = {self.incl_f_rad!r}: expected 0 < i < pi (an equatorial target "
                             "is degenerate in i; fly the 2-D problem)")
        for name in ("V0_ft_s", "weight0_lb", "V_f_ft_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} = {getattr(self, name)!r}: expected > 0")


@dataclass(frozen=True)
class Options3D:
    """Solver settings (as :class:`fmus.openloop.shooting.ShootingOptions`)."""

    rtol: float = 1e-11
    max_iter: int = 20
    fd_rel_step: float = 1e-7
    fd_t_f_step_s: float = 1e-5
    tol_h_ft: float = 1e-5
    tol_V_ft_s: float = 1e-7
    tol_gamma_deg: float = 1e-9
    tol_incl_deg: float = 1e-9
    tol_transversality: float = 1e-10
    tol_H: float = 1e-11
    ds_initial: float = 0.5
    ds_min: float = 1.0 / 64.0
    n_samples_per_stage: int = 801
    max_rhs_per_integration: int = 200_000
    min_altitude_ft: float = -50000.0
    #: Scales of (h ft, lat rad, V ft/s, gamma rad, chi rad): tolerances, transversality.
    state_scales: tuple[float, ...] = (1e3, 1e-4, 1e2, 1e-2, 1e-2)
    #: Scales of the residuals (ft, ft/s, rad, rad, transversality, H).
    residual_scales: tuple[float, ...] = (1e3, 1e2, 1e-2, 1e-2, 1.0, 1.0)
    max_rel_step: float = 4.0


# ----------------------------------------------------------------------
# Controls, canonical equations

def optimal_controls(y, lam, m_slug: float, n_engines: int, dyn: Dynamics):
    """(alpha rad, bank rad, AlphaSolution-like tuple) minimising H at (y, lambda).

    y = (h, lat, V, gamma, chi); lam the matching costates. The bank puts the
    lift and thrust normal force along -(lambda_gamma, lambda_chi / cos gamma);
    alpha from the 2-D Newton with lambda_gamma -> -rho (module docstring).
    """
    A = lam[3]
    B = lam[4] / math.cos(y[3])
    rho = math.hypot(A, B)
    a, Ha, Haa, it, ok, _ = ham._optimal_alpha_core((y[0], y[2], y[3]), (lam[0], lam[2], -rho), m_slug, n_engines,
                                                    dyn, exact_second=False)
    bank = math.atan2(-B, -A)
    return a, bank, (Ha, Haa, it, ok)


def _rates(y, lon, alpha, bank, m, n, data, omega):
    return model3d.equations_of_motion_3d(y[0], y[1], lon, y[2], y[3], y[4], m, alpha, bank, n, data, omega)


def state_rates(y, alpha, bank, m, n, data, omega) -> np.ndarray:
    """(dh, dlat, dV, dgamma, dchi)/dt and dlon/dt as a 6-vector (h, lat, V, gamma, chi, lon)."""
    hd, latd, lond, Vd, gd, cd, _ = _rates(y, 0.0, alpha, bank, m, n, data, omega)
    return np.array([hd, latd, Vd, gd, cd, lond])


def hamiltonian(y, lam, alpha, bank, m, n, data, omega) -> float:
    """H = lambda . f over (h, lat, V, gamma, chi)."""
    f = state_rates(y, alpha, bank, m, n, data, omega)
    return float(np.dot(lam, f[:5]))


def hamiltonian_gradient(y, lam, alpha, bank, m, n, data, omega) -> np.ndarray:
    """dH/dy at fixed controls and mass, by one batched complex-step call of the model."""
    Y = np.asarray(y, float)[:, None] + 1j * _CS * np.eye(5)
    hd, latd, _, Vd, gd, cd, _ = model3d.equations_of_motion_3d(Y[0], Y[1], 0.0, Y[2], Y[3], Y[4], m, alpha, bank,
                                                                 n, data, omega)
    H = lam[0] * hd + lam[1] * latd + lam[2] * Vd + lam[3] * gd + lam[4] * cd
    return np.imag(H) / _CS


def canonical_rhs(t_s, x, seg: Segment, data: VehicleData, omega: float, dyn: Dynamics,
                  counter: Optional[RhsCounter] = None) -> np.ndarray:
    """d/dt of x = (h, lat, V, gamma, chi, lon, lambda (5)) at the optimal controls."""
    y = x[0:5]
    lam = x[6:11]
    m = seg.mass_slug(t_s)
    a, b, (Ha, Haa, it, ok) = optimal_controls(y, lam, m, seg.n_engines, dyn)
    if counter is not None:
        counter.nfev += 1
        if counter.max_nfev is not None and counter.nfev > counter.max_nfev:
            raise ham.RhsBudgetExceeded(f"more than {counter.max_nfev} right-hand-side calls")
        if not ok:
            counter.alpha_failures += 1
    f = state_rates(y, a, b, m, seg.n_engines, data, omega)
    g = hamiltonian_gradient(y, lam, a, b, m, seg.n_engines, data, omega)
    return np.concatenate((f, -g))


# ----------------------------------------------------------------------
# Terminal conditions

def orbit_residual(problem: Problem3D, y) -> np.ndarray:
    """psi(y) = (h - h_f ft, V_I - V_f ft/s, gamma_I - gamma_f rad, i - i_f rad); complex-step safe."""
    V_I, g_I, incl = model3d.orbit_quantities(y[0], y[1], y[2], y[3], y[4], problem.data, problem.omega_rad_s)
    return np.array([y[0] - problem.h_f_ft, V_I - problem.V_f_ft_s, g_I - problem.gamma_f_rad,
                     incl - problem.incl_f_rad])


def orbit_jacobian(problem: Problem3D, y) -> np.ndarray:
    """d psi / d y (4 x 5), complex step."""
    J = np.empty((4, 5))
    for k in range(5):
        yy = np.asarray(y, complex).copy()
        yy[k] += 1j * _CS
        J[:, k] = np.imag(orbit_residual(problem, yy)) / _CS
    return J


def transversality_residual(problem: Problem3D, y_f, lam_f, scales) -> float:
    """n . (D lambda_f) / |n|, n the null vector of psi_y D (generalised cross product), s."""
    D = np.asarray(scales, float)
    M = orbit_jacobian(problem, y_f) * D
    n = np.array([(-1) ** k * np.linalg.det(np.delete(M, k, axis=1)) for k in range(5)])
    return float(n @ (D * lam_f) / np.linalg.norm(n))


@dataclass
class Extremal3D:
    """One integration of the canonical equations from t0 to t_f."""

    x_f: np.ndarray
    H_f: float
    nfev: int
    ok: bool
    message: str
    solutions: list = field(default_factory=list)
    segments: list = field(default_factory=list)


def integrate_extremal(problem: Problem3D, lam0, t_f_s: float, options: Options3D = Options3D(), *,
                       dense: bool = False, lam_scale=None) -> Extremal3D:
    """Integrate states and costates from t0 to ``t_f_s`` (DOP853, split at staging); never raises."""
    lam0 = np.asarray(lam0, float)
    if lam_scale is None:
        lam_scale = np.maximum(np.abs(lam0), 1e-12)
    atol = options.rtol * np.concatenate((options.state_scales, [1e-4], np.abs(lam_scale)))
    x = np.concatenate((problem.y0, [problem.lon0_rad], lam0))
    data, omega = problem.data, problem.omega_rad_s
    dyn = Dynamics(data, 1.0)
    counter = RhsCounter(max_nfev=options.max_rhs_per_integration)
    bad = Extremal3D(x, math.nan, 0, False, "")
    if not (math.isfinite(t_f_s) and t_f_s > problem.t0_s) or not np.all(np.isfinite(x)):
        bad.message = f"invalid unknowns: t_f = {t_f_s!r} s, lambda0 = {lam0.tolist()}"
        return bad
    last = problem.segments()[-1]
    if not t_f_s < last.t_start_s + last.m_start_slug / last.flow_slug_s:
        bad.message = f"t_f = {t_f_s:.6g} s is beyond the zero-mass time"
        return bad

    def ground(t, xx, *args):
        return xx[0] - options.min_altitude_ft
    ground.terminal = True
    sols, segs = [], []
    for seg in problem.segments():
        t_a, t_b = seg.t_start_s, min(seg.t_end_s, t_f_s)
        if t_b <= t_a:
            break
        try:
            sol = solve_ivp(canonical_rhs, (t_a, t_b), x, method="DOP853", rtol=options.rtol, atol=atol,
                            args=(seg, data, omega, dyn, counter), dense_output=dense, events=ground)
        except (ValueError, ZeroDivisionError, OverflowError, FloatingPointError, ham.RhsBudgetExceeded) as exc:
            bad.message, bad.nfev = f"integration raised {exc!r} on stage {seg.stage}", counter.nfev
            return bad
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            bad.message, bad.nfev = (f"integration failed on stage {seg.stage} at t = {sol.t[-1]:.6g} s: "
                                     f"{sol.message}"), counter.nfev
            return bad
        x = sol.y[:, -1].copy()
        sols.append(sol)
        segs.append(seg)
        if t_b >= t_f_s:
            break
    seg = segs[-1]
    m_f = seg.mass_slug(t_f_s)
    a, b, (_, _, _, ok_f) = optimal_controls(x[0:5], x[6:11], m_f, seg.n_engines, dyn)
    H_f = hamiltonian(x[0:5], x[6:11], a, b, m_f, seg.n_engines, data, omega)
    ok = ok_f and counter.alpha_failures == 0
    msg = "ok" if ok else f"alpha minimisation failed ({counter.alpha_failures} right-hand-side calls)"
    return Extremal3D(x, H_f, counter.nfev, ok, msg, sols, segs)


def shooting_residual(problem: Problem3D, ext: Extremal3D, options: Options3D) -> np.ndarray:
    """(psi (4), transversality, H(t_f) + 1): the six shooting conditions (unscaled)."""
    y_f, lam_f = ext.x_f[0:5], ext.x_f[6:11]
    return np.concatenate((orbit_residual(problem, y_f),
                           [transversality_residual(problem, y_f, lam_f, options.state_scales), ext.H_f + 1.0]))


def _converged(res, o: Options3D) -> bool:
    return (abs(res[0]) < o.tol_h_ft and abs(res[1]) < o.tol_V_ft_s and abs(math.degrees(res[2])) < o.tol_gamma_deg
            and abs(math.degrees(res[3])) < o.tol_incl_deg and abs(res[4]) < o.tol_transversality
            and abs(res[5]) < o.tol_H)


# ----------------------------------------------------------------------
# Newton, continuation

@dataclass
class _Outcome:
    lam0: np.ndarray
    t_f_s: float
    res: np.ndarray
    converged: bool
    iterations: int
    nfev: int
    message: str


def _newton(problem: Problem3D, lam0, t_f_s, options: Options3D, lam_scale) -> _Outcome:
    """Damped Newton on the 6 shooting conditions (forward-difference Jacobian); never raises."""
    sc = np.asarray(options.residual_scales, float)
    lam, tf = np.asarray(lam0, float).copy(), float(t_f_s)
    nfev = 0
    ext = integrate_extremal(problem, lam, tf, options, lam_scale=lam_scale)
    nfev += ext.nfev
    if not ext.ok:
        return _Outcome(lam, tf, np.full(6, math.nan), False, 0, nfev, f"start: {ext.message}")
    res = shooting_residual(problem, ext, options)
    F = res / sc
    for it in range(1, options.max_iter + 1):
        if _converged(res, options):
            return _Outcome(lam, tf, res, True, it - 1, nfev, "converged")
        J = np.empty((6, 6))
        for i in range(6):
            lp, tp = lam.copy(), tf
            if i < 5:
                d = options.fd_rel_step * lam_scale[i]
                lp[i] += d
                unit = d / lam_scale[i]
            else:
                tp += options.fd_t_f_step_s
                unit = options.fd_t_f_step_s
            e = integrate_extremal(problem, lp, tp, options, lam_scale=lam_scale)
            nfev += e.nfev
            if not e.ok:
                return _Outcome(lam, tf, res, False, it, nfev, f"Jacobian column {i}: {e.message}")
            J[:, i] = (shooting_residual(problem, e, options) / sc - F) / unit
        step, why = newton_direction(J, F)
        if step is None:
            return _Outcome(lam, tf, res, False, it, nfev, why)
        scale = bounded_step_scale(step, 5, options.max_rel_step, ((5, MAX_T_F_STEP_S),))
        normF = np.linalg.norm(F)
        accepted = False
        for _ in range(12):
            lam_new = lam + scale * step[:5] * lam_scale
            tf_new = tf + scale * step[5]
            e = integrate_extremal(problem, lam_new, tf_new, options, lam_scale=lam_scale)
            nfev += e.nfev
            if e.ok:
                r_new = shooting_residual(problem, e, options)
                if np.linalg.norm(r_new / sc) <= (1.0 - 1e-4 * scale) * normF or _converged(r_new, options):
                    accepted = True
                    break
            scale *= 0.5
        if not accepted:
            return _Outcome(lam, tf, res, False, it, nfev, f"line search failed at iteration {it} (|F| = {normF:.3e})")
        lam, tf, res = lam_new, tf_new, r_new
        F = res / sc
    ok = _converged(res, options)
    return _Outcome(lam, tf, res, ok, options.max_iter, nfev,
                    "converged" if ok else f"no convergence in {options.max_iter} iterations")


@dataclass
class Result3D:
    """The 3-D shooting optimum (or the last iterate, with status and message).

    Attributes
    ----------
    problem : Problem3D
    lam0 : ndarray (5,)
        Costates at t0 (h, lat, V, gamma, chi) = d t_f / d y0.
    t_f_s, weight_f_lb : float
        Optimal cut-off time (s) and final weight (lb).
    status : int
        0 converged, 2 failed.
    message : str
    iterations, nfev : int
        Newton iterations and right-hand-side calls (all continuation steps).
    residuals : dict
        dh_ft, dV_inertial_ft_s, dgamma_inertial_deg, dincl_deg, transversality, dH.
    wall_time_s : float
    path : list of dict
        Continuation record (s, omega, chi0_deg, incl_f_deg, iterations, converged, message).
    start : str
        Where the start came from.
    t_s, stage, states, costates, alpha_rad, bank_rad, H, H_alpha_alpha : ndarray
        Samples (states: h, lat, V, gamma, chi, lon) per arc (staging on both).
    """

    problem: Problem3D
    lam0: np.ndarray
    t_f_s: float
    weight_f_lb: float
    status: int
    message: str
    iterations: int
    nfev: int
    residuals: dict
    wall_time_s: float
    path: list = field(default_factory=list)
    start: str = ""
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stage: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    states: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))
    costates: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    alpha_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bank_rad: np.ndarray = field(default_factory=lambda: np.zeros(0))
    H: np.ndarray = field(default_factory=lambda: np.zeros(0))
    H_alpha_alpha: np.ndarray = field(default_factory=lambda: np.zeros(0))
    _splines: Optional[ArcSplines] = field(default=None, repr=False, compare=False)

    @property
    def success(self) -> bool:
        return self.status == STATUS_OK

    def terminal(self) -> dict:
        """Terminal orbit quantities of the sampled solution.

        h ft, inertial V ft/s and gamma deg, inclination deg, latitude,
        longitude and heading deg, Earth-relative V ft/s, and the ascending
        node: inertial (frame of :func:`fmus.vehicle.model3d.to_inertial_cartesian`
        aligned with the Earth-fixed frame at t0, ``t_ref_s = t0_s``) and the
        Earth-fixed longitude of the node at cut-off, deg.
        """
        y = self.states[-1]
        p = self.problem
        V_I, g_I, inc = model3d.orbit_quantities(y[0], y[1], y[2], y[3], y[4], p.data, p.omega_rad_s)
        yy = (y[0], y[1], y[5], y[2], y[3], y[4])
        node = float(model3d.ascending_node_rad(self.t_f_s, yy, p.data, p.omega_rad_s, t_ref_s=p.t0_s))
        return dict(h_ft=float(y[0]), V_inertial_ft_s=float(V_I), gamma_inertial_deg=math.degrees(float(g_I)),
                    inclination_deg=math.degrees(float(inc)), latitude_deg=math.degrees(y[1]),
                    longitude_deg=math.degrees(y[5]), heading_deg=math.degrees(y[4]), V_ft_s=float(y[2]),
                    ascending_node_inertial_deg=math.degrees(node),
                    ascending_node_earth_fixed_at_cutoff_deg=math.degrees(
                        node - p.omega_rad_s * (self.t_f_s - p.t0_s)))

    def _arcs(self) -> ArcSplines:
        if self._splines is None:
            self._splines = ArcSplines(self.t_s, self.stage, np.column_stack(
                (self.alpha_rad, self.bank_rad, self.states, self.costates)))
        return self._splines

    def _eval(self, t_s, col):
        return self._arcs().eval(t_s, col)

    def alpha(self, t_s):
        """Optimal angle of attack at ``t_s``, rad."""
        return self._eval(t_s, 0)

    def bank(self, t_s):
        """Optimal bank angle at ``t_s``, rad."""
        return self._eval(t_s, 1)

    def states_at(self, t_s):
        """(h, lat, V, gamma, chi, lon) at ``t_s``."""
        return self._eval(t_s, slice(2, 8))

    def costates_at(self, t_s):
        """(lambda_h, lambda_lat, lambda_V, lambda_gamma, lambda_chi) at ``t_s`` (s/ft, s/rad, s^2/ft, s/rad, s/rad)."""
        return self._eval(t_s, slice(8, 13))

    def _integral(self, t_a: float, t_b: float, col: int) -> float:
        return self._arcs().integral(t_a, t_b, col)

    def alpha_mean(self, t_a: float, t_b: float) -> float:
        """Mean optimal alpha over [t_a, t_b], rad (the open-loop command of a step)."""
        return float(self.alpha(t_a)) if t_b <= t_a else self._integral(t_a, t_b, 0) / (t_b - t_a)

    def bank_mean(self, t_a: float, t_b: float) -> float:
        """Mean optimal bank over [t_a, t_b], rad."""
        return float(self.bank(t_a)) if t_b <= t_a else self._integral(t_a, t_b, 1) / (t_b - t_a)


def _embedded_start(problem: Problem3D, two_d: Optional[ShootingResult]):
    """(lam0 3-D, t_f, source, 2-D result): the 2-D optimum in the plane of the initial heading."""
    if two_d is None:
        two_d = solve_shooting(problem.problem_2d(), sample=False)
    if not two_d.success:
        return None, math.nan, f"2-D start failed: {two_d.message}", two_d
    lh, lV, lg = (float(v) for v in two_d.lam0)
    return np.array([lh, 0.0, lV, lg, 0.0]), float(two_d.t_f_s), "2-D optimum embedded (lambda_lat = lambda_chi = 0)", two_d


def solve_shooting_3d(problem: Problem3D = Problem3D(), options: Options3D = Options3D(), *,
                      two_d: Optional[ShootingResult] = None, guess: Optional[tuple] = None,
                      sample: bool = True) -> Result3D:
    """Solve the 3-D minimum-time problem; never raises on non-convergence.

    Parameters
    ----------
    problem : Problem3D
    options : Options3D
    two_d : ShootingResult, optional
        The 2-D optimum of the same initial state and targets (solved if not given).
    guess : (lam0, t_f_s), optional
        A start for ``problem`` itself (e.g. a neighbouring solution); tried
        before the continuation from the 2-D embedding.
    sample : bool
        Sample the converged solution (for playback and plots).

    Returns
    -------
    Result3D
    """
    wall0 = time.perf_counter()
    try:
        problem.validate()
    except ValueError as exc:
        return Result3D(problem, np.full(5, math.nan), math.nan, math.nan, STATUS_FAILED, f"invalid problem: {exc}",
                        0, 0, {}, time.perf_counter() - wall0)
    path: list[dict] = []
    it_total = nf_total = 0
    out = None
    start = ""
    if guess is not None:
        lam0, tf0 = np.asarray(guess[0], float), float(guess[1])
        lam_scale = np.maximum(np.abs(lam0), 1e-6 * np.max(np.abs(lam0)))
        out = _newton(problem, lam0, tf0, options, lam_scale)
        it_total += out.iterations
        nf_total += out.nfev
        start = "given"
        path.append(dict(s=1.0, iterations=out.iterations, converged=out.converged, message=out.message))
    if out is None or not out.converged:
        lam0, tf0, start, _ = _embedded_start(problem, two_d)
        if lam0 is None:
            return Result3D(problem, np.full(5, math.nan), math.nan, math.nan, STATUS_FAILED, start, it_total,
                            nf_total, {}, time.perf_counter() - wall0, path)
        out, it, nf, cpath = _continuation(problem, lam0, tf0, options)
        it_total += it
        nf_total += nf
        path.extend(cpath)
    res = out.res
    residuals = dict(dh_ft=float(res[0]), dV_inertial_ft_s=float(res[1]), dgamma_inertial_deg=math.degrees(res[2]),
                     dincl_deg=math.degrees(res[3]), transversality=float(res[4]), dH=float(res[5]))
    result = Result3D(problem, out.lam0, out.t_f_s,
                      problem.weight_at_lb(out.t_f_s) if math.isfinite(out.t_f_s) else math.nan,
                      STATUS_OK if out.converged else STATUS_FAILED,
                      out.message if out.converged else f"3-D shooting failed: {out.message}",
                      it_total, nf_total, residuals, 0.0, path, start)
    if sample and out.converged:
        result.nfev += _sample(result, options)
    result.wall_time_s = time.perf_counter() - wall0
    return result


def _continuation(problem: Problem3D, lam0, tf0, options: Options3D):
    """s: 0 -> 1 from the embedded 2-D case (omega 0, natural inclination) to ``problem``."""
    chi_a = problem.chi0_rad
    p0 = (0.0, chi_a, problem.natural_inclination_rad())
    p1 = (problem.omega_rad_s, problem.chi0_rad, problem.incl_f_rad)

    def at(s):
        return problem.replace(omega_rad_s=p0[0] + s * (p1[0] - p0[0]), chi0_rad=p0[1] + s * (p1[1] - p0[1]),
                               incl_f_rad=p0[2] + s * (p1[2] - p0[2]))

    path = []
    it_total = nf_total = 0
    lam_scale = np.maximum(np.abs(lam0), 1e-6 * np.max(np.abs(lam0)))
    # lambda_lat and lambda_chi start at 0: scales from their neighbours (a radian of latitude is
    # r_e feet of altitude-like displacement; a radian of heading is like one of path angle).
    lam_scale[1] = max(lam_scale[1], 1e-3 * abs(lam0[0]) * problem.data.r_e_ft)
    lam_scale[4] = max(lam_scale[4], 1e-2 * abs(lam0[3]))
    out = _newton(at(0.0), lam0, tf0, options, lam_scale)
    it_total += out.iterations
    nf_total += out.nfev
    path.append(dict(s=0.0, iterations=out.iterations, converged=out.converged, message=out.message))
    if not out.converged:
        return out, it_total, nf_total, path
    z_prev = None
    z_cur = np.concatenate((out.lam0, [out.t_f_s]))
    s_cur, ds = 0.0, options.ds_initial
    last = out
    while s_cur < 1.0:
        s_new = min(1.0, s_cur + ds)
        pred = z_cur if z_prev is None else z_cur + (z_cur - z_prev[0]) * (s_new - s_cur) / (s_cur - z_prev[1])
        out = _newton(at(s_new), pred[:5], pred[5], options, lam_scale)
        it_total += out.iterations
        nf_total += out.nfev
        path.append(dict(s=s_new, iterations=out.iterations, converged=out.converged, message=out.message))
        if out.converged:
            z_prev = (z_cur, s_cur)
            z_cur = np.concatenate((out.lam0, [out.t_f_s]))
            s_cur = s_new
            last = out
            ds = min(2 * ds, 1.0)
        else:
            ds *= 0.5
            if ds < options.ds_min:
                last.converged = False
                last.message = f"continuation stalled at s = {s_cur:.6g} ({out.message})"
                return last, it_total, nf_total, path
    return out, it_total, nf_total, path


def _sample(result: Result3D, options: Options3D) -> int:
    """Fill the samples from a dense re-integration of the converged extremal."""
    p = result.problem
    ext = integrate_extremal(p, result.lam0, result.t_f_s, options, dense=True)
    dyn = Dynamics(p.data, 1.0)
    ts, st, X, A, Bk, Hs, Haa = [], [], [], [], [], [], []
    for sol, seg in zip(ext.solutions, ext.segments):
        t = np.linspace(sol.t[0], sol.t[-1], options.n_samples_per_stage)
        x = sol.sol(t)
        x[:, 0], x[:, -1] = sol.y[:, 0], sol.y[:, -1]
        for k in range(t.size):
            y, lam = x[0:5, k], x[6:11, k]
            m = seg.mass_slug(t[k])
            a, b, (_, haa, _, _) = optimal_controls(y, lam, m, seg.n_engines, dyn)
            A.append(a)
            Bk.append(b)
            Haa.append(haa)
            Hs.append(hamiltonian(y, lam, a, b, m, seg.n_engines, p.data, p.omega_rad_s))
        ts.append(t)
        st.append(np.full(t.size, seg.stage))
        X.append(x.T)
    Xc = np.concatenate(X)
    result.t_s = np.concatenate(ts)
    result.stage = np.concatenate(st)
    result.states = Xc[:, 0:6]
    result.costates = Xc[:, 6:11]
    result.alpha_rad = np.array(A)
    result.bank_rad = np.array(Bk)
    result.H = np.array(Hs)
    result.H_alpha_alpha = np.array(Haa)
    result._splines = None
    return ext.nfev


# ----------------------------------------------------------------------
# Re-fly: the optimum played back open loop through the RK4 plant

def fly_open_loop(result: Result3D, steps_per_stage: int = 400, substeps: int = 1) -> dict:
    """Fly the optimum's step-mean alpha and bank through :func:`fmus.vehicle.integrate3d.step`.

    The report's schedule: ``steps_per_stage`` equal steps from t0 to staging
    and from staging to the optimum's t_f (plus steps of the same length
    until the inertial-speed cut-off at V_f, at most 50), each holding the
    mean of the optimal alpha and bank over the step (as the OpenLoop FMU
    outputs them).

    Returns
    -------
    dict
        t_f_s, weight_f_lb and the terminal state at the cut-off (h_ft,
        V_inertial_ft_s, gamma_inertial_deg, inclination_deg, latitude_deg,
        longitude_deg, heading_deg) and its errors (dh_ft, dV_inertial_ft_s,
        dgamma_inertial_deg, dincl_deg); ``cutoff`` False if V_f was not
        reached.
    """
    from fmus.vehicle import integrate3d

    p = result.problem
    d = p.data
    m0 = model.mass_from_weight_slug(p.weight0_lb, d)
    s = integrate3d.initial_state(p.t0_s, p.h0_ft, p.lat0_rad, p.lon0_rad, p.V0_ft_s, p.gamma0_rad, p.chi0_rad,
                                  m0, d)
    ts = d.t_stage_s
    grid = list(np.linspace(p.t0_s, ts, steps_per_stage + 1)) if p.t0_s < ts else [p.t0_s]
    t_a = max(p.t0_s, ts)
    grid += list(np.linspace(t_a, result.t_f_s, steps_per_stage + 1)[1:])
    dt_last = grid[-1] - grid[-2]
    grid += [grid[-1] + dt_last * k for k in range(1, 51)]
    cut = None
    for a, b in zip(grid[:-1], grid[1:]):
        al, bk = result.alpha_mean(a, b), result.bank_mean(a, b)
        r = integrate3d.step(s, b - a, al, bk, d, omega_rad_s=p.omega_rad_s, substeps=substeps,
                             cutoff_velocity_ft_s=p.V_f_ft_s)
        s = r.state
        if r.cutoff_state is not None:
            cut = r.cutoff_state
            break
    if cut is None:
        return dict(cutoff=False, t_f_s=math.nan, weight_f_lb=math.nan)
    V_I, g_I, inc = model3d.orbit_quantities(cut.h_ft, cut.lat_rad, cut.V_ft_s, cut.gamma_rad, cut.chi_rad, d,
                                             p.omega_rad_s)
    return dict(cutoff=True, t_f_s=cut.t_s, weight_f_lb=float(model.weight_lb(cut.m_slug, d)), h_ft=cut.h_ft,
                V_inertial_ft_s=float(V_I), gamma_inertial_deg=math.degrees(float(g_I)),
                inclination_deg=math.degrees(float(inc)), latitude_deg=math.degrees(cut.lat_rad),
                longitude_deg=math.degrees(cut.lon_rad), heading_deg=math.degrees(cut.chi_rad),
                dh_ft=cut.h_ft - p.h_f_ft, dV_inertial_ft_s=float(V_I) - p.V_f_ft_s,
                dgamma_inertial_deg=math.degrees(float(g_I) - p.gamma_f_rad),
                dincl_deg=math.degrees(float(inc) - p.incl_f_rad))
