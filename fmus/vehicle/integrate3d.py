"""Fixed-step RK4 of the 3-D rotating-Earth plant, alpha and bank held over a step.

The 3-D counterpart of :mod:`fmus.vehicle.integrate` (same algorithm, same
events, same validation, whose helpers it reuses): one communication step of
length ``dt_s`` in ``substeps`` equal RK4 pieces, split exactly at staging
(``data.t_stage_s``: mass drop, 10 -> 3 engines) and at the backstop cut-off
time; the velocity cut-off is located inside the piece by Brent's method.

Engine cut-off speed: the **inertial** speed |v + omega x R|
(:func:`fmus.vehicle.model3d.inertial_velocity`), because orbit targets
(V_f = 25,770 ft/s, the perigee speed of the transfer orbit) are inertial;
with omega = 0 it is the Earth-relative V itself (the same number, so the
2-D special case is exact).

State: (h ft, lat rad, lon rad, V ft/s, gamma rad, chi rad, m slug);
derivatives from :func:`fmus.vehicle.model3d.equations_of_motion_3d`.
No module-level mutable state.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from fmus.vehicle import model3d
from fmus.vehicle.integrate import (MAX_BELOW_GROUND_FT, split_at_events, check_finite, check_step_options,
                                    validate_alpha, validate_step)
from fmus.vehicle.model import VehicleData


@dataclass(frozen=True)
class PlantState3D:
    """State of the 3-D plant at one time (Earth-relative V, gamma, chi; see :mod:`model3d`).

    Attributes
    ----------
    t_s : float
        Time from lift-off, s.
    h_ft, lat_rad, lon_rad, V_ft_s, gamma_rad, chi_rad, m_slug : float
        Altitude ft, latitude rad, longitude rad, speed ft/s, flight-path angle
        rad, heading from north rad, mass slug.
    stage : int
        1 before staging, 2 after.
    burning : bool
        True until engine cut-off.
    cutoff_time_s : float
        Time of engine cut-off, s (nan until cut-off).
    """

    t_s: float
    h_ft: float
    lat_rad: float
    lon_rad: float
    V_ft_s: float
    gamma_rad: float
    chi_rad: float
    m_slug: float
    stage: int = 1
    burning: bool = True
    cutoff_time_s: float = math.nan

    def y(self) -> np.ndarray:
        """The integrated vector (h, lat, lon, V, gamma, chi, m)."""
        return np.array([self.h_ft, self.lat_rad, self.lon_rad, self.V_ft_s, self.gamma_rad,
                         self.chi_rad, self.m_slug])

    def with_y(self, t_s: float, y: np.ndarray) -> "PlantState3D":
        """A copy at time ``t_s`` with the integrated vector ``y``."""
        return replace(self, t_s=float(t_s), h_ft=float(y[0]), lat_rad=float(y[1]), lon_rad=float(y[2]),
                       V_ft_s=float(y[3]), gamma_rad=float(y[4]), chi_rad=float(y[5]), m_slug=float(y[6]))


@dataclass(frozen=True)
class StepResult3D:
    """Outcome of :func:`step` (fields as :class:`fmus.vehicle.integrate.StepResult`)."""

    state: PlantState3D
    status: int
    message: str
    n_pieces: int
    nfev: int
    iterations: int
    residual_ft_s: float
    cutoff_state: Optional[PlantState3D]
    staged: bool
    wall_time_s: float


def validate_state(state: PlantState3D, max_below_ground_ft: float = MAX_BELOW_GROUND_FT,
                   where: str = "") -> None:
    """Raise ``ValueError`` naming the first non-finite or impossible state variable.

    Impossible: m <= 0, V <= 0, h < -max_below_ground_ft, |lat| >= pi/2
    (the equations are singular at the poles), |gamma| >= pi/2 (singular
    heading rate), stage not 1 or 2.
    """
    suffix = f" {where}" if where else ""
    for name, unit in (("t_s", "s"), ("h_ft", "ft"), ("lat_rad", "rad"), ("lon_rad", "rad"),
                       ("V_ft_s", "ft/s"), ("gamma_rad", "rad"), ("chi_rad", "rad"), ("m_slug", "slug")):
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
    if not abs(state.lat_rad) < 0.5 * math.pi:
        raise ValueError(f"state lat_rad = {state.lat_rad!r} [rad]: expected |lat| < pi/2 "
                         f"(the equations are singular at the poles){suffix}")
    if not abs(state.gamma_rad) < 0.5 * math.pi:
        raise ValueError(f"state gamma_rad = {state.gamma_rad!r} [rad]: expected |gamma| < pi/2 "
                         f"(the heading rate is singular in vertical flight){suffix}")
    if state.stage not in (1, 2):
        raise ValueError(f"state stage = {state.stage!r}: expected 1 or 2{suffix}")


def cutoff_speed_ft_s(y: np.ndarray, data: VehicleData, omega_rad_s: float) -> float:
    """The speed the engine cut-off compares with V_cut: inertial (= V exactly when omega = 0), ft/s."""
    if omega_rad_s == 0.0:
        return float(y[3])
    return float(model3d.inertial_velocity(y[0], y[1], y[3], y[4], y[5], data, omega_rad_s)[0])


def derivatives(y: np.ndarray, alpha_rad: float, bank_rad: float, n_engines: int, burning: bool,
                data: VehicleData, omega_rad_s: float) -> np.ndarray:
    """d/dt of (h, lat, lon, V, gamma, chi, m); :func:`model3d.equations_of_motion_3d`."""
    d = model3d.equations_of_motion_3d(y[0], y[1], y[2], y[3], y[4], y[5], y[6], alpha_rad, bank_rad,
                                       n_engines, data, omega_rad_s, burning=1.0 if burning else 0.0)
    return np.array(d, dtype=float)


def rk4_step(y: np.ndarray, tau_s: float, alpha_rad: float, bank_rad: float, n_engines: int,
             burning: bool, data: VehicleData, omega_rad_s: float) -> np.ndarray:
    """One classic RK4 step of length ``tau_s`` with alpha and bank held constant."""
    args = (alpha_rad, bank_rad, n_engines, burning, data, omega_rad_s)
    k1 = derivatives(y, *args)
    k2 = derivatives(y + 0.5 * tau_s * k1, *args)
    k3 = derivatives(y + 0.5 * tau_s * k2, *args)
    k4 = derivatives(y + tau_s * k3, *args)
    return y + (tau_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def step(state: PlantState3D, dt_s: float, alpha_rad: float, bank_rad: float, data: VehicleData,
         omega_rad_s: float = model3d.EARTH_RATE_RAD_S, substeps: int = 1,
         cutoff_velocity_ft_s: float = math.inf, cutoff_time_s: float = math.inf,
         max_below_ground_ft: float = MAX_BELOW_GROUND_FT) -> StepResult3D:
    """Advance the 3-D plant over one communication step (as :func:`fmus.vehicle.integrate.step`).

    Parameters
    ----------
    state : PlantState3D
        State at the start of the step.
    dt_s : float
        Step length, s (> 0).
    alpha_rad, bank_rad : float
        Angle of attack and bank angle held over the step, rad (|.| <= pi).
    data : VehicleData
        Vehicle data.
    omega_rad_s : float, optional
        Earth rate, rad/s (0: non-rotating).
    substeps : int, optional
        Equal RK4 sub-steps per call (>= 1).
    cutoff_velocity_ft_s : float, optional
        Engine cut-off when the inertial speed reaches this, ft/s (inf: never).
    cutoff_time_s : float, optional
        Backstop cut-off time, s (inf: never).
    max_below_ground_ft : float, optional
        Refuse a step that takes h below ``-max_below_ground_ft``, ft.

    Returns
    -------
    StepResult3D

    Raises
    ------
    ValueError
        On invalid input or a step ending in an impossible state.
    """
    wall0 = time.perf_counter()
    alpha = validate_alpha(alpha_rad)
    bank = validate_alpha(bank_rad, "bank_rad")
    dt = validate_step(dt_s)
    w = check_finite("omega_rad_s", omega_rad_s, "rad/s")
    substeps, v_cut, t_cut = check_step_options(substeps, cutoff_velocity_ft_s, cutoff_time_s)
    limit = check_finite("max_below_ground_ft", max_below_ground_ft, "ft")
    validate_state(state, limit, "at the start of the step")

    with np.errstate(all="ignore"):
        n = split_at_events(
            state, dt, substeps, v_cut, t_cut, data,
            rk4=lambda y, tau, n_engines, burning: rk4_step(y, tau, alpha, bank, n_engines, burning, data, w),
            speed=lambda y: cutoff_speed_ft_s(y, data, w),
            state_speed=lambda st: cutoff_speed_ft_s(st.y(), data, w),
            check=lambda st, where: validate_state(st, limit, where),
            controls=f"alpha_rad = {alpha!r}, bank_rad = {bank!r}", speed_label=", inertial", speed_symbol="V_I")
    return StepResult3D(state=n.state, status=1 if n.events else 0,
                        message="; ".join(n.events) if n.events else "no event", n_pieces=n.n_pieces,
                        nfev=n.nfev, iterations=n.iterations, residual_ft_s=n.residual,
                        cutoff_state=n.cutoff_state, staged=n.staged, wall_time_s=time.perf_counter() - wall0)


def initial_state(t0_s: float, h0_ft: float, lat0_rad: float, lon0_rad: float, V0_ft_s: float,
                  gamma0_rad: float, chi0_rad: float, m0_slug: float, data: VehicleData,
                  max_below_ground_ft: float = MAX_BELOW_GROUND_FT) -> PlantState3D:
    """The burning 3-D plant at ``t0_s`` (stage 2 if ``t0_s >= t_stage_s``); ``ValueError`` if invalid."""
    vals = {}
    for name, v, unit in (("t0_s", t0_s, "s"), ("h0_ft", h0_ft, "ft"), ("lat0_rad", lat0_rad, "rad"),
                          ("lon0_rad", lon0_rad, "rad"), ("V0_ft_s", V0_ft_s, "ft/s"),
                          ("gamma0_rad", gamma0_rad, "rad"), ("chi0_rad", chi0_rad, "rad"),
                          ("m0_slug", m0_slug, "slug")):
        vals[name] = check_finite(name, v, unit)
    s = PlantState3D(vals["t0_s"], vals["h0_ft"], vals["lat0_rad"], vals["lon0_rad"], vals["V0_ft_s"],
                     vals["gamma0_rad"], vals["chi0_rad"], vals["m0_slug"],
                     stage=1 if t0_s < data.t_stage_s else 2)
    validate_state(s, max_below_ground_ft, "(initial state)")
    return s
