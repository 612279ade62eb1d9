"""Three-dimensional point-mass flight over a rotating spherical Earth (CR-4568 ch. 3 and 9, App. A).

The report writes the 3-D equations of motion over a *non-rotating* Earth,
Eqs. (3.1)-(3.7), and flies only their equatorial special case. This module
adds the Earth's rotation (rate ``omega_rad_s`` about the polar axis, 0
allowed) in the standard Earth-relative form (e.g. Vinh, *Optimal
Trajectories in Atmospheric Flight*, 1981, ch. 2), with the atmosphere
rotating with the Earth, so that V, gamma and chi are **Earth-relative** and
the aerodynamics (:func:`fmus.vehicle.model.aero_forces_lbf`) use them.

State (ft, rad, ft/s, slug)
---------------------------
h       altitude above the sphere r_e, ft (r = r_e + h)
lat     geocentric latitude phi, rad (north positive)
lon     longitude lambda, rad (east positive; Earth-fixed)
V       Earth-relative speed, ft/s
gamma   Earth-relative flight-path angle, rad (above the local horizontal)
chi     Earth-relative heading (azimuth), rad, clockwise from north: 0 north,
        pi/2 east (the report's equatorial case), pi south
m       mass, slug

Controls: the angle of attack alpha and the **bank angle** mu (velocity roll
angle), rad, with zero sideslip. Bank angle, not sideslip, because the report
does the same (section 3.3: "the vehicle is assumed to fly at zero sideslip
angle ... The direction of the lift vector is then controlled through the
velocity roll angle"; sideslip causes drag and the side-force model Q is not
given): the thrust (along the body axis, at alpha from the velocity) and the
lift both lie in the plane rotated by mu about the velocity, so thrust pitch
and yaw (theta_p, psi of Appendix A) are reached through (alpha, mu).
Positive mu turns the velocity to the right (chi increases).

Equations (omega = Earth rate, r = r_e + h, g = g_s (r_e/r)^2, F = T sin(alpha) + L)::

    h_dot     = V sin(gamma)                                                     # Eq. (3.1)
    lat_dot   = V cos(gamma) cos(chi) / r                                        # Eq. (3.6), chi from north
    lon_dot   = V cos(gamma) sin(chi) / (r cos(lat))                             # Eq. (3.5), chi from north
    V_dot     = (T cos(alpha) - D)/m - g sin(gamma)                              # Eq. (3.2), beta = 0
                + omega^2 r cos(lat) (sin(gamma) cos(lat) - cos(gamma) sin(lat) cos(chi))
    gamma_dot = F cos(mu)/(m V) + (V/r - g/V) cos(gamma)                         # Eq. (3.3), beta = 0
                + 2 omega cos(lat) sin(chi)
                + omega^2 r cos(lat) (cos(gamma) cos(lat) + sin(gamma) sin(lat) cos(chi)) / V
    chi_dot   = F sin(mu)/(m V cos(gamma)) + V cos(gamma) sin(chi) tan(lat) / r  # Eq. (3.4), beta = 0
                - 2 omega (tan(gamma) cos(chi) cos(lat) - sin(lat))
                + omega^2 r sin(lat) cos(lat) sin(chi) / (V cos(gamma))
    m_dot     = -sigma T_vac                                                     # Eq. (3.7)

The report's (3.4)-(3.6) measure its heading from east, positive toward the
south (clockwise seen from above; its phi is the latitude, north positive):
chi here = pi/2 + chi_report, and with omega = 0 the equations agree term by
term (tests/test_vehicle_model3d.py). Here chi is the usual azimuth (from
north, clockwise), so the equatorial eastward flight of the report is
lat = 0, chi = pi/2, and with omega = 0 the (h, V, gamma, lon, m) rates are *the same
floating-point numbers* as :func:`fmus.vehicle.model.equations_of_motion`
(the extra terms are exact zeros, sin(pi/2) = 1 and cos(0) = 1 exactly):
tests/test_vehicle_model3d.py checks that and, independently, the rotating
terms against an integration in inertial Cartesian coordinates.

The switches of :class:`~fmus.vehicle.model.VehicleData` are honoured as in
the 2-D model: ``spherical_earth`` off drops the V/r transport terms and
uses r_e in the kinematics (g = g_s from the model); the Earth-rate terms
stay (set omega = 0 for the report's zeroth-order limit).

Inertial quantities (for orbit targets and engine cut-off): the inertial
velocity is v_I = v + omega x R, whose local (east, north, up) components are
(V cos(gamma) sin(chi) + omega r cos(lat), V cos(gamma) cos(chi), V sin(gamma));
its speed, flight-path angle and azimuth are :func:`inertial_velocity`; the
orbit's inclination is cos(i) = cos(lat) sin(chi_I) (:func:`inclination_rad`).

Every function is a plain function of numbers or numpy arrays, complex-step
safe (no abs, no max, no branch on values) like :mod:`fmus.vehicle.model`,
whose constants, atmosphere, propulsion and aerodynamics it uses (one source
of truth: nothing is copied here except the Earth rate, which lives here).
"""
from __future__ import annotations

