"""The 3-D zeroth-order boundary-value problem (Appendix A) to an orbit plane of given inclination.

Frame: the target-plane frame of :mod:`fmus.guidance.frames_3d` (equator = a
plane of inclination i and node Omega), flat and non-rotating (A.4)-(A.9),
state (X, Y, h, u, v, w) with X = 0 at the current time.

Terminal conditions at t_f (agreed with the shooting optimum, issue 14): altitude
h_f, inertial speed V_f and flight-path angle gamma_f, inclination i_f with the
ascending node **free** (the launch time within the window sets it). A plane of
the family is Omega; a point on the plane of node Omega + dOmega has, in the
frame of Omega, the cross-plane position and velocity
(Y, v) = -sin(i) dOmega (r_e cos(theta'), v.P1), v.P1 = -u sin(theta') - w cos(theta')
(n moves by dOmega z x n = dOmega sin(i) P1), so with s = -sin(i) dOmega the
terminal set in the frame of the current Omega is

    h_f = h_T, u_f = V_f cos(gamma_f), w_f = -V_f sin(gamma_f),
    Y_f = s r_e cos(theta'_f),  v_f = s (v_f.P1)          (s free)

and the free-node transversality condition (lambda_X = 0: X_f free)

    lambda_Y r_e cos(theta'_f) + lambda_v(t_f) (v_f.P1) = 0.

Unknowns z = (lambda_Y, lambda_h, C_u, C_v, C_w, t_f, s), equations
(h, Y, u, v, w, H_f + 1, transversality): seven, the report's "seven unknown
constants" with lambda_X = 0 and s in place of the fixed terminal X, Y of its
point-in-space problem. The guidance moves the frame's node by -s/sin(i) after
each solve, so s -> 0 along a flight. At i = 0 (the equator) the family is one
plane and s is dropped (six unknowns): the 2-D problem of chapter 4 is then
the exact special case (lambda_Y = C_v = 0 for a state in the plane).

Newton: residual evaluated with the stable arcs (:class:`ZerothOrderPath3D`),
Jacobian by complex step through the report's own formulas (A.34)-(A.39)
(:func:`report_path_final`; exact to round-off, checked against finite
differences in the tests); multiplier scale projected onto H_f = -1 after every
evaluation (the states and the transversality condition are homogeneous in the
multipliers); Armijo backtracking on the weighted residual. Cold start: the 2-D
problem of the in-plane part of the state (:func:`fmus.guidance.bvp.solve`),
then continuation in the out-of-plane part if Newton fails from it.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from fmus.guidance import bvp as bvp2
from fmus.guidance.zeroth_order_3d import (PulseSchedule3D, ZerothOrderPath3D, make_arcs_3d, path_from_unknowns,
                                           report_arc)
from fmus.vehicle.model import VehicleData, weight_lb

__all__ = ["Targets3D", "BVP3DState", "BVP3DResult", "solve_3d", "residual_3d"]

_CS = 1e-30


@dataclass(frozen=True)
class Targets3D:
    """h_f (ft), inertial V_f (ft/s), gamma_f (rad), inclination i (rad); node free."""

    h_f_ft: float = 486080.0
    V_f_ft_s: float = 25770.0
    gamma_f_rad: float = 0.0
    inclination_rad: float = 0.0

    def planar(self) -> bvp2.Targets:
        return bvp2.Targets(self.h_f_ft, self.V_f_ft_s, self.gamma_f_rad)


@dataclass(frozen=True)
class BVP3DState:
    """Current state in the target-plane frame: t0 (s), m0 (slug), theta' (rad), Y (ft), h (ft), (u, v, w) ft/s."""

    t0_s: float
    m0_slug: float
    theta_rad: float
    y_ft: float
    h_ft: float
    vel_ft_s: tuple
    stage: Optional[int] = None
    node_free: bool = True
    s_fixed: float = 0.0

    def problem(self) -> Optional[str]:
        vals = (self.t0_s, self.m0_slug, self.theta_rad, self.y_ft, self.h_ft, *self.vel_ft_s)
        if not all(math.isfinite(float(v)) for v in vals):
            return f"state {vals!r} is not finite"
        if not self.m0_slug > 0.0:
            return f"m0_slug = {self.m0_slug!r} must be > 0"
        return None


