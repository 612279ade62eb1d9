"""Aerodynamic pulse functions: constant forces per interval in the zeroth-order problem (chapter 6).

The zeroth-order problem of chapter 4 flies in a vacuum; its path departs far
from the optimum, and the first-order corrections are then not small. Chapter 6
adds to the zeroth-order dynamics constant aerodynamic forces, one set per
interval (a "pulse"), averaged along the vacuum zeroth-order path (Eq. 6.6, with
the averaging factor 1/(t_{i+1} - t_i) of ERRATA.md item 9):

    A_x^0 = 1/(t_{i+1} - t_i) int (-D cos g - L sin g) dtau,
    A_z^0 = 1/(t_{i+1} - t_i) int ( D sin g - L cos g) dtau          (local horizon, z down)

and re-solves the zeroth-order problem with them (Eqs. 6.10-6.11); the same
forces, with the opposite sign, move into the perturbation (Eq. 6.12). The
body-axes variant (section 6.3, Eqs. 6.14-6.21, ERRATA.md item 13) averages the
axial and normal components A_A, A_N instead; its zeroth-order control law then
depends on the pulses (Eq. 6.16).

This module holds the averaging
(:func:`average_pulses`) by Gauss-Legendre quadrature per interval (into a
:class:`fmus.guidance.pulse_schedule.PulseSchedule`, the one pulse-schedule type), and the
default interval layout (one pulse per remaining part of each stage). Pulses are
held fixed when the first-order term is differentiated with respect to the
initial state (ERRATA.md, "What the report leaves open").
"""
from __future__ import annotations

import math
import time
from dataclasses import replace as dc_replace
from typing import Callable, Sequence

import numpy as np

from fmus.guidance import bvp, kernels
from fmus.guidance.perturbation import aerodynamic_force_components
from fmus.guidance.pulse_schedule import FRAMES, PulseSchedule
from fmus.guidance.frames import cartesian_to_wind_state
from fmus.guidance.zeroth_order import ZerothOrderPath, angle_of_attack_rad, make_arcs, pitch_angle_rad
from fmus.vehicle.model import VehicleData, weight_lb

__all__ = ["FRAMES", "PulseSchedule", "WEIGHTINGS", "default_edges", "reference_rule", "gauss_legendre",
           "arc_nodes", "average_pulses", "to_bvp_pulses", "vacuum_path_sampler", "solve_with_pulses",
           "body_arcs", "solve_body_bvp", "solve_with_body_pulses"]


def default_edges(t0_s: float, t_f_s: float, data: VehicleData, pulses_per_stage: int = 1) -> tuple[float, ...]:
    """Interval edges: ``pulses_per_stage`` equal intervals over the rest of each stage, s.

    With the current time before staging: [t0, t_stage] and [t_stage, t_f] are each
    cut into ``pulses_per_stage`` equal parts; after staging only [t0, t_f] is.
    """
    if pulses_per_stage < 1:
        raise ValueError(f"pulses_per_stage = {pulses_per_stage!r}: expected >= 1")
    k = int(pulses_per_stage)
    ts = data.t_stage_s
    spans = [(t0_s, ts), (ts, t_f_s)] if t0_s < ts else [(t0_s, t_f_s)]
    edges: list[float] = [float(t0_s)]
    for a, b in spans:
        edges.extend(float(a + (b - a) * (j + 1) / k) for j in range(k))
    return tuple(edges)


def _reference_rule(n: int) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(int(n))
    x.setflags(write=False)
    w.setflags(write=False)
    return x, w


#: Gauss-Legendre rules on [-1, 1] of the orders the guidance uses, computed once at import
#: (``leggauss`` costs about 1 ms per call; read-only arrays, so no mutable module state).
_RULES = {n: _reference_rule(n) for n in (3, 4, 6, 8, 12, 16, 24, 32, 48)}


