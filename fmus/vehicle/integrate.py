"""Fixed-step RK4 of the plant with alpha held over a step, exact at staging and cut-off.

The report's approximate guidance integrates the vehicle "by a fourth-order
Runge-Kutta integrator ... with the control held fixed over each step"
(chapter 7). :func:`advance` does that for one communication step of length
``dt_s``, split into ``substeps`` equal RK4 sub-steps, and handles the
discrete events inside the step instead of at its end:

* **staging** at ``data.t_stage_s`` (section 3.4, ERRATA.md item 7): the
  integration is split exactly there; the mass drops by
  ``data.staging_drop_mass_slug`` and the engine count goes from
  ``data.engines_stage1`` (10) to ``data.engines_stage2`` (3);
* **backstop cut-off** at ``cutoff_time_s``: split exactly there, thrust and
  mass flow vanish after it;
* **velocity cut-off** (DESIGN.md: engine cut-off on velocity): when an RK4
  piece that starts with V < ``cutoff_velocity_ft_s`` ends with V >= it while
  burning, the piece length tau at which the RK4 step gives V = V_cut is found
  by Brent's method (:func:`fmus.vehicle.roots.brentq`, scipy's ``brentq`` in plain
  Python, ``xtol`` 1e-12 s); the vehicle
  then coasts (thrust 0, no mass flow, aerodynamics and gravity still act) for
  the rest of the step. Only the end of each piece is tested, so a V that rises
  above V_cut and falls back inside one piece is not detected.

The state is (h, V, gamma, theta, m); the mass is integrated as a state (its
derivative is piecewise constant, so RK4 is exact for it). Derivatives come
from :func:`fmus.vehicle.model.equations_of_motion`, Eqs. (3.1)-(3.3), (3.5),
(3.7). Everything is a pure function of its arguments: no module-level
mutable state.

Validation raises ``ValueError`` with a message naming the variable and its
value: non-finite or out-of-range alpha (|alpha| > pi rad), non-finite or
non-positive step, non-finite or impossible state (m <= 0, V <= 0, stage not 1
or 2), and any RK4 piece that ends non-finite, with V <= 0 or m <= 0, or more
than ``max_below_ground_ft`` (default :data:`MAX_BELOW_GROUND_FT` = 1000 ft)
below the ground (h < -1000 ft). The threshold is generous on purpose: the
point-mass model has no ground, so a state slightly below h = 0 is still a
valid number, but one far below it means a bad input (a huge step, an
impossible initial flight-path angle) whose outputs would be garbage.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Callable, Optional

import numpy as np

from fmus.vehicle import model
from fmus.vehicle.model import VehicleData
from fmus.vehicle.roots import brentq

#: Default altitude below the ground (ft) past which a step is refused: h < -1000 ft.
MAX_BELOW_GROUND_FT = 1000.0

#: Largest |alpha| accepted, rad (beyond it the input is surely a units mistake).
MAX_ABS_ALPHA_RAD = math.pi

#: Absolute tolerance of the cut-off root find on the piece length, s.
CUTOFF_XTOL_S = 1e-12


@dataclass(frozen=True)
class PlantState:
    """State of the plant at one time.

    Attributes
    ----------
    t_s : float
        Time from lift-off, s.
    h_ft : float
        Altitude, ft.
    V_ft_s : float
        Speed, ft/s.
    gamma_rad : float
        Flight-path angle, rad.
    theta_rad : float
        Longitude (range angle), rad.
    m_slug : float
        Mass, slug.
    stage : int
        1 before staging, 2 after.
    burning : bool
        True until engine cut-off.
    cutoff_time_s : float
        Time of engine cut-off, s (nan until cut-off).
    """

    t_s: float
    h_ft: float
    V_ft_s: float
    gamma_rad: float
    theta_rad: float
    m_slug: float
    stage: int = 1
    burning: bool = True
    cutoff_time_s: float = math.nan

    def y(self) -> np.ndarray:
        """The integrated vector (h ft, V ft/s, gamma rad, theta rad, m slug)."""
        return np.array([self.h_ft, self.V_ft_s, self.gamma_rad, self.theta_rad, self.m_slug])

    def with_y(self, t_s: float, y: np.ndarray) -> "PlantState":
        """A copy at time ``t_s`` with the integrated vector ``y``."""
        return PlantState(float(t_s), float(y[0]), float(y[1]), float(y[2]), float(y[3]), float(y[4]),
                          self.stage, self.burning, self.cutoff_time_s)


@dataclass(frozen=True)
class StepResult:
    """Outcome of :func:`step`.

    Attributes
    ----------
    state : PlantState
        State at the end of the step.
    status : int
        0: no event; 1: at least one event (staging, cut-off) inside the step.
    message : str
        What happened (events with their times).
    n_pieces : int
        RK4 pieces integrated (sub-steps, split at events).
    nfev : int
        Evaluations of the equations of motion (root find included).
    iterations : int
        Brent iterations of the velocity cut-off root find (0 if none).
    residual_ft_s : float
        |V - V_cut| at the located cut-off, ft/s (0 if none).
    cutoff_state : PlantState or None
        State at the moment of cut-off if it happened in this step.
    staged : bool
        Staging happened in this step.
    wall_time_s : float
        Wall time of the call, s.
    """

    state: PlantState
    status: int
    message: str
    n_pieces: int
    nfev: int
    iterations: int
    residual_ft_s: float
    cutoff_state: Optional[PlantState]
    staged: bool
    wall_time_s: float


# ----------------------------------------------------------------------
# Validation

def check_finite(name: str, value: float, unit: str) -> float:
    """Return ``float(value)``; raise ``ValueError`` naming ``name`` if not finite."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} = {value!r} [{unit}]: expected a number") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} = {v!r} [{unit}]: expected a finite number")
    return v