@dataclass(frozen=True)
class BVP3DResult:
    """Outcome of :func:`solve_3d`: z = (lambda_Y s/ft, lambda_h s/ft, C_u, C_v, C_w s^2/ft, t_f s, s), status etc."""

    z: np.ndarray
    status: str
    message: str
    iterations: int
    residual: np.ndarray
    residual_norm: float
    nfev: int
    wall_time_s: float
    state: BVP3DState
    m_f_slug: float = math.nan
    weight_f_lb: float = math.nan
    cold_start: bool = False
    path: Optional[ZerothOrderPath3D] = field(default=None, repr=False)
    jacobian: Optional[np.ndarray] = field(default=None, repr=False)
    targets: Optional[Targets3D] = None
    pulses: Optional[PulseSchedule3D] = field(default=None, repr=False)

    @property
    def converged(self) -> bool:
        return self.status == "converged"

    @property
    def t_f_s(self) -> float:
        return float(self.z[5])

    @property
    def t0_s(self) -> float:
        return self.state.t0_s

    @property
    def lambda_xyh(self) -> np.ndarray:
        return np.array([0.0, self.z[0], self.z[1]])

    @property
    def c0(self) -> np.ndarray:
        return np.asarray(self.z[2:5], dtype=float)

    def lam_vel(self, t_s: float) -> np.ndarray:
        """(lambda_u, lambda_v, lambda_w) at time t_s, s^2/ft (A.16)."""
        return self.c0 + (t_s - self.state.t0_s) * np.array([0.0, -self.z[0], self.z[1]])

    def moved(self, t0_s: float) -> np.ndarray:
        """z referred to another current time (C moved along lambda(t)); s reset to 0."""
        z = np.array(self.z, dtype=float)
        z[2:5] = self.lam_vel(t0_s)
        z[6] = 0.0
        return z


def _final_complex(z, st: BVP3DState, data: VehicleData, pulses):
    """(X, Y, h, u, v, w, m_f, last arc) at t_f by the report's formulas; complex-safe in every z."""
    tf_real = float(np.real(z[5]))
    arcs, forces = make_arcs_3d(st.t0_s, st.m0_slug, tf_real, data, pulses, st.stage)
    lx, ly, lh = 0.0, z[0], z[1]
    k = (0.0, -ly, lh)
    x, y, h = 0.0, st.y_ft, st.h_ft
    u, v, w = st.vel_ft_s
    m_end = None
    for j, (arc, f) in enumerate(zip(arcs, forces)):
        dt = arc.t_start_s - st.t0_s
        c = [z[2 + i] + k[i] * dt for i in range(3)]
        t_end = z[5] if j == len(arcs) - 1 else arc.t_end_s
        m_end = arc.m_start_slug - arc.mass_flow_slug_s * (t_end - arc.t_start_s)
        x, y, h, u, v, w = report_arc(m_end, m0=arc.m_start_slug, thrust=arc.thrust_lbf, flow=arc.mass_flow_slug_s,
                                      lambda_x=lx, lambda_y=ly, lambda_h=lh, c_u=c[0], c_v=c[1], c_w=c[2],
                                      x0=x, y0=y, h0=h, u0=u, v0=v, w0=w, g_s=data.g_s_ft_s2,
                                      a_x=f[0], a_y=f[1], a_z=f[2])
    return (x, y, h, u, v, w), m_end, arcs[-1], forces[-1]


