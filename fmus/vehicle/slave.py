"""The vehicle plant's FMU behaviour, for the FMI 2.0 and FMI 3.0 adapters: class :class:`VehicleSlave`.

A thin layer over :func:`fmus.vehicle.integrate.step`: every ``do_step``
holds the input ``alpha_deg`` over the step and integrates with RK4
(``substeps`` equal sub-steps), splitting exactly at staging and at the
backstop cut-off time and locating the velocity cut-off inside the step.
:data:`VARIABLES` is the one table of its FMI variables (adding one is one
line); ``fmus/vehicle/vehicle_fmu.py`` (FMI 2.0, pythonfmu) and
``fmus/vehicle/vehicle_fmu3.py`` (FMI 3.0, pythonfmu3) only put it on their
FMI base class.

Time axis: time from lift-off, s. The state starts at parameter ``t0_s``;
the experiment's start time must equal ``t0_s`` (within 1e-9 s), else
initialization is flagged as failed and every ``doStep`` is refused with a
message naming both. A ``doStep`` whose ``currentCommunicationPoint`` is more
than 1e-6 s away from the vehicle's time is refused as well; to go back in
time, set an FMU state (``canGetAndSetFMUstate``): within that tolerance the
master's time is adopted.

Initial values: the outputs that the parameters determine (state, mass,
stage, q, Mach, forces: the forces with the input ``alpha_deg`` too) are
``initial="calculated"`` and computed from the current parameters whenever
they are read in initialization mode; "no cut-off yet" (``burning`` true,
``cutoff_time_out_s`` = -1, the ``*_at_cutoff_*`` outputs 0) is exact.

FMU state: the table variables plus the plant state, the state at cut-off,
the vehicle data (nominal and flown), the ``isp_scale`` they were made with,
the experiment start time and the initialization error
(:data:`VehicleSlave.STATE_ATTRS`); in 3-D the plant state is a
:class:`~fmus.vehicle.integrate3d.PlantState3D` in the same attributes.

Engine what-if (report chapter 9): the tunable parameter ``isp_scale``
(dimensionless, default 1.0, 0 < isp_scale <= 1.5) scales the specific
impulse of every engine at unchanged propellant mass flow
(:func:`fmus.vehicle.model.with_isp_scale`: vacuum thrust and ``isp_s`` both
times ``isp_scale``, Eqs. (3.7)-(3.8); the back-pressure loss p A_e and the
staging are unchanged). Set before initialization it applies from ``t0_s``;
set between steps it applies from the next ``doStep`` on (each ``doStep``
compares it with the value its data were made with: one float compare). A
NaN, infinite or out-of-range value makes that ``doStep`` discard with an
error naming ``isp_scale``, its value and the range, the state unchanged.
1.0 flies the nominal data to the last bit.

3-D option: parameter ``model_3d`` true flies the 3-D point mass over a
rotating spherical Earth (:mod:`fmus.vehicle.fmu3d`, :mod:`fmus.vehicle.model3d`)
with the input ``bank_deg``, the parameters ``launch_latitude_deg``,
``launch_longitude_deg``, ``heading0_deg``, ``earth_rate_rad_s`` and the
outputs ``latitude_deg``, ``longitude_deg``, ``heading_deg``,
``V_inertial_ft_s``, ``gamma_inertial_deg``, ``heading_inertial_deg``,
``inclination_deg`` (and their ``*_at_cutoff_*``); the cut-off is then on the
inertial speed. With ``model_3d`` false (default) the 2-D path runs as before
and the 3-D outputs describe the equatorial, due-east, non-rotating case.

Errors. pythonfmu 0.7.0 maps ``do_step`` returning False to fmi2Discard and
any Python exception to fmi2Fatal; fmi2Error cannot be returned from Python.
So every bad input or failure (NaN/inf or out-of-range ``alpha_deg``, NaN
``cutoff_time_s``, an invalid parameter or ``isp_scale``, a step that would end in an
impossible state such as more than ``max_below_ground_ft`` below the ground)
is logged at error level naming the variable and
its value, ``do_step`` returns False (fmi2Discard) and the state is left
unchanged, so the master may retry with another input or step. Invalid
parameters are detected in ``exit_initialization_mode`` (logged there) and
make every later ``do_step`` discard with the same message.

Outputs are updated only in ``do_step`` (and at initialization), never when an
input is set, so no output depends directly on an input at the same
communication point: every ``ModelStructure/Outputs/Unknown`` is declared with
``dependencies=""`` (no direct feedthrough). ``thrust_lbf``, ``lift_lbf`` and
``drag_lbf`` are evaluated at the end of the step with the alpha of that step.
The state at the cut-off instant itself (inside a step, before the coast to the
end of the step) is output as ``*_at_cutoff_*`` (0 before cut-off), so that a
master can read the terminal conditions and the final weight at the cut-off.

No module-level mutable state: two instances in one process are independent.
"""
from __future__ import annotations