import numpy as np

from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

#: Sidereal rotation rate of the Earth, rad/s (IERS: 7.292115e-5 rad/s).
EARTH_RATE_RAD_S = 7.292115e-5

#: Names of the 3-D state vector, in order (units: ft, rad, rad, ft/s, rad, rad, slug).
STATE_NAMES = ("h_ft", "lat_rad", "lon_rad", "V_ft_s", "gamma_rad", "chi_rad", "m_slug")


def _radius_ft(h_ft, data: VehicleData):
    """r used by the kinematics: r_e + h (r_e on a flat Earth, as the 2-D model's theta rate)."""
    return data.r_e_ft + h_ft if data.spherical_earth else data.r_e_ft + 0.0 * h_ft


def equations_of_motion_3d(h_ft, lat_rad, lon_rad, V_ft_s, gamma_rad, chi_rad, m_slug, alpha_rad,
                           bank_rad, n_engines, data: VehicleData, omega_rad_s=EARTH_RATE_RAD_S,
                           burning=1.0):
    """Time derivatives of the 3-D state over a rotating spherical Earth.

    Eqs. (3.1)-(3.7) with beta = 0, mu = bank, plus the Coriolis and
    centrifugal terms of the Earth rate (module docstring).

    Parameters
    ----------
    h_ft, lat_rad, lon_rad, V_ft_s, gamma_rad, chi_rad, m_slug : float or ndarray
        Altitude (ft), latitude (rad), longitude (rad), Earth-relative speed
        (ft/s), flight-path angle (rad), heading from north clockwise (rad),
        mass (slug).
    alpha_rad, bank_rad : float or ndarray
        Angle of attack and bank (velocity roll) angle, rad.
    n_engines : int, float or ndarray
        Burning engines (10 in stage 1, 3 in stage 2).
    data : VehicleData
        Vehicle data and switches (:mod:`fmus.vehicle.model`).
    omega_rad_s : float, optional
        Earth rate, rad/s (default :data:`EARTH_RATE_RAD_S`; 0: non-rotating).
    burning : float or ndarray, optional
        1 while the engines burn, 0 after cut-off.

    Returns
    -------
    tuple
        (dh/dt ft/s, dlat/dt rad/s, dlon/dt rad/s, dV/dt ft/s^2,
        dgamma/dt rad/s, dchi/dt rad/s, dm/dt slug/s).
    """
    T = burning * model.thrust_lbf(h_ft, n_engines, data)
    L, D = model.aero_forces_lbf(h_ft, V_ft_s, alpha_rad, data)
    g = model.gravity_ft_s2(h_ft, data)
    r = _radius_ft(h_ft, data)
    curvature = 1.0 if data.spherical_earth else 0.0
    w = omega_rad_s
    sg, cg = np.sin(gamma_rad), np.cos(gamma_rad)
    sc, cc = np.sin(chi_rad), np.cos(chi_rad)
    sl, cl = np.sin(lat_rad), np.cos(lat_rad)
    sb, cb = np.sin(bank_rad), np.cos(bank_rad)
    F = T * np.sin(alpha_rad) + L
    h_dot = V_ft_s * sg  # Eq. (3.1)
    lat_dot = V_ft_s * cg * cc / r  # Eq. (3.6)
    lon_dot = V_ft_s * cg * sc / (r * cl)  # Eq. (3.5)
    V_dot = (T * np.cos(alpha_rad) - D) / m_slug - g * sg + (
        w * w * r * cl * (sg * cl - cg * sl * cc))  # Eq. (3.2) + centrifugal
    gamma_dot = F * cb / (m_slug * V_ft_s) + (curvature * V_ft_s / r - g / V_ft_s) * cg + (
        2.0 * w * cl * sc + w * w * r * cl * (cg * cl + sg * sl * cc) / V_ft_s)  # Eq. (3.3) + Coriolis, centrifugal
    chi_dot = F * sb / (m_slug * V_ft_s * cg) + curvature * V_ft_s * cg * sc * np.tan(lat_rad) / r + (
        -2.0 * w * (np.tan(gamma_rad) * cc * cl - sl)
        + w * w * r * sl * cl * sc / (V_ft_s * cg))  # Eq. (3.4) + Coriolis, centrifugal
    m_dot = -burning * data.sigma_s_per_ft * n_engines * data.thrust_vac_per_engine_lbf  # Eq. (3.7)
    return h_dot, lat_dot, lon_dot, V_dot, gamma_dot, chi_dot, m_dot


