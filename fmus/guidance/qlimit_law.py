"""The guidance orders under a dynamic-pressure limit: the strategy wrapper of :mod:`fmus.guidance.qlimit`.

:class:`QLimitStrategy` wraps any order of :data:`fmus.guidance.law.ORDERS`
(``zeroth``, ``first``, ``first_pulse``, ...). At each update:

1. the wrapped order solves its unconstrained problem as always (vacuum, or
   with its pulses) -- its warm starts are kept as they are;
2. the real dynamic pressure is evaluated along the predicted zeroth-order
   path (:func:`fmus.guidance.qlimit.predicted_peak_q`; the exponential
   atmosphere at the predicted h, V: see the module docstring of qlimit). If
   its peak is below the limit and no constrained solution is being flown,
   the unconstrained solution is flown: with a limit far away the command is
   the unconstrained one to the last digit;
3. otherwise the split problem (t1, Pi, C.9, C.12) is solved (warm start: the
   last split solution; cold: continuation in q_max from the unconstrained
   solution), and for the first orders the first-order multipliers are the
   quadratures along the split path (C.7, continuous across the corner, C.10);
4. once the touch point is behind the vehicle (the predicted peak or t1 is
   within ``pass_window_s`` of now: q is falling from here on), the
   unconstrained law is flown for the rest of the flight (``passed``); and
   also (``q_correction``, default on) as soon as the unconstrained law, flown
   on the **full** equations of motion, is predicted to keep q at or below the
   limit (:func:`fmus.guidance.qlimit_predict.full_dynamics_peak_q`: its pitch
   program plus the first-order alpha correction seen now, checked while the
   predicted peak is less than ``correction_window_s`` ahead). The zeroth-order
   (pulse) path over-predicts q, so without this test the split law keeps the
   real q some 12 lbf/ft^2 below the limit and flies a receding touch point;
5. an infeasible limit (the continuation cannot reach it, or the split path
   still exceeds it elsewhere by more than 5 %) is reported (``infeasible``,
   with the message) and the **unconstrained law is flown** for the rest of
   the flight (the documented fallback: the vehicle still reaches its
   target; nothing is NaN).

``q_status`` (:data:`fmus.guidance.qlimit.QLIMIT_STATUS`) and ``q_message``
say which case holds. No module-level mutable state.
"""
from __future__ import annotations

import math
from typing import Optional

from fmus.guidance.frames import cartesian_to_wind_multipliers
from fmus.guidance.qlimit import (QLIMIT_STATUS, QLimitSolution, first_order_split, predicted_peak_q,
                                  solve_split)
from fmus.guidance.zeroth_order import angle_of_attack_rad, pitch_angle_rad

__all__ = ["QLimitStrategy"]


