"""The guidance law: state in, angle of attack out (pure Python, no FMI). :class:`GuidanceLaw`.

Each :meth:`GuidanceLaw.update` solves the boundary-value problem of
:mod:`fmus.guidance.bvp` from the current state, warm-started from the
instance's last good solution, and returns the command of the solution at the
current time with a :class:`GuidanceOutput` (alpha, pitch, multipliers,
predicted cut-off time and weight, status).

Status codes (:data:`STATUS_CODES`):

* 0 ``converged``: solved at this update;
* 1 ``fallback``: the solve failed; the last good solution's open-loop law is
  flown at the current time (its pitch theta_p(t), alpha = theta_p(t) - gamma);
* 2 ``failed``: the solve failed and there is no good solution yet: alpha = 0,
  multipliers and predictions NaN;
* 3 ``frozen``: end game (``freeze_time_to_go_s``): the predicted time-to-go
  is below the freeze time, so the last solution is held and its open-loop law
  flown (ERRATA.md "What the report leaves open"). Default
  :data:`DEFAULT_FREEZE_TIME_TO_GO_S` = 0.1 s: every step of the report's
  400-step schedule (about 0.54 s each in stage 2) re-solves, as DESIGN.md asks
  (a freeze of even 1 s costs 0.008 deg of gamma_f); only a step that starts
  less than 0.1 s before cut-off holds the last solution. There the BVP is
  nearly singular: a re-solve with a few milliseconds to go commands a
  meaningless 80 deg of alpha (first order: +0.016 deg of gamma_f, -145 lb).

alpha is never NaN. The multipliers are the minimum-time ones (H(t_f) = -1,
ERRATA 4): lambda_h s/ft, lambda_V s^2/ft, lambda_gamma s/rad.

Orders
------
``order`` selects an :class:`~fmus.guidance.strategy.OrderStrategy` from
:data:`fmus.guidance.orders.ORDERS` (re-exported here): ``"zeroth"``
(:mod:`fmus.guidance.strategy`) and the first-order orders ``"first"``, ``"first_pulse"``,
``"first_pulse_body"`` (:mod:`fmus.guidance.first_order`). A strategy owns how
the boundary-value problem is solved (e.g. with pulse forces averaged along the
vacuum path for ``"first_pulse"``) and how the control is formed from the
solution (e.g. with first-order corrected multipliers minimising the full
Hamiltonian). New orders plug in there: add a strategy class to :data:`ORDERS`
or pass ``strategy=`` to the constructor. Unknown orders raise ``ValueError``.

No module-level mutable state: the last solution lives on the instance.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping, Optional


from fmus.guidance.bvp import BVPResult, BVPState, Targets, Tolerances
from fmus.guidance.orders import ORDERS, PLANNED_ORDERS
from fmus.guidance.strategy import Control, OrderStrategy, ZerothOrderStrategy
from fmus.vehicle.model import VehicleData

__all__ = ["GuidanceLaw", "GuidanceOutput", "Control", "OrderStrategy", "ZerothOrderStrategy", "ORDERS",
           "PLANNED_ORDERS", "STATUS_CODES", "DEFAULT_FREEZE_TIME_TO_GO_S"]

#: End-game default (s): hold the last solution when the predicted time-to-go is below this.
DEFAULT_FREEZE_TIME_TO_GO_S = 0.1

#: Status name -> integer code (the Guidance FMU's ``status`` output).
STATUS_CODES: Mapping[str, int] = MappingProxyType({"converged": 0, "fallback": 1, "failed": 2, "frozen": 3})

@dataclass(frozen=True)
class GuidanceOutput:
    """One guidance update.

    Attributes
    ----------
    alpha_rad, theta_p_rad : float
        Commanded angle of attack and thrust pitch, rad (never NaN).
    lambda_h, lambda_V, lambda_gamma : float
        Multipliers at the current state (s/ft, s^2/ft, s/rad), NaN if failed.
    t_f_pred_s : float
        Predicted cut-off time, s (NaN if failed).
    weight_f_pred_lb : float
        Predicted sea-level weight at cut-off, lb (NaN if failed).
    status : int
        :data:`STATUS_CODES` value.
    status_name : str
        ``converged``, ``fallback``, ``failed`` or ``frozen``.
    iterations : int
        Newton iterations of this update (0 if frozen).
    message : str
        The solver's message.
    wall_time_s : float
        Wall time of the update, s.
    solution : BVPResult or None
        The solution flown (None if failed).
    """

    alpha_rad: float
    theta_p_rad: float
    lambda_h: float
    lambda_V: float
    lambda_gamma: float
    t_f_pred_s: float
    weight_f_pred_lb: float
    status: int
    status_name: str
    iterations: int
    message: str
    wall_time_s: float
    solution: Optional[BVPResult] = field(default=None, repr=False)


class GuidanceLaw:
    """Closed-loop guidance: re-solves the boundary-value problem at each update.

    Parameters
    ----------
    order : str, optional
        Guidance order, a key of :data:`ORDERS` (``"zeroth"``).
    targets : Targets, optional
        Terminal constraints (h_f, V_f, gamma_f).
    data : VehicleData, optional
        Vehicle data.
    freeze_time_to_go_s : float, optional
        When the predicted time-to-go is below this (s), hold the last solution
        and fly its open-loop law (default :data:`DEFAULT_FREEZE_TIME_TO_GO_S`;
        0 re-solves at every update however close to cut-off).
    tol : Tolerances, optional
        Newton tolerances.
    max_iter : int, optional
        Newton iterations per attempt.
    strategy : OrderStrategy, optional
        Overrides ``order``'s strategy (for new orders and tests).
    q_max_lbf_ft2 : float, optional
        Dynamic-pressure limit, lbf/ft^2 (Appendix C); 0 (default): none. With a limit the
        order's strategy is wrapped in :class:`fmus.guidance.qlimit_law.QLimitStrategy`.

    Raises
    ------
    ValueError
        Unknown ``order`` (the message names it and the allowed ones), or a
        negative / non-finite ``freeze_time_to_go_s``.
    """

    def __init__(self, order: str = "zeroth", targets: Targets = Targets(), data: VehicleData = VehicleData(),
                 freeze_time_to_go_s: float = DEFAULT_FREEZE_TIME_TO_GO_S, tol: Tolerances = Tolerances(), max_iter: int = 30,
                 strategy: Optional[OrderStrategy] = None, q_max_lbf_ft2: float = 0.0) -> None:
        if strategy is None:
            if order not in ORDERS:
                planned = f" ({order!r} is planned but not implemented yet)" if order in PLANNED_ORDERS else ""
                raise ValueError(f"order = {order!r} is not a guidance order{planned}; "
                                 f"allowed: {tuple(ORDERS)}")
            strategy = ORDERS[order]()
        qm = float(q_max_lbf_ft2)
        if not (math.isfinite(qm) and qm >= 0.0):
            raise ValueError(f"q_max_lbf_ft2 = {q_max_lbf_ft2!r} [lbf/ft2]: expected a finite number >= 0 "
                             "(0: no dynamic-pressure limit)")
        if qm > 0.0:  # Appendix C: the order under a dynamic-pressure limit (fmus.guidance.qlimit_law)
            from fmus.guidance.qlimit_law import QLimitStrategy

            strategy = QLimitStrategy(strategy, qm)
        self.q_max_lbf_ft2 = qm
        f = float(freeze_time_to_go_s)
        if not (math.isfinite(f) and f >= 0.0):
            raise ValueError(f"freeze_time_to_go_s = {freeze_time_to_go_s!r} [s]: expected a finite number >= 0")
        self.order = strategy.name
        self.strategy = strategy
        self.targets = targets
        self.data = data
        self.freeze_time_to_go_s = f
        self.tol = tol
        self.max_iter = int(max_iter)
        self._last: Optional[BVPResult] = None

    @property
    def last_solution(self) -> Optional[BVPResult]:
        """The last converged solution (the warm start and the fallback), or None."""
        return self._last

    def reset(self) -> None:
        """Forget the last solution (the next update cold-starts); resets the strategy too."""
        self._last = None
        reset = getattr(self.strategy, "reset", None)
        if callable(reset):
            reset()

    def update(self, t_s: float, h_ft: float, V_ft_s: float, gamma_rad: float, m_slug: float,
               stage: Optional[int] = None) -> GuidanceOutput:
        """The command at time ``t_s`` for the state (h, V, gamma, m).

        Parameters
        ----------
        t_s : float
            Time from lift-off, s.
        h_ft, V_ft_s, gamma_rad, m_slug : float
            Altitude (ft), speed (ft/s), flight-path angle (rad), mass (slug).
        stage : int, optional
            1 or 2; default from time and mass
            (:func:`fmus.guidance.zeroth_order.stage_at`).

        Returns
        -------
        GuidanceOutput

        Raises
        ------
        ValueError
            On a non-finite input, m <= 0 or V <= 0 (naming the variable and value).
        """
        wall0 = time.perf_counter()
        for name, v, unit in (("t_s", t_s, "s"), ("h_ft", h_ft, "ft"), ("V_ft_s", V_ft_s, "ft/s"),
                              ("gamma_rad", gamma_rad, "rad"), ("m_slug", m_slug, "slug")):
            if not math.isfinite(v):
                raise ValueError(f"{name} = {v!r} [{unit}]: expected a finite number")
        if not m_slug > 0.0:
            raise ValueError(f"m_slug = {m_slug!r} [slug]: expected > 0")
        if not V_ft_s > 0.0:
            raise ValueError(f"V_ft_s = {V_ft_s!r} [ft/s]: expected > 0")
        t, h, V, g, m = float(t_s), float(h_ft), float(V_ft_s), float(gamma_rad), float(m_slug)
        last = self._last
        if last is not None and self.freeze_time_to_go_s > 0.0 and last.t_f_s - t < self.freeze_time_to_go_s:
            return self._output(last, t, h, V, g, m, "frozen", 0,
                                f"frozen: predicted time-to-go {last.t_f_s - t:.6g} s < freeze_time_to_go_s "
                                f"= {self.freeze_time_to_go_s:.6g} s", wall0)
        state = BVPState(t, h, V, g, m, stage)
        sol = self.strategy.solve(state, self.targets, self.data, last, self.tol, self.max_iter)
        if sol.converged:
            self._last = sol
            return self._output(sol, t, h, V, g, m, "converged", sol.iterations, sol.message, wall0)
        if last is not None:
            return self._output(last, t, h, V, g, m, "fallback", sol.iterations,
                                f"fallback to the solution of t = {last.t0_s:.6g} s: {sol.message}", wall0)
        nan = math.nan
        return GuidanceOutput(0.0, g, nan, nan, nan, nan, nan, STATUS_CODES["failed"], "failed", sol.iterations,
                              f"failed, no solution to fall back on (alpha = 0): {sol.message}",
                              time.perf_counter() - wall0, None)

    def _output(self, sol: BVPResult, t: float, h: float, V: float, g: float, m: float, status: str,
                iterations: int, message: str, wall0: float) -> GuidanceOutput:
        c = self.strategy.control(sol, t, h, V, g, m, self.data)
        alpha = c.alpha_rad if math.isfinite(c.alpha_rad) else 0.0
        return GuidanceOutput(alpha, c.theta_p_rad, c.lambda_h, c.lambda_V, c.lambda_gamma, sol.t_f_s,
                              sol.weight_f_lb, STATUS_CODES[status], status, iterations, message,
                              time.perf_counter() - wall0, sol)
