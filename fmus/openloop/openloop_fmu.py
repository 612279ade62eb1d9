"""The shooting optimum as an open-loop command: FMI 2.0 co-simulation FMU (pythonfmu), class :class:`OpenLoop`.

At ``exit_initialization_mode`` the slave solves the minimum-time shooting
problem (:func:`fmus.openloop.shooting.solve_shooting`) of its own
parameters (initial state, targets, vehicle data), so that an SSP parameter
set changes the case. With a non-empty ``cache_dir`` a stored solution is
used only when the hash of all parameters matches exactly
(:func:`fmus.openloop.io.load_or_solve`); a fresh converged solution is
stored there.

Sampled-data semantics (decided by the lead): ``do_step(t, dt)`` sets the
outputs for the step [t, t + dt]: ``alpha_deg`` is the mean of the optimal
alpha over [t, t + dt] (exact integral of the interpolant; alpha is held at
its end values outside [t0, t_f]), the costates are the optimum's at t, and
``t_f_pred_s`` is the optimum's cut-off time (the name of the guidance
FMU's output, so that a master can place the stage-2 steps on it). After
initialization the outputs hold the values at t0 (alpha at t0 itself).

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

from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from fmus.common.fmi import UnitSlave, register_vehicle_parameters, vehicle_data_from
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


class OpenLoop(UnitSlave):
    """Open-loop playback of the shooting-optimal alpha(t) of NASA CR-4568's full launch problem."""

    description = ("Shooting-optimal (minimum-time) open-loop angle of attack of the ALS launch of NASA "
                   "CR-4568, solved at initialization; outputs the step mean of alpha over [t, t + dt]")
    author = "als-hjb-guidance"
    default_experiment = DefaultExperiment(start_time=35.0, stop_time=370.0, step_size=0.5)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        for name, unit, desc, default in CASE_PARAMETERS:
            setattr(self, name, default)
            self.add_real(name, "parameter", unit, desc)
        self.cache_dir = ""
        self.add_string("cache_dir", "parameter",
                        "folder of cached solutions ('' = no cache); used only on an exact match of all parameters")
        register_vehicle_parameters(self)
        openloop3d.register(self)  # the 3-D option: model_3d, its parameters, output bank_deg
        # Outputs (start values before initialization).
        self.alpha_deg = 0.0
        self.t_f_pred_s = 0.0
        self.weight_f_pred_lb = 0.0
        self.lambda_h = 0.0
        self.lambda_V = 0.0
        self.lambda_gamma = 0.0
        self.status = STATUS_OK
        self.iterations = 0
        self.add_real("alpha_deg", "output", "deg",
                      "angle of attack: mean of the optimal alpha over the step [t, t + dt]")
        self.add_real("t_f_pred_s", "output", "s", "the optimum's engine cut-off (final) time from lift-off")
        self.add_real("weight_f_pred_lb", "output", "lb", "the optimum's final sea-level weight")
        self.add_real("lambda_h", "output", "s/ft",
                      "the optimum's altitude costate d t_f / d h at t (H(t_f) = -1 normalisation)")
        self.add_real("lambda_V", "output", "s2/ft", "the optimum's speed costate d t_f / d V at t")
        self.add_real("lambda_gamma", "output", "s/rad",
                      "the optimum's flight-path-angle costate d t_f / d gamma at t (per radian)")
        self.add_integer("status", "output", "0: optimum available, 2: failed (see the log)")
        self.add_integer("iterations", "output", "Newton iterations of the shooting solve (all continuation steps)")
        self._result = None
        self._error: Optional[str] = None

    # ------------------------------------------------------------------
    def _case_text(self) -> str:
        return ", ".join(f"{name} = {getattr(self, name)!r}" for name, *_ in CASE_PARAMETERS)

    def _problem(self):
        from fmus.openloop.shooting import ShootingProblem

        data = vehicle_data_from(self)
        values = {}
        for name, unit, _, _ in CASE_PARAMETERS:
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"parameter {name} = {v!r} [{unit}]: expected a finite number")
            values[name] = v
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
        self._error = message
        self.status = STATUS_FAILED
        self.log(message, Fmi2Status.error)

    # ------------------------------------------------------------------
    # FMI
    def exit_initialization_mode(self) -> None:
        self._result = None
        self._error = None
        try:
            problem = self._problem()
        except ValueError as exc:
            self._mark_failed(f"initialization failed: {exc}")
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
        self._result = result
        self.status = STATUS_OK
        self._publish(problem.t0_s, None)
        how = "loaded from the cache" if cached else f"solved in {result.wall_time_s:.2f} s"
        self.log(f"optimum {how}: t_f = {result.t_f_s:.6f} s, final weight = {result.weight_f_lb:.1f} lb, "
                 f"{result.iterations} iterations", Fmi2Status.ok)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._result is None:
            self.log(f"doStep(t = {current_time!r} s) refused: {self._error or 'not initialized'}",
                     Fmi2Status.error)
            self.status = STATUS_FAILED
            return False
        t, dt = float(current_time), float(step_size)
        if not (math.isfinite(t) and math.isfinite(dt) and dt >= 0.0):
            self.log(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) refused: expected finite t and dt >= 0",
                     Fmi2Status.error)
            return False
        try:
            self._publish(t, t + dt)
        except Exception as exc:  # noqa: BLE001 (an exception here would be fmi2Fatal)
            self.log(f"doStep(t = {t!r} s, dt = {dt!r} s) failed: {type(exc).__name__}: {exc}", Fmi2Status.error)
            return False
        return True
