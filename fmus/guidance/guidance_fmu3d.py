"""The 3-D option of the Guidance FMU (Appendix A, issue 14): its variables (one table), law and update.

Kept apart from :mod:`fmus.guidance.slave` (which appends :data:`VARIABLES_3D` to its
table) so that the 2-D path stays as it is: with parameter ``model_3d`` false (the
default) none of this runs and the 3-D outputs stay 0. With ``model_3d`` true the law is
:class:`fmus.guidance.law_3d.GuidanceLaw3D` (orders zeroth, first,
first_pulse), fed with the plant's Earth-relative state including
``latitude_deg``, ``longitude_deg`` and ``heading_deg``; it commands
``alpha_deg`` and ``bank_deg``. Targets: h_f, inertial V_f and gamma_f (the
2-D parameters) and ``inclination_f_deg`` (tunable: retargeting in flight),
node free.
"""
from __future__ import annotations

import math

from fmus.common.slave import Var, input_, output, parameter
from fmus.vehicle.model3d import EARTH_RATE_RAD_S

#: 3-D parameters: (name, default, unit, description, tunable).
PARAMETERS_3D = (
    ("inclination_f_deg", 0.0, "deg", "3-D: target orbit inclination (node free; tunable)", True),
    ("earth_rate_rad_s", 0.0, "rad/s",
     f"3-D: Earth rate used to map the Earth-relative state to inertial (0: non-rotating; {EARTH_RATE_RAD_S}: "
     "sidereal)", False),
)

#: 3-D inputs: (name, default, unit, description).
INPUTS_3D = (
    ("latitude_deg", 0.0, "deg", "3-D: geocentric latitude (from the plant)"),
    ("longitude_deg", 0.0, "deg", "3-D: Earth-fixed longitude (from the plant)"),
    ("heading_deg", 90.0, "deg", "3-D: Earth-relative heading, azimuth from north clockwise (from the plant)"),
)

#: 3-D outputs: (name, unit, description, function of GuidanceOutput3D -> value).
OUTPUTS_3D = (
    ("bank_deg", "deg", "3-D: commanded bank angle about the Earth-relative velocity (positive turns right)",
     lambda o: math.degrees(o.bank_rad)),
    ("psi_deg", "deg", "3-D: thrust yaw psi in the target-plane local frame (Eq. A.13)",
     lambda o: math.degrees(o.psi_rad) if math.isfinite(o.psi_rad) else 0.0),
    ("node_deg", "deg", "3-D: inertial ascending node of the target plane the guidance flies to (node free)",
     lambda o: math.degrees(o.node_rad) if o.node_rad is not None and math.isfinite(o.node_rad) else 0.0),
)


#: The 3-D option's FMI variables, appended to the guidance's table (fmus/guidance/slave.py).
VARIABLES_3D: tuple[Var, ...] = (
    parameter("model_3d", "", "true: 3-D guidance to an orbit plane over a rotating Earth (Appendix A; inputs "
              "latitude_deg, longitude_deg, heading_deg; output bank_deg); false: the report's 2-D guidance", False),
    *(parameter(name, unit, desc, default, tunable=tunable) for name, default, unit, desc, tunable in PARAMETERS_3D),
    *(input_(name, unit, desc, default) for name, default, unit, desc in INPUTS_3D),
    *(output(name, unit, desc, initial_inputs=True) for name, unit, desc, _ in OUTPUTS_3D),
)


def enabled(slave) -> bool:
    return bool(slave.model_3d)


def targets(slave, planar):
    """Targets3D from the 2-D targets and ``inclination_f_deg`` (ValueError naming a bad value)."""
    from fmus.guidance.bvp_3d import Targets3D

    i = float(slave.inclination_f_deg)
    if not (math.isfinite(i) and 0.0 <= i <= 180.0):
        raise ValueError(f"parameter inclination_f_deg = {i!r} [deg]: expected 0 <= inclination <= 180")
    return Targets3D(planar.h_f_ft, planar.V_f_ft_s, planar.gamma_f_rad, math.radians(i))


def make_law(slave, order: str, planar_targets, data, freeze: float):
    from fmus.guidance.law_3d import GuidanceLaw3D

    w = float(slave.earth_rate_rad_s)
    if not math.isfinite(w):
        raise ValueError(f"parameter earth_rate_rad_s = {w!r} [rad/s]: expected a finite number")
    try:
        return GuidanceLaw3D(order, targets(slave, planar_targets), data, w, freeze_time_to_go_s=freeze)
    except ValueError as exc:
        raise ValueError(f"parameter {exc}") from None


def inputs(slave) -> tuple[float, float, float]:
    """(lat, lon, chi) in rad from the 3-D inputs (ValueError naming a bad one)."""
    out = []
    for name, _, unit, _ in INPUTS_3D:
        v = float(getattr(slave, name))
        if not math.isfinite(v):
            raise ValueError(f"input {name} = {v!r} [{unit}]: expected a finite number")
        out.append(v)
    if not abs(out[0]) < 90.0:
        raise ValueError(f"input latitude_deg = {out[0]!r} [deg]: expected |latitude| < 90")
    return tuple(math.radians(v) for v in out)


def update(slave, t_s: float, h: float, V: float, gamma: float, m: float):
    """One 3-D update: sets alpha_deg, theta_p_deg, the 3-D outputs and the predictions; returns the output."""
    lat, lon, chi = inputs(slave)
    out = slave._law.update(t_s, h, lat, lon, V, gamma, chi, m)
    slave._publish(out)
    for name, _, _, fn in OUTPUTS_3D:
        setattr(slave, name, float(fn(out)))
    return out


def retarget(slave, planar_targets) -> bool:
    """Pass changed targets (incl. inclination) to the 3-D law; True if they changed."""
    new = targets(slave, planar_targets)
    if new != slave._law.targets:
        slave._law.retarget(new)
        return True
    return False
