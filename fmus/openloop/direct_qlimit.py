"""Direct (SLSQP) check of the q-limited optimum: q <= q_max as a path constraint on a fine grid.

The independent route to :mod:`fmus.openloop.constrained` (which assumes one
touch point and uses costates): the approach of :mod:`fmus.openloop.direct`
(alpha on equally spaced nodes per burn arc, piecewise linear in time; t_f
free; fixed-step RK4 of Eqs. (3.1)-(3.3); SLSQP minimises t_f subject to the
terminal equalities) plus the inequality

    q(h_k, V_k) <= q_max   at every RK4 step point k                       # Eq. (C.2) as a path constraint

No costates, no assumption about how the optimum meets the limit: the
solution shows whether it touches it at one point or rides it along an arc
(:func:`active_set`). Gradients by complex step through the batched RK4
(every variable one column). The piecewise-linear control cannot jump at the
touch time (the indirect optimum's alpha jumps there), which costs it a
little time: more stage-1 intervals shrink that loss.

Units: ft, s, slug, lb, rad, lbf/ft^2.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fmus.openloop.direct import (arc_node_times, interp_nodes, minimise_final_time, sample_inside_arcs, simulate,
                                  split_scaled)
from fmus.openloop.shooting import STATUS_FAILED, STATUS_OK, ShootingProblem
from fmus.vehicle import model

__all__ = ["QDirectOptions", "QDirectResult", "simulate_with_q", "solve_direct_q_limited", "active_set"]

_CS = 1e-30


@dataclass(frozen=True)
class QDirectOptions:
    """Settings.

    Attributes
    ----------
    intervals : tuple of int
        Control intervals on stage 1 and stage 2.
    substeps : int
        RK4 steps per control interval (the q grid: every RK4 step point).
    maxiter : int
        SLSQP iterations.
    ftol : float
        SLSQP tolerance.
    alpha_scale_rad, t_f_scale_s : float
        Variable scalings.
    constraint_scales : tuple of float
        Terminal constraint scalings (ft, ft/s, rad).
    q_scale_lbf_ft2 : float
        Scaling of the path constraint.
    """

    intervals: tuple[int, int] = (40, 20)
    substeps: int = 6
    maxiter: int = 300
    ftol: float = 1e-13
    alpha_scale_rad: float = 0.1
    t_f_scale_s: float = 10.0
    constraint_scales: tuple[float, float, float] = (1e3, 1e2, 1e-2)
    q_scale_lbf_ft2: float = 100.0


@dataclass
class QDirectResult:
    """Outcome of :func:`solve_direct_q_limited`.

    Attributes
    ----------
    t_f_s, weight_f_lb : float
    node_times_s, alpha_nodes_rad : list of ndarray
        Per arc.
    grid_t_s, grid_q_lbf_ft2 : ndarray
        The RK4 step points and q there.
    max_q_lbf_ft2, t_max_q_s : float
    residuals : dict
        Terminal errors dh_ft, dV_ft_s, dgamma_deg.
    status : int
    message : str
    iterations, nfev, njev : int
    wall_time_s : float
    """

    t_f_s: float
    weight_f_lb: float
    node_times_s: list
    alpha_nodes_rad: list
    grid_t_s: np.ndarray
    grid_q_lbf_ft2: np.ndarray
    max_q_lbf_ft2: float
    t_max_q_s: float
    residuals: dict
    status: int
    message: str
    iterations: int
    nfev: int
    njev: int
    wall_time_s: float
    options: QDirectOptions = field(default_factory=QDirectOptions)

    def alpha(self, t_s):
        """The piecewise-linear control at ``t_s``, rad."""
        return interp_nodes(self.node_times_s, self.alpha_nodes_rad, t_s)


def simulate_with_q(problem: ShootingProblem, alpha_nodes: list, t_f_s, substeps: int):
    """RK4 with the piecewise-linear control: terminal (h, V, gamma), step times and q at every step point.

    :func:`fmus.openloop.direct.simulate` (batches of columns, complex-safe) recording
    q = rho V^2 / 2 (Eq. (C.1)) at the end of every RK4 step.

    Returns
    -------
    (h_f, V_f, gamma_f), t_grid (list of times), q_grid (list of arrays per point)
    """
    data = problem.data
    t_grid, q_grid = [], []

    def record(t, h, V, gamma):
        t_grid.append(t)
        q_grid.append(model.dynamic_pressure_lbf_ft2(h, V, data))

    y = simulate(problem, alpha_nodes, t_f_s, substeps, on_step=record)
    return y, t_grid, q_grid


class _Evaluator:
    def __init__(self, problem, options: QDirectOptions, n_nodes, t_f_ref, q_max, window):
        self.problem, self.options, self.n_nodes, self.t_f_ref = problem, options, n_nodes, t_f_ref
        self.q_max, self.window = q_max, window
        self.nvar = sum(n_nodes) + 1
        self._x = self._xj = None
        self.nfev = self.njev = 0

    def unpack(self, x):
        nodes, _ = split_scaled(x, self.n_nodes, self.options.alpha_scale_rad)
        return nodes, self.t_f_ref + x[-1] * self.options.t_f_scale_s

    def _all(self, x):
        nodes, tf = self.unpack(x)
        y, tg, qg = simulate_with_q(self.problem, nodes, tf, self.options.substeps)
        p, sc = self.problem, self.options.constraint_scales
        eq = [(y[0] - p.h_f_ft) / sc[0], (y[1] - p.V_f_ft_s) / sc[1], (y[2] - p.gamma_f_rad) / sc[2]]
        tg = np.array([float(np.real(np.atleast_1d(t))[0]) for t in tg])
        sel = self.window(tg)
        ineq = [(self.q_max - qg[k]) / self.options.q_scale_lbf_ft2 for k in np.flatnonzero(sel)]
        return eq, ineq, tg, qg

    def _value(self, x):
        if self._x is None or not np.array_equal(x, self._x):
            eq, ineq, tg, qg = self._all(np.asarray(x, float))
            self._eq = np.array([float(np.real(v)) for v in eq])
            self._ineq = np.array([float(np.real(v)) for v in ineq])
            self._tg, self._qg = tg, np.array([float(np.real(v)) for v in qg])
            self._x = np.array(x, float)
            self.nfev += 1

    def _jac(self, x):
        if self._xj is None or not np.array_equal(x, self._xj):
            x = np.asarray(x, float)
            X = x[:, None] + 1j * _CS * np.eye(self.nvar)
            eq, ineq, _, _ = self._all(X)
            self._Jeq = np.array([np.imag(v) / _CS for v in eq])
            self._Jin = np.array([np.imag(v) / _CS for v in ineq]).reshape(len(ineq), self.nvar)
            self._xj = x.copy()
            self.njev += 1

    def eq(self, x):
        self._value(x)
        return self._eq

    def ineq(self, x):
        self._value(x)
        return self._ineq

    def jeq(self, x):
        self._jac(x)
        return self._Jeq

    def jin(self, x):
        self._jac(x)
        return self._Jin


def solve_direct_q_limited(problem: ShootingProblem, q_max_lbf_ft2: float,
                           alpha_init: Callable[[np.ndarray], np.ndarray], t_f_init_s: float,
                           options: QDirectOptions = QDirectOptions(),
                           constrain_before_s: float = math.inf) -> QDirectResult:
    """Minimise t_f over the alpha nodes and t_f with q <= q_max at every RK4 step point (SLSQP).

    Parameters
    ----------
    problem : ShootingProblem
        The case.
    q_max_lbf_ft2 : float
        The limit, lbf/ft^2.
    alpha_init : callable
        Initial control (rad) as a function of time (s).
    t_f_init_s : float
        Initial final time, s.
    options : QDirectOptions
        Settings.
    constrain_before_s : float
        Impose the path constraint only at step points before this time (default: all; the
        limit can only bind in the dense atmosphere, so a finite value just saves work).

    Returns
    -------
    QDirectResult
        Never raises on non-convergence (status 2 with SLSQP's message).
    """
    t0 = time.perf_counter()
    segs = problem.segments()
    node_times = arc_node_times(segs, options.intervals, t_f_init_s)
    x0 = sample_inside_arcs(node_times, alpha_init, options.alpha_scale_rad)
    n_nodes = [len(nt) for nt in node_times]
    ev = _Evaluator(problem, options, n_nodes, t_f_init_s, float(q_max_lbf_ft2),
                    lambda tg: tg < constrain_before_s)
    x0 = np.concatenate(x0 + [np.zeros(1)])
    cons = [dict(type="eq", fun=ev.eq, jac=ev.jeq), dict(type="ineq", fun=ev.ineq, jac=ev.jin)]
    x, ok, msg, nit = minimise_final_time(x0, cons, options.maxiter, options.ftol)
    nodes, tf = ev.unpack(x)
    c = ev.eq(x)
    sc = options.constraint_scales
    residuals = dict(dh_ft=float(c[0] * sc[0]), dV_ft_s=float(c[1] * sc[1]), dgamma_deg=math.degrees(c[2] * sc[2]))
    final_times = arc_node_times(segs, options.intervals, tf)
    tg, qg = ev._tg, ev._qg
    k = int(np.argmax(qg))
    finite = all(math.isfinite(v) for v in residuals.values()) and math.isfinite(tf)
    return QDirectResult(float(tf), problem.weight_at_lb(float(tf)) if finite else math.nan, final_times,
                         [np.asarray(a, float) for a in nodes], tg, qg, float(qg[k]), float(tg[k]), residuals,
                         STATUS_OK if ok and finite else STATUS_FAILED, msg, nit, ev.nfev, ev.njev,
                         time.perf_counter() - t0, options)


def active_set(result: QDirectResult, q_max_lbf_ft2: float, rel_tol: float = 1e-6):
    """Grid points where the path constraint is active (q >= q_max (1 - rel_tol)): (times s, runs).

    ``runs`` is a list of (t_start, t_end, n_points) of consecutive active points: one short run
    is a touch point, a long run an arc on the limit.
    """
    act = result.grid_q_lbf_ft2 >= q_max_lbf_ft2 * (1.0 - rel_tol)
    idx = np.flatnonzero(act)
    runs = []
    if idx.size:
        start = prev = idx[0]
        for i in idx[1:]:
            if i != prev + 1:
                runs.append((float(result.grid_t_s[start]), float(result.grid_t_s[prev]), int(prev - start + 1)))
                start = i
            prev = i
        runs.append((float(result.grid_t_s[start]), float(result.grid_t_s[prev]), int(prev - start + 1)))
    return result.grid_t_s[idx], runs