def validate_alpha(alpha_rad: float, name: str = "alpha_rad") -> float:
    """Check an angle of attack (finite, |alpha| <= pi rad); return it as float."""
    a = check_finite(name, alpha_rad, "rad")
    if abs(a) > MAX_ABS_ALPHA_RAD:
        raise ValueError(f"{name} = {a!r} [rad]: expected |alpha| <= pi rad (degrees passed as radians?)")
    return a


def validate_step(dt_s: float, name: str = "dt_s") -> float:
    """Check a step length (finite, > 0); return it as float."""
    dt = check_finite(name, dt_s, "s")
    if not dt > 0.0:
        raise ValueError(f"{name} = {dt!r} [s]: expected > 0")
    return dt


def validate_state(state: PlantState, max_below_ground_ft: float = MAX_BELOW_GROUND_FT,
                   where: str = "") -> None:
    """Raise ``ValueError`` naming the first non-finite or impossible state variable.

    Impossible: m <= 0, V <= 0, h < -max_below_ground_ft, stage not 1 or 2.
    ``where`` is appended to the message (e.g. "after the RK4 piece ending at t = ... s").
    """
    suffix = f" {where}" if where else ""
    for name, unit in (("t_s", "s"), ("h_ft", "ft"), ("V_ft_s", "ft/s"), ("gamma_rad", "rad"),
                       ("theta_rad", "rad"), ("m_slug", "slug")):
        v = getattr(state, name)
        if not math.isfinite(v):
            raise ValueError(f"state {name} = {v!r} [{unit}]: expected a finite number{suffix}")
    if not state.m_slug > 0.0:
        raise ValueError(f"state m_slug = {state.m_slug!r} [slug]: expected > 0{suffix}")
    if not state.V_ft_s > 0.0:
        raise ValueError(f"state V_ft_s = {state.V_ft_s!r} [ft/s]: expected > 0{suffix}")
    if state.h_ft < -max_below_ground_ft:
        raise ValueError(f"state h_ft = {state.h_ft!r} [ft]: expected >= {-max_below_ground_ft!r} ft "
                         f"(no further below the ground){suffix}")
    if state.stage not in (1, 2):
        raise ValueError(f"state stage = {state.stage!r}: expected 1 or 2{suffix}")


# ----------------------------------------------------------------------
# Numerics

def derivatives(y: np.ndarray, alpha_rad: float, n_engines: int, burning: bool,
                data: VehicleData) -> np.ndarray:
    """d/dt of (h, V, gamma, theta, m). Eqs. (3.1)-(3.3), (3.5), (3.7).

    Parameters
    ----------
    y : ndarray, shape (5,)
        (h ft, V ft/s, gamma rad, theta rad, m slug).
    alpha_rad : float
        Angle of attack, rad.
    n_engines : int
        Engines of the current stage.
    burning : bool
        Engines burning (False after cut-off: no thrust, no mass flow).
    data : VehicleData
        Vehicle data.

    Returns
    -------
    ndarray, shape (5,)
        (ft/s, ft/s^2, rad/s, rad/s, slug/s).
    """
    d = model.equations_of_motion(y[0], y[1], y[2], y[4], alpha_rad, n_engines, data,
                                  burning=1.0 if burning else 0.0)
    return np.array(d, dtype=float)


