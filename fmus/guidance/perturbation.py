"""The first-order forcing along the zeroth-order path: eps g = f_full - f_zeroth.

Chapter 5 (Eq. 5.2), chapter 6 (Eqs. 6.12 and 6.20). The perturbation is
*computed*, never re-typed: it is the difference of
:func:`fmus.vehicle.model.equations_of_motion` with the full vehicle data and
with its vacuum, flat-Earth limit (:meth:`VehicleData.vacuum_flat_earth`),
evaluated with the same (zeroth-order) angle of attack, minus the constant
pulse forces that the zeroth-order problem already carries (Eqs. 6.1-6.2 for
local-horizon pulses, 6.14 and 6.21 for body-axes pulses). Every neglected
term is thus in it: lift and drag, the back-pressure thrust loss ``n p A_e``,
the inverse-square gravity and the ``V^2/r`` (``V/r``) curvature term.

Sign (ERRATA.md item 17): with R1 = -P0x g (Eq. 5.2),

    eps P1 = - integral R1 dtau = + integral lambda0^T (f_full - f_zeroth) dtau,

so :func:`first_order_integrand` returns ``lambda0^T eps g`` = ``-eps R1``.
Only the V and gamma equations differ between the two models (h_dot is
V sin(gamma) in both, mass is a known function of time), so the integrand
needs only lambda_V and lambda_gamma.

Pulse forces are in lbf. Local horizon (Eq. 6.5): A_x along +X (east),
A_z along +Z (down). Body axes (Eq. 6.14): A_A along the thrust axis, A_N
normal to it, positive towards the lift side (the thrust axis turned by +90 deg
in the vertical plane).

All functions take floats or numpy arrays (broadcasting) and are complex-step
safe, like the vehicle model.
"""
from __future__ import annotations

from typing import Any, Optional, Union

import numpy as np

from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

ArrayLike = Any


def engines_at(t_s: ArrayLike, data: VehicleData) -> Union[np.ndarray, int]:
    """Number of burning engines at lift-off time ``t_s`` (10 before staging, 3 after).

    Staging is at ``data.t_stage_s`` (fixed, ERRATA.md item 7); a time exactly at
    staging belongs to stage 2. A Python float gives an int (the per-update case, without numpy);
    anything else an array.
    """
    if type(t_s) is float:
        return data.engines_stage1 if t_s < data.t_stage_s else data.engines_stage2
    t = np.real(np.asarray(t_s))
    return np.where(t < data.t_stage_s, data.engines_stage1, data.engines_stage2)