import math
from typing import Optional

from fmus.common.slave import vehicle_data_from
from fmus.common.slave import SlaveCore, input_, output, parameter, vehicle_parameters
from fmus.vehicle import fmu3d, model
from fmus.vehicle.integrate import (MAX_BELOW_GROUND_FT, PlantState, check_finite, initial_state,
                                    step)
from fmus.vehicle.limits import check_alpha_input_deg, check_substeps

#: |startTime - t0_s| accepted by setupExperiment, s.
START_TIME_TOL_S = 1e-9
#: |currentCommunicationPoint - vehicle time| accepted by doStep, s.
TIME_TOL_S = 1e-6

DESCRIPTION = ("ALS vehicle of NASA CR-4568 ch. 3: point mass over a spherical non-rotating Earth, "
               "RK4 with alpha held over each step, exact staging and velocity cut-off inside the step; "
               "tunable isp_scale: engine what-if at unchanged mass flow; "
               "option model_3d: 3-D flight over a rotating Earth with bank angle. Needs a Python 3 with numpy and scipy on the host")

#: The FMI variables: inputs, parameters (initial state ERRATA 1-2, cut-off, vehicle data), outputs.
VARIABLES = (
    input_("alpha_deg", "deg", "angle of attack alpha, held over each step", 0.0),
    input_("cutoff_time_s", "s", "backstop engine cut-off time from lift-off (1e9: never); the engines are cut "
           "at this time if the velocity cut-off has not happened before", 1e9),
    parameter("t0_s", "s", "initial time from lift-off (must equal the experiment start time)", 35.0),
    parameter("h0_ft", "ft", "initial altitude (ERRATA 1)", 9406.0),
    parameter("V0_ft_s", "ft/s", "initial speed (ERRATA 1)", 660.0),
    parameter("gamma0_deg", "deg", "initial flight-path angle", 58.0),
    parameter("theta0_deg", "deg", "initial longitude (range angle)", -79.0),
    parameter("weight0_lb", "lb", "initial sea-level weight at t0_s (a stage-2 weight if t0_s >= t_stage_s)",
              3021107.44),
    parameter("cutoff_velocity_ft_s", "ft/s",
              "engine cut-off when the speed reaches this value, located inside the step (DESIGN.md)", 25770.0),
    parameter("substeps", "", "equal RK4 sub-steps per communication step (1 to 1000)", 1),
    parameter("max_below_ground_ft", "ft",
              "a step ending more than this below the ground (h < -max_below_ground_ft) is refused",
              MAX_BELOW_GROUND_FT),
    parameter("q_max_lbf_ft2", "lbf/ft2",
              "dynamic-pressure limit, for reporting only (the plant does not enforce it; 0: none)", 0.0),
    # Tunable: an engine what-if in flight (report chapter 9), e.g. a --branch of the master.
    parameter("isp_scale", "1", "specific-impulse ratio I_sp / isp_s of every engine at unchanged propellant mass "
              "flow: vacuum thrust and I_sp both scale by it, the back-pressure loss p A_e does not (Eqs. 3.7-3.8; "
              f"tunable: applies from the next doStep; 0 < isp_scale <= {model.ISP_SCALE_MAX!r}; 1: nominal)", 1.0,
              tunable=True),
    *vehicle_parameters(),
    output("h_ft", "ft", "altitude h"),
    output("V_ft_s", "ft/s", "speed V"),
    output("gamma_deg", "deg", "flight-path angle gamma"),
    output("theta_deg", "deg", "longitude (range angle) theta"),
    output("downrange_ft", "ft", "downrange r_e (theta - theta0)"),
    output("weight_lb", "lb", "sea-level weight m g_s"),
    output("mass_slug", "slug", "mass m"),
    output("stage", "", "stage: 1 before staging, 2 after", type=int),
    output("q_lbf_ft2", "lbf/ft2", "dynamic pressure q = rho V^2 / 2"),
    output("mach", "1", "Mach number V / speed of sound"),
    output("thrust_lbf", "lbf", "thrust at the end of the step (0 after cut-off)"),
    output("lift_lbf", "lbf", "lift at the end of the step, with the alpha of the step", initial_inputs=True),
    output("drag_lbf", "lbf", "drag at the end of the step, with the alpha of the step", initial_inputs=True),
    output("burning", "", "true while the engines burn (false after cut-off)", type=bool, exact=True),
    output("cutoff_time_out_s", "s", "time of engine cut-off from lift-off (-1 before cut-off)", exact=-1.0),
    output("time_s", "s", "time of the vehicle state from lift-off"),
    output("h_at_cutoff_ft", "ft", "altitude at the engine cut-off instant (0 before cut-off)", exact=0.0),
    output("V_at_cutoff_ft_s", "ft/s", "speed at the engine cut-off instant (0 before cut-off)", exact=0.0),
    output("gamma_at_cutoff_deg", "deg", "flight-path angle at the engine cut-off instant (0 before cut-off)",
           exact=0.0),
    output("weight_at_cutoff_lb", "lb", "sea-level weight at the engine cut-off instant (0 before cut-off)",
           exact=0.0),
    *fmu3d.VARIABLES_3D,  # the 3-D option: model_3d, its parameters, bank_deg, its outputs
)


