"""The ALS two-stage vehicle of NASA CR-4568, chapter 3: the single source of truth.

Constants (Table 3.1, sections 3.2-3.5, ERRATA.md items 2, 3, 5, 7) and the
equations of motion (3.1)-(3.7) for point-mass flight in the equatorial plane
over a spherical, non-rotating Earth. Every function here is a plain function
of numbers or numpy arrays (broadcasting), and complex-step safe (no ``abs``,
no ``max``, no branching on values), so that the plant FMU, the guidance law's
perturbation model and the shooting solver can all use it.

Internal units: ft, s, slug, lbf, radians. Weights (lb) appear only in names
that say ``weight``/``_lb``; angles of attack enter the aerodynamic polynomials
in degrees (ERRATA.md item 5), converted inside :func:`aero_coefficients`.

The time origin is lift-off: staging is at ``t_stage_s`` = 153.54 s.
"""
from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, Callable

import numpy as np

#: Degrees per radian.
DEG = 180.0 / np.pi


# Elementary functions for floats, complex numbers (complex step) and numpy arrays alike: plain
# Python numbers go through math/cmath (a numpy ufunc on a scalar costs about a microsecond and
# turns every later operation into slower numpy-scalar arithmetic), everything else through numpy.
def _elementary(real: Callable, cplx: Callable, array: Callable) -> Callable:
    """``f(x)``: ``real`` for a float or int, ``cplx`` for a complex, ``array`` (numpy) for anything else."""
    def f(x):
        t = type(x)
        if t is float or t is int:
            return real(x)
        if t is complex:
            return cplx(x)
        return array(x)
    return f


_exp = _elementary(math.exp, cmath.exp, np.exp)
_sin = _elementary(math.sin, cmath.sin, np.sin)
_cos = _elementary(math.cos, cmath.cos, np.cos)


def _sqrt(x):
    t = type(x)
    if (t is float or t is int) and x >= 0.0:  # a negative float: numpy's nan, not math's ValueError
        return math.sqrt(x)
    if t is complex:
        return cmath.sqrt(x)
    return np.sqrt(x)


def _f(default: Any, unit: str, description: str):
    """A dataclass field with its unit and description (used for FMI parameters)."""
    return field(default=default, metadata={"unit": unit, "description": description})


