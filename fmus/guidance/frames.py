"""Wind-axis <-> Cartesian (local-horizon) states and multipliers, Eqs. (4.11)-(4.17).

The zeroth-order problem is solved in the Cartesian frame of section 4.2:
``u`` is the horizontal speed (positive east, along X) and ``w`` the vertical
speed, positive **down** (along Z = -h). The transformation is canonical, so
the multipliers transform with the transposed Jacobian of the state map:

    u = V cos(gamma),  w = -V sin(gamma)                            # Eq. (4.11)
    lambda_V     =  lambda_u cos(gamma) - lambda_w sin(gamma)       # Eq. (4.12)
    lambda_gamma = -V (lambda_u sin(gamma) + lambda_w cos(gamma))   # Eq. (4.13)
    V = sqrt(u^2 + w^2),  sin(gamma) = -w / V                       # Eqs. (4.16)-(4.17)

Units: V, u, w in ft/s; gamma in rad. With the minimum-time normalisation
H(t_f) = -1 (ERRATA.md item 4) the multipliers are d t_f / d state:
lambda_u, lambda_w, lambda_V in s^2/ft, lambda_gamma in s/rad (lambda_h in s/ft).

Every function is vectorised (numpy broadcasting) and pure.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "wind_to_cartesian_state",
    "cartesian_to_wind_state",
    "cartesian_to_wind_multipliers",
    "wind_to_cartesian_multipliers",
]


def wind_to_cartesian_state(V_ft_s: ArrayLike, gamma_rad: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Velocity components (u, w) from speed and flight-path angle. Eq. (4.11).

    Parameters
    ----------
    V_ft_s : array_like
        Speed, ft/s.
    gamma_rad : array_like
        Flight-path angle, rad (positive up).

    Returns
    -------
    u_ft_s, w_ft_s : ndarray
        Horizontal speed (positive downrange) and vertical speed (positive
        **down**), ft/s.
    """
    V = np.asarray(V_ft_s, dtype=float)
    g = np.asarray(gamma_rad, dtype=float)
    return V * np.cos(g), -V * np.sin(g)  # Eq. (4.11)


def cartesian_to_wind_state(u_ft_s: ArrayLike, w_ft_s: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Speed and flight-path angle from (u, w). Eqs. (4.16)-(4.17).

    ``gamma = atan2(-w, u)`` keeps the quadrant (the report's sin(gamma) = -w/V
    alone does not).

    Parameters
    ----------
    u_ft_s, w_ft_s : array_like
        Horizontal speed and vertical speed (positive down), ft/s.

    Returns
    -------
    V_ft_s, gamma_rad : ndarray
        Speed (ft/s) and flight-path angle (rad).
    """
    u = np.asarray(u_ft_s, dtype=float)
    w = np.asarray(w_ft_s, dtype=float)
    return np.hypot(u, w), np.arctan2(-w, u)  # Eqs. (4.16), (4.17)


def cartesian_to_wind_multipliers(lambda_u: ArrayLike, lambda_w: ArrayLike, V_ft_s: ArrayLike,
                                  gamma_rad: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Wind-axis multipliers (lambda_V, lambda_gamma) from (lambda_u, lambda_w). Eqs. (4.12)-(4.13).

    Parameters
    ----------
    lambda_u, lambda_w : array_like
        Multipliers of u and w, s^2/ft (minimum-time normalisation).
    V_ft_s : array_like
        Speed, ft/s.
    gamma_rad : array_like
        Flight-path angle, rad.

    Returns
    -------
    lambda_V : ndarray
        Multiplier of V, s^2/ft.
    lambda_gamma : ndarray
        Multiplier of gamma, s/rad.
    """
    lu = np.asarray(lambda_u, dtype=float)
    lw = np.asarray(lambda_w, dtype=float)
    V = np.asarray(V_ft_s, dtype=float)
    s, c = np.sin(gamma_rad), np.cos(gamma_rad)
    lambda_V = lu * c - lw * s  # Eq. (4.12)
    lambda_gamma = -V * (lu * s + lw * c)  # Eq. (4.13)
    return lambda_V, lambda_gamma


def wind_to_cartesian_multipliers(lambda_V: ArrayLike, lambda_gamma: ArrayLike, V_ft_s: ArrayLike,
                                  gamma_rad: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Cartesian multipliers (lambda_u, lambda_w) from (lambda_V, lambda_gamma): inverse of (4.12)-(4.13).

    The matrix of (4.12)-(4.13), [[cos g, -sin g], [-V sin g, -V cos g]], has
    determinant -V, so

        lambda_u =  lambda_V cos(gamma) - lambda_gamma sin(gamma) / V
        lambda_w = -lambda_V sin(gamma) - lambda_gamma cos(gamma) / V

    Parameters
    ----------
    lambda_V : array_like
        Multiplier of V, s^2/ft.
    lambda_gamma : array_like
        Multiplier of gamma, s/rad.
    V_ft_s : array_like
        Speed, ft/s (> 0).
    gamma_rad : array_like
        Flight-path angle, rad.

    Returns
    -------
    lambda_u, lambda_w : ndarray
        Multipliers of u and w, s^2/ft.
    """
    lV = np.asarray(lambda_V, dtype=float)
    lg = np.asarray(lambda_gamma, dtype=float)
    V = np.asarray(V_ft_s, dtype=float)
    s, c = np.sin(gamma_rad), np.cos(gamma_rad)
    return lV * c - lg * s / V, -lV * s - lg * c / V
