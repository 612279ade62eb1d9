"""Direct (SLSQP) check of the minimum-time optimum: an independent route to the same answer.

The control is parameterised by its values on equally spaced nodes over each
burn arc (piecewise linear in time over each stage, so alpha may jump at
staging, as the optimum does: T and m jump there), the final time t_f is
free (the stage-2 nodes stretch with it), the states (h, V, gamma) are
integrated by fixed-step RK4 (``substeps`` steps per control interval,
Eqs. (3.1)-(3.3) from :func:`fmus.vehicle.model.equations_of_motion`, mass
known in time, Eq. (3.28) with the staging drop), and SLSQP minimises t_f
(equivalently maximises the final weight) subject to the terminal
equalities h(t_f) = h_f, V(t_f) = V_f, gamma(t_f) = gamma_f.

No costates, no Hamiltonian: the gradients of t_f and of the terminal
constraints are exact, by complex step through the vectorised RK4 (all
variables perturbed at once, one column each, so one batched integration
gives the whole Jacobian).

Its optimum cannot beat the true one except by the RK4 error (a restricted
control space can only lose time); its loss is the discretisation error of
the control parameterisation.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np
from scipy.optimize import minimize

from fmus.openloop.shooting import STATUS_FAILED, STATUS_OK, ShootingProblem
from fmus.vehicle import model

_CS = 1e-30


@dataclass(frozen=True)
class DirectOptions:
    """Settings of the direct method.

    Attributes
    ----------
    intervals_per_stage : int
        Control intervals per burn arc (nodes = intervals + 1 per arc; the
        default 20 gives 42 nodes on the two arcs).
    substeps : int
        RK4 steps per control interval.
    maxiter : int
        SLSQP iterations.
    ftol : float
        SLSQP tolerance on the scaled objective.
    alpha_scale_rad : float
        Variable scaling of the alpha nodes.
    t_f_scale_s : float
        Variable scaling of t_f.
    constraint_scales : tuple of float
        Scaling of the terminal constraints (ft, ft/s, rad).
    """

    intervals_per_stage: int = 20
    substeps: int = 12
    maxiter: int = 200
    ftol: float = 1e-14
    alpha_scale_rad: float = 0.1
    t_f_scale_s: float = 10.0
    constraint_scales: tuple[float, float, float] = (1e3, 1e2, 1e-2)


@dataclass
class DirectResult:
    """Outcome of :func:`solve_direct`.

    Attributes
    ----------
    t_f_s : float
        Final time, s.
    weight_f_lb : float
        Final weight, lb.
    node_times_s : list of ndarray
        Node times per arc, s.
    alpha_nodes_rad : list of ndarray
        alpha at the nodes per arc, rad.
    residuals : dict
        Terminal errors dh_ft, dV_ft_s, dgamma_deg of the RK4 solution.
    status : int
        0 success, 2 failure.
    message : str
        SLSQP's message (and ours).
    iterations, nfev, njev : int
        SLSQP iterations, batched integrations for values and for Jacobians.
    wall_time_s : float
    options : DirectOptions
    """

    t_f_s: float
    weight_f_lb: float
    node_times_s: list
    alpha_nodes_rad: list
    residuals: dict
    status: int
    message: str
    iterations: int
    nfev: int
    njev: int
    wall_time_s: float
    options: DirectOptions = field(default_factory=DirectOptions)

    def alpha(self, t_s):
        """The piecewise-linear control at ``t_s``, rad (arc chosen by t < staging end)."""
        return interp_nodes(self.node_times_s, self.alpha_nodes_rad, t_s)


# ----------------------------------------------------------------------
# The node parameterisation, shared by the direct methods (2-D, q-limited, 3-D)

def interp_nodes(node_times_s: list, node_values: list, t_s):
    """Piecewise-linear values at ``t_s`` of a control given on per-arc nodes.

    The arc is the first whose last node time exceeds ``t`` (so a control
    that jumps at staging takes its stage-2 value from the staging time on).

    Parameters
    ----------
    node_times_s : list of ndarray
        Node times per arc, s.
    node_values : list of ndarray
        Values at those nodes per arc (e.g. rad).
    t_s : float or array_like
        Times, s.

    Returns
    -------
    float or ndarray
        The values, shaped as ``t_s``.
    """
    t = np.atleast_1d(np.asarray(t_s, float))
    out = np.empty(t.size)
    for i, ti in enumerate(t):
        k = next((j for j, nt in enumerate(node_times_s) if ti < nt[-1]), len(node_times_s) - 1)
        out[i] = np.interp(ti, node_times_s[k], node_values[k])
    return out if np.ndim(t_s) else out[0]


def arc_node_times(segments, intervals, t_f_s: float) -> list:
    """Equally spaced node times on every burn arc, s; the open last arc ends at ``t_f_s``.

    ``intervals`` is the number of control intervals of each arc (a sequence, one per arc).
    """
    return [np.linspace(seg.t_start_s, seg.t_end_s if math.isfinite(seg.t_end_s) else t_f_s, n + 1)
            for seg, n in zip(segments, intervals)]


def sample_inside_arcs(node_times_s: list, control: Callable[[np.ndarray], np.ndarray], scale: float) -> list:
    """``control`` at the node times of every arc divided by ``scale`` (scaled variables).

    The first and last node of an arc are sampled 1e-9 of the arc length
    inside it, so that a control with a jump at staging is sampled on the
    right side.
    """
    out = []
    for nt in node_times_s:
        tt = nt.copy()
        eps = 1e-9 * (nt[-1] - nt[0])
        tt[0] += eps
        tt[-1] -= eps
        out.append(np.asarray(control(tt), float) / scale)
    return out


def minimise_final_time(x0: np.ndarray, constraints: list, maxiter: int, ftol: float):
    """SLSQP on the last variable (the scaled t_f) under ``constraints``; never raises.

    Returns
    -------
    (x, success, message, iterations)
        ``x0``, False and the exception's text when SLSQP raises.
    """
    grad = np.zeros(x0.size)
    grad[-1] = 1.0
    try:
        res = minimize(lambda x: x[-1], x0, jac=lambda x: grad, constraints=constraints, method="SLSQP",
                       options=dict(maxiter=maxiter, ftol=ftol))
        return res.x, bool(res.success), str(res.message), int(res.nit)
    except (ValueError, FloatingPointError, OverflowError, ZeroDivisionError) as exc:
        return x0, False, f"SLSQP raised {exc!r}", 0


def split_scaled(x, n_nodes: Sequence[int], scale: float, start: int = 0):
    """Per-arc node values (``x`` slices of ``n_nodes`` times ``scale``) and the index after them."""
    out, i = [], start
    for n in n_nodes:
        out.append(x[i:i + n] * scale)
        i += n
    return out, i


# ----------------------------------------------------------------------
# Batched RK4 (complex-step safe)

def _rates(h, V, g, m, alpha, n, data):
    hd, Vd, gd, _, _ = model.equations_of_motion(h, V, g, m, alpha, n, data)
    return hd, Vd, gd


def simulate(problem: ShootingProblem, alpha_nodes: list, t_f_s, substeps: int,
             on_step: Optional[Callable] = None):
    """Terminal state (h ft, V ft/s, gamma rad) of RK4 with the piecewise-linear control.

    Parameters
    ----------
    problem : ShootingProblem
        Initial state and vehicle.
    alpha_nodes : list of ndarray
        Per arc, alpha at its ``n_k + 1`` equally spaced nodes, rad; each
        array of shape (n_k + 1,) or (n_k + 1, ncol) (a batch of columns,
        real or complex).
    t_f_s : float, complex or ndarray
        Final time, s (may be complex or a batch, for complex step).
    substeps : int
        RK4 steps per control interval.
    on_step : callable, optional
        Called after every RK4 step as ``on_step(t_s, h_ft, V_ft_s, gamma_rad)``
        with the state at the end of the step (e.g. to record a path quantity).

    Returns
    -------
    tuple of ndarray
        (h, V, gamma) at t_f, one value per column.
    """
    data = problem.data
    segs = problem.segments()
    y_h = problem.h0_ft + 0.0 * np.asarray(alpha_nodes[0][0])
    y_V = problem.V0_ft_s + 0.0 * y_h
    y_g = problem.gamma0_rad + 0.0 * y_h
    for seg, nodes in zip(segs, alpha_nodes):
        nodes = np.asarray(nodes)
        n_int = nodes.shape[0] - 1
        t_a = seg.t_start_s
        t_b = seg.t_end_s if math.isfinite(seg.t_end_s) else t_f_s
        dt = (t_b - t_a) / (n_int * substeps)
        n = seg.n_engines
        for k in range(n_int):
            a0, a1 = nodes[k], nodes[k + 1]
            for j in range(substeps):
                i = k * substeps + j
                t = t_a + i * dt
                f0, fh, f1 = j / substeps, (j + 0.5) / substeps, (j + 1) / substeps
                al0 = a0 + (a1 - a0) * f0
                alh = a0 + (a1 - a0) * fh
                al1 = a0 + (a1 - a0) * f1
                m0 = seg.mass_slug(t)
                mh = seg.mass_slug(t + 0.5 * dt)
                m1 = seg.mass_slug(t + dt)
                k1 = _rates(y_h, y_V, y_g, m0, al0, n, data)
                k2 = _rates(y_h + 0.5 * dt * k1[0], y_V + 0.5 * dt * k1[1], y_g + 0.5 * dt * k1[2], mh, alh, n, data)
                k3 = _rates(y_h + 0.5 * dt * k2[0], y_V + 0.5 * dt * k2[1], y_g + 0.5 * dt * k2[2], mh, alh, n, data)
                k4 = _rates(y_h + dt * k3[0], y_V + dt * k3[1], y_g + dt * k3[2], m1, al1, n, data)
                y_h = y_h + dt / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
                y_V = y_V + dt / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
                y_g = y_g + dt / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
                if on_step is not None:
                    on_step(t + dt, y_h, y_V, y_g)
    return y_h, y_V, y_g


class _Evaluator:
    """Values and complex-step Jacobians of the terminal constraints, cached by x."""

    def __init__(self, problem, options, n_nodes, t_f_ref):
        self.problem, self.options = problem, options
        self.n_nodes = n_nodes
        self.t_f_ref = t_f_ref
        self.nvar = sum(n_nodes) + 1
        self._x = None
        self._x_jac = None
        self.nfev = 0
        self.njev = 0

    def unpack(self, x):
        nodes, _ = split_scaled(x, self.n_nodes, self.options.alpha_scale_rad)
        return nodes, self.t_f_ref + x[-1] * self.options.t_f_scale_s

    def _constraints(self, yh, yV, yg):
        p, sc = self.problem, self.options.constraint_scales
        return ((yh - p.h_f_ft) / sc[0], (yV - p.V_f_ft_s) / sc[1], (yg - p.gamma_f_rad) / sc[2])

    def values(self, x):
        if self._x is None or not np.array_equal(x, self._x):
            nodes, tf = self.unpack(np.asarray(x, float))
            y = simulate(self.problem, nodes, tf, self.options.substeps)
            self._c = np.array([float(np.real(v)) for v in self._constraints(*y)])
            self._x = np.array(x, float)
            self.nfev += 1
        return self._c

    def jacobian(self, x):
        if self._x_jac is None or not np.array_equal(x, self._x_jac):
            x = np.asarray(x, float)
            X = x[:, None] + 1j * _CS * np.eye(self.nvar)
            nodes, tf = self.unpack(X)
            y = simulate(self.problem, nodes, tf, self.options.substeps)
            c = self._constraints(*y)
            self._J = np.array([np.imag(ci) / _CS for ci in c])
            self._c_from_jac = np.array([float(np.real(ci[0])) for ci in c])
            self._x_jac = x.copy()
            self.njev += 1
        return self._J


def solve_direct(problem: ShootingProblem, alpha_init: Callable[[np.ndarray], np.ndarray],
                 t_f_init_s: float, options: DirectOptions = DirectOptions()) -> DirectResult:
    """Minimise t_f over the node values of alpha and t_f (SLSQP, terminal equalities).

    Parameters
    ----------
    problem : ShootingProblem
        The case (initial state, targets, vehicle).
    alpha_init : callable
        Initial control, rad, as a function of time (s), vectorised; the
        initial node values are its values at the nodes (stage-2 nodes laid
        on [t_stage, t_f_init_s]).
    t_f_init_s : float
        Initial final time, s.
    options : DirectOptions
        Settings.

    Returns
    -------
    DirectResult
        Never raises on non-convergence: ``status`` 2 with SLSQP's message.
    """
    t_start = time.perf_counter()
    segs = problem.segments()
    intervals = [options.intervals_per_stage] * len(segs)
    x0_parts = sample_inside_arcs(arc_node_times(segs, intervals, t_f_init_s), alpha_init, options.alpha_scale_rad)
    ev = _Evaluator(problem, options, [n + 1 for n in intervals], t_f_init_s)
    x0 = np.concatenate(x0_parts + [np.zeros(1)])
    cons = dict(type="eq", fun=ev.values, jac=ev.jacobian)
    x, ok, msg, nit = minimise_final_time(x0, [cons], options.maxiter, options.ftol)
    nodes, tf = ev.unpack(x)
    c = ev.values(x)
    sc = options.constraint_scales
    residuals = dict(dh_ft=float(c[0] * sc[0]), dV_ft_s=float(c[1] * sc[1]),
                     dgamma_deg=float(math.degrees(c[2] * sc[2])))
    final_times = arc_node_times(segs, intervals, tf)
    finite = all(math.isfinite(v) for v in residuals.values()) and math.isfinite(tf)
    status = STATUS_OK if ok and finite else STATUS_FAILED
    return DirectResult(t_f_s=float(tf), weight_f_lb=problem.weight_at_lb(float(tf)) if finite else math.nan,
                        node_times_s=final_times, alpha_nodes_rad=[np.asarray(a, float) for a in nodes],
                        residuals=residuals, status=status, message=msg, iterations=nit,
                        nfev=ev.nfev, njev=ev.njev, wall_time_s=time.perf_counter() - t_start,
                        options=options)
