"""The HJB guidance's FMU behaviour, for the FMI 2.0 and FMI 3.0 adapters: class :class:`GuidanceSlave`.

A thin layer over :class:`fmus.guidance.law.GuidanceLaw`; :data:`VARIABLES` is
the one table of its FMI variables (adding one is one line), put on the FMI
base class by ``fmus/guidance/guidance_fmu.py`` (FMI 2.0, pythonfmu) and
``fmus/guidance/guidance_fmu3.py`` (FMI 3.0, pythonfmu3).

Sampled-data semantics (decided by the lead): ``do_step(t, dt)`` computes the
command from the inputs set at time t (the plant's outputs at t); its outputs
then hold over [t, t + dt]. The master calls guidance.doStep(t_k, dt) before
vehicle.doStep(t_k, dt). The FMU's time is its own: the experiment's start
time plus the steps taken; a ``currentCommunicationPoint`` more than 1e-6 s
away from it is refused (to go back, set an FMU state).

Initial values: every output is ``initial="calculated"``, a function of the
parameters and the inputs: the first solution at the start time, computed when
an output is read in initialization mode (a fresh law, cold start; the result
is kept for the same parameters, inputs and start time) and by
``exit_initialization_mode`` (which reuses it), so the values read in
initialization mode are the values after it. ``update_time_s`` is the wall
time of that update (a measurement of this run, not a start value).

Engine what-if: by default the guidance keeps its nominal engine model when
the plant's ``isp_scale`` changes (it adapts by feedback). Its own tunable
``isp_scale`` (the same meaning, :func:`fmus.vehicle.model.with_isp_scale`)
tells it: from the next update on the law solves with the scaled data
(``law.data``, read at every update), warm-started from its last solution.
A NaN, infinite or out-of-range value refuses that ``doStep`` naming it.

FMU state: the table variables plus the law (its last solution, the order's
warm start, solution history and pulse data), the vehicle data (nominal and
as flown, with their ``isp_scale``), the time, the experiment start
time and the initialization bookkeeping (:data:`GuidanceSlave.STATE_ATTRS`); with the
3-D option the law in ``_law`` is a :class:`~fmus.guidance.law_3d.GuidanceLaw3D`
(its solution, warm start and pulse data are pickled with it), and with a
dynamic-pressure limit the law's q-limit strategy (split path, touch point,
status) is part of the law as well.

3-D option (Appendix A, :mod:`fmus.guidance.guidance_fmu3d`): parameter
``model_3d`` true flies :class:`~fmus.guidance.law_3d.GuidanceLaw3D` with the
extra inputs ``latitude_deg``, ``longitude_deg``, ``heading_deg``, the
parameters ``inclination_f_deg`` (tunable) and ``earth_rate_rad_s``, and the
outputs ``bank_deg``, ``psi_deg``, ``node_deg``.

Outputs change only in ``do_step`` and at initialization, never when an input
is set: every output is declared with ``dependencies=""`` (no direct
feedthrough).

Errors. pythonfmu 0.7.0 maps ``do_step`` returning False to fmi2Discard and
any Python exception to fmi2Fatal. So a bad input (NaN/inf, V <= 0,
weight <= 0) or an invalid parameter (unknown ``order``, NaN target, bad
vehicle datum) is logged at error level naming the variable and its value,
and ``do_step`` returns False with the outputs left unchanged. A guidance
solve that fails is not an FMI error: it is the ``status`` output (1 fallback,
2 failed), logged as a warning.

No module-level mutable state.
"""
from __future__ import annotations

import math
import time
from typing import Optional

from fmus.common.slave import SlaveCore, input_, output, parameter, vehicle_data_from, vehicle_parameters
from fmus.guidance import guidance_fmu3d
from fmus.guidance.law import DEFAULT_FREEZE_TIME_TO_GO_S
from fmus.guidance.limits import check_state_inputs, state_inputs_ok
from fmus.vehicle.model import ISP_SCALE_MAX, check_isp_scale, with_isp_scale

#: |currentCommunicationPoint - own time| accepted by doStep, s.
TIME_TOL_S = 1e-6
#: Start time when no experiment sets one, s.
DEFAULT_START_TIME_S = 35.0

