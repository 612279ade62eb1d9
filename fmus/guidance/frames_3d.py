"""Frames of the 3-D guidance: Earth-fixed state -> inertial -> the target-plane frame, and back to controls.

The zeroth-order problem of Appendix A is flat-Earth and non-rotating. We pose
it in an **inertial spherical frame whose equator is a plane of the target
inclination** (node Omega): theta' is the argument of latitude in that plane,
phi' the angle out of it. Near that plane the report's map X = r_e theta,
Y = r_e phi (section A.1) is accurate (cos phi' ~ 1; in Earth coordinates at
28.5 deg latitude it would be off by cos(28.5 deg) = 0.88), the plane
conditions are Y_f = 0 and v_f = 0, and the report's 2-D problem is the exact
special case (plane = equator, no rotation).

Conventions: inertial frame of :func:`fmus.vehicle.model3d.to_inertial_cartesian`
(x = Greenwich meridian at t = 0 s, z = north pole). Plane basis:
P1 = ascending node direction (cos Omega, sin Omega, 0), n = orbit normal
(sin i sin Omega, -sin i cos Omega, cos i), P2 = n x P1. Local flat frame at a
point R: U = R/|R| (up), E' = n x U / |n x U| (along the plane's direction of
motion), N' = U x E'; velocity components u = v.E', v = v.N', w = -v.U (down),
as (A.1)-(A.3).

Controls (the plant's, :mod:`fmus.vehicle.model3d`): alpha and bank mu about
the Earth-relative velocity, sideslip 0; the thrust is
cos(alpha) e_V + sin(alpha) (cos(mu) e_L + sin(mu) e_R) with e_L the upward
normal of e_V in the vertical plane and e_R = e_V x e_L (to the right).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fmus.vehicle import model3d
from fmus.vehicle.model import VehicleData

__all__ = ["plane_basis", "PlaneState", "plane_state", "flat_to_inertial", "alpha_bank_from_thrust",
           "thrust_from_alpha_bank", "inertial_state"]


def plane_basis(inclination_rad: float, node_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(P1, P2, n): node direction, 90 deg ahead in the plane, orbit normal (inertial, unit vectors)."""
    si, ci = math.sin(inclination_rad), math.cos(inclination_rad)
    so, co = math.sin(node_rad), math.cos(node_rad)
    p1 = np.array([co, so, 0.0])
    n = np.array([si * so, -si * co, ci])
    return p1, np.cross(n, p1), n


@dataclass(frozen=True)
class PlaneState:
    """A state in the target-plane frame.

    Attributes
    ----------
    theta_rad : float
        Argument of latitude theta' in the plane, rad.
    y_ft : float
        Cross-plane coordinate Y = r_e phi', ft.
    h_ft : float
        Altitude |R| - r_e, ft.
    vel_ft_s : ndarray (3,)
        (u, v, w) = (v.E', v.N', -v.U), ft/s (inertial velocity).
    basis : ndarray (3, 3)
        Rows E', N', U (inertial components).
    """

    theta_rad: float
    y_ft: float
    h_ft: float
    vel_ft_s: np.ndarray
    basis: np.ndarray


def plane_state(R_ft: np.ndarray, v_ft_s: np.ndarray, inclination_rad: float, node_rad: float,
                data: VehicleData) -> PlaneState:
    """Inertial position and velocity in the plane frame of (i, Omega)."""
    p1, p2, n = plane_basis(inclination_rad, node_rad)
    R = np.asarray(R_ft, dtype=float)
    v = np.asarray(v_ft_s, dtype=float)
    r = float(np.linalg.norm(R))
    U = R / r
    e = np.cross(n, U)
    E = e / np.linalg.norm(e)
    N = np.cross(U, E)
    phi = math.asin(max(-1.0, min(1.0, float(U @ n))))
    theta = math.atan2(float(R @ p2), float(R @ p1))
    return PlaneState(theta, data.r_e_ft * phi, r - data.r_e_ft, np.array([v @ E, v @ N, -(v @ U)]),
                      np.vstack([E, N, U]))


def flat_to_inertial(vec_uvw: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """A (u, v, w)-frame vector (w down) as an inertial vector: u E' + v N' - w U."""
    a = np.asarray(vec_uvw, dtype=float)
    return a[0] * basis[0] + a[1] * basis[1] - a[2] * basis[2]


def inertial_state(t_s: float, h_ft: float, lat_rad: float, lon_rad: float, V_ft_s: float, gamma_rad: float,
                   chi_rad: float, data: VehicleData, omega_rad_s: float):
    """Inertial position (ft), inertial velocity (ft/s) and Earth-relative velocity (ft/s, inertial axes)."""
    R, vI = model3d.to_inertial_cartesian(t_s, np.array([h_ft, lat_rad, lon_rad, V_ft_s, gamma_rad, chi_rad]),
                                          data, omega_rad_s)
    v_rel = vI - np.cross([0.0, 0.0, omega_rad_s], R)
    return R, vI, v_rel


def _wind_basis(R: np.ndarray, v_rel: np.ndarray):
    eV = v_rel / np.linalg.norm(v_rel)
    U = R / np.linalg.norm(R)
    lv = U - (U @ eV) * eV
    eL = lv / np.linalg.norm(lv)
    return eV, eL, np.cross(eV, eL)


def alpha_bank_from_thrust(thrust_dir: np.ndarray, R_ft: np.ndarray, v_rel_ft_s: np.ndarray) -> tuple[float, float]:
    """(alpha, mu) in rad of a thrust direction relative to the Earth-relative velocity.

    mu in (-pi/2, pi/2], alpha signed (negative: thrust below the velocity), so the 2-D law
    (mu = 0) is the special case.
    """
    eV, eL, eR = _wind_basis(np.asarray(R_ft, float), np.asarray(v_rel_ft_s, float))
    t = np.asarray(thrust_dir, dtype=float)
    tV, tL, tR = float(t @ eV), float(t @ eL), float(t @ eR)
    a = math.atan2(math.hypot(tL, tR), tV)
    if tL >= 0.0:
        return a, math.atan2(tR, tL) if (tL or tR) else 0.0
    return -a, math.atan2(-tR, -tL)


def thrust_from_alpha_bank(alpha_rad: float, bank_rad: float, R_ft: np.ndarray, v_rel_ft_s: np.ndarray) -> np.ndarray:
    """Inertial unit thrust direction of (alpha, mu) (the inverse of :func:`alpha_bank_from_thrust`)."""
    eV, eL, eR = _wind_basis(np.asarray(R_ft, float), np.asarray(v_rel_ft_s, float))
    sa = math.sin(alpha_rad)
    return math.cos(alpha_rad) * eV + sa * (math.cos(bank_rad) * eL + math.sin(bank_rad) * eR)
