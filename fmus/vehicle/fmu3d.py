"""The 3-D option of the Vehicle FMU: its variables (one table), initial state, step and outputs.

Kept apart from :mod:`fmus.vehicle.slave` (which appends :data:`VARIABLES_3D` to its
table) so that the 2-D path stays as it is: with parameter ``model_3d`` false (the default) the 2-D
plant runs and the 3-D outputs describe its equatorial, due-east, non-rotating flight (:func:`publish_2d`). With ``model_3d``
true the plant is :mod:`fmus.vehicle.model3d` integrated by
:func:`fmus.vehicle.integrate3d.step` (RK4, alpha and ``bank_deg`` held over
the step, cut-off on the inertial speed), and the common outputs (h, V,
gamma, theta = longitude, weight, ...) come from the 3-D state; ``V_ft_s``
and ``gamma_deg`` are Earth-relative, the ``*_inertial_*`` outputs are the
orbit quantities.

The report's case is the exact special case: ``launch_latitude_deg`` = 0,
``heading0_deg`` = 90, ``earth_rate_rad_s`` = 0 (the defaults) give the 2-D
trajectory (tests/test_vehicle_fmu3d.py).
"""
from __future__ import annotations

import math
from typing import Any, Optional

from fmus.common.slave import Var, input_, output, parameter
from fmus.vehicle import integrate3d, model, model3d
from fmus.vehicle.integrate import check_finite
from fmus.vehicle.integrate3d import PlantState3D

#: The 3-D parameters: (name, default, unit, description). Defaults: the report's 2-D case.
PARAMETERS_3D: tuple[tuple[str, float, str, str], ...] = (
    ("launch_latitude_deg", 0.0, "deg",
     "3-D: geocentric latitude of the initial state at t0_s (0: the report's equatorial case)"),
    ("launch_longitude_deg", 0.0, "deg", "3-D: Earth-fixed longitude of the initial state at t0_s"),
    ("heading0_deg", 90.0, "deg",
     "3-D: initial Earth-relative heading, azimuth clockwise from north (90: due east, the report's case)"),
    ("earth_rate_rad_s", 0.0, "rad/s",
     "3-D: Earth rotation rate (0: non-rotating, the report; 7.292115e-5: sidereal rate)"),
)

#: The 3-D outputs: (name, unit, description, function of (state, data, omega) -> value).
def _inertial(s: PlantState3D, d, w):
    """(V_I, gamma_I, chi_I); without Earth rate exactly (V, gamma, chi) (no rounding of a recomputation)."""
    if w == 0.0:
        return s.V_ft_s, s.gamma_rad, s.chi_rad
    return model3d.inertial_velocity(s.h_ft, s.lat_rad, s.V_ft_s, s.gamma_rad, s.chi_rad, d, w)


def _incl_deg(s: PlantState3D, d, w) -> float:
    return math.degrees(float(model3d.inclination_rad(s.lat_rad, _inertial(s, d, w)[2])))


OUTPUTS_3D: tuple[tuple[str, str, str, Any], ...] = (
    ("latitude_deg", "deg", "geocentric latitude (3-D; 0 in 2-D)", lambda s, d, w: math.degrees(s.lat_rad)),
    ("longitude_deg", "deg", "Earth-fixed longitude (3-D; theta in 2-D)", lambda s, d, w: math.degrees(s.lon_rad)),
    ("heading_deg", "deg", "Earth-relative heading, azimuth from north (3-D; 90 in 2-D)",
     lambda s, d, w: math.degrees(s.chi_rad)),
    ("V_inertial_ft_s", "ft/s", "inertial speed |v + omega x R| (= V_ft_s without Earth rate)",
     lambda s, d, w: float(_inertial(s, d, w)[0])),
    ("gamma_inertial_deg", "deg", "inertial flight-path angle (= gamma_deg without Earth rate)",
     lambda s, d, w: math.degrees(float(_inertial(s, d, w)[1]))),
    ("heading_inertial_deg", "deg", "inertial azimuth from north (= heading_deg without Earth rate)",
     lambda s, d, w: math.degrees(float(_inertial(s, d, w)[2]))),
    ("inclination_deg", "deg", "inclination of the osculating orbit plane, cos i = cos(lat) sin(heading_I)",
     _incl_deg),
)

#: Outputs at the cut-off instant: (name, unit, description, source output name).
CUTOFF_OUTPUTS_3D: tuple[tuple[str, str, str, str], ...] = (
    ("latitude_at_cutoff_deg", "deg", "latitude at the engine cut-off instant (0 before cut-off)", "latitude_deg"),
    ("longitude_at_cutoff_deg", "deg", "longitude at the engine cut-off instant (0 before cut-off)",
     "longitude_deg"),
    ("V_inertial_at_cutoff_ft_s", "ft/s", "inertial speed at the engine cut-off instant (0 before cut-off)",
     "V_inertial_ft_s"),
    ("gamma_inertial_at_cutoff_deg", "deg",
     "inertial flight-path angle at the engine cut-off instant (0 before cut-off)", "gamma_inertial_deg"),
    ("inclination_at_cutoff_deg", "deg", "orbit inclination at the engine cut-off instant (0 before cut-off)",
     "inclination_deg"),
)


