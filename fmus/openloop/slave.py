"""The shooting optimum as an open-loop command, for the FMI 2.0 and 3.0 adapters: class :class:`OpenLoopSlave`.

:data:`VARIABLES` is the one table of its FMI variables; ``fmus/openloop/openloop_fmu.py``
(FMI 2.0, pythonfmu) and ``fmus/openloop/openloop_fmu3.py`` (FMI 3.0, pythonfmu3) put it
on their FMI base class.

At ``exit_initialization_mode`` the slave solves the minimum-time shooting
problem (:func:`fmus.openloop.shooting.solve_shooting`) of its own
parameters (initial state, targets, vehicle data), so that an SSP parameter
set changes the case. With a non-empty ``cache_dir`` a stored solution is
used only when the hash of all parameters matches exactly
(:func:`fmus.openloop.io.load_or_solve`); a fresh converged solution is
stored there. With ``q_max_lbf_ft2`` > 0 the optimum under that dynamic-pressure
limit is solved from it (:func:`fmus.openloop.constrained.solve_q_limited`, not
cached) and played back instead. With ``model_3d`` true the 3-D rotating-Earth
optimum (:mod:`fmus.openloop.openloop3d`, started from the 2-D one) is played
back, with the output ``bank_deg``.

Sampled-data semantics (decided by the lead): ``do_step(t, dt)`` sets the
outputs for the step [t, t + dt]: ``alpha_deg`` is the mean of the optimal
alpha over [t, t + dt] (exact integral of the interpolant; alpha is held at
its end values outside [t0, t_f]), the costates are the optimum's at t, and
``t_f_pred_s`` is the optimum's cut-off time (the name of the guidance
FMU's output, so that a master can place the stage-2 steps on it). After
initialization the outputs hold the values at t0 (alpha at t0 itself).

Initial values: every output is ``initial="calculated"`` from the parameters:
reading one in initialization mode solves the case (kept while the parameters
hold; ``exit_initialization_mode`` reuses it), so the values read there are the
values after it. FMU state: the table variables plus the solution
(:data:`OpenLoopSlave.STATE_ATTRS`; ``_result`` is the 2-D, the q-limited or the
3-D solution, whichever is played back): a restored instance plays the same optimum
back without solving again.

No inputs: the command depends on time only. Declaring plant-state inputs
that are ignored would let a system structure wire a feedback that does not
exist; the open-loop system structure simply leaves the plant state
unconnected.

Errors: invalid parameters or a shooting failure are logged (error status)
naming the case, ``status`` is set to 2 and every ``do_step`` returns False
(fmi2Discard in pythonfmu 0.7.0); no exception leaves the slave (that would
be fmi2Fatal).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

from fmus.common.slave import SlaveCore, output, parameter, vehicle_data_from, vehicle_parameters
from fmus.openloop import openloop3d

#: Parameters of the case: (name, unit, description, default).
CASE_PARAMETERS: tuple[tuple[str, str, str, float], ...] = (
    ("t0_s", "s", "initial time from lift-off", 35.0),
    ("h0_ft", "ft", "initial altitude (ERRATA 1)", 9406.0),
    ("V0_ft_s", "ft/s", "initial speed (ERRATA 1)", 660.0),
    ("gamma0_deg", "deg", "initial flight-path angle", 58.0),
    ("weight0_lb", "lb", "initial sea-level weight at t0_s (a stage-2 weight if t0_s >= t_stage_s)", 3021107.44),
    ("h_f_ft", "ft", "target altitude at cut-off", 486080.0),
    ("V_f_ft_s", "ft/s", "target speed at cut-off", 25770.0),
    ("gamma_f_deg", "deg", "target flight-path angle at cut-off", 0.0),
)

STATUS_OK = 0
STATUS_FAILED = 2

DESCRIPTION = ("Shooting-optimal (minimum-time) open-loop angle of attack of the ALS launch of NASA "
               "CR-4568, solved at initialization; outputs the step mean of alpha over [t, t + dt]. "
               "Needs a Python 3 with numpy and scipy on the host")

#: The FMI variables.
VARIABLES = (
    *(parameter(name, unit, desc, default) for name, unit, desc, default in CASE_PARAMETERS),
    parameter("q_max_lbf_ft2", "lbf/ft2", "dynamic-pressure limit of the optimum (CR-4568 App. C: a touch point, "
              "fmus.openloop.constrained); 0 = none (the unconstrained optimum)", 0.0),
    parameter("cache_dir", "", "folder of cached solutions ('' = no cache); used only on an exact match of all "
              "parameters", ""),
    *vehicle_parameters(),
    output("alpha_deg", "deg", "angle of attack: mean of the optimal alpha over the step [t, t + dt]"),
    output("t_f_pred_s", "s", "the optimum's engine cut-off (final) time from lift-off"),
    output("weight_f_pred_lb", "lb", "the optimum's final sea-level weight"),
    output("lambda_h", "s/ft", "the optimum's altitude costate d t_f / d h at t (H(t_f) = -1 normalisation)"),
    output("lambda_V", "s2/ft", "the optimum's speed costate d t_f / d V at t"),
    output("lambda_gamma", "s/rad", "the optimum's flight-path-angle costate d t_f / d gamma at t (per radian)"),
    output("status", "", "0: optimum available, 2: failed (see the log)", type=int),
    output("iterations", "", "Newton iterations of the shooting solve (all continuation steps)", type=int),
    *openloop3d.VARIABLES_3D,  # the 3-D option: model_3d, its parameters, output bank_deg
)


class OpenLoopSlave(SlaveCore):
    """Open-loop playback of the shooting-optimal alpha(t) of NASA CR-4568's full launch problem."""

    VARIABLES = VARIABLES
    STATE_ATTRS = ("_result", "_error", "_init_signature", "_init_messages", "_time_s")
    STATE_VERSION = 1

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._declare_variables()
        self._result = None
        self._error: Optional[str] = None
        self._init_signature: Optional[tuple] = None
        self._init_messages: tuple = ()
        self._time_s: Optional[float] = None  # end of the last step, s

    def _independent_time_s(self) -> float:
        return self._time_s if self._time_s is not None else float(self.t0_s)

    # ------------------------------------------------------------------
    def _case_text(self) -> str:
        return ", ".join(f"{name} = {getattr(self, name)!r}" for name, *_ in CASE_PARAMETERS)

    def _problem(self):
        from fmus.openloop.shooting import ShootingProblem
        from fmus.vehicle.integrate import check_finite

        data = vehicle_data_from(self)
        values = {name: check_finite(f"parameter {name}", getattr(self, name), unit)
                  for name, unit, _, _ in CASE_PARAMETERS}
        p = ShootingProblem(t0_s=values["t0_s"], h0_ft=values["h0_ft"], V0_ft_s=values["V0_ft_s"],
                            gamma0_rad=math.radians(values["gamma0_deg"]), weight0_lb=values["weight0_lb"],
                            h_f_ft=values["h_f_ft"], V_f_ft_s=values["V_f_ft_s"],
                            gamma_f_rad=math.radians(values["gamma_f_deg"]), data=data)
        p.validate()
        return p

    def _publish(self, t_s: float, t_end_s: Optional[float]) -> None:
        r = self._result
        if t_end_s is None:
            a = float(r.alpha(t_s))
        else:
            a = r.alpha_mean(t_s, t_end_s)
        lam = r.costates_at(t_s)
        self.alpha_deg = math.degrees(a)
        if len(lam) == 5:  # 3-D: (h, lat, V, gamma, chi)
            lam = (lam[0], lam[2], lam[3])
            self.bank_deg = math.degrees(r.bank(t_s) if t_end_s is None else r.bank_mean(t_s, t_end_s))
        self.lambda_h, self.lambda_V, self.lambda_gamma = (float(v) for v in lam)
        self.t_f_pred_s = float(r.t_f_s)
        self.weight_f_pred_lb = float(r.weight_f_lb)

    def _mark_failed(self, message: str) -> None:
        """Initialization failed with ``message`` (logged at exit_initialization_mode)."""
        self._error = message
        self.status = STATUS_FAILED
        self._init_messages = (("error", message),)

    # ------------------------------------------------------------------
    # Initialization
    def _initial_outputs(self) -> None:
        """Solve the case of the current parameters (kept while they hold); messages logged at exit."""
        sig = self._signature(v.name for v in self.VARIABLES if v.causality == "parameter")
        if sig == self._init_signature:
            return
        self._init_signature = sig
        self._result = None
        self._error = None
        msgs: list = []
        self._init_messages = ()
        try:
            problem = self._problem()
        except ValueError as exc:
            self._mark_failed(f"initialization failed: {exc}")
            return
        q_max = float(self.q_max_lbf_ft2)
        if not (math.isfinite(q_max) and q_max >= 0.0):
            self._mark_failed(f"initialization failed: parameter q_max_lbf_ft2 = {q_max!r} [lbf/ft2]: "
                              "expected a finite number >= 0 (0 = no limit)")
            return
        if q_max > 0.0 and bool(self.model_3d):
            self._mark_failed(f"initialization failed: parameter q_max_lbf_ft2 = {q_max!r} [lbf/ft2] with "
                              "model_3d: the q-limited optimum is 2-D only (expected q_max_lbf_ft2 = 0 in 3-D)")
            return
        try:
            from fmus.openloop.io import load_or_solve

            cache = str(self.cache_dir).strip()
            result, cached = load_or_solve(problem, Path(cache) if cache else None)
        except Exception as exc:  # noqa: BLE001 (an exception here would be fmi2Fatal)
            self._mark_failed(f"shooting solve raised {type(exc).__name__}: {exc} (case: {self._case_text()})")
            return
        if result.success and bool(self.model_3d):
            try:
                p3 = openloop3d.problem_3d(self, problem)
                result, cached = openloop3d.solve_cached(p3, result, Path(cache) if cache else None)
            except ValueError as exc:
                self._mark_failed(f"initialization failed: {exc}")
                return
            except Exception as exc:  # noqa: BLE001 (an exception here would be fmi2Fatal)
                self._mark_failed(f"3-D shooting solve raised {type(exc).__name__}: {exc} "
                                  f"(case: {self._case_text()})")
                return
        self.iterations = int(result.iterations)
        if not result.success:
            self._mark_failed(f"shooting failed for the case {self._case_text()}: {result.message} "
                              f"(iterations {result.iterations}, residuals {result.residuals})")
            return
        how = "loaded from the cache" if cached else f"solved in {result.wall_time_s:.2f} s"
        if q_max > 0.0:
            try:
                from fmus.openloop.constrained import solve_q_limited

                con = solve_q_limited(problem, q_max, unconstrained=result)
            except Exception as exc:  # noqa: BLE001 (an exception here would be fmi2Fatal)
                self._mark_failed(f"q-limited solve (q_max_lbf_ft2 = {q_max!r}) raised {type(exc).__name__}: "
                                  f"{exc} (case: {self._case_text()})")
                return
            if not con.success:
                self._mark_failed(f"q-limited optimum (q_max_lbf_ft2 = {q_max!r}) failed for the case "
                                  f"{self._case_text()}: {con.message}")
                return
            how = (f"unconstrained optimum {how}, q-limited optimum (q_max = {q_max:g} lbf/ft2: {con.message}, "
                   f"peak {con.max_q_lbf_ft2:.4f} lbf/ft2 at {con.t_max_q_s:.3f} s) in {con.wall_time_s:.2f} s")
            result = con.playback()
        self._result = result
        self.status = STATUS_OK
        self._publish(problem.t0_s, None)
        msgs.append(("info", f"optimum {how}: t_f = {result.t_f_s:.6f} s, final weight = "
                             f"{result.weight_f_lb:.1f} lb, {result.iterations} iterations"))
        self._init_messages = tuple(msgs)

    # ------------------------------------------------------------------
    # FMI
    def exit_initialization_mode(self) -> None:
        self._initialized = True
        try:
            self._initial_outputs()
        except Exception as exc:  # noqa: BLE001 (an exception would be fmi2Fatal)
            self._error = f"initialization failed: {type(exc).__name__}: {exc}"
            self._init_messages = (("error", self._error),)
        for level, message in self._init_messages:
            (self._log_error if level == "error" else self._log_info)(message)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._state_error is not None:
            return self._fail(self._state_error)
        if self._result is None:
            self._log_error(f"doStep(t = {current_time!r} s) refused: {self._error or 'not initialized'}")
            self.status = STATUS_FAILED
            return False
        t, dt = float(current_time), float(step_size)
        if not (math.isfinite(t) and math.isfinite(dt) and dt >= 0.0):
            return self._fail(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) refused: expected finite t "
                              "and dt >= 0")
        try:
            self._publish(t, t + dt)
            self._time_s = t + dt
        except Exception as exc:  # noqa: BLE001 (an exception here would be fmi2Fatal)
            return self._fail(f"doStep(t = {t!r} s, dt = {dt!r} s) failed: {type(exc).__name__}: {exc}")
        return True