@dataclass(frozen=True)
class VehicleData:
    """Vehicle, Earth and atmosphere data (defaults: the report, chapter 3).

    Every field carries its unit in its name. ``atmosphere``,
    ``back_pressure`` and ``spherical_earth`` switch the perturbations of the
    zeroth-order (vacuum, flat-Earth) problem on and off: with all three off,
    the equations of motion are (3.24)-(3.28).
    """

    thrust_vac_per_engine_lbf: float = _f(580110.0, "lbf", "vacuum thrust per engine (Sec. 3.2)")
    engines_stage1: int = _f(10, "1", "engines burning in stage 1: 7 booster + 3 core (Sec. 3.2)")
    engines_stage2: int = _f(3, "1", "engines burning in stage 2 (Sec. 3.2)")
    nozzle_exit_area_per_engine_ft2: float = _f(5814.8 / 144.0, "ft2", "nozzle exit area per engine A_e (Sec. 3.2)")
    isp_s: float = _f(430.0, "s", "specific impulse I_sp (Sec. 3.2)")
    g_s_ft_s2: float = _f(32.174, "ft/s2", "sea-level gravity g_s (Sec. 3.5)")
    r_e_ft: float = _f(2.09256725e7, "ft", "radius of the Earth r_e (Sec. 3.5)")
    rho_s_slug_ft3: float = _f(0.002377, "slug/ft3", "sea-level density rho_s, Eq. (3.12)")
    h_s_ft: float = _f(23800.0, "ft", "density scale height h_s, Eq. (3.12)")
    p_s_lbf_ft2: float = _f(2116.24, "lbf/ft2", "sea-level pressure p_s, Eq. (3.16)")
    h_p_ft: float = _f(23200.0, "ft", "pressure scale height h_p, Eq. (3.16)")
    gamma_air: float = _f(1.4, "1", "ratio of specific heats of air (Sec. 3.5)")
    t_stage_s: float = _f(153.54, "s", "staging time from lift-off (Sec. 3.4, ERRATA 7)")
    staging_drop_weight_lb: float = _f(216880.0, "lb", "weight dropped at staging: booster inert weight (Table 3.1)")
    liftoff_weight_lb: float = _f(3493290.0, "lb", "total weight at lift-off (Table 3.1)")
    booster_propellant_weight_lb: float = _f(1449980.0, "lb", "booster propellant weight (Table 3.1)")
    s_ref_ft2: float = _f(1413.7, "ft2", "aerodynamic reference area S (ERRATA 3)")
    # Stage-2 aerodynamics (3.11), coefficients per degree (ERRATA.md item 5),
    # used for the whole flight (chapter 7).
    cd0: float = _f(0.2011, "1", "zero-lift drag coefficient C_D0, Eq. (3.11)")
    cd_alpha_per_deg: float = _f(0.0, "1/deg", "linear drag coefficient C_D_alpha, Eq. (3.11)")
    cd_alpha2_per_deg2: float = _f(0.001811, "1/deg2", "quadratic drag coefficient C_D_alpha2, Eq. (3.11)")
    cl_alpha_per_deg: float = _f(0.039962, "1/deg", "lift slope C_L_alpha, Eq. (3.11)")
    cl_alpha2_per_deg2: float = _f(0.00100272, "1/deg2", "quadratic lift coefficient C_L_alpha2, Eq. (3.11)")
    # Perturbation switches (all on: the full problem).
    atmosphere: bool = _f(True, "1", "aerodynamic forces on (density rho > 0)")
    back_pressure: bool = _f(True, "1", "nozzle back-pressure thrust loss n p A_e on")
    spherical_earth: bool = _f(True, "1", "inverse-square gravity and the V/r term on (off: flat Earth, g = g_s)")

    # ------------------------------------------------------------------
    def replace(self, **changes: Any) -> "VehicleData":
        """A copy with some fields changed (unknown names raise ``TypeError``)."""
        return replace(self, **changes)

    def vacuum_flat_earth(self) -> "VehicleData":
        """The zeroth-order limit: no atmosphere, no back pressure, flat Earth."""
        return replace(self, atmosphere=False, back_pressure=False, spherical_earth=False)

    @classmethod
    def field_specs(cls) -> tuple[tuple[str, type, str, str], ...]:
        """(name, type, unit, description) of every field, in declaration order."""
        return tuple((f.name, type(f.default), f.metadata["unit"], f.metadata["description"])
                     for f in fields(cls))

    # Derived quantities ------------------------------------------------
    @property
    def sigma_s_per_ft(self) -> float:
        """Specific fuel consumption sigma = 1 / (I_sp g_s), s/ft. Eq. (3.8)."""
        return 1.0 / (self.isp_s * self.g_s_ft_s2)

    def engines(self, stage: int) -> int:
        """Number of burning engines in ``stage`` (1 or 2)."""
        return self.engines_stage1 if stage == 1 else self.engines_stage2

    def thrust_vac_lbf(self, stage: int) -> float:
        """Total vacuum thrust of ``stage``, lbf (T_vac = n x 580,110 lbf)."""
        return self.engines(stage) * self.thrust_vac_per_engine_lbf

    def mass_flow_slug_s(self, stage: int) -> float:
        """Mass flow sigma T_vac of ``stage``, slug/s. Eq. (3.7)."""
        return self.sigma_s_per_ft * self.thrust_vac_lbf(stage)

    def weight_flow_lb_s(self, stage: int) -> float:
        """Weight flow T_vac / I_sp of ``stage``, lb/s (ERRATA.md item 7)."""
        return self.thrust_vac_lbf(stage) / self.isp_s

    @property
    def staging_drop_mass_slug(self) -> float:
        """Mass dropped at staging, slug."""
        return self.staging_drop_weight_lb / self.g_s_ft_s2

    def staging_time_from_propellant_s(self) -> float:
        """t_stage = booster propellant / (7 sigma T_vac), s (section 3.4)."""
        booster_engines = self.engines_stage1 - self.engines_stage2
        return self.booster_propellant_weight_lb / (
            booster_engines * self.thrust_vac_per_engine_lbf / self.isp_s
        )


# ----------------------------------------------------------------------
# Engine what-if (report chapter 9): a degraded (or improved) specific impulse

#: Largest accepted ``isp_scale`` (1.5: I_sp = 645 s, beyond any chemical engine; a bound against units
#: mistakes such as a percentage, not a physical limit).
ISP_SCALE_MAX = 1.5


def check_isp_scale(isp_scale: Any, name: str = "isp_scale") -> float:
    """``isp_scale`` as a float, checked: finite and 0 < isp_scale <= :data:`ISP_SCALE_MAX`.

    Raises
    ------
    ValueError
        Naming ``name``, its value and the expected range.
    """
    k = float(isp_scale)
    if not (math.isfinite(k) and 0.0 < k <= ISP_SCALE_MAX):
        raise ValueError(f"{name} = {k!r} [1]: expected a finite number in 0 < isp_scale <= {ISP_SCALE_MAX!r} "
                         "(the ratio I_sp / nominal I_sp; 1: the nominal engine)")
    return k