DESCRIPTION = ("Approximate optimal HJB guidance of NASA CR-4568 (zeroth order: closed-form vacuum "
               "flat-Earth extremal, Newton on (lambda_h, C_u, C_w, t_f); first order and pulses: chapters 5-7); "
               "sampled data: the command of doStep(t, dt) is computed from the inputs at t and holds over "
               "[t, t + dt]. Needs a Python 3 with numpy and scipy on the host")

#: Inputs (name, unit): the plant state.
INPUT_UNITS = (("h_ft", "ft"), ("V_ft_s", "ft/s"), ("gamma_deg", "deg"), ("weight_lb", "lb"))

#: The FMI variables. Default inputs: the report's initial state at t0 = 35 s (chapter 7, ERRATA 1-2).
VARIABLES = (
    input_("h_ft", "ft", "altitude h (from the plant)", 9406.0),
    input_("V_ft_s", "ft/s", "speed V (from the plant)", 660.0),
    input_("gamma_deg", "deg", "flight-path angle gamma (from the plant)", 58.0),
    input_("weight_lb", "lb", "sea-level weight m g_s (from the plant)", 3021107.44),
    parameter("order", "", "guidance order: zeroth (chapter 4); first, first_pulse, first_pulse_body (chapters 5-7); "
              "first_ch8, first_pulse_ch8 (chapter 8 multipliers, Table 8.2); first_pulse_plus "
              "(first_pulse plus a second-order term in stage 1; ours, not the report's)", "zeroth"),
    # Tunable: retargeting in flight (chapter 9), e.g. by a scenario event of the master.
    parameter("h_f_ft", "ft", "target altitude at cut-off (tunable)", 486080.0, tunable=True),
    parameter("V_f_ft_s", "ft/s", "target speed at cut-off (tunable)", 25770.0, tunable=True),
    parameter("gamma_f_deg", "deg", "target flight-path angle at cut-off (tunable)", 0.0, tunable=True),
    # Tunable: tell the guidance of an engine what-if (chapter 9); by default it keeps its nominal model.
    parameter("isp_scale", "1", "the guidance's model of the engine: I_sp / isp_s at unchanged mass flow, vacuum "
              "thrust and I_sp both scaled (fmus/vehicle/model.py with_isp_scale, Eqs. 3.7-3.8; tunable: from the "
              f"next update on; 0 < isp_scale <= {ISP_SCALE_MAX!r}; 1: nominal)", 1.0, tunable=True),
    parameter("freeze_time_to_go_s", "s",
              "end game: when the predicted time-to-go is below this, hold the last solution and fly "
              f"its open-loop law (default {DEFAULT_FREEZE_TIME_TO_GO_S} s: only a step starting closer "
              "than that to cut-off; 0: re-solve at every step)", DEFAULT_FREEZE_TIME_TO_GO_S),
    parameter("q_max_lbf_ft2", "lbf/ft2", "dynamic-pressure limit on the predicted path (Appendix C; 0: none)", 0.0),
    *vehicle_parameters(),
    output("alpha_deg", "deg", "commanded angle of attack alpha = theta_p - gamma", initial_inputs=True),
    output("theta_p_deg", "deg", "commanded thrust pitch angle theta_p (Eq. 4.25)", initial_inputs=True),
    output("lambda_V", "s2/ft", "speed multiplier lambda_V = d t_f / d V (minimum-time normalisation H(t_f) = -1)",
           initial_inputs=True),
    output("lambda_gamma", "s/rad", "flight-path-angle multiplier lambda_gamma = d t_f / d gamma",
           initial_inputs=True),
    output("lambda_h", "s/ft", "altitude multiplier lambda_h = d t_f / d h", initial_inputs=True),
    output("t_f_pred_s", "s", "predicted engine cut-off time from lift-off", initial_inputs=True),
    output("weight_f_pred_lb", "lb", "predicted sea-level weight at cut-off", initial_inputs=True),
    output("status", "", "guidance status: 0 converged, 1 fallback (last good solution flown open loop), "
           "2 failed (no solution: alpha = 0), 3 frozen (end game: last solution held)", type=int,
           initial_inputs=True),
    output("iterations", "", "Newton iterations of the last update", type=int, initial_inputs=True),
    output("update_time_s", "s", "wall time of the last guidance update (a measurement, not reproducible)",
           initial_inputs=True),
    output("q_limit_status", "", "dynamic-pressure limit: 0 off, 1 inactive (predicted peak below), 2 active (split "
           "path, Appendix C), 3 passed (unconstrained law after the touch point), 4 infeasible "
           "(unconstrained law flown)", type=int, initial_inputs=True),
    *guidance_fmu3d.VARIABLES_3D,  # the 3-D option (Appendix A): off by default
)


