"""Hamiltonian, optimal control and costate equations of the full launch problem.

Minimum final time (report section 4.1 with the chapter-7 full model; ERRATA
items 4, 5, 7): states y = (h ft, V ft/s, gamma rad); the mass is a known
function of time (staging at a fixed time), so it is not a state; theta is
free, so lambda_theta = 0 and theta drops out. With f(y, alpha, m) the rates
(3.1)-(3.3) of :func:`fmus.vehicle.model.equations_of_motion`,

    H = lambda . f                                          # Eq. (4.6), full model
    lambda_dot = -dH/dy                                     # Euler-Lagrange
    alpha = argmin_alpha H   (locally: H_alpha = 0, H_alpha_alpha > 0)

and H(t_f) = -1 (minimum-time normalisation, lambda = d t_f / d y).

Homotopy to the zeroth-order problem: f_s = f_vac + s (f_full - f_vac) with
f_vac from ``data.vacuum_flat_earth()``; at s = 0 the problem is the
zeroth-order (vacuum, flat-Earth) problem (3.24)-(3.28).

Derivatives
-----------
* dH/dy and dH/dm: complex step through the model (exact to rounding), so
  the model stays the single source of truth of the dynamics.
* H_alpha, H_alpha_alpha: by hand from the alpha-structure of (3.2)-(3.3),
  H(alpha) = (lambda_V/m)(T cos a - C_D(a) q S) + (lambda_gamma/(m V))(T sin a + C_L(a) q S) + ...,
  with T, q S and (C_L, C_D) from the model's functions, C_L' and C_D' by
  complex step of :func:`~fmus.vehicle.model.aero_coefficients` and C''
  by a central difference of C' (exact for the quadratic polynomials (3.11)).
  tests/test_hamiltonian.py checks all of them against finite differences.

Units: ft, s, slug, lbf, rad. Costates: lambda_h s/ft, lambda_V s^2/ft,
lambda_gamma s/rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

#: Complex-step size (any tiny number works: no subtractive cancellation).
_CS = 1e-30
#: Step of the central difference of C'(alpha) for C''(alpha), rad.
_D2_STEP_RAD = 1e-3


# ----------------------------------------------------------------------
# Problem pieces

@dataclass(frozen=True)
class Segment:
    """One burn arc with a fixed number of engines and linear mass (Eq. (3.28)).

    Attributes
    ----------
    stage : int
        1 or 2.
    n_engines : int
        Burning engines (10 or 3).
    t_start_s : float
        Start of the arc, s from lift-off.
    t_end_s : float
        End of the arc (staging time for stage 1; ``inf`` for stage 2), s.
    m_start_slug : float
        Mass at ``t_start_s`` (after the staging drop for stage 2), slug.
    flow_slug_s : float
        Mass flow sigma T_vac, slug/s (Eq. (3.7)).
    """

    stage: int
    n_engines: int
    t_start_s: float
    t_end_s: float
    m_start_slug: float
    flow_slug_s: float

    def mass_slug(self, t_s):
        """Mass at time ``t_s`` on this arc, slug (linear, Eq. (3.28))."""
        return self.m_start_slug - self.flow_slug_s * (t_s - self.t_start_s)


def burn_segments(t0_s: float, weight0_lb: float, data: VehicleData) -> tuple[Segment, ...]:
    """The burn arcs from ``t0_s`` on: stage 1 to staging (if ``t0_s`` is before it), then stage 2.

    Masses come from :func:`fmus.vehicle.model.mass_slug` (staging drop included).

    Parameters
    ----------
    t0_s : float
        Initial time from lift-off, s.
    weight0_lb : float
        Weight at ``t0_s``, lb.
    data : VehicleData
        Vehicle data.

    Returns
    -------
    tuple of Segment
        One or two arcs, in time order.
    """
    m0 = float(model.mass_from_weight_slug(weight0_lb, data))
    ts = data.t_stage_s
    segs = []
    if t0_s < ts:
        segs.append(Segment(1, data.engines(1), float(t0_s), float(ts), m0, data.mass_flow_slug_s(1)))
        m2 = float(model.mass_slug(ts, t0_s, m0, data))  # after the drop (np.where at t = ts)
        segs.append(Segment(2, data.engines(2), float(ts), math.inf, m2, data.mass_flow_slug_s(2)))
    else:
        segs.append(Segment(2, data.engines(2), float(t0_s), math.inf, m0, data.mass_flow_slug_s(2)))
    return tuple(segs)


@dataclass(frozen=True)
class Dynamics:
    """The homotopy f_s = f_vac + s (f_full - f_vac) between the zeroth-order and the full model.

    Attributes
    ----------
    data : VehicleData
        The full model's data (its switches are honoured as they are).
    s : float
        Homotopy parameter: 0 gives the vacuum flat-Earth problem
        (``data.vacuum_flat_earth()``), 1 the model ``data``.
    """

    data: VehicleData = field(default_factory=VehicleData)
    s: float = 1.0
    _parts: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s = float(self.s)
        if not 0.0 <= s <= 1.0:
            raise ValueError(f"homotopy parameter s = {s!r}: expected 0 <= s <= 1")
        vac = self.data.vacuum_flat_earth()
        if s == 1.0:
            parts = ((1.0, self.data),)
        elif s == 0.0:
            parts = ((1.0, vac),)
        else:
            parts = ((1.0 - s, vac), (s, self.data))
        object.__setattr__(self, "_parts", parts)

    @property
    def data_vac(self) -> VehicleData:
        """The zeroth-order (vacuum, flat-Earth) data."""
        return self.data.vacuum_flat_earth()

    def parts(self) -> tuple[tuple[float, VehicleData], ...]:
        """(weight, data) pairs whose weighted sum is f_s (zero weights left out)."""
        return self._parts


# ----------------------------------------------------------------------
# Rates and Hamiltonian (from the model)

def _rates(h, V, gamma, m, alpha, n, data):
    hd, Vd, gd, _, _ = model.equations_of_motion(h, V, gamma, m, alpha, n, data)
    return hd, Vd, gd


def state_rates(y, alpha_rad: float, m_slug: float, n_engines: int, dyn: Dynamics) -> np.ndarray:
    """Rates (dh/dt ft/s, dV/dt ft/s^2, dgamma/dt rad/s) of f_s. Eqs. (3.1)-(3.3).

    Parameters
    ----------
    y : array_like, shape (3,)
        (h ft, V ft/s, gamma rad).
    alpha_rad : float
        Angle of attack, rad.
    m_slug : float
        Mass, slug.
    n_engines : int
        Burning engines.
    dyn : Dynamics
        Model and homotopy parameter.

    Returns
    -------
    ndarray, shape (3,)
    """
    a = b = c = 0.0
    for w, d in dyn.parts():
        hd, Vd, gd = _rates(y[0], y[1], y[2], m_slug, alpha_rad, n_engines, d)
        a, b, c = a + w * hd, b + w * Vd, c + w * gd
    return np.array([a, b, c])


def hamiltonian(y, lam, alpha_rad: float, m_slug: float, n_engines: int, dyn: Dynamics):
    """H = lambda . f_s, dimensionless for the minimum-time normalisation. Eq. (4.6), full model.

    Parameters
    ----------
    y : array_like, shape (3,)
        (h ft, V ft/s, gamma rad).
    lam : array_like, shape (3,)
        (lambda_h s/ft, lambda_V s^2/ft, lambda_gamma s/rad).
    alpha_rad, m_slug, n_engines, dyn
        As in :func:`state_rates`.

    Returns
    -------
    float (or complex, under complex step)
    """
    H = 0.0
    for w, d in dyn.parts():
        hd, Vd, gd = _rates(y[0], y[1], y[2], m_slug, alpha_rad, n_engines, d)
        H = H + w * (lam[0] * hd + lam[1] * Vd + lam[2] * gd)
    return H


def hamiltonian_gradient(y, lam, alpha_rad: float, m_slug: float, n_engines: int,
                         dyn: Dynamics) -> np.ndarray:
    """dH/dy = (H_h, H_V, H_gamma) at fixed alpha and m, by complex step through the model.

    The costate equations are lambda_dot = -dH/dy (at the optimal alpha,
    H_alpha = 0, so the alpha dependence on y does not enter).

    Returns
    -------
    ndarray, shape (3,)
        (dH/dh 1/ft, dH/dV s/ft, dH/dgamma 1/rad).
    """
    h, V, g = float(y[0]), float(y[1]), float(y[2])
    l0, l1, l2 = float(lam[0]), float(lam[1]), float(lam[2])
    out = np.zeros(3)
    for w, d in dyn.parts():
        for i, (hh, VV, gg) in enumerate(((complex(h, _CS), V, g), (h, complex(V, _CS), g),
                                          (h, V, complex(g, _CS)))):
            hd, Vd, gd = _rates(hh, VV, gg, m_slug, alpha_rad, n_engines, d)
            out[i] += w * (l0 * hd.imag + l1 * Vd.imag + l2 * gd.imag) / _CS
    return out


def hamiltonian_mass_derivative(y, lam, alpha_rad: float, m_slug: float, n_engines: int,
                                dyn: Dynamics) -> float:
    """dH/dm at fixed y and alpha, 1/slug (complex step). dH/dt along a path = H_m dm/dt."""
    H = hamiltonian(y, lam, alpha_rad, complex(m_slug, _CS), n_engines, dyn)
    return float(np.imag(H) / _CS)


# ----------------------------------------------------------------------
# Optimal angle of attack

def alpha_vacuum_law(V_ft_s: float, lam_V: float, lam_gamma: float) -> float:
    """The zeroth-order control: cos a = -V lam_V / r, sin a = -lam_gamma / r. Eq. (4.8).

    Returns
    -------
    float
        alpha in rad, in (-pi, pi] (atan2 keeps the quadrant, ERRATA 15).
    """
    return math.atan2(-lam_gamma, -V_ft_s * lam_V)


def _alpha_coefficients(y, lam, m, n, dyn):
    """Per model part: (w, T/m * lam_V, T/(mV) * lam_gamma, qS/m * lam_V, qS/(mV) * lam_gamma, data)."""
    h, V = y[0], y[1]
    out = []
    for w, d in dyn.parts():
        T = float(model.thrust_lbf(h, n, d))
        qS = float(model.dynamic_pressure_lbf_ft2(h, V, d)) * d.s_ref_ft2
        out.append((w, T * lam[1] / m, T * lam[2] / (m * V), qS * lam[1] / m, qS * lam[2] / (m * V), d))
    return out


def _aero_first(alpha, d):
    """(C_L', C_D') in 1/rad by complex step of the model's polynomials (3.11)."""
    cl, cd = model.aero_coefficients(complex(alpha, _CS), d)
    return cl.imag / _CS, cd.imag / _CS


