"""Direct (SLSQP) check of the 3-D rotating-Earth optimum: no costates, no Hamiltonian.

The 3-D counterpart of :mod:`fmus.openloop.direct`: alpha and the bank angle
are piecewise linear in time on equally spaced nodes over each burn arc (they
may jump at staging), t_f is free (the stage-2 nodes stretch with it), the
states (h, lat, V, gamma, chi) are integrated by fixed-step RK4 of
:func:`fmus.vehicle.model3d.equations_of_motion_3d` (mass known in time, with
the staging drop), and SLSQP minimises t_f subject to the orbit conditions
h = h_f, V_I = V_f, gamma_I = gamma_f, i = i_f
(:func:`fmus.vehicle.model3d.orbit_quantities`; the node is free, as in
:mod:`fmus.openloop.shooting3d`).

The gradients are exact: complex step through the batched RK4 (every
variable perturbed in its own column of one integration). Its optimum cannot
beat the true one except by the RK4 error; the loss is the discretisation of
the control.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fmus.openloop.direct import arc_node_times, interp_nodes, minimise_final_time, sample_inside_arcs, split_scaled
from fmus.openloop.shooting import STATUS_FAILED, STATUS_OK
from fmus.openloop.shooting3d import Problem3D
from fmus.vehicle import model3d

_CS = 1e-30


@dataclass(frozen=True)
class Direct3DOptions:
    """Settings (as :class:`fmus.openloop.direct.DirectOptions`, with a bank scale and four constraints)."""

    intervals_per_stage: int = 20
    substeps: int = 12
    maxiter: int = 300
    ftol: float = 1e-14
    alpha_scale_rad: float = 0.1
    bank_scale_rad: float = 0.1
    t_f_scale_s: float = 10.0
    constraint_scales: tuple[float, float, float, float] = (1e3, 1e2, 1e-2, 1e-2)


@dataclass
class Direct3DResult:
    """Outcome of :func:`solve_direct_3d` (fields as :class:`fmus.openloop.direct.DirectResult`)."""

    t_f_s: float
    weight_f_lb: float
    node_times_s: list
    alpha_nodes_rad: list
    bank_nodes_rad: list
    residuals: dict
    status: int
    message: str
    iterations: int
    nfev: int
    njev: int
    wall_time_s: float
    options: Direct3DOptions = field(default_factory=Direct3DOptions)

    def alpha(self, t_s):
        """Piecewise-linear alpha at ``t_s``, rad."""
        return interp_nodes(self.node_times_s, self.alpha_nodes_rad, t_s)

    def bank(self, t_s):
        """Piecewise-linear bank at ``t_s``, rad."""
        return interp_nodes(self.node_times_s, self.bank_nodes_rad, t_s)


def fold_controls(alpha_rad, bank_rad):
    """The same thrust direction with the bank in [-pi/2, pi/2]: (alpha, bank) -> (-alpha, bank -+ pi) where |bank| > pi/2.

    Exact in vacuum (where the optimum rolls over, lambda_gamma > 0); used to
    start the direct method on a control history without the roll through
    +-90 deg that piecewise-linear nodes cannot follow.
    """
    a = np.asarray(alpha_rad, float)
    b = np.asarray(bank_rad, float)
    flip = np.abs(b) > 0.5 * np.pi
    return np.where(flip, -a, a), np.where(flip, b - np.sign(b) * np.pi, b)


def simulate(problem: Problem3D, alpha_nodes: list, bank_nodes: list, t_f_s, substeps: int):
    """Terminal (h, lat, V, gamma, chi) of RK4 with piecewise-linear controls (batched, complex-safe)."""
    data, w = problem.data, problem.omega_rad_s
    zero = 0.0 * np.asarray(alpha_nodes[0][0])
    y = [problem.h0_ft + zero, problem.lat0_rad + zero, problem.V0_ft_s + zero, problem.gamma0_rad + zero,
         problem.chi0_rad + zero]

    def f(yy, m, a, b, n):
        hd, latd, _, Vd, gd, cd, _ = model3d.equations_of_motion_3d(yy[0], yy[1], 0.0, yy[2], yy[3], yy[4], m, a,
                                                                    b, n, data, w)
        return (hd, latd, Vd, gd, cd)

    for seg, an, bn in zip(problem.segments(), alpha_nodes, bank_nodes):
        an, bn = np.asarray(an), np.asarray(bn)
        n_int = an.shape[0] - 1
        t_a = seg.t_start_s
        t_b = seg.t_end_s if math.isfinite(seg.t_end_s) else t_f_s
        dt = (t_b - t_a) / (n_int * substeps)
        n = seg.n_engines
        for k in range(n_int):
            for j in range(substeps):
                t = t_a + (k * substeps + j) * dt
                fr = (j / substeps, (j + 0.5) / substeps, (j + 1) / substeps)
                al = [an[k] + (an[k + 1] - an[k]) * q for q in fr]
                bl = [bn[k] + (bn[k + 1] - bn[k]) * q for q in fr]
                m0, mh, m1 = seg.mass_slug(t), seg.mass_slug(t + 0.5 * dt), seg.mass_slug(t + dt)
                k1 = f(y, m0, al[0], bl[0], n)
                k2 = f([y[i] + 0.5 * dt * k1[i] for i in range(5)], mh, al[1], bl[1], n)
                k3 = f([y[i] + 0.5 * dt * k2[i] for i in range(5)], mh, al[1], bl[1], n)
                k4 = f([y[i] + dt * k3[i] for i in range(5)], m1, al[2], bl[2], n)
                y = [y[i] + dt / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]) for i in range(5)]
    return y


class _Evaluator:
    """Values and complex-step Jacobians of the orbit constraints, cached by x."""

    def __init__(self, problem, options, n_nodes, t_f_ref):
        self.problem, self.options, self.n_nodes, self.t_f_ref = problem, options, n_nodes, t_f_ref
        self.nvar = 2 * sum(n_nodes) + 1
        self._x = self._xj = None
        self.nfev = self.njev = 0

    def unpack(self, x):
        o = self.options
        al, i = split_scaled(x, self.n_nodes, o.alpha_scale_rad)
        bk, _ = split_scaled(x, self.n_nodes, o.bank_scale_rad, i)
        return al, bk, self.t_f_ref + x[-1] * o.t_f_scale_s

    def _constraints(self, y):
        p, sc = self.problem, self.options.constraint_scales
        V_I, g_I, inc = model3d.orbit_quantities(y[0], y[1], y[2], y[3], y[4], p.data, p.omega_rad_s)
        return ((y[0] - p.h_f_ft) / sc[0], (V_I - p.V_f_ft_s) / sc[1], (g_I - p.gamma_f_rad) / sc[2],
                (inc - p.incl_f_rad) / sc[3])

    def values(self, x):
        if self._x is None or not np.array_equal(x, self._x):
            al, bk, tf = self.unpack(np.asarray(x, float))
            self._c = np.array([float(np.real(v)) for v in self._constraints(
                simulate(self.problem, al, bk, tf, self.options.substeps))])
            self._x = np.array(x, float)
            self.nfev += 1
        return self._c

    def jacobian(self, x):
        if self._xj is None or not np.array_equal(x, self._xj):
            x = np.asarray(x, float)
            X = x[:, None] + 1j * _CS * np.eye(self.nvar)
            al, bk, tf = self.unpack(X)
            c = self._constraints(simulate(self.problem, al, bk, tf, self.options.substeps))
            self._J = np.array([np.imag(ci) / _CS for ci in c])
            self._xj = x.copy()
            self.njev += 1
        return self._J


def solve_direct_3d(problem: Problem3D, alpha_init: Callable, bank_init: Callable, t_f_init_s: float,
                    options: Direct3DOptions = Direct3DOptions()) -> Direct3DResult:
    """Minimise t_f over the node values of alpha, bank and t_f (SLSQP, orbit equalities); never raises."""
    wall0 = time.perf_counter()
    segs = problem.segments()
    intervals = [options.intervals_per_stage] * len(segs)
    node_times = arc_node_times(segs, intervals, t_f_init_s)
    xa = sample_inside_arcs(node_times, alpha_init, options.alpha_scale_rad)
    xb = sample_inside_arcs(node_times, bank_init, options.bank_scale_rad)
    ev = _Evaluator(problem, options, [n + 1 for n in intervals], t_f_init_s)
    x0 = np.concatenate(xa + xb + [np.zeros(1)])
    x, ok, msg, nit = minimise_final_time(x0, [dict(type="eq", fun=ev.values, jac=ev.jacobian)],
                                          options.maxiter, options.ftol)
    al, bk, tf = ev.unpack(x)
    c = ev.values(x)
    sc = options.constraint_scales
    residuals = dict(dh_ft=float(c[0] * sc[0]), dV_inertial_ft_s=float(c[1] * sc[1]),
                     dgamma_inertial_deg=math.degrees(c[2] * sc[2]), dincl_deg=math.degrees(c[3] * sc[3]))
    finite = all(math.isfinite(v) for v in residuals.values()) and math.isfinite(tf)
    final_times = arc_node_times(segs, intervals, tf)
    return Direct3DResult(float(tf), problem.weight_at_lb(float(tf)) if finite else math.nan, final_times,
                          [np.asarray(a, float) for a in al], [np.asarray(b, float) for b in bk], residuals,
                          STATUS_OK if ok and finite else STATUS_FAILED, msg, nit, ev.nfev, ev.njev,
                          time.perf_counter() - wall0, options)