def with_isp_scale(data: VehicleData, isp_scale: float) -> VehicleData:
    """The vehicle data of an engine whose specific impulse is ``isp_scale`` times ``data.isp_s``.

    The what-if is an I_sp loss (or gain) **at unchanged propellant mass flow**: the turbopumps deliver
    the same flow and the exhaust velocity changes. So both the specific impulse and the vacuum thrust
    per engine scale by ``isp_scale`` (I_sp' = k I_sp, T_vac' = k T_vac, section 3.2), and the mass flow
    sigma' T_vac' = k T_vac / (k I_sp g_s) = sigma T_vac of Eqs. (3.7)-(3.8) stays the same (to the
    rounding of the two products, below 1e-15 relative). The staging time from the booster propellant,
    t_stage = W_p / (7 T_vac,e / I_sp) (section 3.4), and the propellant budget therefore stay as they
    are, consistent with the fixed staging time ``t_stage_s``; the back-pressure loss n p A_e of the
    thrust T = n (T_vac,e - p A_e) (section 3.2: same nozzle, same ambient pressure) is unchanged, so
    the thrust loses (1 - k) n T_vac,e at every altitude. (The other reading, the same thrust at a
    higher flow, would burn the booster's propellant before the fixed staging time.)

    ``isp_scale`` = 1.0 returns data equal to ``data`` field for field (x * 1.0 == x in IEEE
    arithmetic): the nominal flight is unchanged to the last bit.

    Parameters
    ----------
    data : VehicleData
        The nominal vehicle data (``isp_s`` in s, ``thrust_vac_per_engine_lbf`` in lbf).
    isp_scale : float
        I_sp' / I_sp, dimensionless: 0 < isp_scale <= :data:`ISP_SCALE_MAX` (e.g. 0.99: a 1 % loss).

    Returns
    -------
    VehicleData
        A copy with ``isp_s`` and ``thrust_vac_per_engine_lbf`` scaled; every other field the same.

    Raises
    ------
    ValueError
        ``isp_scale`` not finite or outside (0, ISP_SCALE_MAX] (:func:`check_isp_scale`).
    """
    k = check_isp_scale(isp_scale)
    return replace(data, isp_s=data.isp_s * k,  # I_sp' = k I_sp, Eq. (3.8): sigma' = sigma / k
                   thrust_vac_per_engine_lbf=data.thrust_vac_per_engine_lbf * k)  # T_vac' = k T_vac, Eq. (3.7)


# ----------------------------------------------------------------------
# Atmosphere and gravity (section 3.5)

def density_slug_ft3(h_ft, data: VehicleData):
    """Atmospheric density rho = rho_s exp(-h/h_s), slug/ft^3. Eq. (3.12).

    Zero when ``data.atmosphere`` is off.
    """
    scale = 1.0 if data.atmosphere else 0.0
    return scale * data.rho_s_slug_ft3 * _exp(-h_ft / data.h_s_ft)


def pressure_lbf_ft2(h_ft, data: VehicleData):
    """Atmospheric pressure p = p_s exp(-h/h_p), lbf/ft^2. Eq. (3.16)."""
    return data.p_s_lbf_ft2 * _exp(-h_ft / data.h_p_ft)


def speed_of_sound_ft_s(h_ft, data: VehicleData):
    """Speed of sound sqrt(Gamma p / rho) of the exponential atmosphere, ft/s.

    Uses the atmosphere's own density even when ``data.atmosphere`` is off, so
    that the Mach number stays defined in the vacuum limit.
    """
    rho = data.rho_s_slug_ft3 * _exp(-h_ft / data.h_s_ft)
    return _sqrt(data.gamma_air * pressure_lbf_ft2(h_ft, data) / rho)


def gravity_ft_s2(h_ft, data: VehicleData):
    """Gravity g = g_s r_e^2 / (r_e + h)^2, ft/s^2 (section 3.5); g_s when flat."""
    if not data.spherical_earth:
        return data.g_s_ft_s2 + 0.0 * h_ft
    r = data.r_e_ft + h_ft
    return data.g_s_ft_s2 * (data.r_e_ft / r) ** 2


# ----------------------------------------------------------------------
# Propulsion (section 3.2) and aerodynamics (section 3.3)

def thrust_lbf(h_ft, n_engines, data: VehicleData):
    """Thrust T = n (T_vac,e - p A_e), lbf, of ``n_engines`` burning engines.

    Section 3.2; the back-pressure loss is dropped when ``data.back_pressure``
    is off.
    """
    loss = pressure_lbf_ft2(h_ft, data) * data.nozzle_exit_area_per_engine_ft2
    if not data.back_pressure:
        loss = 0.0 * loss
    return n_engines * (data.thrust_vac_per_engine_lbf - loss)