#: The 3-D option's FMI variables, appended to the vehicle's table (fmus/vehicle/slave.py): the switch,
#: the parameters, the bank input, the outputs (calculated from the parameters) and the cut-off outputs.
VARIABLES_3D: tuple[Var, ...] = (
    parameter("model_3d", "", "true: 3-D point mass over a rotating spherical Earth (fmus/vehicle/model3d.py) "
              "with input bank_deg; false: the report's 2-D equatorial model", False),
    *(parameter(name, unit, desc, default) for name, default, unit, desc in PARAMETERS_3D),
    input_("bank_deg", "deg",
           "3-D: bank (velocity roll) angle, held over each step; positive turns right (ignored in 2-D)", 0.0),
    *(output(name, unit, desc) for name, unit, desc, _ in OUTPUTS_3D),
    *(output(name, unit, desc, exact=0.0) for name, unit, desc, _ in CUTOFF_OUTPUTS_3D),
)


def earth_rate(slave) -> float:
    """The ``earth_rate_rad_s`` parameter, checked finite, rad/s."""
    return check_finite("parameter earth_rate_rad_s", slave.earth_rate_rad_s, "rad/s")


def initial_state(slave, data, max_below_ground_ft: float) -> PlantState3D:
    """The 3-D initial state from the slave's parameters (``ValueError`` naming a bad one)."""
    for name, _, unit, _ in PARAMETERS_3D:
        check_finite(f"parameter {name}", getattr(slave, name), unit)
    lat = float(slave.launch_latitude_deg)
    if not abs(lat) < 90.0:
        raise ValueError(f"parameter launch_latitude_deg = {lat!r} [deg]: expected |latitude| < 90 "
                         "(the equations are singular at the poles)")
    return integrate3d.initial_state(
        float(slave.t0_s), float(slave.h0_ft), math.radians(lat), math.radians(float(slave.launch_longitude_deg)),
        float(slave.V0_ft_s), math.radians(float(slave.gamma0_deg)), math.radians(float(slave.heading0_deg)),
        model.mass_from_weight_slug(float(slave.weight0_lb), data), data, max_below_ground_ft)


def bank_rad(slave) -> float:
    """The ``bank_deg`` input, checked (finite, |bank| <= 180 deg), rad."""
    b = float(slave.bank_deg)
    if not math.isfinite(b):
        raise ValueError(f"input bank_deg = {b!r} [deg]: expected a finite number")
    if abs(b) > 180.0:
        raise ValueError(f"input bank_deg = {b!r} [deg]: expected |bank_deg| <= 180")
    return math.radians(b)


def step(slave, start: PlantState3D, dt: float, alpha: float, data, t_cut: float):
    """One 3-D step with the slave's bank, Earth rate, substeps, cut-off velocity and ground limit."""
    return integrate3d.step(start, dt, alpha, bank_rad(slave), data, omega_rad_s=earth_rate(slave),
                            substeps=int(slave.substeps), cutoff_velocity_ft_s=float(slave.cutoff_velocity_ft_s),
                            cutoff_time_s=t_cut, max_below_ground_ft=float(slave.max_below_ground_ft))


def restart_at(s: PlantState3D, t_s: float) -> PlantState3D:
    """The state ``s`` at the master's time ``t_s`` (within the adapter's tolerance)."""
    return PlantState3D(t_s, s.h_ft, s.lat_rad, s.lon_rad, s.V_ft_s, s.gamma_rad, s.chi_rad, s.m_slug,
                        s.stage, s.burning, s.cutoff_time_s)


def publish(slave, s: PlantState3D, cutoff: Optional[PlantState3D], data) -> None:
    """Set the 3-D outputs (and the cut-off ones) from ``s`` and ``cutoff``."""
    w = float(slave.earth_rate_rad_s)
    for name, _, _, fn in OUTPUTS_3D:
        setattr(slave, name, float(fn(s, data, w)))
    values = {name: float(fn(cutoff, data, w)) for name, _, _, fn in OUTPUTS_3D} if cutoff is not None else None
    for name, _, _, source in CUTOFF_OUTPUTS_3D:
        setattr(slave, name, values[source] if values is not None else 0.0)


def publish_2d(slave, s, cutoff) -> None:
    """The 3-D outputs of the 2-D model's state (equator, due east, non-rotating)."""
    def values(x):
        g = math.degrees(x.gamma_rad)
        return {"latitude_deg": 0.0, "longitude_deg": math.degrees(x.theta_rad), "heading_deg": 90.0,
                "V_inertial_ft_s": x.V_ft_s, "gamma_inertial_deg": g, "heading_inertial_deg": 90.0,
                "inclination_deg": 0.0}
    for name, v in values(s).items():
        setattr(slave, name, v)
    c = values(cutoff) if cutoff is not None else None
    for name, _, _, source in CUTOFF_OUTPUTS_3D:
        setattr(slave, name, c[source] if c is not None else 0.0)


def downrange_ft(s: PlantState3D, lat0_rad: float, lon0_rad: float, data) -> float:
    """Great-circle distance on the sphere r_e from the initial point, ft (= r_e (theta - theta0) in 2-D)."""
    c = (math.sin(lat0_rad) * math.sin(s.lat_rad)
         + math.cos(lat0_rad) * math.cos(s.lat_rad) * math.cos(s.lon_rad - lon0_rad))
    ang = math.acos(max(-1.0, min(1.0, c)))
    # Signed by the eastward sense, as the 2-D theta - theta0.
    return data.r_e_ft * math.copysign(ang, math.sin(s.lon_rad - lon0_rad) if ang > 0 else 1.0)