def rk4_step(y: np.ndarray, tau_s: float, alpha_rad: float, n_engines: int, burning: bool,
             data: VehicleData) -> np.ndarray:
    """One classic RK4 step of length ``tau_s`` with alpha held constant.

    Returns the state vector after the step (same layout as ``y``).
    """
    try:
        return _rk4_step_floats(y, tau_s, alpha_rad, n_engines, burning, data)
    except ArithmeticError:  # a float operation that numpy would turn into inf/nan: the array form
        with np.errstate(all="ignore"):
            k1 = derivatives(y, alpha_rad, n_engines, burning, data)
            k2 = derivatives(y + 0.5 * tau_s * k1, alpha_rad, n_engines, burning, data)
            k3 = derivatives(y + 0.5 * tau_s * k2, alpha_rad, n_engines, burning, data)
            k4 = derivatives(y + tau_s * k3, alpha_rad, n_engines, burning, data)
            return y + (tau_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _rk4_step_floats(y, tau_s, alpha_rad, n_engines, burning, data) -> np.ndarray:
    """:func:`rk4_step` in plain floats (the model then runs on math, not on numpy scalars): the same
    operations in the same order as the array form y + (tau/6) (k1 + 2 k2 + 2 k3 + k4)."""
    eom = model.equations_of_motion
    b = 1.0 if burning else 0.0
    y0 = [float(v) for v in y]
    tau = float(tau_s)
    half = 0.5 * tau
    k1 = eom(y0[0], y0[1], y0[2], y0[4], alpha_rad, n_engines, data, burning=b)
    ya = [y0[i] + half * k1[i] for i in range(5)]
    k2 = eom(ya[0], ya[1], ya[2], ya[4], alpha_rad, n_engines, data, burning=b)
    yb = [y0[i] + half * k2[i] for i in range(5)]
    k3 = eom(yb[0], yb[1], yb[2], yb[4], alpha_rad, n_engines, data, burning=b)
    yc = [y0[i] + tau * k3[i] for i in range(5)]
    k4 = eom(yc[0], yc[1], yc[2], yc[4], alpha_rad, n_engines, data, burning=b)
    sixth = tau / 6.0
    return np.array([y0[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(5)])


def _apply_staging(state, data: VehicleData):
    """Drop the booster's inert mass and go to stage 2 (section 3.4)."""
    return replace(state, stage=2, m_slug=state.m_slug - data.staging_drop_mass_slug)


def check_step_options(substeps: int, cutoff_velocity_ft_s: float, cutoff_time_s: float) -> tuple[int, float, float]:
    """Checked (substeps, cut-off velocity ft/s, backstop cut-off time s) of a plant step (2-D and 3-D).

    Raises
    ------
    ValueError
        ``substeps`` not an integer >= 1, or a cut-off that is NaN (inf means never).
    """
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps = {substeps!r}: expected an integer >= 1")
    v_cut = float(cutoff_velocity_ft_s)
    t_cut = float(cutoff_time_s)
    if math.isnan(v_cut):
        raise ValueError(f"cutoff_velocity_ft_s = {v_cut!r} [ft/s]: expected a number (inf: never)")
    if math.isnan(t_cut):
        raise ValueError(f"cutoff_time_s = {t_cut!r} [s]: expected a number (inf: never)")
    return int(substeps), v_cut, t_cut


def step(state: PlantState, dt_s: float, alpha_rad: float, data: VehicleData, substeps: int = 1,
         cutoff_velocity_ft_s: float = math.inf, cutoff_time_s: float = math.inf,
         max_below_ground_ft: float = MAX_BELOW_GROUND_FT) -> StepResult:
    """Advance the plant over one communication step; return a :class:`StepResult`.

    Parameters
    ----------
    state : PlantState
        State at the start of the step (time ``state.t_s``).
    dt_s : float
        Step length, s (> 0). The step ends at ``state.t_s + dt_s``.
    alpha_rad : float
        Angle of attack held over the step, rad.
    data : VehicleData
        Vehicle data (staging time, drop mass, engines, switches).
    substeps : int, optional
        Equal RK4 sub-steps per call (>= 1).
    cutoff_velocity_ft_s : float, optional
        Engine cut-off when V reaches this speed while burning, ft/s (inf: never).
    cutoff_time_s : float, optional
        Backstop cut-off time, s (inf: never). A time at or before the start of
        the step cuts off at the start.
    max_below_ground_ft : float, optional
        Refuse a step that takes h below ``-max_below_ground_ft``, ft.

    Returns
    -------
    StepResult

    Raises
    ------
    ValueError
        On invalid input or a step that ends in an impossible state (the
        message names the variable and its value).
    """
    wall0 = time.perf_counter()
    alpha = validate_alpha(alpha_rad)
    dt = validate_step(dt_s)
    substeps, v_cut, t_cut = check_step_options(substeps, cutoff_velocity_ft_s, cutoff_time_s)
    limit = check_finite("max_below_ground_ft", max_below_ground_ft, "ft")
    validate_state(state, limit, "at the start of the step")

    n = split_at_events(state, dt, substeps, v_cut, t_cut, data,
                         rk4=lambda y, tau, n_engines, burning: rk4_step(y, tau, alpha, n_engines, burning, data),
                         speed=lambda y: y[1], state_speed=lambda st: st.V_ft_s,
                         check=lambda st, where: validate_state(st, limit, where),
                         controls=f"alpha_rad = {alpha!r}", speed_label="", speed_symbol="V")
    return StepResult(state=n.state, status=1 if n.events else 0,
                      message="; ".join(n.events) if n.events else "no event", n_pieces=n.n_pieces,
                      nfev=n.nfev, iterations=n.iterations, residual_ft_s=n.residual,
                      cutoff_state=n.cutoff_state, staged=n.staged,
                      wall_time_s=time.perf_counter() - wall0)


@dataclass
class Pieces:
    """What :func:`split_at_events` did in one communication step."""

    state: Any
    events: list
    staged: bool = False
    cutoff_state: Any = None
    nfev: int = 0
    iterations: int = 0
    residual: float = 0.0
    n_pieces: int = 0


def split_at_events(state, dt: float, substeps: int, v_cut: float, t_cut: float, data: VehicleData, *,
                     rk4: Callable, speed: Callable, state_speed: Callable, check: Callable,
                     controls: str, speed_label: str, speed_symbol: str) -> Pieces:
    """One communication step in RK4 pieces split at the events: the loop of the 2-D and 3-D plants.

    The step [t, t + dt] is cut at the ``substeps`` sub-step boundaries, at
    staging (``data.t_stage_s``: the mass drop, section 3.4) and at the
    backstop cut-off ``t_cut``; inside a burning piece whose cut-off speed
    crosses ``v_cut`` the crossing is found by Brent's method on the piece
    length, and the rest of the piece is coasted.

    Parameters
    ----------
    state : PlantState or PlantState3D
        State at the start of the step (``y()``, ``with_y``, ``stage``, ``burning``, ``t_s``).
    rk4 : callable
        ``rk4(y, tau_s, n_engines, burning) -> y``: one RK4 piece of length tau with the held controls.
    speed, state_speed : callable
        The cut-off speed (ft/s) of an integrated vector ``y`` and of a state.
    check : callable
        ``check(state, where)``: raise ValueError for an impossible state, naming ``where``.
    controls, speed_label, speed_symbol : str
        Text for the messages: the held controls, the cut-off speed's kind (e.g. ``", inertial"``)
        and symbol (``V``, ``V_I``).
    """
    t_start = state.t_s
    t_end = t_start + dt
    out = Pieces(state=state, events=[])
    events = out.events
    s = state
    # Events due at the very start of the step.
    if s.stage == 1 and s.t_s >= data.t_stage_s:
        s = _apply_staging(s, data)
        out.staged = True
        events.append(f"staging at t = {s.t_s!r} s (start of step)")
    if s.burning and (s.t_s >= t_cut or state_speed(s) >= v_cut):
        why = "cutoff_time_s" if s.t_s >= t_cut else "cutoff_velocity_ft_s"
        s = replace(s, burning=False, cutoff_time_s=s.t_s)
        out.cutoff_state = s
        events.append(f"cut-off ({why}) at t = {s.t_s!r} s (start of step)")

    # Break points: sub-step boundaries plus the events inside (t_start, t_end).
    points = {t_start + dt * k / substeps for k in range(1, substeps)}
    points.add(t_end)
    if s.stage == 1 and t_start < data.t_stage_s < t_end:
        points.add(data.t_stage_s)
    if s.burning and t_start < t_cut < t_end:
        points.add(t_cut)
    breaks = sorted(p for p in points if p > t_start)
    breaks[-1] = t_end  # (t_end is the largest point)

    a = t_start
    for b in breaks:
        if b <= a:
            continue
        n = data.engines(s.stage)
        y0 = s.y()
        y1 = rk4(y0, b - a, n, s.burning)
        out.nfev += 4
        out.n_pieces += 1
        if s.burning and speed(y0) < v_cut <= speed(y1):
            # Velocity cut-off inside the piece: root of speed(RK4(y0, tau)) - V_cut.
            def f(tau: float) -> float:
                return float(speed(rk4(y0, tau, n, True)) - v_cut)

            root = brentq(f, 0.0, b - a, xtol=CUTOFF_XTOL_S)
            tau = root.root
            out.iterations += root.iterations
            out.nfev += 4 * root.function_calls
            yc = rk4(y0, tau, n, True)
            out.nfev += 4
            tc = a + tau
            out.residual = abs(float(speed(yc)) - v_cut)
            s = replace(s.with_y(tc, yc), burning=False, cutoff_time_s=tc)
            check(s, f"at the velocity cut-off at t = {tc!r} s")
            out.cutoff_state = s
            events.append(f"cut-off (cutoff_velocity_ft_s = {v_cut!r}{speed_label}) at t = {tc!r} s, "
                          f"|{speed_symbol} - V_cut| = {out.residual:.3g} ft/s, {root.iterations} Brent iterations")
            if b - tc > 0.0:
                y1 = rk4(yc, b - tc, n, False)
                out.nfev += 4
                out.n_pieces += 1
            else:
                y1 = yc
        s = s.with_y(b, y1)
        check(s, f"after the RK4 piece ending at t = {b!r} s (step from t = {t_start!r} s, dt_s = {dt!r}, "
                 f"{controls})")
        if s.stage == 1 and b == data.t_stage_s:
            s = _apply_staging(s, data)
            out.staged = True
            events.append(f"staging at t = {b!r} s")
            check(s, f"after staging at t = {b!r} s")
        if s.burning and b >= t_cut:
            s = replace(s, burning=False, cutoff_time_s=b)
            out.cutoff_state = s
            events.append(f"cut-off (cutoff_time_s = {t_cut!r}) at t = {b!r} s")
        a = b
    out.state = replace(s, t_s=t_end)
    return out


def advance(state: PlantState, dt_s: float, alpha_rad: float, data: VehicleData, substeps: int = 1,
            cutoff_velocity_ft_s: float = math.inf, cutoff_time_s: float = math.inf,
            max_below_ground_ft: float = MAX_BELOW_GROUND_FT) -> PlantState:
    """The state after one step: ``step(...).state`` (same parameters and errors)."""
    return step(state, dt_s, alpha_rad, data, substeps, cutoff_velocity_ft_s, cutoff_time_s,
                max_below_ground_ft).state


def initial_state(t0_s: float, h0_ft: float, V0_ft_s: float, gamma0_rad: float, theta0_rad: float,
                  m0_slug: float, data: VehicleData,
                  max_below_ground_ft: float = MAX_BELOW_GROUND_FT) -> PlantState:
    """The burning plant at ``t0_s``: stage 1 before ``data.t_stage_s``, stage 2 from it on.

    ``m0_slug`` is the mass at ``t0_s`` (a stage-2 mass if ``t0_s >= t_stage_s``,
    as in :func:`fmus.vehicle.model.mass_slug`). Raises ``ValueError`` naming an
    invalid value.
    """
    s = PlantState(t_s=check_finite("t0_s", t0_s, "s"), h_ft=check_finite("h0_ft", h0_ft, "ft"),
                   V_ft_s=check_finite("V0_ft_s", V0_ft_s, "ft/s"),
                   gamma_rad=check_finite("gamma0_rad", gamma0_rad, "rad"),
                   theta_rad=check_finite("theta0_rad", theta0_rad, "rad"),
                   m_slug=check_finite("m0_slug", m0_slug, "slug"),
                   stage=1 if t0_s < data.t_stage_s else 2)
    validate_state(s, max_below_ground_ft, "(initial state)")
    return s