def _equations(fin, m_f, last, force, z, st: BVP3DState, targets: Targets3D, data: VehicleData):
    """Residual vector (complex-safe) from the terminal state."""
    x, y, h, u, v, w = fin
    ly, lh = z[0], z[1]
    ttg = z[5] - st.t0_s
    lu_f, lv_f, lw_f = z[2], z[3] - ly * ttg, z[4] + lh * ttg
    norm = np.sqrt(lu_f * lu_f + lv_f * lv_f + lw_f * lw_f)
    H = (ly * v - lh * w - last.thrust_lbf * norm / m_f + (lu_f * force[0] + lv_f * force[1] + lw_f * force[2]) / m_f
         + lw_f * data.g_s_ft_s2)  # Eq. (A.10) at t_f
    u_t = targets.V_f_ft_s * math.cos(targets.gamma_f_rad)
    w_t = -targets.V_f_ft_s * math.sin(targets.gamma_f_rad)
    r = [h - targets.h_f_ft, None, u - u_t, None, w - w_t, H + 1.0]
    if st.node_free:
        th = st.theta_rad + x / data.r_e_ft
        a_y = data.r_e_ft * np.cos(th)
        a_v = -u * np.sin(th) - w * np.cos(th)
        s = z[6]
        r[1] = y - s * a_y
        r[3] = v - s * a_v
        r.append(ly * a_y + lv_f * a_v)
    else:  # node fixed: the plane moved by s_fixed (0: the frame's own plane)
        th = st.theta_rad + x / data.r_e_ft
        r[1] = y - st.s_fixed * data.r_e_ft * np.cos(th)
        r[3] = v - st.s_fixed * (-u * np.sin(th) - w * np.cos(th))
    return r


def residual_3d(z, st: BVP3DState, targets: Targets3D, data: VehicleData,
                pulses: Optional[PulseSchedule3D] = None, jacobian: bool = True):
    """Residual (h, Y, u, v, w, H_f + 1[, transversality]), its Jacobian (complex step) and the path.

    ``z``: (lambda_Y, lambda_h, C_u, C_v, C_w, t_f[, s]) with C at ``st.t0_s``.
    """
    z = np.asarray(z, dtype=float)
    n = 7 if st.node_free else 6
    path = path_from_unknowns(st.t0_s, st.m0_slug, (0.0, st.y_ft, st.h_ft), st.vel_ft_s, (0.0, z[0], z[1]),
                              z[2:5], z[5], data, pulses, st.stage)
    fs = path.final_state()
    fin = (*fs.r_ft, *fs.vel_ft_s)
    last, force = path.arcs[-1], path.forces[-1]
    zz = np.append(z[:6], z[6] if n == 7 else 0.0)
    r = np.array(_equations(fin, path.m_f_slug, last, force, zz, st, targets, data), dtype=float)
    if not jacobian:
        return r, None, path
    J = np.empty((n, n))
    for j in range(n):
        zc = zz.astype(complex)
        zc[j] += 1j * _CS
        fin_c, m_c, last_c, f_c = _final_complex(zc, st, data, pulses)
        J[:, j] = np.imag(np.array(_equations(fin_c, m_c, last_c, f_c, zc, st, targets, data))) / _CS
    return r, J, path


def _weights(st: BVP3DState, targets: Targets3D, ttg: float, n: int) -> np.ndarray:
    v_s = targets.V_f_ft_s + 1.0
    h_s = 0.5 * v_s * ttg + 1.0
    w = np.array([1 / h_s, 1 / h_s, 1 / v_s, 1 / v_s, 1 / v_s, 1.0, 1.0])
    return w[:n]


@dataclass(frozen=True)
class Tolerances3D:
    """|h_f|, |Y_f| (ft), |u, v, w| (ft/s), |H_f + 1| and |transversality| (s) below these."""

    pos_ft: float = 1e-6
    v_ft_s: float = 1e-8
    hamiltonian: float = 1e-11
    transversality: float = 1e-9

    def vector(self, n: int) -> np.ndarray:
        return np.array([self.pos_ft, self.pos_ft, self.v_ft_s, self.v_ft_s, self.v_ft_s, self.hamiltonian,
                         self.transversality])[:n]