def aero_coefficients(alpha_rad, data: VehicleData):
    """Lift and drag coefficients (C_L, C_D) of the stage-2 model. Eq. (3.11).

    The polynomials take alpha in degrees (ERRATA.md item 5).
    """
    a = alpha_rad * DEG
    cl = data.cl_alpha_per_deg * a + data.cl_alpha2_per_deg2 * a * a
    cd = data.cd0 + data.cd_alpha_per_deg * a + data.cd_alpha2_per_deg2 * a * a
    return cl, cd


def dynamic_pressure_lbf_ft2(h_ft, V_ft_s, data: VehicleData):
    """Dynamic pressure q = rho V^2 / 2, lbf/ft^2 (zero in vacuum)."""
    return 0.5 * density_slug_ft3(h_ft, data) * V_ft_s * V_ft_s


def mach_number(h_ft, V_ft_s, data: VehicleData):
    """Mach number V / sos (ERRATA.md item 6)."""
    return V_ft_s / speed_of_sound_ft_s(h_ft, data)


def aero_forces_lbf(h_ft, V_ft_s, alpha_rad, data: VehicleData):
    """Lift and drag (L, D) = (C_L, C_D) q S, lbf. Eq. (3.9)."""
    cl, cd = aero_coefficients(alpha_rad, data)
    qs = dynamic_pressure_lbf_ft2(h_ft, V_ft_s, data) * data.s_ref_ft2
    return cl * qs, cd * qs


# ----------------------------------------------------------------------
# Equations of motion (3.1)-(3.7) with beta = mu = 0, chi = phi = 0

def equations_of_motion(h_ft, V_ft_s, gamma_rad, m_slug, alpha_rad, n_engines, data: VehicleData,
                        burning=1.0):
    """Time derivatives of (h, V, gamma, theta, m). Eqs. (3.1)-(3.3), (3.5), (3.7).

    Parameters
    ----------
    h_ft, V_ft_s, gamma_rad, m_slug : float or ndarray
        Altitude (ft), speed (ft/s), flight-path angle (rad), mass (slug).
    alpha_rad : float or ndarray
        Angle of attack, rad.
    n_engines : int, float or ndarray
        Number of burning engines (10 in stage 1, 3 in stage 2).
    data : VehicleData
        Vehicle data and perturbation switches.
    burning : float or ndarray, optional
        1 while the engines burn, 0 after cut-off (thrust and flow vanish).

    Returns
    -------
    tuple of float or ndarray
        (dh/dt ft/s, dV/dt ft/s^2, dgamma/dt rad/s, dtheta/dt rad/s,
        dm/dt slug/s).
    """
    T = burning * thrust_lbf(h_ft, n_engines, data)
    L, D = aero_forces_lbf(h_ft, V_ft_s, alpha_rad, data)
    g = gravity_ft_s2(h_ft, data)
    r = data.r_e_ft + h_ft
    sg, cg = _sin(gamma_rad), _cos(gamma_rad)
    curvature = 1.0 if data.spherical_earth else 0.0
    h_dot = V_ft_s * sg  # Eq. (3.1)
    V_dot = (T * _cos(alpha_rad) - D) / m_slug - g * sg  # Eq. (3.2)
    gamma_dot = (T * _sin(alpha_rad) + L) / (m_slug * V_ft_s) + (
        curvature * V_ft_s / r - g / V_ft_s) * cg  # Eq. (3.3)
    theta_dot = V_ft_s * cg / (r if data.spherical_earth else data.r_e_ft)  # Eq. (3.5), (3.27)
    m_dot = -burning * data.sigma_s_per_ft * n_engines * data.thrust_vac_per_engine_lbf  # Eq. (3.7)
    return h_dot, V_dot, gamma_dot, theta_dot, m_dot


def mass_slug(t_s, t0_s: float, m0_slug: float, data: VehicleData):
    """Mass on the burn as a known function of time, slug (staging at a fixed time).

    Linear in each stage (3.28); drops by the booster's inert mass at
    ``data.t_stage_s``. Valid for ``t0_s`` before or after staging (if after,
    ``m0_slug`` is already a stage-2 mass).
    """
    t = np.asarray(t_s, dtype=float)
    ts = data.t_stage_s
    f1, f2 = data.mass_flow_slug_s(1), data.mass_flow_slug_s(2)
    if t0_s >= ts:
        return m0_slug - f2 * (t - t0_s)
    m_stage1 = m0_slug - f1 * (ts - t0_s)
    m1 = m0_slug - f1 * (t - t0_s)
    m2 = m_stage1 - data.staging_drop_mass_slug - f2 * (t - ts)
    return np.where(t < ts, m1, m2)


def weight_lb(m_slug, data: VehicleData):
    """Sea-level weight m g_s, lb, of a mass in slugs."""
    return m_slug * data.g_s_ft_s2


def mass_from_weight_slug(weight_lb_, data: VehicleData):
    """Mass in slugs of a sea-level weight in lb."""
    return weight_lb_ / data.g_s_ft_s2
