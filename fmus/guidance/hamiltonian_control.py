"""The angle of attack that minimises the full Hamiltonian with given multipliers (chapter 7).

The report found that the linear first-order control correction (5.1) is worse
than the first-order multipliers it comes from, and instead minimised the
Hamiltonian of the *full* system with the corrected multipliers:

    H(alpha) = lambda_V dV/dt(alpha) + lambda_gamma dgamma/dt(alpha) + (alpha-free terms),

with dV/dt and dgamma/dt from :func:`fmus.vehicle.model.equations_of_motion`
(the full model, never re-typed). The minimisation is local (ERRATA.md item 5:
C_L is lopsided, and H is unbounded below for large |alpha|): a safeguarded
Newton iteration started from the previous alpha (or, the first time, from the
vacuum law (4.8)), with steps capped so that it cannot jump to a distant
minimum, and H_alpha_alpha > 0 checked at the answer.

H_alpha is computed by complex-step differentiation of the model (exact to
round-off); H_alpha_alpha by a central difference of complex-step H_alpha.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from fmus.guidance import kernels
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

_CS_STEP = 1e-30  # complex-step size, rad
_FD_STEP = 1e-4   # central-difference step for H_alpha_alpha, rad


@dataclass(frozen=True)
class HamiltonianControlResult:
    """Result of :func:`minimize_hamiltonian`.

    Attributes
    ----------
    alpha_rad : float
        The minimising angle of attack, rad.
    status : str
        ``"converged"``, ``"max_iterations"``, ``"not_a_minimum"`` (H_alpha_alpha <= 0
        at the answer) or ``"no_local_minimum"`` (alpha left the search window).
    message : str
        Human-readable account.
    iterations : int
        Newton iterations taken.
    residual : float
        |H_alpha| at the answer, 1/s per rad (minimum-time normalisation).
    H_alpha_alpha : float
        Second derivative at the answer (must be > 0), 1/s per rad^2.
    nfev : int
        Evaluations of the equations of motion (complex or real).
    wall_time_s : float
        Wall-clock time, s.
    """

    alpha_rad: float
    status: str
    message: str
    iterations: int
    residual: float
    H_alpha_alpha: float
    nfev: int
    wall_time_s: float

    @property
    def converged(self) -> bool:
        """True when |H_alpha| is below tolerance and H_alpha_alpha > 0."""
        return self.status == "converged"


def vacuum_alpha_rad(lambda_V: float, lambda_gamma: float, V_ft_s: float) -> float:
    """The zeroth-order (vacuum) law, Eq. (4.8): cos a = -V l_V / n, sin a = -l_g / n."""
    return math.atan2(-lambda_gamma, -V_ft_s * lambda_V)  # Eq. (4.8), quadrant kept


def hamiltonian_alpha_part(alpha_rad, lambda_V: float, lambda_gamma: float, h_ft: float, V_ft_s: float,
                           gamma_rad: float, m_slug: float, n_engines: float, data: VehicleData):
    """lambda_V dV/dt + lambda_gamma dgamma/dt of the full model, 1/s (H up to alpha-free terms)."""
    _, Vd, gd, _, _ = model.equations_of_motion(h_ft, V_ft_s, gamma_rad, m_slug, alpha_rad, n_engines, data)
    return lambda_V * Vd + lambda_gamma * gd


def minimize_hamiltonian(lambda_V: float, lambda_gamma: float, h_ft: float, V_ft_s: float,
                         gamma_rad: float, m_slug: float, n_engines: float, data: VehicleData, *,
                         alpha_start_rad: float | None = None, max_step_rad: float = math.radians(2.0),
                         max_excursion_rad: float = math.radians(30.0), tol: float = 1e-10,
                         max_iterations: int = 50) -> HamiltonianControlResult:
    """Local minimum of the full Hamiltonian in alpha (chapter 7), safeguarded Newton.

    Parameters
    ----------
    lambda_V, lambda_gamma : float
        Multipliers in wind axes (s/(ft/s), s/rad), e.g. P0x + eps P1x.
    h_ft, V_ft_s, gamma_rad, m_slug : float
        Current state.
    n_engines : float
        Burning engines.
    data : VehicleData
        The full model.
    alpha_start_rad : float, optional
        Start (the previous step's alpha); default the vacuum law (4.8).
    max_step_rad : float
        Cap on one Newton step, rad (keeps the iteration in the basin it starts in).
    max_excursion_rad : float
        The search gives up (status ``"no_local_minimum"``) if alpha moves further
        than this from the start, rad: H has no minimum nearby (ERRATA.md item 5).
    tol : float
        Convergence on |H_alpha| relative to |lambda_V| T/m + |lambda_gamma| T/(m V).
    max_iterations : int
        Newton iterations allowed.

    Returns
    -------
    HamiltonianControlResult
    """
    t_start = time.perf_counter()
    if kernels.available():  # the same iteration compiled (fmus.guidance.kernels_law); None: numpy below
        r = _minimize_compiled(lambda_V, lambda_gamma, h_ft, V_ft_s, gamma_rad, m_slug, n_engines, data,
                               alpha_start_rad, max_step_rad, max_excursion_rad, tol, max_iterations, t_start)
        if r is not None:
            return r
    nfev = 0
    offsets = np.array([0.0, _FD_STEP, -_FD_STEP])

    def h_alpha3(a: float) -> tuple[float, float]:
        """H_alpha at a (complex step) and H_alpha_alpha at a (central difference of complex-step
        H_alpha at a +- _FD_STEP), the three evaluations in one vectorised call."""
        nonlocal nfev
        nfev += 3
        z = hamiltonian_alpha_part((a + offsets) + 1j * _CS_STEP, lambda_V, lambda_gamma, h_ft, V_ft_s,
                                   gamma_rad, m_slug, n_engines, data)
        d = np.imag(z) / _CS_STEP
        return float(d[0]), (float(d[1]) - float(d[2])) / (2.0 * _FD_STEP)

    if alpha_start_rad is None:
        alpha = vacuum_alpha_rad(lambda_V, lambda_gamma, V_ft_s)
    else:
        alpha = float(alpha_start_rad)
    alpha_first = alpha
    thrust = float(model.thrust_lbf(h_ft, n_engines, data))
    scale = (abs(lambda_V) + abs(lambda_gamma) / V_ft_s) * thrust / m_slug
    status, it = "max_iterations", 0
    g, haa_here = h_alpha3(alpha)
    haa = float("nan")
    for it in range(1, max_iterations + 1):
        haa = haa_here
        if haa > 0.0:
            step = -g / haa
        else:  # concave here: go downhill by the cap
            step = -math.copysign(max_step_rad, g)
        step = max(-max_step_rad, min(max_step_rad, step))
        alpha += step
        if abs(alpha - alpha_first) > max_excursion_rad:
            status = "no_local_minimum"
            break
        g, haa_here = h_alpha3(alpha)
        if abs(g) <= tol * scale and abs(step) < 1e-6:
            haa = haa_here
            status = "converged" if haa > 0.0 else "not_a_minimum"
            break
    message = _message(status, it, g, haa, alpha, alpha_first, max_excursion_rad, max_iterations)
    return HamiltonianControlResult(alpha_rad=alpha, status=status, message=message, iterations=it,
                                    residual=abs(g), H_alpha_alpha=haa, nfev=nfev,
                                    wall_time_s=time.perf_counter() - t_start)


def _minimize_compiled(lambda_V, lambda_gamma, h_ft, V_ft_s, gamma_rad, m_slug, n_engines, data, alpha_start_rad,
                       max_step_rad, max_excursion_rad, tol, max_iterations, t_start):
    """:func:`minimize_hamiltonian` by the compiled iteration (:func:`fmus.guidance.kernels_law.minimize`), its
    result and messages as the numpy path forms them; None if the kernel failed (then numpy runs)."""
    from fmus.guidance import kernels_law

    if alpha_start_rad is None:
        alpha = vacuum_alpha_rad(lambda_V, lambda_gamma, V_ft_s)
    else:
        alpha = float(alpha_start_rad)
    r = kernels.call(kernels_law.minimize, float(lambda_V), float(lambda_gamma), float(h_ft), float(V_ft_s),
                     float(gamma_rad), float(m_slug), float(n_engines), alpha, float(max_step_rad),
                     float(max_excursion_rad), float(tol), int(max_iterations), data)
    if r is None:
        return None
    a, code, it, g, haa, nfev = r
    status = {kernels_law.H_CONVERGED: "converged", kernels_law.H_NOT_A_MINIMUM: "not_a_minimum",
              kernels_law.H_NO_LOCAL_MINIMUM: "no_local_minimum"}.get(code, "max_iterations")
    message = _message(status, it, g, haa, a, alpha, max_excursion_rad, max_iterations)
    return HamiltonianControlResult(alpha_rad=a, status=status, message=message, iterations=int(it),
                                    residual=abs(g), H_alpha_alpha=haa, nfev=int(nfev),
                                    wall_time_s=time.perf_counter() - t_start)


def _message(status: str, it: int, g: float, haa: float, alpha: float, alpha_first: float,
             max_excursion_rad: float, max_iterations: int) -> str:
    """The message of a :class:`HamiltonianControlResult` with ``status`` (numpy and compiled iterations alike):
    ``alpha`` (rad) where it stopped, ``alpha_first`` its start, ``g`` H_alpha and ``haa`` H_alpha_alpha there."""
    if status == "converged":
        return f"|H_alpha| = {abs(g):.3e} after {it} iterations"
    if status == "not_a_minimum":
        return f"H_alpha_alpha = {haa:.3e} <= 0 at alpha = {alpha:.6f} rad"
    if status == "no_local_minimum":
        return (f"alpha left the window |alpha - start| <= {max_excursion_rad:.4f} rad "
                f"(start {alpha_first:.6f} rad) after {it} iterations: no local minimum of H nearby")
    return f"no convergence in {max_iterations} iterations"