def _newton(z0, st, targets, data, pulses, tol: Tolerances3D, max_iter, counters):
    n = 7 if st.node_free else 6
    tolv = tol.vector(n)

    def evaluate(z):
        r, J, path = residual_3d(z, st, targets, data, pulses)
        counters["nfev"] += 1
        H_unit = r[5] - 1.0
        if np.isfinite(H_unit) and H_unit < 0.0 and abs(r[5]) > 0.0:
            kappa = -1.0 / H_unit  # homogeneity: states and transversality do not change
            z = z.copy()
            z[:5] *= kappa
            r[5] = kappa * H_unit + 1.0
            if n == 7:
                r[6] *= kappa
            J[:, :5] /= kappa
            J[5, :] *= kappa
            if n == 7:
                J[6, :] *= kappa
        return z, r, J, path

    z = np.asarray(z0, dtype=float)[:n].copy()
    try:
        z, r, J, path = evaluate(z)
    except (ValueError, ZeroDivisionError, OverflowError, FloatingPointError) as exc:
        return z, None, None, None, False, f"initial guess unusable: {exc}", 0
    it = 0
    t_max = st.t0_s + 0.98 * _time_to_burnout(st, data)
    while True:
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(J))):
            return z, r, J, path, False, "non-finite residual or Jacobian", it
        if np.all(np.abs(r) < tolv):
            return z, r, J, path, True, f"converged in {it} iterations", it
        if it >= max_iter:
            return z, r, J, path, False, f"no convergence in {max_iter} iterations", it
        ttg = z[5] - st.t0_s
        w = _weights(st, targets, ttg, n)
        scale = np.maximum(np.abs(z), 1e-300)
        scale[5] = ttg
        if n == 7:
            scale[6] = 1e-3
        scale[0] = max(abs(z[0]), 1e-3 * abs(z[1]))
        scale[3] = max(abs(z[3]), 1e-2 * abs(z[2]))
        Js = (w[:, None] * J) * scale[None, :]
        try:
            step = scale * np.linalg.lstsq(Js, -w * r, rcond=None)[0]
        except np.linalg.LinAlgError:
            return z, r, J, path, False, "singular Jacobian", it
        it += 1
        lam = 1.0
        rel = np.max(np.abs(step[:5])) / max(np.linalg.norm(z[:5]), 1e-300)
        if rel > 0.3:
            lam = 0.3 / rel
        if step[5] < 0.0:
            lam = min(lam, 0.5 * ttg / -step[5])
        if step[5] > 0.0 and z[5] + lam * step[5] > t_max:
            lam = min(lam, 0.5 * (t_max - z[5]) / step[5])
        phi0 = 0.5 * float(np.sum((w * r) ** 2))
        for _ in range(30):
            try:
                zt, rt, Jt, pt = evaluate(z + lam * step)
                phit = 0.5 * float(np.sum((w * rt) ** 2))
                if np.all(np.isfinite(rt)) and (phit <= (1.0 - 1e-4 * lam) * phi0 or np.all(np.abs(rt) < tolv)):
                    break
            except (ValueError, ZeroDivisionError, OverflowError, FloatingPointError):
                pass
            lam *= 0.5
        else:
            return z, r, J, path, False, f"line search failed at iteration {it}", it
        z, r, J, path = zt, rt, Jt, pt


def _time_to_burnout(st: BVP3DState, data: VehicleData) -> float:
    """Time from t0 until the stage-2 mass is spent (the latest admissible t_f is 98 % of it), s."""
    ts = data.t_stage_s
    if st.t0_s < ts and (st.stage in (None, 1)):
        m2 = st.m0_slug - data.mass_flow_slug_s(1) * (ts - st.t0_s) - data.staging_drop_mass_slug
        return (ts - st.t0_s) + m2 / data.mass_flow_slug_s(2)
    return st.m0_slug / data.mass_flow_slug_s(2)


def _planar_guess(st: BVP3DState, targets: Targets3D, data: VehicleData) -> Optional[np.ndarray]:
    u, v, w = st.vel_ft_s
    V = math.sqrt(u * u + v * v + w * w)
    s2 = bvp2.BVPState(st.t0_s, st.h_ft, V, math.atan2(-w, math.hypot(u, v)), st.m0_slug, st.stage)
    sol = bvp2.solve(s2, targets.planar(), data)
    if not sol.converged:
        return None
    return np.array([0.0, sol.lambda_h, sol.c_u, 0.0, sol.c_w, sol.t_f_s, 0.0])