def _aero_second(alpha, d):
    """(C_L'', C_D'') in 1/rad^2: central difference of the complex-step C' (exact for quadratics)."""
    lp, dp = _aero_first(alpha + _D2_STEP_RAD, d)
    lm, dm = _aero_first(alpha - _D2_STEP_RAD, d)
    return (lp - lm) / (2 * _D2_STEP_RAD), (dp - dm) / (2 * _D2_STEP_RAD)


def _h_alpha(alpha, coeffs, second=None):
    """(H_alpha, H_alpha_alpha, second) from the coefficients. Derivatives of Eqs. (3.2)-(3.3) in alpha.

    ``second`` is the list of (C_L'', C_D'') per model part; evaluated at
    ``alpha`` when None (Newton reuses the start's values: a quasi-Newton
    step, exact for the quadratic polynomials of (3.11)).
    """
    ca, sa = math.cos(alpha), math.sin(alpha)
    Ha = 0.0
    Haa = 0.0
    new_second = []
    for k, (w, tv, tg, qv, qg, d) in enumerate(coeffs):
        if qv == 0.0 and qg == 0.0:
            dcl = dcd = d2cl = d2cd = 0.0
        else:
            dcl, dcd = _aero_first(alpha, d)
            d2cl, d2cd = _aero_second(alpha, d) if second is None else second[k]
        new_second.append((d2cl, d2cd))
        # H = tv cos a - qv C_D(a) + tg sin a + qg C_L(a) + (alpha-free terms)
        Ha += w * (-tv * sa - qv * dcd + tg * ca + qg * dcl)
        Haa += w * (-tv * ca - qv * d2cd - tg * sa + qg * d2cl)
    return Ha, Haa, new_second