def rates_vector(y, alpha_rad, bank_rad, n_engines, data: VehicleData, omega_rad_s=EARTH_RATE_RAD_S,
                 burning=1.0) -> np.ndarray:
    """:func:`equations_of_motion_3d` on a state vector y = (h, lat, lon, V, gamma, chi, m).

    Returns an array of the same dtype family (complex under complex step).
    """
    d = equations_of_motion_3d(y[0], y[1], y[2], y[3], y[4], y[5], y[6], alpha_rad, bank_rad,
                               n_engines, data, omega_rad_s, burning)
    return np.array(d)


# ----------------------------------------------------------------------
# Inertial velocity, orbit plane

def local_inertial_velocity_ft_s(h_ft, lat_rad, V_ft_s, gamma_rad, chi_rad, data: VehicleData,
                                 omega_rad_s=EARTH_RATE_RAD_S):
    """(east, north, up) components of the inertial velocity v + omega x R, ft/s.

    R is the geocentric position of radius r_e + h (always: the Earth's
    surface speed does not depend on the flat-Earth switch).
    """
    r = data.r_e_ft + h_ft
    cg = np.cos(gamma_rad)
    east = V_ft_s * cg * np.sin(chi_rad) + omega_rad_s * r * np.cos(lat_rad)
    north = V_ft_s * cg * np.cos(chi_rad)
    up = V_ft_s * np.sin(gamma_rad)
    return east, north, up


def inertial_velocity(h_ft, lat_rad, V_ft_s, gamma_rad, chi_rad, data: VehicleData,
                      omega_rad_s=EARTH_RATE_RAD_S):
    """Inertial speed (ft/s), flight-path angle (rad) and azimuth from north (rad).

    With omega = 0 these are (V, gamma, chi) up to rounding. Not complex-step
    safe (arctan2); :func:`orbit_quantities` is.
    """
    e, n, u = local_inertial_velocity_ft_s(h_ft, lat_rad, V_ft_s, gamma_rad, chi_rad, data, omega_rad_s)
    horiz = np.sqrt(e * e + n * n)
    V_I = np.sqrt(horiz * horiz + u * u)
    return V_I, np.arctan2(u, horiz), np.arctan2(e, n)


def orbit_quantities(h_ft, lat_rad, V_ft_s, gamma_rad, chi_rad, data: VehicleData,
                     omega_rad_s=EARTH_RATE_RAD_S):
    """(inertial speed ft/s, inertial flight-path angle rad, inclination rad): complex-step safe.

    The same numbers as :func:`inertial_velocity` and :func:`inclination_rad`
    (up to rounding) but with arcsin/arccos instead of arctan2 (numpy's
    arctan2 does not take complex arguments): gamma_I = arcsin(up / V_I),
    cos i = cos(lat) east / sqrt(east^2 + north^2). These are the terminal
    targets of the 3-D optimum (fmus/openloop/shooting3d.py).
    """
    e, n, u = local_inertial_velocity_ft_s(h_ft, lat_rad, V_ft_s, gamma_rad, chi_rad, data, omega_rad_s)
    horiz = np.sqrt(e * e + n * n)
    V_I = np.sqrt(horiz * horiz + u * u)
    return V_I, np.arcsin(u / V_I), np.arccos(np.cos(lat_rad) * e / horiz)


def inclination_rad(lat_rad, chi_inertial_rad):
    """Orbit inclination from latitude and inertial azimuth: cos i = cos(lat) sin(chi_I), rad.

    In [0, pi]: prograde (eastward) orbits have i < pi/2.
    """
    return np.arccos(np.cos(lat_rad) * np.sin(chi_inertial_rad))


def launch_azimuth_rad(lat_rad, inclination_rad_, ascending: bool = True):
    """Inertial azimuth at latitude ``lat_rad`` that lies in an orbit of the given inclination, rad.

    sin(chi_I) = cos(i) / cos(lat) (spherical triangle; needs |lat| <= i <=
    pi - |lat|). ``ascending`` picks the northward branch (chi_I in
    [0, pi/2]), else the southward one (pi - that).
    """
    a = np.arcsin(np.cos(inclination_rad_) / np.cos(lat_rad))
    return a if ascending else np.pi - a