def solve_3d(st: BVP3DState, targets: Targets3D, data: VehicleData = VehicleData(), *, guess=None,
             pulses: Optional[PulseSchedule3D] = None, tol: Tolerances3D = Tolerances3D(),
             max_iter: int = 30) -> BVP3DResult:
    """Solve the 3-D zeroth-order BVP from ``st`` (never raises on failure: see ``status``).

    ``guess``: a previous :class:`BVP3DResult` or z vector (C at ``st.t0_s``), or a list of them.
    """
    wall0 = time.perf_counter()
    counters = {"nfev": 0}
    problem = st.problem()
    if problem is not None:
        return BVP3DResult(np.full(7, math.nan), "failed", f"invalid state: {problem}", 0, np.full(7, math.nan),
                           math.nan, 0, 0.0, st)
    guesses = [] if guess is None else list(guess) if isinstance(guess, (list, tuple)) else [guess]
    attempts = []
    for g in guesses:
        attempts.append((g.moved(st.t0_s) if isinstance(g, BVP3DResult) else np.asarray(g, float), False))
    messages = []
    iterations = 0
    best = None
    with np.errstate(all="ignore"):
        tried_cold = False
        i = 0
        while True:
            if i >= len(attempts):
                if tried_cold:
                    break
                tried_cold = True
                g = _planar_guess(st, targets, data)
                counters["nfev"] += 1
                if g is None:
                    messages.append("cold start: the planar problem has no solution")
                    break
                attempts.append((g, True))
                # continuation in the out-of-plane part of the state, used if the direct attempt fails
                attempts.append(("continuation", True))
                continue
            z0, cold = attempts[i]
            i += 1
            if isinstance(z0, str):
                z, r, J, path, ok, msg, it = _continuation(attempts[-2][0], st, targets, data, pulses, tol,
                                                            max_iter, counters)
            else:
                z, r, J, path, ok, msg, it = _newton(z0, st, targets, data, pulses, tol, max_iter, counters)
            iterations += it
            messages.append(("cold" if cold else "warm") + f" start: {msg}")
            if ok:
                return _result(st, data, z, r, J, path, "converged", "; ".join(messages), iterations, counters,
                               wall0, tol, cold, targets, pulses)
            if r is not None and np.all(np.isfinite(r)):
                n = len(r)
                if best is None or np.max(np.abs(r) / tol.vector(n)) < np.max(np.abs(best[1]) / tol.vector(n)):
                    best = (z, r, J, path, cold)
    if best is None:
        return BVP3DResult(np.full(7, math.nan), "failed", "; ".join(messages) or "no attempt", iterations,
                           np.full(7, math.nan), math.nan, counters["nfev"], time.perf_counter() - wall0, st)
    z, r, J, path, cold = best
    return _result(st, data, z, r, J, path, "failed", "; ".join(messages), iterations, counters, wall0, tol, cold,
                   targets, pulses)


def _continuation(z0, st, targets, data, pulses, tol, max_iter, counters, steps: int = 8):
    """Newton along the homotopy (Y, v) -> eps (Y, v), eps = 1/steps ... 1 from the planar guess."""
    z = np.asarray(z0, dtype=float)
    its = 0
    for k in range(1, steps + 1):
        eps = k / steps
        u, v, w = st.vel_ft_s
        sk = BVP3DState(st.t0_s, st.m0_slug, st.theta_rad, eps * st.y_ft, st.h_ft, (u, eps * v, w), st.stage,
                        st.node_free, st.s_fixed)
        z, r, J, path, ok, msg, it = _newton(z, sk, targets, data, pulses, tol, max_iter, counters)
        its += it
        if not ok:
            return z, r, J, path, False, f"continuation failed at eps = {eps:.3f}: {msg}", its
        if len(z) == 6:
            z = np.append(z, 0.0)
    return z, r, J, path, True, f"converged by continuation in {its} iterations", its


def _result(st, data, z, r, J, path, status, message, iterations, counters, wall0, tol, cold, targets=None,
            pulses=None) -> BVP3DResult:
    zz = np.append(np.asarray(z, dtype=float)[:6], z[6] if len(z) == 7 else 0.0)
    m_f = path.m_f_slug
    return BVP3DResult(zz, status, message, iterations, np.asarray(r, float),
                       float(np.max(np.abs(r) / tol.vector(len(r)))), counters["nfev"],
                       time.perf_counter() - wall0, st, m_f, float(weight_lb(m_f, data)), cold, path, J, targets,
                       pulses)