@dataclass(frozen=True)
class AlphaSolution:
    """The local minimiser of H in alpha.

    Attributes
    ----------
    alpha_rad : float
        Angle of attack, rad.
    H_alpha : float
        dH/dalpha at ``alpha_rad``, 1/rad.
    H_alpha_alpha : float
        d^2H/dalpha^2, 1/rad^2 (> 0 at a strict local minimum).
    iterations : int
        Newton iterations.
    converged : bool
        True when |step| < tolerance and H_alpha_alpha > 0.
    alpha_start_rad : float
        The vacuum-law start (4.8).
    """

    alpha_rad: float
    H_alpha: float
    H_alpha_alpha: float
    iterations: int
    converged: bool
    alpha_start_rad: float


#: Largest Newton step on alpha, rad (keeps the search local, ERRATA 5).
MAX_ALPHA_STEP_RAD = 0.1


def _optimal_alpha_core(y, lam, m, n, dyn, alpha0=None, tol=1e-14, max_iter=40, exact_second=True):
    """Newton on H_alpha = 0 from the vacuum law; returns (alpha, Ha, Haa, iterations, converged, alpha0)."""
    if alpha0 is None:
        alpha0 = alpha_vacuum_law(y[1], lam[1], lam[2])
    coeffs = _alpha_coefficients(y, lam, m, n, dyn)
    a = alpha0
    Ha, Haa, second = _h_alpha(a, coeffs)
    for it in range(1, max_iter + 1):
        if Haa > 0.0:
            step = -Ha / Haa
        else:
            # Not convex here: a bounded descent step (keeps going downhill, locally).
            step = -math.copysign(MAX_ALPHA_STEP_RAD, Ha)
        if abs(step) > MAX_ALPHA_STEP_RAD:
            step = math.copysign(MAX_ALPHA_STEP_RAD, step)
        a += step
        Ha, Haa, _ = _h_alpha(a, coeffs, second)
        if abs(step) <= tol * max(1.0, abs(a)) or Ha == 0.0:
            if exact_second:
                Ha, Haa, _ = _h_alpha(a, coeffs)
            return a, Ha, Haa, it, Haa > 0.0, alpha0
    return a, Ha, Haa, max_iter, False, alpha0