class GuidanceSlave(SlaveCore):
    """Approximate optimal HJB launch guidance of NASA CR-4568."""

    VARIABLES = VARIABLES
    STATE_ATTRS = ("_law", "_data", "_nominal_data", "_isp_scale", "_error", "_time_s", "_start_time_s",
                   "_init_signature", "_init_message")
    STATE_VERSION = 2  # 2: the engine what-if (_nominal_data, _isp_scale)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._declare_variables()
        self.status = 2  # no solution yet
        self._law = None
        self._data = None  # the law's vehicle data: _nominal_data with isp_scale applied
        self._nominal_data = None  # the vehicle-data parameters
        self._isp_scale = 1.0  # the isp_scale that _data was made with
        self._error: Optional[str] = None
        self._time_s: Optional[float] = None
        self._start_time_s = DEFAULT_START_TIME_S
        self._init_signature: Optional[tuple] = None
        self._init_message: Optional[str] = None

    def _independent_time_s(self) -> float:
        return self._time_s if self._time_s is not None else self._start_time_s

    # ------------------------------------------------------------------
    def _make_law(self) -> None:
        """The law from the parameters; on failure ``self._error`` names the bad parameter."""
        from fmus.guidance.law import GuidanceLaw

        try:
            nominal = vehicle_data_from(self)
            isp_scale = check_isp_scale(self.isp_scale, "parameter isp_scale")
            data = with_isp_scale(nominal, isp_scale)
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
        self._data, self._nominal_data, self._isp_scale = data, nominal, isp_scale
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
        h, V, gamma, w = self.h_ft, self.V_ft_s, self.gamma_deg, self.weight_lb
        if state_inputs_ok(h, V, gamma, w):  # the common case, without the dict and the messages
            return h, V, math.radians(gamma), w / self._data.g_s_ft_s2
        vals = check_state_inputs({name: getattr(self, name) for name, _ in INPUT_UNITS})
        return (vals["h_ft"], vals["V_ft_s"], math.radians(vals["gamma_deg"]),
                vals["weight_lb"] / self._data.g_s_ft_s2)

    def _retarget(self, t_s: float) -> None:
        """Pass changed (tunable) targets to the law before an update (retargeting, chapter 9).

        The next solve is warm-started from the last solution (for the old targets); if it
        fails, the law's fallback holds that last good solution (status 1) and the
        following steps keep re-solving for the new targets. Raises ValueError naming a
        non-finite target or V_f_ft_s <= 0 (the step is then refused, targets unchanged).
        """
        if guidance_fmu3d.enabled(self):
            if guidance_fmu3d.retarget(self, self._targets()):
                self._log_info(f"t = {t_s!r} s: new 3-D targets {self._law.targets!r}")
            return
        # 2-D: nothing to do while the three parameters are those last checked into the law's Targets
        # (one tuple compare per step; a law restored from an FMU state has other Targets: checked again).
        raw = (self.h_f_ft, self.V_f_ft_s, self.gamma_f_deg)
        seen = self.__dict__.get("_targets_seen")
        if seen is not None and seen[1] is self._law.targets and seen[0] == raw:
            return
        new = self._targets()
        if new != self._law.targets:
            self._law.targets = new
            self._log_info(f"t = {t_s!r} s: new targets h_f_ft = {float(self.h_f_ft)!r}, "
                           f"V_f_ft_s = {float(self.V_f_ft_s)!r}, gamma_f_deg = {float(self.gamma_f_deg)!r}")
        self.__dict__["_targets_seen"] = (raw, self._law.targets)

    def _apply_isp_scale(self, t_s: float) -> None:
        """Pass a changed (tunable) ``isp_scale`` to the law: its engine model from this update on.

        The law reads its vehicle data at every update (``law.data``), so the next solve uses the scaled
        data, warm-started from the last solution. Raises ValueError naming ``isp_scale``, its value and
        the range (the step is then refused, nothing changed). One float compare when unchanged.
        """
        if self.isp_scale == self._isp_scale:
            return
        k = check_isp_scale(self.isp_scale, "parameter isp_scale")
        self._data = with_isp_scale(self._nominal_data, k)
        self._law.data = self._data
        self._isp_scale = k
        self._log_info(f"t = {t_s!r} s: isp_scale = {k!r}: the guidance's engine model has I_sp = "
                       f"{self._data.isp_s!r} s, vacuum thrust per engine {self._data.thrust_vac_per_engine_lbf!r} lbf")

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
                self._log_warning(f"t = {t_s!r} s: guidance {out.status_name}: {out.message}")
            return
        out = self._law.update(t_s, h, V, gamma, m)
        self._publish(out)
        self.q_limit_status = int(getattr(self._law.strategy, "q_status_code", 0))
        self.update_time_s = time.perf_counter() - wall0
        if out.status in (1, 2):
            self._log_warning(f"t = {t_s!r} s: guidance {out.status_name}: {out.message}")

    def _publish(self, out) -> None:
        """The outputs every law output (2-D :class:`~fmus.guidance.law.GuidanceOutput` or 3-D) sets."""
        self.alpha_deg = math.degrees(out.alpha_rad)
        self.theta_p_deg = math.degrees(out.theta_p_rad) if math.isfinite(out.theta_p_rad) else 0.0
        self.lambda_V = out.lambda_V
        self.lambda_gamma = out.lambda_gamma
        self.lambda_h = out.lambda_h
        self.t_f_pred_s = out.t_f_pred_s
        self.weight_f_pred_lb = out.weight_f_pred_lb
        self.status = int(out.status)
        self.iterations = int(out.iterations)

    # ------------------------------------------------------------------
    # Initialization
    def _initial_outputs(self) -> None:
        """The first solution at the start time from the parameters and inputs (kept while they hold)."""
        sig = self._signature(v.name for v in self.VARIABLES if v.causality in ("parameter", "input")) + (
            repr(self._start_time_s),)
        if sig == self._init_signature:
            return
        self._init_signature = sig
        self._init_message = None
        self._time_s = None
        self._make_law()
        if self._error is not None:
            return
        if not math.isfinite(self._start_time_s):
            self._error = f"initialization failed: startTime = {self._start_time_s!r} s is not finite"
            return
        self._time_s = self._start_time_s
        try:
            self._update(self._time_s)
        except ValueError as exc:  # bad inputs at t0: reported, the first doStep checks them again
            self._init_message = f"initialization: no first solution at t = {self._start_time_s!r} s: {exc}"
        except Exception as exc:  # noqa: BLE001 (an exception would be fmi2Fatal)
            self._error = f"initialization failed: {type(exc).__name__}: {exc}"

    # ------------------------------------------------------------------
    # FMI
    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        self._start_time_s = float(start_time)

    def exit_initialization_mode(self) -> None:
        self._initialized = True
        try:
            self._initial_outputs()
        except Exception as exc:  # noqa: BLE001 (an exception would be fmi2Fatal)
            self._error = f"initialization failed: {type(exc).__name__}: {exc}"
        if self._error is not None:
            self._log_error(self._error)
        elif self._init_message is not None:
            self._log_error(self._init_message)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._state_error is not None:
            return self._fail(self._state_error)
        if self._error is not None or self._law is None or self._time_s is None:
            return self._fail(self._error or "doStep before initialization")
        try:
            t = float(current_time)
            dt = float(step_size)
            if not (math.isfinite(dt) and dt > 0.0):
                raise ValueError(f"communicationStepSize = {step_size!r} [s]: expected a finite number > 0")
            if not (math.isfinite(t) and abs(t - self._time_s) <= TIME_TOL_S):
                raise ValueError(f"currentCommunicationPoint = {current_time!r} s but the guidance is at "
                                 f"t = {self._time_s!r} s (to go back in time, set an FMU state)")
            self._apply_isp_scale(self._time_s)
            self._retarget(self._time_s)
            self._update(self._time_s)
        except ValueError as exc:
            return self._fail(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) refused: {exc}")
        except Exception as exc:  # noqa: BLE001 (anything else would be fmi2Fatal)
            return self._fail(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) failed: "
                              f"{type(exc).__name__}: {exc}")
        self._time_s = self._time_s + dt
        return True