def reference_rule(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights of order ``n`` on [-1, 1] (read-only arrays)."""
    rule = _RULES.get(int(n))
    return rule if rule is not None else _reference_rule(n)


def gauss_legendre(a: float, b: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights of order ``n`` on [a, b]."""
    x, w = reference_rule(n)
    half = 0.5 * (b - a)
    return a + half * (x + 1.0), half * w


def arc_nodes(arcs, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes (s) and weights of order ``n`` on every arc of a path, concatenated.

    ``arcs``: objects with ``t_start_s`` and ``t_end_s`` (the arcs of a
    :class:`~fmus.guidance.zeroth_order.ZerothOrderPath`): the quadrature is split
    where the integrand is not smooth (staging, pulse edges).
    """
    return interval_nodes([arc.t_start_s for arc in arcs], [arc.t_end_s for arc in arcs], n)


def interval_nodes(starts_s, ends_s, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes (s) and weights of order ``n`` on every interval [starts_s[i], ends_s[i]],
    concatenated (:func:`gauss_legendre` on each, in one vectorised pass)."""
    x, w = reference_rule(n)
    a = np.asarray(starts_s, dtype=float)
    half = 0.5 * (np.asarray(ends_s, dtype=float) - a)
    return (a[:, None] + half[:, None] * (x + 1.0)[None, :]).ravel(), (half[:, None] * w[None, :]).ravel()


def tail_nodes(arcs, t_from_s, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One composite Gauss-Legendre rule for the tails [t_k, t_f] of a path from each time of ``t_from_s``.

    The breakpoints are the arcs' boundaries (``arcs``: objects with ``t_start_s`` and ``t_end_s``, the
    arcs of a :class:`~fmus.guidance.zeroth_order.ZerothOrderPath`) and the times ``t_from_s`` (inside the
    path), from the earliest of these on; each segment between two breakpoints gets ``n`` nodes. The tail
    from ``t_from_s[k]`` is the segments that start at or after it, so every tail shares the nodes (and the
    integrand evaluated there) with the tails that start before it, and none crosses an arc boundary.

    Returns
    -------
    t_s, weights : ndarray
        Nodes (s) and weights of every segment, in time order.
    segment_start_s : ndarray
        The start of each node's segment, s: the tail from t_k is ``segment_start_s >= t_k``.
    """
    t_from = np.asarray(t_from_s, dtype=float).ravel()
    bounds = np.unique(np.concatenate([[arc.t_start_s for arc in arcs], [arcs[-1].t_end_s], t_from]))
    bounds = bounds[bounds >= t_from.min()]
    t, w = interval_nodes(bounds[:-1], bounds[1:], n)
    return t, w, np.repeat(bounds[:-1], int(n))


#: Averaging weights: the report's time average (6.6), or averages of the accelerations
#: (force/m, weight 1/m), or the multiplier-weighted acceleration (lambda_u/m for A_x,
#: lambda_w/m for A_z: the pulse then cancels the first-order return P1 of each interval).
WEIGHTINGS = ("time", "inverse_mass", "multiplier")


def average_pulses(path: Callable[[np.ndarray], dict[str, np.ndarray]], t_edges_s: Sequence[float],
                   data: VehicleData, frame: str = "local", n_nodes: int = 48,
                   weighting: str = "time") -> PulseSchedule:
    """Average the full model's aerodynamic force along a path over each interval. Eq. (6.6).

    Parameters
    ----------
    path : callable
        ``path(t_s)`` for an array of times returns a dict with arrays ``h_ft``,
        ``V_ft_s``, ``gamma_rad``, ``alpha_rad`` (the zeroth-order path and control
        along which the forces are averaged, e.g. the vacuum path).
    t_edges_s : sequence of float
        Interval edges, s.
    data : VehicleData
        The full vehicle (density, S, aerodynamic coefficients).
    frame : str
        ``"local"``: A_x, A_z; ``"body"``: A_A, A_N.
    n_nodes : int
        Gauss-Legendre nodes per interval.
    weighting : str
        ``"time"`` (Eq. 6.6, the report's method), ``"inverse_mass"`` or
        ``"multiplier"`` (options beyond the report; need ``m_slug``, and for
        ``"multiplier"`` ``lambda_u``, ``lambda_w`` in the path dict; local frame only).

    Returns
    -------
    PulseSchedule
        The averaged forces, lbf (factor 1/(t_{i+1} - t_i), ERRATA.md item 9).
    """
    if frame not in FRAMES:
        raise ValueError(f"frame = {frame!r}: expected one of {FRAMES}")
    if weighting not in WEIGHTINGS:
        raise ValueError(f"weighting = {weighting!r}: expected one of {WEIGHTINGS}")
    if weighting == "multiplier" and frame != "local":
        raise ValueError("weighting = 'multiplier' is defined for local-horizon pulses only")
    k1, k2 = ("A_x_lbf", "A_z_lbf") if frame == "local" else ("A_A_lbf", "A_N_lbf")
    a1, a2 = [], []
    # Every node of every interval in one evaluation of the path and of the forces.
    spans = list(zip(t_edges_s[:-1], t_edges_s[1:]))
    rules = [gauss_legendre(a, b, n_nodes) for a, b in spans]
    n = len(rules[0][0])
    p_all = path(np.concatenate([t for t, _ in rules]))
    f_all = aerodynamic_force_components(p_all["h_ft"], p_all["V_ft_s"], p_all["gamma_rad"], p_all["alpha_rad"],
                                         data, frame=frame)
    for i, ((a, b), (t, w)) in enumerate(zip(spans, rules)):
        sl = slice(i * n, (i + 1) * n)
        f = {k1: f_all[k1][sl], k2: f_all[k2][sl]}
        if weighting == "time":
            a1.append(float(np.sum(w * f[k1]) / (b - a)))  # Eq. (6.6), ERRATA 9
            a2.append(float(np.sum(w * f[k2]) / (b - a)))
            continue
        p = {k: p_all[k][sl] for k in ("m_slug", "lambda_u", "lambda_w")}
        w1 = w / p["m_slug"]
        w2 = w1
        if weighting == "multiplier":
            w1, w2 = w1 * p["lambda_u"], w1 * p["lambda_w"]
        a1.append(float(np.sum(w1 * f[k1]) / np.sum(w1)))
        a2.append(float(np.sum(w2 * f[k2]) / np.sum(w2)))
    return PulseSchedule(frame, tuple(float(t) for t in t_edges_s), tuple(a1), tuple(a2))


# ----------------------------------------------------------------------
# The zeroth-order problem re-solved with the pulses (6.10)-(6.11)

def to_bvp_pulses(schedule: PulseSchedule) -> PulseSchedule:
    """The schedule as the closed-form arcs take it (local-horizon forces; the same object: one
    pulse-schedule type, :class:`fmus.guidance.pulse_schedule.PulseSchedule`)."""
    if schedule.frame != "local":
        raise ValueError(f"to_bvp_pulses: frame {schedule.frame!r}; the closed-form arcs take local-horizon "
                         "A_x, A_z only")
    return schedule


def vacuum_path_sampler(vacuum) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
    """``path(t)`` for :func:`average_pulses` from a vacuum :class:`fmus.guidance.bvp.BVPResult`:
    states and the zeroth-order alpha along the vacuum zeroth-order path."""
    zop = vacuum.path

    def path(t: np.ndarray) -> dict[str, np.ndarray]:
        # What the averages need, not all of ZerothOrderPath.evaluate (no H, no wind-axes multipliers);
        # the same functions, so the same values as evaluate.
        t = np.asarray(t, dtype=float)
        s = zop.states(t)
        V, gamma = cartesian_to_wind_state(s.u_ft_s, s.w_ft_s)
        lu = np.full_like(t, zop.c_u)
        lw = zop.lambda_w(t)
        alpha = angle_of_attack_rad(pitch_angle_rad(lu, lw), gamma)
        return {"h_ft": s.h_ft, "V_ft_s": V, "gamma_rad": gamma, "alpha_rad": alpha,
                "m_slug": zop.mass_slug(t), "lambda_u": lu, "lambda_w": lw}
    return path


def _average_along(sol, edges, data: VehicleData, frame: str, n_nodes: int, weighting: str = "time") -> PulseSchedule:
    """:func:`average_pulses` along the zeroth-order path of ``sol`` (:func:`vacuum_path_sampler`); with the
    time weighting (6.6) by the compiled kernel when available (:mod:`fmus.guidance.kernels`, the same
    averages to round-off), else (or if it gives a non-finite force) numpy."""
    if weighting == "time" and kernels.available():
        e = np.array(edges, dtype=float)
        t, wq = interval_nodes(e[:-1], e[1:], n_nodes)
        r = kernels.call(kernels.average_pulses_along, sol.path, e, t, wq, int(n_nodes), data, frame)
        if r is not None:
            a1, a2 = r[0].tolist(), r[1].tolist()
            if all(map(math.isfinite, a1)) and all(map(math.isfinite, a2)):
                return PulseSchedule(frame, tuple(e.tolist()), tuple(a1), tuple(a2))
    return average_pulses(vacuum_path_sampler(sol), edges, data, frame, n_nodes, weighting)


def solve_with_pulses(state, targets, data: VehicleData, vacuum, *, pulses_per_stage: int = 1,
                      n_nodes: int = 48, guess=None, tol=None, max_iter: int = 30, reaverage: int = 0,
                      relaxation: float = 1.0, weighting: str = "time"):
    """Average local-horizon pulses along the vacuum path (6.6) and re-solve the BVP with them (6.10)-(6.11).

    Parameters
    ----------
    state : fmus.guidance.bvp.BVPState
        Current state.
    targets : fmus.guidance.bvp.Targets
    data : VehicleData
    vacuum : fmus.guidance.bvp.BVPResult
        The converged vacuum solution from ``state``.
    pulses_per_stage : int
        Equal intervals over the remaining part of each stage.
    n_nodes : int
        Gauss-Legendre nodes per interval for the averages.
    guess : BVPResult or Unknowns, optional
        Warm start of the pulse problem (default: the vacuum solution).
    tol, max_iter
        Newton settings of :func:`fmus.guidance.bvp.solve`.
    reaverage : int
        Extra passes (an option beyond the report, section 6.2 discusses it): average
        the forces again along the last pulse path and re-solve, mixing old and new
        forces as ``(1 - relaxation) old + relaxation new``. 0: the report's method.
    relaxation : float
        Weight of the new averages in a re-averaging pass.
    weighting : str
        See :func:`average_pulses` (``"time"``: the report's Eq. 6.6).

    Returns
    -------
    (BVPResult, PulseSchedule)
        The pulse problem's solution and the forces it carries (to be removed
        from the perturbation, Eq. 6.12).
    """
    edges = default_edges(state.t0_s, vacuum.t_f_s, data, pulses_per_stage)
    schedule = _average_along(vacuum, edges, data, "local", n_nodes, weighting)
    kw = {} if tol is None else {"tol": tol}
    sol = bvp.solve(state, targets, data, guess=vacuum if guess is None else guess,
                    pulses=to_bvp_pulses(schedule), max_iter=max_iter, **kw)
    for _ in range(int(reaverage)):
        if not sol.converged:
            break
        new = _average_along(sol, edges, data, "local", n_nodes, weighting)
        r = float(relaxation)
        schedule = PulseSchedule("local", edges,
                                 tuple((1 - r) * a + r * b for a, b in zip(schedule.A1_lbf, new.A1_lbf)),
                                 tuple((1 - r) * a + r * b for a, b in zip(schedule.A2_lbf, new.A2_lbf)))
        sol = bvp.solve(state, targets, data, guess=sol, pulses=to_bvp_pulses(schedule), max_iter=max_iter, **kw)
    return sol, schedule


# ----------------------------------------------------------------------
# Body-axes pulses (section 6.3, Eqs. 6.14-6.21, ERRATA 13)
#
# With constant (A_A, A_N) in the body frame, thrust plus pulse is a fixed vector in the body,
# of magnitude T~ = sqrt((T + A_A)^2 + A_N^2) at the angle delta = atan(A_N/(T + A_A)) from the
# thrust axis. The zeroth-order problem is then the vacuum problem with the force T~ (mass flow
# still sigma T): the multipliers are unchanged, the effective force direction follows (4.25),
# the pitch is theta_p = theta_eff - delta (6.16), and the states are G0's arc with thrust T~
# and flow sigma T (6.17, whose T~/T factors are exactly that). G0's BVP builds its arcs from
# the stage thrust, so the body-axes BVP is solved here on G0's arcs and path partials.

def body_arcs(t0_s: float, m0_slug: float, t_f_s: float, data: VehicleData, schedule: PulseSchedule,
              stage=None):
    """Burn arcs with the effective force T~ of body-axes pulses (6.14)-(6.17), split at the pulse edges."""
    if schedule.frame != "body":
        raise ValueError(f"body_arcs: frame {schedule.frame!r}, expected 'body'")
    n = schedule.n_intervals
    edges = PulseSchedule("local", schedule.t_edges_s, (0.0,) * n, (0.0,) * n)  # the edges only
    arcs = make_arcs(t0_s, m0_slug, t_f_s, data, edges, stage)
    out = []
    for a in arcs:
        A_A, A_N = (float(v) for v in schedule.values(0.5 * (a.t_start_s + a.t_end_s)))
        T = a.thrust_lbf
        if not T + A_A > 0.0:
            raise ValueError(f"body_arcs: T + A_A = {T + A_A!r} lbf <= 0 on [{a.t_start_s}, {a.t_end_s}] s")
        out.append(dc_replace(a, thrust_lbf=math.hypot(T + A_A, A_N)))  # Eq. (6.17): T~
    return tuple(out)


def _body_residual(z, state, targets, data, schedule, jacobian=True):
    arcs = body_arcs(state.t0_s, state.m0_slug, float(z[3]), data, schedule, state.stage)
    path = ZerothOrderPath(arcs, state.u0_ft_s, state.w0_ft_s, state.h0_ft, float(z[0]), float(z[1]),
                           float(z[2]), data.g_s_ft_s2)
    u_f, w_f, h_f, _, du, dw, dh = path.terminal_floats()  # the state at t_f and its partials
    H_f = path.terminal_hamiltonian(w_f)  # Eq. (5.29) with T~
    r = np.array([h_f - targets.h_f_ft, u_f - targets.u_f_ft_s, w_f - targets.w_f_ft_s, H_f + 1.0])
    lh, cu = path.lambda_h, path.c_u
    last = path.arcs[-1]
    m_f = path.m_f_slug
    lw = path.c_w + lh * (path.t_f_s - path.t0_s)
    rho = math.hypot(cu, lw)
    dH_dlw = -last.thrust_lbf * lw / (rho * m_f) + data.g_s_ft_s2
    dH_dcu = -last.thrust_lbf * cu / (rho * m_f)
    udot, wdot, hdot, _ = path.terminal_rates()
    J = np.array([[dh[0], dh[1], dh[2], hdot],
                  [du[0], du[1], du[2], udot],
                  [dw[0], dw[1], dw[2], wdot],
                  [-w_f - lh * dw[0] + (path.t_f_s - path.t0_s) * dH_dlw,  # (5.32)
                   -lh * dw[1] + dH_dcu,  # (5.33)
                   -lh * dw[2] + dH_dlw,  # (5.34)
                   path.terminal_hamiltonian_rate()]])  # (5.35)
    return r, J, path


def solve_body_bvp(state, targets, data: VehicleData, schedule: PulseSchedule, guess, *,
                   max_iter: int = 30, tol=None):
    """Zeroth-order BVP with body-axes pulses: damped Newton on (lambda_h, C_u, C_w, t_f).

    Same residual, scaling and convergence test as :func:`fmus.guidance.bvp.solve`
    (G0's :class:`~fmus.guidance.bvp.Tolerances`), on :func:`body_arcs`. ``guess``: a
    :class:`~fmus.guidance.bvp.BVPResult` or :class:`~fmus.guidance.bvp.Unknowns`, or a list of
    them tried in order (the first converged solve is returned, else the last). Returns a
    :class:`fmus.guidance.bvp.BVPResult` (so ``sensitivity()`` and the first-order
    quadratures work on it); failures are a status.
    """
    if isinstance(guess, (list, tuple)):  # warm starts tried in order: the first that converges
        if not guess:
            raise ValueError("solve_body_bvp: empty list of warm starts")
        sol = None
        for g in guess:
            sol = solve_body_bvp(state, targets, data, schedule, g, max_iter=max_iter, tol=tol)
            if sol.converged:
                return sol
        return sol
    wall0 = time.perf_counter()
    tolv = (tol or bvp.Tolerances()).vector()
    g = guess.unknowns() if isinstance(guess, bvp.BVPResult) else guess
    z = g.at(state.t0_s).vector()
    if kernels.available() and schedule.frame == "body":  # the same Newton compiled (fmus.guidance.kernels_law)
        sol = _solve_body_compiled(state, targets, data, schedule, z, tol or bvp.Tolerances(), max_iter, wall0)
        if sol is not None:
            return sol
    nfev, it, msg, ok = 0, 0, "", False
    try:
        r, J, path = _body_residual(z, state, targets, data, schedule)
        nfev += 1
    except ValueError as exc:
        return bvp.BVPResult(*(math.nan,) * 6, status="failed", message=f"body-axes BVP: {exc}", iterations=0,
                             residual=np.full(4, math.nan), residual_norm=math.nan, nfev=nfev,
                             wall_time_s=time.perf_counter() - wall0, t0_s=state.t0_s, state=state)
    while True:
        if np.all(np.abs(r) < tolv):
            ok, msg = True, f"body-axes BVP converged in {it} iterations"
            break
        if it >= max_iter or not np.all(np.isfinite(r)):
            msg = f"body-axes BVP: no convergence in {it} iterations (residual {r})"
            break
        ttg = max(z[3] - state.t0_s, 1e-6)
        rho = math.hypot(z[1], z[2])
        d = np.array([rho / ttg, rho, rho, ttg])
        v_s = math.hypot(targets.u_f_ft_s - state.u0_ft_s, targets.w_f_ft_s - state.w0_ft_s) + 1.0
        wts = np.array([1.0 / (0.5 * v_s * ttg + 1.0), 1.0 / v_s, 1.0 / v_s, 1.0])
        dzeta = np.linalg.solve((wts[:, None] * J) * d[None, :], -wts * r)
        lam = min(1.0, 1.0 / max(np.max(np.abs(dzeta)), 1e-300))
        dz = d * dzeta
        if dz[3] < 0.0:
            lam = min(lam, 0.5 * ttg / -dz[3])
        phi0 = float(np.sum((wts * r) ** 2))
        it += 1
        for _ in range(30):
            try:
                rt, Jt, pt = _body_residual(z + lam * dz, state, targets, data, schedule)
                nfev += 1
                if np.all(np.isfinite(rt)) and (float(np.sum((wts * rt) ** 2)) <= (1 - 1e-4 * lam) * phi0
                                                or np.all(np.abs(rt) < tolv)):
                    break
            except ValueError:
                pass
            lam *= 0.5
        else:
            msg = f"body-axes BVP: line search failed at iteration {it}"
            break
        z, r, J, path = z + lam * dz, rt, Jt, pt
    m_f = path.m_f_slug
    return bvp.BVPResult(lambda_h=float(z[0]), c_u=float(z[1]), c_w=float(z[2]), t_f_s=float(z[3]),
                         m_f_slug=m_f, weight_f_lb=float(weight_lb(m_f, data)),
                         status="converged" if ok else "failed", message=msg, iterations=it,
                         residual=np.asarray(r, dtype=float),
                         residual_norm=float(np.max(np.abs(r) / tolv)), nfev=nfev,
                         wall_time_s=time.perf_counter() - wall0, t0_s=state.t0_s, path=path, jacobian=J,
                         state=state)


def _solve_body_compiled(state, targets, data: VehicleData, schedule: PulseSchedule, z, tol, max_iter: int,
                         wall0: float):
    """:func:`solve_body_bvp` from ``z`` by the compiled Newton (:func:`fmus.guidance.kernels_law.body_newton`):
    its converged result, else None (the numpy iteration then runs from the same start)."""
    from fmus.guidance import kernels_law

    ans = bvp._kernel_newton(kernels_law.body_newton, z, state, targets, data, tol, True, schedule, max_iter)
    if ans is None:
        return None
    z, r, J, path, it, nfev = ans
    m_f = path.m_f_slug
    r0, r1, r2, r3 = r.tolist()
    tv = tol.vector().tolist()
    return bvp._new_result(lambda_h=float(z[0]), c_u=float(z[1]), c_w=float(z[2]), t_f_s=float(z[3]), m_f_slug=m_f,
                           weight_f_lb=float(weight_lb(m_f, data)), status="converged",
                           message=f"body-axes BVP converged in {it} iterations", iterations=it, residual=r,
                           residual_norm=max(abs(r0) / tv[0], abs(r1) / tv[1], abs(r2) / tv[2], abs(r3) / tv[3]),
                           nfev=nfev, wall_time_s=time.perf_counter() - wall0, t0_s=state.t0_s, cold_start=False,
                           path=path, jacobian=J, state=state)


def solve_with_body_pulses(state, targets, data: VehicleData, vacuum, *, pulses_per_stage: int = 1,
                           n_nodes: int = 48, guess=None, tol=None, max_iter: int = 30):
    """Body-axes pulses averaged along the vacuum path (6.6 in the body frame), BVP re-solved (6.14-6.18).

    Returns (BVPResult, PulseSchedule) like :func:`solve_with_pulses`.
    """
    edges = default_edges(state.t0_s, vacuum.t_f_s, data, pulses_per_stage)
    schedule = _average_along(vacuum, edges, data, "body", n_nodes)
    sol = solve_body_bvp(state, targets, data, schedule, vacuum if guess is None else guess,
                         max_iter=max_iter, tol=tol)
    return sol, schedule