class QLimitStrategy:
    """A guidance order that keeps the predicted dynamic pressure at or below ``q_max_lbf_ft2``.

    Parameters
    ----------
    base : OrderStrategy
        The wrapped order (its unconstrained solve, pulses and control).
    q_max_lbf_ft2 : float
        The limit, lbf/ft^2 (> 0).
    pass_window_s : float
        The touch point counts as passed when it is less than this ahead, s.
    q_correction : bool
        Switch to the unconstrained law once its full-dynamics q prediction keeps the limit (step 4).
    correction_window_s : float
        That prediction is trusted when the predicted peak is less than this ahead, s (at longer
        horizons the pitch-program model of the closed loop is too rough: at 35 s it predicts
        738 lbf/ft^2 for a law that flies to 848).
    """

    def __init__(self, base, q_max_lbf_ft2: float, pass_window_s: float = 0.5,
                 q_correction: bool = True, correction_window_s: float = 25.0) -> None:
        q = float(q_max_lbf_ft2)
        if not (math.isfinite(q) and q > 0.0):
            raise ValueError(f"q_max_lbf_ft2 = {q_max_lbf_ft2!r} [lbf/ft2]: expected a finite number > 0")
        self.base = base
        self.name = base.name
        self.q_max_lbf_ft2 = q
        self.pass_window_s = float(pass_window_s)
        self.q_correction = bool(q_correction)
        self.correction_window_s = float(correction_window_s)
        self.reset_own()

    def reset_own(self) -> None:
        self._unc = None
        self._con: Optional[QLimitSolution] = None
        self._first: dict = {}
        self._latched: Optional[str] = None
        self.q_status = "inactive"
        self.q_message = ""
        self.last_solution: Optional[QLimitSolution] = None
        #: The last full-dynamics prediction of the peak q under the unconstrained law, lbf/ft^2.
        self.q_full_lbf_ft2 = math.nan

    def reset(self) -> None:
        """Forget every warm start and the latch."""
        r = getattr(self.base, "reset", None)
        if callable(r):
            r()
        self.reset_own()

    @property
    def q_status_code(self) -> int:
        return QLIMIT_STATUS[self.q_status]

    def _pulses(self):
        if not getattr(self.base, "uses_pulses", False):
            return None, None
        sched = getattr(self.base, "last_pulses", None)
        if sched is None:
            return None, None
        from fmus.guidance.pulses import to_bvp_pulses
        return sched, to_bvp_pulses(sched)

    def solve(self, state, targets, data, guess, tol, max_iter: int):
        unc = self.base.solve(state, targets, data, self._unc if guess is not None else None, tol, max_iter)
        if not unc.converged:
            return unc
        self._unc = unc
        if self._latched is not None:
            self.q_status = self._latched
            return unc
        sched, arc_pulses = self._pulses()
        q_pk, t_pk = predicted_peak_q(unc.path, state.t0_s, unc.t_f_s, data)
        if self._con is None and q_pk <= self.q_max_lbf_ft2:
            self.q_status, self.q_message = "inactive", f"predicted peak q {q_pk:.6g} lbf/ft^2 below the limit"
            return unc
        if t_pk - state.t0_s < self.pass_window_s or (self._con is not None
                                                      and self._con.t1_s - state.t0_s < self.pass_window_s):
            self._latched = self.q_status = "passed"
            self.q_message = f"touch point passed at t = {state.t0_s:.6g} s: unconstrained law from here on"
            return unc
        if (self.q_correction and self._con is not None and t_pk - state.t0_s < self.correction_window_s
                and self._unconstrained_keeps_limit(unc, state, data, t_pk)):
            self._latched = self.q_status = "passed"
            self.q_message = (f"at t = {state.t0_s:.6g} s the unconstrained law keeps the full-dynamics predicted q "
                              f"({self.q_full_lbf_ft2:.6g} lbf/ft^2) at or below the limit: unconstrained law")
            return unc
        con = solve_split(state, targets, data, self.q_max_lbf_ft2, unconstrained=unc, guess=self._con,
                          pulses=arc_pulses, max_iter=max_iter)
        if con.status == "inactive":
            self._con = None
            self.q_status, self.q_message = "inactive", con.message
            return unc
        if not con.converged:
            self._latched = self.q_status = "infeasible"
            self.q_message = (f"q_max = {self.q_max_lbf_ft2:.6g} lbf/ft^2 infeasible at t = {state.t0_s:.6g} s "
                              f"({con.message}); fallback: the unconstrained law for the rest of the flight")
            return unc
        if con.t1_s - state.t0_s < self.pass_window_s:
            self._latched = self.q_status = "passed"
            self.q_message = f"touch point passed at t = {state.t0_s:.6g} s: unconstrained law from here on"
            return unc
        if hasattr(self.base, "n_nodes"):
            fo = first_order_split(con, data, sched, n_nodes=self.base.n_nodes)
            if fo["status"] != "ok":
                self._latched = self.q_status = "infeasible"
                self.q_message = "first-order correction along the split path failed; unconstrained law"
                return unc
            self._first = {id(con): fo}
        self._con = con
        self.last_solution = con
        self.q_status, self.q_message = "active", con.message
        return con

    def _unconstrained_keeps_limit(self, unc, state, data, t_pk: float) -> bool:
        """Does flying the unconstrained solution (its pitch program plus today's first-order alpha offset)
        keep the real q, predicted on the full equations of motion, at or below the limit?"""
        from fmus.guidance.qlimit_predict import LinearMultipliers, full_dynamics_peak_q

        lin = LinearMultipliers(unc.lambda_h, unc.c_u, unc.c_w, state.t0_s)
        saved = getattr(self.base, "_alpha", None)
        c = self.base.control(unc, state.t0_s, state.h0_ft, state.V0_ft_s, state.gamma0_rad, state.m0_slug, data)
        if hasattr(self.base, "_alpha"):
            self.base._alpha = saved
        _, lu, lw = lin.multipliers_at(state.t0_s)
        offset = float(c.alpha_rad - angle_of_attack_rad(pitch_angle_rad(lu, lw), state.gamma0_rad))
        q_full, _ = full_dynamics_peak_q(lin, state.t0_s, state.h0_ft, state.V0_ft_s, state.gamma0_rad,
                                         state.m0_slug, t_pk + 5.0, data, alpha_offset_rad=offset)
        self.q_full_lbf_ft2 = q_full
        return bool(q_full <= self.q_max_lbf_ft2)

    def control(self, solution, t_s: float, h_ft: float, V_ft_s: float, gamma_rad: float, m_slug: float, data):
        from fmus.guidance.strategy import Control

        if not isinstance(solution, QLimitSolution):
            return self.base.control(solution, t_s, h_ft, V_ft_s, gamma_rad, m_slug, data)
        lh, lu, lw = solution.multipliers_at(t_s)
        lV0, lg0 = (float(v) for v in cartesian_to_wind_multipliers(lu, lw, V_ft_s, gamma_rad))  # (4.12)-(4.13)
        fo = self._first.get(id(solution))
        if fo is None and not hasattr(self.base, "n_nodes"):
            theta = float(pitch_angle_rad(lu, lw))  # Eq. (4.25)
            return Control(float(angle_of_attack_rad(theta, gamma_rad)), theta, float(lh), lV0, lg0)
        from fmus.guidance.hamiltonian_control import minimize_hamiltonian, vacuum_alpha_rad
        from fmus.guidance.perturbation import engines_at

        if fo is None:
            fo = next(iter(self._first.values()), None)
        lV = lV0 + (float(fo["P1x"][0]) if fo is not None else 0.0)
        lg = lg0 + (float(fo["P1x"][1]) if fo is not None else 0.0)
        n = int(engines_at(t_s, data))
        r = minimize_hamiltonian(lV, lg, h_ft, V_ft_s, gamma_rad, m_slug, n, data,
                                 alpha_start_rad=getattr(self.base, "_alpha", None))
        alpha = r.alpha_rad if r.converged else vacuum_alpha_rad(lV, lg, V_ft_s)
        if hasattr(self.base, "_alpha"):
            self.base._alpha = alpha
        return Control(float(alpha), float(alpha + gamma_rad), float(lh), float(lV), float(lg))