def relative_heading_for_inertial_azimuth_rad(h_ft, lat_rad, V_ft_s, gamma_rad, chi_inertial_rad,
                                              data: VehicleData, omega_rad_s=EARTH_RATE_RAD_S):
    """Earth-relative heading chi whose inertial azimuth is ``chi_inertial_rad`` at speed V, rad.

    Solves tan(chi_I) = (V cos(gamma) sin(chi) + omega r cos(lat)) / (V cos(gamma) cos(chi))
    in closed form: with a = V cos(gamma), b = omega r cos(lat),
    a sin(chi - chi_I) = -b cos(chi_I), the root nearest chi_I.
    """
    a = V_ft_s * np.cos(gamma_rad)
    b = omega_rad_s * (data.r_e_ft + h_ft) * np.cos(lat_rad)
    return chi_inertial_rad + np.arcsin(-b * np.cos(chi_inertial_rad) / a)


# ----------------------------------------------------------------------
# Earth-centred inertial (ECI) Cartesian coordinates (for checks and the orbit's node)

def to_inertial_cartesian(t_s, y, data: VehicleData, omega_rad_s=EARTH_RATE_RAD_S, t_ref_s=0.0):
    """Position (ft) and inertial velocity (ft/s) in an Earth-centred inertial frame.

    The frame's x axis is the Earth-fixed meridian lon = 0 at ``t_ref_s``;
    z is the north pole; the Earth turns by omega (t - t_ref) about z.

    Parameters
    ----------
    t_s : float
        Time, s.
    y : array_like, shape (7,) (or 6: the mass is not used)
        (h ft, lat rad, lon rad, V ft/s, gamma rad, chi rad[, m slug]).

    Returns
    -------
    (ndarray (3,), ndarray (3,))
    """
    h, lat, lon, V, gam, chi = y[0], y[1], y[2], y[3], y[4], y[5]
    r = data.r_e_ft + h
    L = lon + omega_rad_s * (t_s - t_ref_s)  # inertial longitude
    cl, sl, cL, sL = np.cos(lat), np.sin(lat), np.cos(L), np.sin(L)
    up = np.array([cl * cL, cl * sL, sl])
    east = np.array([-sL, cL, 0.0 * sL])
    north = np.array([-sl * cL, -sl * sL, cl])
    ve, vn, vu = local_inertial_velocity_ft_s(h, lat, V, gam, chi, data, omega_rad_s)
    return r * up, ve * east + vn * north + vu * up


def from_inertial_cartesian(t_s, R_ft, v_ft_s, data: VehicleData, omega_rad_s=EARTH_RATE_RAD_S,
                            t_ref_s=0.0) -> np.ndarray:
    """Inverse of :func:`to_inertial_cartesian`: (h, lat, lon, V, gamma, chi), Earth-relative.

    The longitude is wrapped to (-pi, pi].
    """
    R = np.asarray(R_ft)
    v = np.asarray(v_ft_s)
    r = np.sqrt(R @ R)
    lat = np.arcsin(R[2] / r)
    L = np.arctan2(R[1], R[0])
    lon = np.angle(np.exp(1j * (L - omega_rad_s * (t_s - t_ref_s))))
    cl, sl, cL, sL = np.cos(lat), np.sin(lat), np.cos(L), np.sin(L)
    up = np.array([cl * cL, cl * sL, sl])
    east = np.array([-sL, cL, 0.0])
    north = np.array([-sl * cL, -sl * sL, cl])
    v_rel = v - np.cross([0.0, 0.0, omega_rad_s], R)
    ve, vn, vu = v_rel @ east, v_rel @ north, v_rel @ up
    V = np.sqrt(v_rel @ v_rel)
    return np.array([r - data.r_e_ft, lat, lon, V, np.arcsin(vu / V), np.arctan2(ve, vn)])


def ascending_node_rad(t_s, y, data: VehicleData, omega_rad_s=EARTH_RATE_RAD_S, t_ref_s=0.0):
    """Inertial longitude of the ascending node of the osculating orbit, rad (frame of
    :func:`to_inertial_cartesian`): Omega = atan2(h_x, -h_y), h = R x v_I."""
    R, v = to_inertial_cartesian(t_s, y, data, omega_rad_s, t_ref_s)
    hx = R[1] * v[2] - R[2] * v[1]
    hy = R[2] * v[0] - R[0] * v[2]
    return np.arctan2(hx, -hy)
