"""Experiments beyond the report's first-order pulse guidance (not the report's method).

Second-order term of the HJB expansion (chapter 2). With R_i of Eq. (2.11),
the first-order optimality condition H0_uu u1 + P0x g_u + P1x f_u = 0 (the
epsilon^1 part of Eq. 2.28) and P0x f_u = 0 (2.29),

    R2 = -P0x (f2 + g1) - P1x (f1 + g0) = u1^2/2 H0_uu - P1x g0,

so by (2.26)

    eps^2 P2(x, t) = int_t^tf [ P1x(y0(tau), tau) g0 - 1/2 H0_uu u1^2 ] dtau,
    u1 = -(P1x f_u + P0x g_u) / H0_uu                     (control u = alpha, theta - gamma),

along the zeroth-order path y0 (with the pulse forces of :mod:`fmus.guidance.pulses`),
P1x(y0(tau), tau) being the first-order HJB correction from the path point
(:func:`fmus.guidance.first_order.first_order_correction`, whose zeroth-order
solution from a point of the path is the tail of the same path). (The report's
text of Eqs. 2.30-2.36 is lost in the extraction; the R2 above is derived from
2.11-2.21.) eps^2 P2x = d(eps^2 P2)/d(V0, gamma0) is taken by forward differences
on the pulse BVP's solutions of the perturbed states, predicted to first order by its
sensitivities (5.31) (pulses held fixed, as for P1x). The nested corrections of one P2 share
one quadrature rule of their tails, so the costly integrand gradient is evaluated once per
node of that rule (:func:`fmus.guidance.first_order.first_order_P1x_tails`).

Strategies: :class:`SecondOrderPulseStrategy` (first_pulse with multipliers
P0x + eps P1x + w eps^2 P2x, the weight w set by a truncation rule, options for the
exploration of benchmarks/explore_gap.py) and :class:`FirstPulsePlusStrategy`
(order ``first_pulse_plus``: the best measured setting, stage 1 only, w from the
relative size of the second-order term). The series diverges before about 58 s
(eps^2 P2x is 1-16 times P0x + eps P1x there), which the weight handles by flying
first_pulse there. Not registered in :data:`fmus.guidance.law.ORDERS` (the Guidance
FMU's ``order`` description must then name it too).

Units: multipliers in the minimum-time normalisation (H(t_f) = -1): lambda_V s^2/ft,
lambda_gamma s/rad, P2 in s.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from fmus.guidance import bvp, kernels
from fmus.guidance.bvp import BVPResult, BVPState, Targets
from fmus.guidance.first_order import (FirstOrderResult, FirstPulseStrategy, constant_sensitivities,
                                       first_order_correction, first_order_P1x_tails, initial_state_partials)
from fmus.guidance.perturbation import engines_at, first_order_integrand, perturbation_wind
from fmus.guidance.pulses import PulseSchedule, arc_nodes, reference_rule, to_bvp_pulses
from fmus.vehicle.model import VehicleData

_CS = 1e-30

__all__ = ["SecondOrderResult", "second_order_P2", "second_order_P2x", "SecondOrderPulseStrategy",
           "FirstPulsePlusStrategy"]


@dataclass(frozen=True)
class SecondOrderResult:
    """eps^2 P2 (s) and its pieces, see :func:`second_order_P2`.

    Attributes
    ----------
    P2_s : float
        eps^2 P2, s.
    coupling_s, control_s : float
        The parts int P1x g0 and -int 1/2 H0_uu u1^2, s.
    n_nodes : int
        Quadrature nodes in all.
    status, message : str
    nfev : int
        First-order corrections evaluated (one per node).
    wall_time_s : float
    """

    P2_s: float
    coupling_s: float
    control_s: float
    n_nodes: int
    status: str
    message: str
    nfev: int
    wall_time_s: float


def _node_P1x(sol: BVPResult, t_s: float, targets: Targets, data: VehicleData,
              schedule: Optional[PulseSchedule], n_nodes: int, at=None) -> np.ndarray:
    """eps P1x at the point of sol's zeroth-order path at time t_s (the tail of the same solution).

    ``at``: (h ft, V ft/s, gamma rad, m slug) of the path at t_s if already evaluated."""
    if at is None:
        s = sol.evaluate(np.array([t_s]))
        at = tuple(float(np.asarray(a).ravel()[0]) for a in (s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug))
    h, V, g, m = at
    stage = 1 if t_s < data.t_stage_s else 2
    st = BVPState(float(t_s), h, V, g, m, stage)
    z = sol.unknowns().at(float(t_s))
    arc_p = to_bvp_pulses(schedule) if schedule is not None else None
    _, J, path = bvp.residual_and_jacobian(z, st, targets, data, pulses=arc_p)
    drdx = np.array([[1.0, 0.0, -(z.t_f_s - t_s)], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -z.lambda_h]])
    dp_dx = (-np.linalg.solve(J, drdx))[:, 1:3] @ initial_state_partials(V, g)  # Eq. (5.31), (5.28)
    return first_order_correction(path, data, V, g, dp_dx, pulses=schedule, n_nodes=n_nodes).P1x


def _nodes_P1x(sol: BVPResult, t_s: np.ndarray, ats, targets: Targets, data: VehicleData,
               schedule: Optional[PulseSchedule], n_nodes: int) -> np.ndarray:
    """:func:`_node_P1x` at every time of ``t_s`` (``ats[k]``: h, V, gamma, m there): each node's correction
    from its own solution (the tail of sol's path, its Jacobian and sensitivities), the quadratures of all
    of them on one shared rule of ``n_nodes`` per segment (:func:`fmus.guidance.first_order.first_order_P1x_tails`,
    one complex-step gradient per node of that rule); (N, 2)."""
    arc_p = to_bvp_pulses(schedule) if schedule is not None else None
    paths, dps, Vs, gs = [], [], [], []
    for tk, (h, V, g, m) in zip(t_s, ats):
        tk = float(tk)
        st = BVPState(tk, h, V, g, m, 1 if tk < data.t_stage_s else 2)
        z = sol.unknowns().at(tk)
        _, J, path = bvp.residual_and_jacobian(z, st, targets, data, pulses=arc_p)
        drdx = np.array([[1.0, 0.0, -(z.t_f_s - tk)], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, -z.lambda_h]])
        dps.append((-np.linalg.solve(J, drdx))[:, 1:3] @ initial_state_partials(V, g))  # Eq. (5.31), (5.28)
        paths.append(path)
        Vs.append(V)
        gs.append(g)
    return first_order_P1x_tails(sol.path, paths, data, Vs, gs, dps, pulses=schedule, n_nodes=n_nodes)


def _second_order_P2_compiled(cases, targets: Targets, data: VehicleData, schedule: Optional[PulseSchedule],
                              n_nodes: int, inner_nodes: int) -> Optional[list]:
    """:func:`second_order_P2` on the paths of ``cases`` [(unknowns (lambda_h, C_u, C_w at the state's time, t_f),
    state), ...] in one compiled call (:func:`fmus.guidance.kernels_law.second_order_P2_many`, the nested
    corrections of :func:`_nodes_P1x` included): a list of (P2, coupling, control, min H0_aa, nodes), or None
    where the kernel is off or gives no answer for one of them (the numpy path then runs and decides)."""
    from fmus.guidance import kernels_law

    if not kernels.available() or (schedule is not None and schedule.frame != "local"):
        return None
    kps = [bvp._kernel_params(z, st, targets, data, bvp.Tolerances(), False) for z, st in cases]
    if any(kp is None for kp in kps):
        return None
    rows = kernels.call(kernels_law.second_order_P2_many, [kp[0] for kp in kps], [kp[1] for kp in kps], schedule,
                        reference_rule(n_nodes), reference_rule(inner_nodes), data)
    if rows is None or any(r is None for r in rows):
        return None
    return rows


def second_order_P2(sol: BVPResult, targets: Targets, data: VehicleData, schedule: Optional[PulseSchedule],
                    n_nodes: int = 8, inner_nodes: int = 6) -> SecondOrderResult:
    """eps^2 P2 = int [P1x g0 - 1/2 H0_uu u1^2] dtau along sol's zeroth-order path (R2 from Eq. 2.11).

    Parameters
    ----------
    sol : BVPResult
        Converged zeroth-order solution (vacuum or with ``schedule``'s pulses).
    targets, data
        The problem.
    schedule : PulseSchedule or None
        Local-horizon pulses the zeroth-order problem carries (held fixed).
    n_nodes : int
        Gauss-Legendre nodes per arc of the outer quadrature.
    inner_nodes : int
        Nodes per segment of the rule the nested first-order corrections (P1x at the nodes) share
        (:func:`fmus.guidance.pulses.tail_nodes`: segments between the outer nodes and the arc boundaries).
    """
    wall = time.perf_counter()
    if sol.state is not None and sol.state.t0_s == sol.t0_s:
        # the same quadratures compiled (fmus.guidance.kernels_law), to round-off
        r = _second_order_P2_compiled([((sol.lambda_h, sol.c_u, sol.c_w, sol.t_f_s), sol.state)], targets, data,
                                      schedule, n_nodes, inner_nodes)
        if r is not None:
            P2, coupling, control, hmin, N = r[0]
            N = int(N)
            return SecondOrderResult(P2, coupling, control, N, "ok",
                                     f"{N // n_nodes} arcs x {n_nodes} nodes; min H0_aa = {hmin:.3e}", N,
                                     time.perf_counter() - wall)
    path = sol.path
    t, wq = arc_nodes(path.arcs, n_nodes)
    s = sol.evaluate(t)
    h, V, g, m, a = (np.asarray(x, dtype=float) for x in (s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, s.alpha_rad))
    lV, lg = np.asarray(s.lambda_V, dtype=float), np.asarray(s.lambda_gamma, dtype=float)
    n = engines_at(t, data)
    kw = schedule.kwargs(t) if schedule is not None else {}
    P1x = _nodes_P1x(sol, t, [(float(h[k]), float(V[k]), float(g[k]), float(m[k])) for k in range(t.size)],
                     targets, data, schedule, inner_nodes)  # (N, 2): _node_P1x at every node, one pass
    gV, gg = perturbation_wind(h, V, g, m, a, n, data, **kw)  # eps g0, Eq. (6.12)
    T = n * data.thrust_vac_per_engine_lbf
    f_a = np.stack([-T * np.sin(a) / m, T * np.cos(a) / (m * V)], axis=1)  # d f0/d alpha (vacuum)
    H0aa = -(lV * T * np.cos(a) / m + lg * T * np.sin(a) / (m * V))  # P0x f0_alpha_alpha
    P0g_a = np.imag(first_order_integrand(lV, lg, h, V, g, m, a + 1j * _CS, n, data, **kw)) / _CS
    u1 = -(np.sum(P1x * f_a, axis=1) + P0g_a) / H0aa  # eps^1 part of Eq. (2.28)
    coupling = float(np.sum(wq * (P1x[:, 0] * gV + P1x[:, 1] * gg)))  # -int of -P1x g0 in R2, Eq. (2.26)
    control = float(-np.sum(wq * 0.5 * H0aa * u1 ** 2))  # -int of u1^2/2 H0_uu in R2, Eqs. (2.11), (2.26)
    P2 = coupling + control
    ok = math.isfinite(P2) and bool(np.all(H0aa > 0.0))
    return SecondOrderResult(P2, coupling, control, int(t.size), "ok" if ok else "failed",
                             f"{len(path.arcs)} arcs x {n_nodes} nodes; min H0_aa = {float(np.min(H0aa)):.3e}",
                             int(t.size), time.perf_counter() - wall)


def second_order_P2x(state: BVPState, targets: Targets, data: VehicleData, sol: BVPResult,
                     schedule: Optional[PulseSchedule], *, dV_ft_s: float = 1e-4, dgamma_rad: float = 4e-8,
                     n_nodes: int = 8, inner_nodes: int = 6, dp_dx: Optional[np.ndarray] = None
                     ) -> tuple[np.ndarray, float, str]:
    """eps^2 P2x = d(eps^2 P2)/d(V0, gamma0) by forward differences (pulses fixed).

    eps^2 P2 is evaluated at the state and on the zeroth-order solutions of the perturbed states
    x0 + d, predicted from ``sol`` to first order, z(x0 + d) = z + d dz/dx0 with sol's
    sensitivities (5.31) (``dp_dx`` if the caller has them, else
    :func:`fmus.guidance.first_order.constant_sensitivities`), not re-solved. The prediction's error
    is O(d^2), the difference quotient's O(d); without a solver's tolerance in the perturbed
    values the steps can be small: 1e-4 ft/s and 4e-8 rad give P2x within 1e-6 of its limit
    (central differences of re-solved solutions, the method until 2026-12, with 0.5 ft/s and
    2e-4 rad: 2e-6), in three evaluations of eps^2 P2 instead of four and no BVP solve
    (tests/test_experimental.py). ``sol`` must be converged (its Jacobian).

    Returns (P2x in s^2/ft and s/rad, eps^2 P2 at the state in s, message); P2x NaN if an evaluation
    failed.
    """
    dz = constant_sensitivities(sol) if dp_dx is None else np.asarray(dp_dx, dtype=float)  # Eqs. (5.28), (5.31)
    u = sol.unknowns().at(state.t0_s)  # C_w at the state's time (sol's own, in the common case)
    z0 = (u.lambda_h, u.c_u, u.c_w, u.t_f_s)
    steps = (("V0_ft_s", dV_ft_s), ("gamma0_rad", dgamma_rad))
    cases = [(z0, state)] + [(tuple(float(z0[i] + d * dz[i, j]) for i in range(4)),
                              replace(state, **{field: getattr(state, field) + d}))
                             for j, (field, d) in enumerate(steps)]
    rows = _second_order_P2_compiled(cases, targets, data, schedule, n_nodes, inner_nodes)  # the three in one call
    if rows is not None:
        P2 = [r[0] for r in rows]
    else:  # one by one (numpy where the kernel gives no answer), which says what failed
        P2 = []
        for k, (z, st) in enumerate(cases):
            r = _predicted_P2(z, st, targets, data, schedule, n_nodes, inner_nodes)
            if r.status != "ok":
                where = "the state" if k == 0 else f"{steps[k - 1][0]} {steps[k - 1][1]:+g}"
                return np.full(2, math.nan), (P2[0] if P2 else math.nan), f"P2x: eps^2 P2 at {where} failed: {r.message}"
            P2.append(r.P2_s)
    out = np.array([(P2[1] - P2[0]) / dV_ft_s, (P2[2] - P2[0]) / dgamma_rad])
    return out, P2[0], "ok"


def _predicted_P2(z: tuple, state: BVPState, targets: Targets, data: VehicleData,
                  schedule: Optional[PulseSchedule], n_nodes: int, inner_nodes: int) -> SecondOrderResult:
    """:func:`second_order_P2` on the zeroth-order path of the unknowns ``z`` (lambda_h, C_u, C_w at
    ``state.t0_s``, t_f) from ``state``, a predicted solution (not a converged one): a
    :class:`~fmus.guidance.bvp.BVPResult` of status ``predicted`` with its path, then :func:`second_order_P2`."""
    wall = time.perf_counter()
    arc_p = to_bvp_pulses(schedule) if schedule is not None else None
    try:
        res, _, path = bvp.residual_and_jacobian(np.array(z), state, targets, data, pulses=arc_p, jacobian=False)
    except ValueError as exc:
        return SecondOrderResult(math.nan, math.nan, math.nan, 0, "failed", f"no zeroth-order path: {exc}", 0,
                                 time.perf_counter() - wall)
    pred = BVPResult(lambda_h=z[0], c_u=z[1], c_w=z[2], t_f_s=z[3], m_f_slug=math.nan, weight_f_lb=math.nan,
                     status="predicted", message="first-order prediction", iterations=0, residual=res,
                     residual_norm=float(np.max(np.abs(res))), nfev=1, wall_time_s=0.0, t0_s=state.t0_s,
                     path=path, state=state)
    try:
        return second_order_P2(pred, targets, data, schedule, n_nodes, inner_nodes)
    except ValueError as exc:  # u <= 0 or lambda_u >= 0 on the predicted path (first_order._check_path)
        return SecondOrderResult(math.nan, math.nan, math.nan, 0, "failed", str(exc), 0, time.perf_counter() - wall)


class SecondOrderPulseStrategy(FirstPulseStrategy):
    """first_pulse with the second-order multiplier term: P0x + eps P1x + eps^2 P2x (experimental).

    Parameters
    ----------
    p2_nodes, p2_inner_nodes : int
        Nodes per arc of the P2 quadrature and of each node's P1x.
    p2_scale : float
        Factor on eps^2 P2x (1: the second-order expansion).
    truncation : str
        ``"none"``: always add eps^2 P2x; ``"decreasing"``: add it only when the series
        decreases, |eps^2 P2x_i| < |eps P1x_i| for both components (optimal truncation of
        an asymptotic series); otherwise the first-order multipliers are flown.
    t_on_s : float
        Add eps^2 P2x only from this time on, s.
    r_lo, r_hi : float
        ``truncation="relative"``: the weight of eps^2 P2x is 1 when its relative size
        r = max_i |eps^2 P2x_i| / |P0x_i + eps P1x_i| is <= r_lo, 0 when r >= r_hi,
        linear in between (the expansion is trusted where its second term is small).
    p2_stages : tuple of int
        Stages in which eps^2 P2x is added (default both).
    ttg_off_s : float
        No eps^2 P2x when the predicted time-to-go is below this, s (end game).

    After each solve: ``last_P2x`` (eps^2 P2x, NaN if not computed), ``last_P2_weight`` (the
    weight it was added with), ``last_P2_used`` and ``last_P2_message`` (why it was not added,
    e.g. a perturbed BVP that failed: the first-order multipliers are then flown).
    """

    name = "first_pulse_p2"

    def __init__(self, p2_nodes: int = 8, p2_inner_nodes: int = 6, p2_scale: float = 1.0,
                 truncation: str = "relative", t_on_s: float = -math.inf, r_lo: float = 0.25, r_hi: float = 0.5,
                 ttg_off_s: float = 0.0, p2_stages: tuple = (1, 2), **kw) -> None:
        if truncation not in ("none", "decreasing", "relative"):
            raise ValueError(f"truncation = {truncation!r}: expected 'none', 'decreasing' or 'relative'")
        if not 0.0 <= r_lo < r_hi:
            raise ValueError(f"r_lo = {r_lo!r}, r_hi = {r_hi!r}: expected 0 <= r_lo < r_hi")
        self.r_lo, self.r_hi, self.ttg_off_s = float(r_lo), float(r_hi), float(ttg_off_s)
        self.p2_stages = tuple(int(k) for k in p2_stages)
        self.p2_nodes, self.p2_inner_nodes, self.p2_scale = int(p2_nodes), int(p2_inner_nodes), float(p2_scale)
        self.truncation, self.t_on_s = truncation, float(t_on_s)
        self._kw = kw
        super().__init__(**kw)
        self.last_P2x = np.full(2, math.nan)
        self.last_P2_used = False
        self.last_P2_weight = 0.0
        self.last_P2_message = "not computed"

    def reset(self) -> None:
        self.__init__(self.p2_nodes, self.p2_inner_nodes, self.p2_scale, self.truncation, self.t_on_s, self.r_lo,
                      self.r_hi, self.ttg_off_s, self.p2_stages, **self._kw)

    def solve(self, state, targets, data, guess, tol, max_iter):
        sol = super().solve(state, targets, data, guess, tol, max_iter)
        self.last_P2x = np.full(2, math.nan)
        self.last_P2_used = False
        self.last_P2_weight = 0.0
        self.last_P2_message = "not computed"
        if not sol.converged or state.t0_s < self.t_on_s or sol.t_f_s - state.t0_s < self.ttg_off_s:
            return sol
        stage = state.stage if state.stage is not None else (1 if state.t0_s < data.t_stage_s else 2)
        if stage not in self.p2_stages:
            return sol
        res: FirstOrderResult = self._first[id(sol)]
        P2x, _, msg = second_order_P2x(state, targets, data, sol, self.last_pulses, n_nodes=self.p2_nodes,
                                       inner_nodes=self.p2_inner_nodes, dp_dx=res.dp_dx)
        if not np.all(np.isfinite(P2x)):  # fly the first-order multipliers, say so
            self.last_P2_message = f"second-order term not added: {msg}"
            return sol
        self.last_P2_message = "ok"
        self.last_P2x = P2x
        if self.truncation == "decreasing" and not np.all(np.abs(P2x) < np.abs(res.P1x)):
            return sol
        wgt = 1.0
        if self.truncation == "relative":
            r = float(np.max(np.abs(P2x) / np.abs(res.lambda0 + res.P1x)))
            wgt = min(1.0, max(0.0, (self.r_hi - r) / (self.r_hi - self.r_lo)))
        self.last_P2_weight = wgt
        if wgt == 0.0:
            return sol
        self.last_P2_used = True
        P = res.P1x + wgt * self.p2_scale * P2x
        res = replace(res, P1x=P, lambda_corrected=res.lambda0 + P)
        self._first = {id(sol): res}
        self.last_first_order = res
        return sol


class FirstPulsePlusStrategy(SecondOrderPulseStrategy):
    """Order ``first_pulse_plus`` (beyond the report): first_pulse plus eps^2 P2x in stage 1, weighted
    by its relative size r (full weight for r <= 0.4, none for r >= 0.8; see
    :class:`SecondOrderPulseStrategy`), 4 Gauss-Legendre nodes per arc for P2, 3 per segment of the
    nested corrections' shared tail rule (P2x within 1-3 % of 8 / 12 nodes per arc). Measured (default
    scenario, 400 RK4 steps per stage, benchmarks/explore_gap.py): 330,594.0 lb against first_pulse's
    330,552.5 lb and the shooting optimum's 330,645.2 lb (8 / 12 nodes: 330,593.6 lb); eps^2 P2x is added
    from about 58 s on, and computed at every stage-1 update; stage 2 as first_pulse. Cost (2026-12-15, in
    pairs with first_pulse in one process, benchmarks/run_all.py's ``order_pair``): 1.46 times first_pulse's
    mean update over the flight; eps^2 P2x 0.33 ms per stage-1 update, three eps^2 P2 in one compiled call
    (until then 4 BVP re-solves and 4 P2 with per-tail rules, 1.06 ms: 2.4 times)."""

    name = "first_pulse_plus"

    def __init__(self, p2_nodes: int = 4, p2_inner_nodes: int = 3, p2_scale: float = 1.0,
                 truncation: str = "relative", t_on_s: float = -math.inf, r_lo: float = 0.4, r_hi: float = 0.8,
                 ttg_off_s: float = 0.0, p2_stages: tuple = (1,), **kw) -> None:
        super().__init__(p2_nodes, p2_inner_nodes, p2_scale, truncation, t_on_s, r_lo, r_hi, ttg_off_s,
                         p2_stages, **kw)
