"""The HJB guidance as an FMI 2.0 co-simulation FMU (pythonfmu): class :class:`Guidance`.

A thin adapter over :class:`fmus.guidance.law.GuidanceLaw`.

Sampled-data semantics (decided by the lead): ``do_step(t, dt)`` computes the
command from the inputs set at time t (the plant's outputs at t); its outputs
then hold over [t, t + dt]. The master calls guidance.doStep(t_k, dt) before
vehicle.doStep(t_k, dt). ``exit_initialization_mode`` computes a first
solution from the inputs and parameters, so that the outputs are valid at the
start time. The FMU's time is its own: the setupExperiment start time plus the
steps taken; a ``currentCommunicationPoint`` more than 1e-6 s away from it is
refused (no rollback).

Outputs change only in ``do_step`` and at initialization, never when an input
is set: every output is declared with ``dependencies=""`` (no direct
feedthrough).

Errors. pythonfmu 0.7.0 maps ``do_step`` returning False to fmi2Discard and
any Python exception to fmi2Fatal. So a bad input (NaN/inf, V <= 0,
weight <= 0) or an invalid parameter (unknown ``order``, NaN target, bad
vehicle datum) is logged with ``self.log(message, Fmi2Status.error)`` naming
the variable and its value, and ``do_step`` returns False with the outputs
left unchanged. A guidance solve that fails is not an FMI error: it is the
``status`` output (1 fallback, 2 failed), logged as a warning.

No module-level mutable state.
"""
from __future__ import annotations

import math
import time
from typing import Optional

from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Status

from fmus.common.fmi import UnitSlave, register_vehicle_parameters, vehicle_data_from
from fmus.guidance import guidance_fmu3d
from fmus.guidance.law import DEFAULT_FREEZE_TIME_TO_GO_S
from fmus.guidance.limits import check_state_inputs

#: |currentCommunicationPoint - own time| accepted by doStep, s.
TIME_TOL_S = 1e-6

#: Default inputs: the report's initial state at t0 = 35 s (chapter 7, ERRATA 1-2).
DEFAULT_INPUTS = (("h_ft", "ft", "altitude h (from the plant)", 9406.0),
                  ("V_ft_s", "ft/s", "speed V (from the plant)", 660.0),
                  ("gamma_deg", "deg", "flight-path angle gamma (from the plant)", 58.0),
                  ("weight_lb", "lb", "sea-level weight m g_s (from the plant)", 3021107.44))