def optimal_alpha(y, lam, m_slug: float, n_engines: int, dyn: Dynamics, *,
                  alpha_start_rad: float | None = None, tol: float = 1e-14,
                  max_iter: int = 40) -> AlphaSolution:
    """The angle of attack that locally minimises the full Hamiltonian (chapter 7).

    Newton on H_alpha = 0, started from the vacuum law (4.8), with steps
    limited to :data:`MAX_ALPHA_STEP_RAD` and a descent step where
    H_alpha_alpha <= 0; converged only if the step fell below ``tol`` and
    H_alpha_alpha > 0 (strengthened Legendre-Clebsch; ERRATA 5: the
    Hamiltonian may be unbounded below for large |alpha|, so stay local).

    Parameters
    ----------
    y : array_like, shape (3,)
        (h ft, V ft/s, gamma rad).
    lam : array_like, shape (3,)
        (lambda_h s/ft, lambda_V s^2/ft, lambda_gamma s/rad).
    m_slug : float
        Mass, slug.
    n_engines : int
        Burning engines.
    dyn : Dynamics
        Model and homotopy parameter.
    alpha_start_rad : float, optional
        Start other than the vacuum law.
    tol : float
        Relative step tolerance.
    max_iter : int
        Newton iteration limit.

    Returns
    -------
    AlphaSolution
    """
    a, Ha, Haa, it, ok, a0 = _optimal_alpha_core(y, lam, m_slug, n_engines, dyn, alpha_start_rad,
                                                 tol, max_iter)
    return AlphaSolution(a, Ha, Haa, it, ok, a0)


def hamiltonian_alpha_derivatives(y, lam, alpha_rad: float, m_slug: float, n_engines: int,
                                  dyn: Dynamics) -> tuple[float, float]:
    """(H_alpha 1/rad, H_alpha_alpha 1/rad^2) at a given alpha (the formulas Newton uses)."""
    Ha, Haa, _ = _h_alpha(alpha_rad, _alpha_coefficients(y, lam, m_slug, n_engines, dyn))
    return Ha, Haa


# ----------------------------------------------------------------------
# Canonical equations

class RhsBudgetExceeded(RuntimeError):
    """Raised by :func:`canonical_rhs` when a counter's ``max_nfev`` is exceeded (stops runaway integrations)."""


@dataclass
class RhsCounter:
    """Counts right-hand-side calls and alpha failures of one integration (no global state).

    ``max_nfev`` (optional) makes :func:`canonical_rhs` raise
    :class:`RhsBudgetExceeded` beyond that many calls.
    """

    nfev: int = 0
    alpha_failures: int = 0
    worst_alpha_iterations: int = 0
    max_nfev: Optional[int] = None


def canonical_rhs(t_s: float, x, seg: Segment, dyn: Dynamics,
                  counter: RhsCounter | None = None) -> np.ndarray:
    """d/dt of x = (h, V, gamma, lambda_h, lambda_V, lambda_gamma) at the optimal alpha.

    Parameters
    ----------
    t_s : float
        Time from lift-off, s.
    x : array_like, shape (6,)
        States (ft, ft/s, rad) and costates (s/ft, s^2/ft, s/rad).
    seg : Segment
        The burn arc (engines, mass law).
    dyn : Dynamics
        Model and homotopy parameter.
    counter : RhsCounter, optional
        Updated in place.

    Returns
    -------
    ndarray, shape (6,)
        (f_s, -dH/dy).
    """
    y = (float(x[0]), float(x[1]), float(x[2]))
    lam = (float(x[3]), float(x[4]), float(x[5]))
    m = seg.mass_slug(t_s)
    a, Ha, Haa, it, ok, _ = _optimal_alpha_core(y, lam, m, seg.n_engines, dyn, exact_second=False)
    if counter is not None:
        counter.nfev += 1
        if counter.max_nfev is not None and counter.nfev > counter.max_nfev:
            raise RhsBudgetExceeded(f"more than {counter.max_nfev} right-hand-side calls")
        if not ok:
            counter.alpha_failures += 1
        counter.worst_alpha_iterations = max(counter.worst_alpha_iterations, it)
    f = state_rates(y, a, m, seg.n_engines, dyn)
    Hy = hamiltonian_gradient(y, lam, a, m, seg.n_engines, dyn)
    return np.concatenate((f, -Hy))
