"""Open-loop first-order multipliers of chapters 5, 6 and 8 and the shooting costates (Table 8.1, Figs. 8.2-8.3)."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from orchestrator.comparison import tables as tb
from orchestrator.comparison.case import Case, p_scale_slug_s


def _trace_of(t: np.ndarray, P_V: np.ndarray, P_gamma: np.ndarray) -> dict:
    return {"P_V": (t, P_V), "P_gamma": (t, P_gamma)}


def open_loop_multipliers(case: Case, shooting_result=None, n_profile: int = 200
                          ) -> tuple[list[tb.MultiplierResult], dict, list[str]]:
    """Open-loop P_V, P_gamma at t0 (35 s) and at staging for every method of Table 8.1 (ERRATA 4 units).

    * HJB first / HJB pulse (chapters 5-6): one update of
      :class:`fmus.guidance.law.GuidanceLaw` (orders ``first``, ``first_pulse``)
      from the state: its corrected multipliers at that state;
    * new first / new pulse (chapter 8): :func:`fmus.guidance.chapter8.first_order_multipliers_ch8`
      on the same zeroth-order solution (and the same pulses) the law solved;
    * shooting: the optimum's costates at t0, and at staging those of a
      shooting solve from the optimum's staging state (warm-started from the
      optimum's costates there; by the principle of optimality the two agree,
      see the notes).

    The staging state is the shooting optimum's at ``t_stage_s`` with the mass
    just after the drop.

    Returns
    -------
    (list of MultiplierResult, {"8.2": {method: trace}, "8.3": {...}}, notes)
        The traces are open-loop profiles P_V(t), P_gamma(t): the shooting
        costates and the zeroth-order multipliers along the zeroth-order paths.
    """
    from fmus.guidance.chapter8 import ZerothConstants, first_order_multipliers_ch8
    from fmus.guidance.law import GuidanceLaw
    from fmus.openloop import shooting
    from fmus.vehicle import model

    data = case.data
    k = p_scale_slug_s(data)
    notes: list[str] = []
    results: list[tb.MultiplierResult] = []
    profiles: dict[str, dict] = {"8.2": {}, "8.3": {}}
    ts = data.t_stage_s
    points = [("8.3", case.t0_s, case.h0_ft, case.V0_ft_s, case.gamma0_rad, case.m0_slug)]
    shoot_ok = shooting_result is not None and shooting_result.success
    if shoot_ok:
        hs, Vs, gs = (float(x) for x in shooting_result.states_at(ts))
        ms = float(model.mass_slug(ts, case.t0_s, case.m0_slug, data))
        points.append(("8.2", ts, hs, Vs, gs, ms))
    else:
        notes.append("Table 8.1 at staging: not computed (no converged shooting solution for the staging state)")
    for fig, t0, h0, V0, g0, m0 in points:
        stage = 1 if t0 < ts else 2
        for order, hjb, ch8 in (("first", "hjb_first", "ch8_first"), ("first_pulse", "hjb_pulse", "ch8_pulse")):
            law = GuidanceLaw(order, targets=case.targets(), data=data)
            out = law.update(t0, h0, V0, g0, m0, stage=stage)
            ok = out.status_name == "converged"
            results.append(tb.MultiplierResult(hjb, t0, k * out.lambda_V, k * out.lambda_gamma,
                                               "ok" if ok else f"{out.status_name}: {out.message}"))
            if not ok:
                results.append(tb.MultiplierResult(ch8, t0, math.nan, math.nan, f"no zeroth-order solution: {out.message}"))
                continue
            sol = out.solution
            c = ZerothConstants(t0, h0, V0, g0, m0, sol.lambda_h, sol.c_u, sol.c_w, sol.t_f_s)
            tt = np.linspace(t0, sol.t_f_s, n_profile)
            r8 = first_order_multipliers_ch8(c, data, pulses=law.strategy.last_pulses,
                                             targets=(case.h_f_ft, case.V_f_ft_s, case.gamma_f_rad),
                                             profile_times_s=tt)
            results.append(tb.MultiplierResult(ch8, t0, k * r8.lambda_V, k * r8.lambda_gamma,
                                               "ok" if r8.status == "ok" else f"{r8.status}: {r8.message}"))
            if r8.status == "ok" and r8.profile is not None:  # the open-loop first-order solution (8.30)
                pr = r8.profile
                profiles[fig][ch8] = _trace_of(pr["t_s"], k * np.asarray(pr["lambda_V"]),
                                               k * np.asarray(pr["lambda_gamma"]))
            ps = sol.evaluate(tt)
            label = "zeroth_vacuum" if order == "first" else "zeroth_pulse"
            profiles[fig][label] = _trace_of(tt, k * ps.lambda_V, k * ps.lambda_gamma)
        if shoot_ok:
            if stage == 1:
                res = shooting_result
                lam = shooting_result.lam0
            else:
                prob = replace(shooting_result.problem, t0_s=ts, h0_ft=h0, V0_ft_s=V0, gamma0_rad=g0,
                               weight0_lb=float(model.weight_lb(m0, data)))
                guess = shooting.ShootingGuess(tuple(float(v) for v in shooting_result.costates_at(ts)),
                                               float(shooting_result.t_f_s), "optimum at staging")
                res = shooting.solve_shooting(prob, guess)
                lam = res.lam0
                along = k * np.asarray(shooting_result.costates_at(ts))[1:]
                if res.success:
                    notes.append(f"Shooting from the staging state: P_V {k * lam[1]:.5f}, P_gamma {k * lam[2]:.3f}; "
                                 f"the 35-s optimum's costates there: {along[0]:.5f}, {along[1]:.3f} "
                                 f"(principle of optimality); t_f {res.t_f_s:.4f} s vs {shooting_result.t_f_s:.4f} s")
            st = "ok" if res.success else f"failed: {res.message}"
            results.append(tb.MultiplierResult("shooting", t0, k * float(lam[1]), k * float(lam[2]), st))
            if res.success:
                tt = np.linspace(t0, res.t_f_s, n_profile)
                lamt = np.asarray(res.costates_at(tt))
                profiles[fig]["shooting"] = _trace_of(tt, k * lamt[:, 1], k * lamt[:, 2])
        else:
            results.append(tb.MultiplierResult("shooting", t0, math.nan, math.nan, "no converged shooting solution"))
    notes.append("Figs. 8.2-8.3: open-loop profiles: the shooting costates, the zeroth-order multipliers along "
                 "the vacuum and the pulse paths, and the chapter 8 first-order solution lambda_0 + lambda_1 "
                 "along them (Eq. 8.30, as the report's figures); the chapter 5 values exist at t0 only "
                 "(markers).")
    return results, profiles, notes