class Guidance(UnitSlave):
    """Approximate optimal HJB launch guidance of NASA CR-4568 (zeroth order: chapter 4)."""

    description = ("Approximate optimal HJB guidance of NASA CR-4568 (zeroth order: closed-form vacuum "
                   "flat-Earth extremal, Newton on (lambda_h, C_u, C_w, t_f)); sampled data: the command of "
                   "doStep(t, dt) is computed from the inputs at t and holds over [t, t + dt]")
    author = "als-hjb-guidance"
    default_experiment = DefaultExperiment(start_time=35.0, stop_time=372.0, step_size=0.5)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        for name, unit, desc, value in DEFAULT_INPUTS:
            setattr(self, name, value)
            self.add_real(name, "input", unit, desc)
        # Parameters.
        self.order = "zeroth"
        self.h_f_ft = 486080.0
        self.V_f_ft_s = 25770.0
        self.gamma_f_deg = 0.0
        self.freeze_time_to_go_s = DEFAULT_FREEZE_TIME_TO_GO_S
        self.add_string("order", "parameter",
                        "guidance order: zeroth (chapter 4); first, first_pulse, first_pulse_body (chapters 5-7); "
                        "first_ch8, first_pulse_ch8 (chapter 8 multipliers, Table 8.2); first_pulse_plus "
                        "(first_pulse plus a second-order term in stage 1; ours, not the report's)")
        # Tunable: retargeting in flight (chapter 9), e.g. by a scenario event of the master.
        self.add_real("h_f_ft", "parameter", "ft", "target altitude at cut-off (tunable)", tunable=True)
        self.add_real("V_f_ft_s", "parameter", "ft/s", "target speed at cut-off (tunable)", tunable=True)
        self.add_real("gamma_f_deg", "parameter", "deg", "target flight-path angle at cut-off (tunable)",
                      tunable=True)
        self.add_real("freeze_time_to_go_s", "parameter", "s",
                      "end game: when the predicted time-to-go is below this, hold the last solution and fly "
                      f"its open-loop law (default {DEFAULT_FREEZE_TIME_TO_GO_S} s: only a step starting closer "
                      "than that to cut-off; 0: re-solve at every step)")
        self.q_max_lbf_ft2 = 0.0
        self.add_real("q_max_lbf_ft2", "parameter", "lbf/ft2",
                      "dynamic-pressure limit on the predicted path (Appendix C; 0: none)")
        register_vehicle_parameters(self)
        guidance_fmu3d.register(self)  # the 3-D option (Appendix A): off by default
        # Outputs.
        self.alpha_deg = 0.0
        self.theta_p_deg = 0.0
        self.lambda_V = 0.0
        self.lambda_gamma = 0.0
        self.lambda_h = 0.0
        self.t_f_pred_s = 0.0
        self.weight_f_pred_lb = 0.0
        self.status = 2
        self.iterations = 0
        self.update_time_s = 0.0
        self.add_real("alpha_deg", "output", "deg", "commanded angle of attack alpha = theta_p - gamma")
        self.add_real("theta_p_deg", "output", "deg", "commanded thrust pitch angle theta_p (Eq. 4.25)")
        self.add_real("lambda_V", "output", "s2/ft",
                      "speed multiplier lambda_V = d t_f / d V (minimum-time normalisation H(t_f) = -1)")
        self.add_real("lambda_gamma", "output", "s/rad", "flight-path-angle multiplier lambda_gamma = d t_f / d gamma")
        self.add_real("lambda_h", "output", "s/ft", "altitude multiplier lambda_h = d t_f / d h")
        self.add_real("t_f_pred_s", "output", "s", "predicted engine cut-off time from lift-off")
        self.add_real("weight_f_pred_lb", "output", "lb", "predicted sea-level weight at cut-off")
        self.add_integer("status", "output",
                         "guidance status: 0 converged, 1 fallback (last good solution flown open loop), "
                         "2 failed (no solution: alpha = 0), 3 frozen (end game: last solution held)")
        self.add_integer("iterations", "output", "Newton iterations of the last update")
        self.add_real("update_time_s", "output", "s", "wall time of the last guidance update")
        self.q_limit_status = 0
        self.add_integer("q_limit_status", "output",
                         "dynamic-pressure limit: 0 off, 1 inactive (predicted peak below), 2 active (split "
                         "path, Appendix C), 3 passed (unconstrained law after the touch point), 4 infeasible "
                         "(unconstrained law flown)")

        self._law = None
        self._error: Optional[str] = None
        self._time_s: Optional[float] = None
        self._start_time_s = float(type(self).default_experiment.start_time)
        # Start values of the outputs: the default case's first solution.
        self._make_law()
        if self._error is None:
            self._time_s = self._start_time_s
            self._update(self._start_time_s)

    # ------------------------------------------------------------------
    def _make_law(self) -> None:
        """The law from the parameters; on failure ``self._error`` names the bad parameter."""
        from fmus.guidance.law import GuidanceLaw

        try:
            data = vehicle_data_from(self)
            targets = self._targets()
            freeze = float(self.freeze_time_to_go_s)
            if not (math.isfinite(freeze) and freeze >= 0.0):
                raise ValueError(f"parameter freeze_time_to_go_s = {freeze!r} [s]: expected a finite number >= 0")
            order = self.order.decode() if isinstance(self.order, bytes) else str(self.order)
            if guidance_fmu3d.enabled(self):
                law = guidance_fmu3d.make_law(self, order, targets, data, freeze)
            else:
                try:
                    law = GuidanceLaw(order, targets, data, freeze_time_to_go_s=freeze,
                                      q_max_lbf_ft2=float(self.q_max_lbf_ft2))
                except ValueError as exc:
                    raise ValueError(f"parameter {exc}") from None
        except (ValueError, TypeError, ArithmeticError) as exc:
            self._error = f"initialization failed: {exc}"
            self._law = None
            return
        self._law = law
        self._data = data
        self._error = None

    def _targets(self):
        """The targets from the (tunable) parameters; ValueError naming a non-finite one or V_f_ft_s <= 0."""
        from fmus.guidance.bvp import Targets

        vals = {}
        for name, unit in (("h_f_ft", "ft"), ("V_f_ft_s", "ft/s"), ("gamma_f_deg", "deg")):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"parameter {name} = {v!r} [{unit}]: expected a finite number")
            vals[name] = v
        if not vals["V_f_ft_s"] > 0.0:
            raise ValueError(f"parameter V_f_ft_s = {vals['V_f_ft_s']!r} [ft/s]: expected > 0")
        return Targets(vals["h_f_ft"], vals["V_f_ft_s"], math.radians(vals["gamma_f_deg"]))

    def _inputs(self) -> tuple[float, float, float, float]:
        """(h ft, V ft/s, gamma rad, m slug) from the inputs; ValueError naming a bad one."""
        vals = check_state_inputs({name: getattr(self, name) for name, _, _, _ in DEFAULT_INPUTS})
        return (vals["h_ft"], vals["V_ft_s"], math.radians(vals["gamma_deg"]),
                vals["weight_lb"] / self._data.g_s_ft_s2)

    def _retarget(self, t_s: float) -> None:
        """Pass changed (tunable) targets to the law before an update (retargeting, chapter 9).

        The next solve is warm-started from the last solution (for the old targets); if it
        fails, the law's fallback holds that last good solution (status 1) and the
        following steps keep re-solving for the new targets. Raises ValueError naming a
        non-finite target or V_f_ft_s <= 0 (the step is then refused, targets unchanged).
        """
        new = self._targets()
        if guidance_fmu3d.enabled(self):
            if guidance_fmu3d.retarget(self, new):
                self.log(f"t = {t_s!r} s: new 3-D targets {self._law.targets!r}", Fmi2Status.ok)
            return
        if new != self._law.targets:
            self._law.targets = new
            self.log(f"t = {t_s!r} s: new targets h_f_ft = {float(self.h_f_ft)!r}, "
                     f"V_f_ft_s = {float(self.V_f_ft_s)!r}, gamma_f_deg = {float(self.gamma_f_deg)!r}",
                     Fmi2Status.ok)

    def _update(self, t_s: float) -> None:
        """One guidance update at ``t_s`` from the current inputs; sets every output.

        Raises ValueError (naming the variable) on a bad input.
        """
        h, V, gamma, m = self._inputs()
        wall0 = time.perf_counter()
        if guidance_fmu3d.enabled(self):
            out = guidance_fmu3d.update(self, t_s, h, V, gamma, m)
            self.update_time_s = time.perf_counter() - wall0
            if out.status in (1, 2):
                self.log(f"t = {t_s!r} s: guidance {out.status_name}: {out.message}", Fmi2Status.warning)
            return
        out = self._law.update(t_s, h, V, gamma, m)
        self.alpha_deg = math.degrees(out.alpha_rad)
        self.theta_p_deg = math.degrees(out.theta_p_rad)
        self.lambda_V = out.lambda_V
        self.lambda_gamma = out.lambda_gamma
        self.lambda_h = out.lambda_h
        self.t_f_pred_s = out.t_f_pred_s
        self.weight_f_pred_lb = out.weight_f_pred_lb
        self.status = int(out.status)
        self.iterations = int(out.iterations)
        self.q_limit_status = int(getattr(self._law.strategy, "q_status_code", 0))
        self.update_time_s = time.perf_counter() - wall0
        if out.status in (1, 2):
            self.log(f"t = {t_s!r} s: guidance {out.status_name}: {out.message}", Fmi2Status.warning)

    # ------------------------------------------------------------------
    # FMI
    def setup_experiment(self, start_time: float, stop_time: Optional[float], tolerance: Optional[float]) -> None:
        self._start_time_s = float(start_time)

    def exit_initialization_mode(self) -> None:
        try:
            self._make_law()
            if self._error is not None:
                self.log(self._error, Fmi2Status.error)
                return
            if not math.isfinite(self._start_time_s):
                self._error = f"initialization failed: startTime = {self._start_time_s!r} s is not finite"
                self.log(self._error, Fmi2Status.error)
                return
            self._time_s = self._start_time_s
            self._update(self._time_s)
        except ValueError as exc:  # bad inputs at t0: reported, the first doStep checks them again
            self.log(f"initialization: no first solution at t = {self._start_time_s!r} s: {exc}", Fmi2Status.error)
        except Exception as exc:  # noqa: BLE001 (an exception would be fmi2Fatal)
            self._error = f"initialization failed: {type(exc).__name__}: {exc}"
            self.log(self._error, Fmi2Status.error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._error is not None or self._law is None or self._time_s is None:
            return self._fail(self._error or "doStep before initialization")
        try:
            t = float(current_time)
            dt = float(step_size)
            if not (math.isfinite(dt) and dt > 0.0):
                raise ValueError(f"communicationStepSize = {step_size!r} [s]: expected a finite number > 0")
            if not (math.isfinite(t) and abs(t - self._time_s) <= TIME_TOL_S):
                raise ValueError(f"currentCommunicationPoint = {current_time!r} s but the guidance is at "
                                 f"t = {self._time_s!r} s (no rollback)")
            self._retarget(self._time_s)
            self._update(self._time_s)
        except ValueError as exc:
            return self._fail(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) refused: {exc}")
        except Exception as exc:  # noqa: BLE001 (anything else would be fmi2Fatal)
            return self._fail(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) failed: "
                              f"{type(exc).__name__}: {exc}")
        self._time_s = self._time_s + dt
        return True