class VehicleSlave(SlaveCore):
    """ALS two-stage vehicle of NASA CR-4568 (point mass, equatorial plane, RK4 with alpha held)."""

    VARIABLES = VARIABLES
    STATE_ATTRS = ("_start_time_s", "_data", "_nominal_data", "_isp_scale", "_state", "_cutoff_state", "_error")
    STATE_VERSION = 2  # 2: the engine what-if (_nominal_data, _isp_scale)

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._declare_variables()
        self._start_time_s: Optional[float] = None
        self._nominal_data = model.VehicleData()  # the vehicle-data parameters
        self._isp_scale = 1.0  # the isp_scale that _data was made with
        self._data = self._nominal_data  # the data flown: _nominal_data with isp_scale applied
        self._state: Optional[PlantState] = None
        self._cutoff_state: Optional[PlantState] = None
        self._error: Optional[str] = None

    def _independent_time_s(self) -> float:
        return self._state.t_s if self._state is not None else float(self.t0_s)

    # ------------------------------------------------------------------
    def _init_state(self) -> None:
        """State and outputs from the parameters; on failure set ``self._error``."""
        try:
            nominal = vehicle_data_from(self)
            isp_scale = model.check_isp_scale(self.isp_scale, "parameter isp_scale")
            data = model.with_isp_scale(nominal, isp_scale)
            for name, unit in (("t0_s", "s"), ("h0_ft", "ft"), ("V0_ft_s", "ft/s"),
                               ("gamma0_deg", "deg"), ("theta0_deg", "deg"), ("weight0_lb", "lb"),
                               ("max_below_ground_ft", "ft")):
                check_finite(f"parameter {name}", getattr(self, name), unit)
            if not float(self.weight0_lb) > 0.0:
                raise ValueError(f"parameter weight0_lb = {float(self.weight0_lb)!r} [lb]: expected > 0")
            if not float(self.V0_ft_s) > 0.0:
                raise ValueError(f"parameter V0_ft_s = {float(self.V0_ft_s)!r} [ft/s]: expected > 0")
            if not float(self.max_below_ground_ft) >= 0.0:
                raise ValueError(f"parameter max_below_ground_ft = {float(self.max_below_ground_ft)!r} [ft]: "
                                 "expected >= 0")
            if math.isnan(float(self.cutoff_velocity_ft_s)):
                raise ValueError(f"parameter cutoff_velocity_ft_s = {float(self.cutoff_velocity_ft_s)!r} "
                                 "[ft/s]: expected a number")
            check_substeps(self.substeps)
            if float(self.h0_ft) < -float(self.max_below_ground_ft):
                raise ValueError(f"parameter h0_ft = {float(self.h0_ft)!r} [ft]: expected >= "
                                 f"-max_below_ground_ft = {-float(self.max_below_ground_ft)!r} ft "
                                 "(no further below the ground)")
            if bool(self.model_3d):
                fmu3d.earth_rate(self)
                state = fmu3d.initial_state(self, data, float(self.max_below_ground_ft))
            else:
                state = initial_state(float(self.t0_s), float(self.h0_ft), float(self.V0_ft_s),
                                      math.radians(float(self.gamma0_deg)), math.radians(float(self.theta0_deg)),
                                      model.mass_from_weight_slug(float(self.weight0_lb), data), data,
                                      float(self.max_below_ground_ft))
        except (ValueError, TypeError, ArithmeticError) as exc:
            self._error = f"initialization failed: {exc}"
            return
        self._nominal_data, self._isp_scale, self._data = nominal, isp_scale, data
        self._state = state
        self._cutoff_state = None
        self._error = None
        try:  # an out-of-range alpha_deg is refused at doStep; the start outputs use 0 (no inf forces)
            alpha0_rad = math.radians(check_alpha_input_deg(self.alpha_deg))
        except ValueError:
            alpha0_rad = 0.0
        try:  # scalar model functions raise (math, not numpy) where a parameter breaks them, e.g. rho_s = 0
            self._publish(state, alpha0_rad)
        except ArithmeticError as exc:  # an exception here would be fmi2Fatal (and corrupt pythonfmu 0.7.0)
            self._state = None
            self._error = (f"initialization failed: the outputs at t0 cannot be computed from the parameters "
                           f"({type(exc).__name__}: {exc}); expected finite, positive vehicle data "
                           f"(rho_s_slug_ft3 = {float(self.rho_s_slug_ft3)!r}, h_s_ft = {float(self.h_s_ft)!r}, "
                           f"h0_ft = {float(self.h0_ft)!r})")

    def _publish(self, s: PlantState, alpha_rad: float) -> None:
        """Set every output from the state ``s`` (forces with ``alpha_rad``)."""
        d = self._data
        self.h_ft = s.h_ft
        self.V_ft_s = s.V_ft_s
        self.gamma_deg = math.degrees(s.gamma_rad)
        if isinstance(s, fmu3d.PlantState3D):
            self.theta_deg = math.degrees(s.lon_rad)
            self.downrange_ft = fmu3d.downrange_ft(s, math.radians(float(self.launch_latitude_deg)),
                                                   math.radians(float(self.launch_longitude_deg)), d)
            fmu3d.publish(self, s, self._cutoff_state, d)
        else:
            self.theta_deg = math.degrees(s.theta_rad)
            self.downrange_ft = d.r_e_ft * (s.theta_rad - math.radians(float(self.theta0_deg)))
            fmu3d.publish_2d(self, s, self._cutoff_state)
        self.mass_slug = s.m_slug
        self.weight_lb = float(model.weight_lb(s.m_slug, d))
        self.stage = int(s.stage)
        self.q_lbf_ft2 = float(model.dynamic_pressure_lbf_ft2(s.h_ft, s.V_ft_s, d))
        self.mach = float(model.mach_number(s.h_ft, s.V_ft_s, d))
        self.thrust_lbf = float(model.thrust_lbf(s.h_ft, d.engines(s.stage), d)) if s.burning else 0.0
        lift, drag = model.aero_forces_lbf(s.h_ft, s.V_ft_s, alpha_rad, d)
        self.lift_lbf = float(lift)
        self.drag_lbf = float(drag)
        self.burning = bool(s.burning)
        self.cutoff_time_out_s = -1.0 if math.isnan(s.cutoff_time_s) else s.cutoff_time_s
        self.time_s = s.t_s
        c = self._cutoff_state
        self.h_at_cutoff_ft = c.h_ft if c is not None else 0.0
        self.V_at_cutoff_ft_s = c.V_ft_s if c is not None else 0.0
        self.gamma_at_cutoff_deg = math.degrees(c.gamma_rad) if c is not None else 0.0
        self.weight_at_cutoff_lb = float(model.weight_lb(c.m_slug, d)) if c is not None else 0.0

    # ------------------------------------------------------------------
    # FMI
    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        self._start_time_s = float(start_time)

    def _initial_outputs(self) -> None:
        self._init_state()

    def exit_initialization_mode(self) -> None:
        self._initialized = True
        self._init_state()
        if self._error is None and self._start_time_s is not None and \
                abs(self._start_time_s - float(self.t0_s)) > START_TIME_TOL_S:
            self._error = (f"initialization failed: setupExperiment startTime = {self._start_time_s!r} s "
                           f"differs from parameter t0_s = {float(self.t0_s)!r} s (time from lift-off)")
        if self._error is not None:
            self._log_error(self._error)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if self._state_error is not None:
            return self._fail(self._state_error)
        if self._error is not None or self._state is None:
            return self._fail(self._error or "doStep before initialization")
        try:
            alpha_deg = check_alpha_input_deg(self.alpha_deg)
            t_cut = float(self.cutoff_time_s)
            if math.isnan(t_cut):
                raise ValueError(f"input cutoff_time_s = {t_cut!r} [s]: expected a number (1e9: never)")
            t = check_finite("currentCommunicationPoint", current_time, "s")
            dt = check_finite("communicationStepSize", step_size, "s")
            if not dt > 0.0:
                raise ValueError(f"communicationStepSize = {dt!r} [s]: expected > 0")
            if abs(t - self._state.t_s) > TIME_TOL_S:
                raise ValueError(f"currentCommunicationPoint = {t!r} s but the vehicle is at "
                                 f"t = {self._state.t_s!r} s (to go back in time, set an FMU state)")
            alpha = math.radians(alpha_deg)
            data, isp_scale = self._data, self._isp_scale
            if self.isp_scale != isp_scale:  # the tunable isp_scale was set (one float compare per step)
                isp_scale = model.check_isp_scale(self.isp_scale, "parameter isp_scale")
                data = model.with_isp_scale(self._nominal_data, isp_scale)
            if isinstance(self._state, fmu3d.PlantState3D):
                r = fmu3d.step(self, fmu3d.restart_at(self._state, t), dt, alpha, data, t_cut)
            else:
                start = self._state  # restarted at the master's t (equal in the common case: no new object)
                if t != start.t_s or t == 0.0:
                    start = PlantState(t, start.h_ft, start.V_ft_s, start.gamma_rad, start.theta_rad, start.m_slug,
                                       start.stage, start.burning, start.cutoff_time_s)
                r = step(start, dt, alpha, data, substeps=int(self.substeps),
                         cutoff_velocity_ft_s=float(self.cutoff_velocity_ft_s), cutoff_time_s=t_cut,
                         max_below_ground_ft=float(self.max_below_ground_ft))
        except ValueError as exc:
            return self._fail(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) refused: {exc}")
        except Exception as exc:  # noqa: BLE001 (anything else would be fmi2Fatal)
            return self._fail(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) failed: "
                              f"{type(exc).__name__}: {exc}")
        previous = (self._state, self._cutoff_state, self._data, self._isp_scale)
        self._state, self._data, self._isp_scale = r.state, data, isp_scale
        if r.cutoff_state is not None:
            self._cutoff_state = r.cutoff_state
        try:  # scalar model functions raise where the state or the data break them (an exception = fmi2Fatal)
            self._publish(r.state, alpha)
        except ArithmeticError as exc:
            self._state, self._cutoff_state, self._data, self._isp_scale = previous  # refused: keep the state of t
            return self._fail(f"doStep(t = {current_time!r} s, dt = {step_size!r} s) failed: the outputs at "
                              f"t = {r.state.t_s!r} s cannot be computed ({type(exc).__name__}: {exc}); expected "
                              f"finite, positive vehicle data (rho_s_slug_ft3, h_s_ft)")
        if previous[3] != isp_scale:
            self._log_info(f"t = {t!r} s: isp_scale = {isp_scale!r} from this step on: I_sp = {data.isp_s!r} s, "
                           f"vacuum thrust per engine {data.thrust_vac_per_engine_lbf!r} lbf (same mass flow)")
        if r.status:
            self._log_info(f"t = {r.state.t_s!r} s: {r.message}")
        return True