def pulse_wind_accelerations(V_ft_s: ArrayLike, gamma_rad: ArrayLike, m_slug: ArrayLike,
                             alpha_rad: ArrayLike = 0.0, *, A_x_lbf: ArrayLike = 0.0,
                             A_z_lbf: ArrayLike = 0.0, A_A_lbf: ArrayLike = 0.0,
                             A_N_lbf: ArrayLike = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Wind-axes accelerations (dV/dt ft/s^2, dgamma/dt rad/s) of constant pulse forces.

    Local horizon, Eqs. (6.1)-(6.2): ``dV = (A_x cos g - A_z sin g)/m`` (the report's
    script D over m) and ``dgamma = -(A_x sin g + A_z cos g)/(m V)`` (minus script L
    over m V). Body axes, Eq. (6.21): ``dV = (A_A cos a - A_N sin a)/m``,
    ``dgamma = (A_A sin a + A_N cos a)/(m V)``.

    Parameters
    ----------
    V_ft_s, gamma_rad, m_slug, alpha_rad : float or ndarray
        Speed (ft/s), flight-path angle (rad), mass (slug), angle of attack (rad;
        only the body-axes pulses need it).
    A_x_lbf, A_z_lbf : float or ndarray
        Local-horizon pulse forces, lbf (x east, z down).
    A_A_lbf, A_N_lbf : float or ndarray
        Body-axes pulse forces, lbf (axial along thrust, normal towards lift).

    Returns
    -------
    tuple of ndarray
        (dV/dt ft/s^2, dgamma/dt rad/s) contributed by the pulses.
    """
    return _pulse_accelerations(V_ft_s, gamma_rad, m_slug, alpha_rad, A_x_lbf, A_z_lbf, A_A_lbf, A_N_lbf)


def _pulse_accelerations(V_ft_s, gamma_rad, m_slug, alpha_rad, A_x_lbf, A_z_lbf, A_A_lbf, A_N_lbf):
    """:func:`pulse_wind_accelerations` with positional arguments (also compiled by
    :mod:`fmus.guidance.kernels`, which cannot call keyword-only arguments)."""
    sg, cg = np.sin(gamma_rad), np.cos(gamma_rad)
    sa, ca = np.sin(alpha_rad), np.cos(alpha_rad)
    drag_like = A_x_lbf * cg - A_z_lbf * sg + A_A_lbf * ca - A_N_lbf * sa  # Eqs. (6.2), (6.21)
    lift_like = -(A_x_lbf * sg + A_z_lbf * cg) + A_A_lbf * sa + A_N_lbf * ca  # Eqs. (6.2), (6.21)
    return drag_like / m_slug, lift_like / (m_slug * V_ft_s)


def perturbation_wind(h_ft: ArrayLike, V_ft_s: ArrayLike, gamma_rad: ArrayLike, m_slug: ArrayLike,
                      alpha_rad: ArrayLike, n_engines: ArrayLike, data: VehicleData, *,
                      A_x_lbf: ArrayLike = 0.0, A_z_lbf: ArrayLike = 0.0, A_A_lbf: ArrayLike = 0.0,
                      A_N_lbf: ArrayLike = 0.0, zeroth_data: Optional[VehicleData] = None,
                      trig=None) -> tuple[np.ndarray, np.ndarray]:
    """The perturbation eps g = f_full - f_zeroth of (dV/dt, dgamma/dt). Eqs. (5.2), (6.12), (6.20).

    ``f_zeroth`` is the vacuum, flat-Earth model plus the constant pulse forces
    (zero by default: the vacuum zeroth-order problem of chapter 4).

    Parameters
    ----------
    h_ft, V_ft_s, gamma_rad, m_slug : float or ndarray
        State along the zeroth-order path: altitude (ft), speed (ft/s),
        flight-path angle (rad), mass (slug).
    alpha_rad : float or ndarray
        The zeroth-order angle of attack, rad.
    n_engines : int or ndarray
        Burning engines (10 in stage 1, 3 in stage 2).
    data : VehicleData
        The full problem; its :meth:`~VehicleData.vacuum_flat_earth` limit is the
        zeroth-order problem.
    A_x_lbf, A_z_lbf, A_A_lbf, A_N_lbf : float or ndarray
        Pulse forces carried by the zeroth-order problem, lbf.
    zeroth_data : VehicleData, optional
        ``data.vacuum_flat_earth()`` if the caller has it already (a loop over many
        evaluations builds it once); must be that limit of ``data``.
    trig : tuple of ndarray, optional
        (sin gamma, cos gamma, sin alpha, cos alpha) from np.sin/np.cos if the caller has
        them (array inputs only; the same values, computed once).

    Returns
    -------
    tuple of ndarray
        (eps g_V ft/s^2, eps g_gamma rad/s).
    """
    full = model.equations_of_motion(h_ft, V_ft_s, gamma_rad, m_slug, alpha_rad, n_engines, data)
    # The vacuum, flat-Earth limit keeps data's thrust and g_s: without zeroth_data, data itself
    # stands for its limit (no copy of the data).
    zero = _zeroth_wind_rates(h_ft, V_ft_s, gamma_rad, m_slug, alpha_rad, n_engines,
                              data if zeroth_data is None else zeroth_data, limit=zeroth_data is None, trig=trig)
    pV, pg = _pulse_wind(V_ft_s, gamma_rad, m_slug, alpha_rad, A_x_lbf, A_z_lbf, A_A_lbf, A_N_lbf, trig=trig)
    return full[1] - zero[0] - pV, full[2] - zero[1] - pg


def _zeroth_wind_rates(h_ft, V_ft_s, gamma_rad, m_slug, alpha_rad, n_engines, zeroth: VehicleData,
                       limit: bool = False, trig=None):
    """(dV/dt, dgamma/dt) of :func:`fmus.vehicle.model.equations_of_motion` with ``zeroth`` data
    (``limit``: with ``zeroth.vacuum_flat_earth()``, which has the same thrust and g_s).
    ``trig``: (sin gamma, cos gamma, sin alpha, cos alpha) if the caller has them (numpy arrays:
    the values np.sin/np.cos, i.e. the model's functions, give).

    With every perturbation switch off (the vacuum, flat-Earth limit: the one the guidance uses)
    the model's terms that vanish are dropped: D = L = 0, g = g_s, no back-pressure loss, no V/r,
    leaving (T cos a)/m - g_s sin g and (T sin a)/(m V) - (g_s/V) cos g (3.25)-(3.26). Dropping an
    exact zero from a sum does not change a floating-point value, so this is the model's result to
    the bit (tests/test_perturbation.py checks it, real and complex step); otherwise the model is
    called.
    """
    if not limit and (zeroth.atmosphere or zeroth.back_pressure or zeroth.spherical_earth):
        r = model.equations_of_motion(h_ft, V_ft_s, gamma_rad, m_slug, alpha_rad, n_engines, zeroth)
        return r[1], r[2]
    T = n_engines * zeroth.thrust_vac_per_engine_lbf  # Sec. 3.2 without n p A_e
    g = zeroth.g_s_ft_s2
    if trig is None:
        sin, cos = model._sin, model._cos  # the model's own elementary functions (float, complex or numpy)
        sg, cg, sa, ca = sin(gamma_rad), cos(gamma_rad), sin(alpha_rad), cos(alpha_rad)
    else:
        sg, cg, sa, ca = trig
    V_dot = (T * ca) / m_slug - g * sg  # Eq. (3.2) -> (3.25)
    gamma_dot = (T * sa) / (m_slug * V_ft_s) - (g / V_ft_s) * cg  # Eq. (3.3) -> (3.26)
    return V_dot, gamma_dot


def _pulse_wind(V_ft_s, gamma_rad, m_slug, alpha_rad, A_x_lbf, A_z_lbf, A_A_lbf, A_N_lbf, trig=None):
    """:func:`pulse_wind_accelerations` without the terms of pulse components that are the scalar 0
    (the frame not in use): adding an exact zero does not change the other terms' sum."""
    local = not (_is_zero(A_x_lbf) and _is_zero(A_z_lbf))
    body = not (_is_zero(A_A_lbf) and _is_zero(A_N_lbf))
    if local and body or not (local or body):
        return pulse_wind_accelerations(V_ft_s, gamma_rad, m_slug, alpha_rad, A_x_lbf=A_x_lbf, A_z_lbf=A_z_lbf,
                                        A_A_lbf=A_A_lbf, A_N_lbf=A_N_lbf)
    if local:
        sg, cg = (np.sin(gamma_rad), np.cos(gamma_rad)) if trig is None else trig[:2]
        drag_like = A_x_lbf * cg - A_z_lbf * sg  # Eq. (6.2)
        lift_like = -(A_x_lbf * sg + A_z_lbf * cg)  # Eq. (6.2)
    else:
        sa, ca = (np.sin(alpha_rad), np.cos(alpha_rad)) if trig is None else trig[2:]
        drag_like = A_A_lbf * ca - A_N_lbf * sa  # Eq. (6.21)
        lift_like = A_A_lbf * sa + A_N_lbf * ca  # Eq. (6.21)
    return drag_like / m_slug, lift_like / (m_slug * V_ft_s)


def _is_zero(x) -> bool:
    return type(x) in (float, int) and x == 0


def first_order_integrand(lambda_V: ArrayLike, lambda_gamma: ArrayLike, h_ft: ArrayLike,
                          V_ft_s: ArrayLike, gamma_rad: ArrayLike, m_slug: ArrayLike,
                          alpha_rad: ArrayLike, n_engines: ArrayLike, data: VehicleData,
                          zeroth_data: Optional[VehicleData] = None, trig=None,
                          **pulses: ArrayLike) -> np.ndarray:
    """``lambda0^T eps g`` = ``-eps R1`` along the zeroth-order path, s/s (dimensionless).

    Eqs. (5.2), (6.12), (6.20) with the sign of ERRATA.md item 17: eps P1 is the
    integral of this from the current time to t_f. Multipliers in the
    minimum-time normalisation (H(t_f) = -1): lambda_V in s/(ft/s),
    lambda_gamma in s/rad.

    Parameters
    ----------
    lambda_V, lambda_gamma : float or ndarray
        Zeroth-order multipliers in wind axes.
    h_ft, V_ft_s, gamma_rad, m_slug, alpha_rad, n_engines, data
        As :func:`perturbation_wind`.
    zeroth_data, trig : optional
        As :func:`perturbation_wind`.
    **pulses
        ``A_x_lbf``, ``A_z_lbf``, ``A_A_lbf``, ``A_N_lbf`` as :func:`perturbation_wind`.

    Returns
    -------
    ndarray
        lambda_V eps g_V + lambda_gamma eps g_gamma.
    """
    gV, gg = perturbation_wind(h_ft, V_ft_s, gamma_rad, m_slug, alpha_rad, n_engines, data,
                               zeroth_data=zeroth_data, trig=trig, **pulses)
    return lambda_V * gV + lambda_gamma * gg


def aerodynamic_force_components(h_ft: ArrayLike, V_ft_s: ArrayLike, gamma_rad: ArrayLike,
                                 alpha_rad: ArrayLike, data: VehicleData,
                                 frame: Optional[str] = None) -> dict[str, np.ndarray]:
    """Aerodynamic force of the full model in the pulse frames, lbf. Eqs. (6.6), (8.37)-(8.38).

    Returns ``A_x = -D cos g - L sin g`` and ``A_z = D sin g - L cos g`` (local
    horizon, z down), and ``A_A = -D cos a + L sin a``, ``A_N = D sin a + L cos a``
    (body axes, Eq. 6.14's convention), as a dict with keys ``A_x_lbf``,
    ``A_z_lbf``, ``A_A_lbf``, ``A_N_lbf``, ``L_lbf``, ``D_lbf``; with ``frame`` = ``"local"``
    or ``"body"`` only that frame's two components (the same values).
    """
    L, D = model.aero_forces_lbf(h_ft, V_ft_s, alpha_rad, data)
    if frame == "local":  # the two local-horizon components only (the averages of one frame)
        sg, cg = np.sin(gamma_rad), np.cos(gamma_rad)
        return {"A_x_lbf": -D * cg - L * sg, "A_z_lbf": D * sg - L * cg}  # Eq. (6.6)
    if frame == "body":
        sa, ca = np.sin(alpha_rad), np.cos(alpha_rad)
        return {"A_A_lbf": -D * ca + L * sa, "A_N_lbf": D * sa + L * ca}
    if frame is not None:
        raise ValueError(f"aerodynamic_force_components: frame = {frame!r}: expected 'local', 'body' or None")
    sg, cg = np.sin(gamma_rad), np.cos(gamma_rad)
    sa, ca = np.sin(alpha_rad), np.cos(alpha_rad)
    return {
        "A_x_lbf": -D * cg - L * sg,  # Eq. (6.6)
        "A_z_lbf": D * sg - L * cg,  # Eq. (6.6)
        "A_A_lbf": -D * ca + L * sa,
        "A_N_lbf": D * sa + L * ca,
        "L_lbf": L,
        "D_lbf": D,
    }
