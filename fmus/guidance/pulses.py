"""Aerodynamic pulse functions: constant forces per interval in the zeroth-order problem (chapter 6).

The zeroth-order problem of chapter 4 flies in a vacuum; its path departs far
from the optimum, and the first-order corrections are then not small. Chapter 6
adds to the zeroth-order dynamics constant aerodynamic forces, one set per
interval (a "pulse"), averaged along the vacuum zeroth-order path (Eq. 6.6, with
the averaging factor 1/(t_{i+1} - t_i) of ERRATA.md item 9):

    A_x^0 = 1/(t_{i+1} - t_i) int (-D cos g - L sin g) dtau,
    A_z^0 = 1/(t_{i+1} - t_i) int ( D sin g - L cos g) dtau          (local horizon, z down)

and re-solves the zeroth-order problem with them (Eqs. 6.10-6.11); the same
forces, with the opposite sign, move into the perturbation (Eq. 6.12). The
body-axes variant (section 6.3, Eqs. 6.14-6.21, ERRATA.md item 13) averages the
axial and normal components A_A, A_N instead; its zeroth-order control law then
depends on the pulses (Eq. 6.16).

This module holds the pulse schedule (:class:`PulseSchedule`), the averaging
(:func:`average_pulses`) by Gauss-Legendre quadrature per interval, and the
default interval layout (one pulse per remaining part of each stage). Pulses are
held fixed when the first-order term is differentiated with respect to the
initial state (ERRATA.md, "What the report leaves open").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from fmus.guidance.perturbation import aerodynamic_force_components
from fmus.vehicle.model import VehicleData

#: Pulse frames: local horizon (A_x east, A_z down) or body axes (A_A axial, A_N normal).
FRAMES = ("local", "body")


@dataclass(frozen=True)
class PulseSchedule:
    """Constant aerodynamic forces per time interval.

    Attributes
    ----------
    frame : str
        ``"local"`` (A_x, A_z of Eq. 6.5) or ``"body"`` (A_A, A_N of Eq. 6.14).
    t_edges_s : tuple of float
        Interval edges, s from lift-off, increasing; interval i is
        [t_edges_s[i], t_edges_s[i+1]). Times before the first edge use the first
        interval, times after the last the last interval.
    A1_lbf : tuple of float
        A_x (local) or A_A (body) per interval, lbf.
    A2_lbf : tuple of float
        A_z (local) or A_N (body) per interval, lbf.
    """

    frame: str
    t_edges_s: tuple[float, ...]
    A1_lbf: tuple[float, ...]
    A2_lbf: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.frame not in FRAMES:
            raise ValueError(f"frame = {self.frame!r}: expected one of {FRAMES}")
        n = len(self.t_edges_s) - 1
        if n < 1 or len(self.A1_lbf) != n or len(self.A2_lbf) != n:
            raise ValueError(f"PulseSchedule: {len(self.t_edges_s)} edges need {n} values of A1 and A2, "
                             f"got {len(self.A1_lbf)} and {len(self.A2_lbf)}")
        if np.any(np.diff(self.t_edges_s) <= 0.0) or not np.all(np.isfinite(self.t_edges_s)):
            raise ValueError(f"t_edges_s = {self.t_edges_s!r} [s]: expected finite, increasing")
        if not (np.all(np.isfinite(self.A1_lbf)) and np.all(np.isfinite(self.A2_lbf))):
            raise ValueError(f"pulse forces A1 = {self.A1_lbf!r}, A2 = {self.A2_lbf!r} [lbf]: not finite")

    @classmethod
    def zero(cls, t0_s: float, t_f_s: float, frame: str = "local") -> "PulseSchedule":
        """No pulses (the vacuum zeroth-order problem) on [t0, t_f]."""
        return cls(frame, (float(t0_s), float(t_f_s)), (0.0,), (0.0,))

    @property
    def n_intervals(self) -> int:
        """Number of pulse intervals."""
        return len(self.t_edges_s) - 1

    def index(self, t_s) -> np.ndarray:
        """Interval index of each time (clipped to the first and last interval)."""
        t = np.real(np.asarray(t_s))
        i = np.searchsorted(np.asarray(self.t_edges_s), t, side="right") - 1
        return np.clip(i, 0, self.n_intervals - 1)

    def values(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """(A1, A2) in lbf at each time."""
        i = self.index(t_s)
        return np.asarray(self.A1_lbf)[i], np.asarray(self.A2_lbf)[i]

    def kwargs(self, t_s) -> dict[str, np.ndarray]:
        """Keyword arguments for :mod:`fmus.guidance.perturbation` at each time."""
        a1, a2 = self.values(t_s)
        if self.frame == "local":
            return {"A_x_lbf": a1, "A_z_lbf": a2}
        return {"A_A_lbf": a1, "A_N_lbf": a2}

    def breakpoints(self, t_start_s: float, t_end_s: float) -> list[float]:
        """Interior edges strictly inside (t_start, t_end), s."""
        return [t for t in self.t_edges_s if t_start_s < t < t_end_s]


def default_edges(t0_s: float, t_f_s: float, data: VehicleData, pulses_per_stage: int = 1) -> tuple[float, ...]:
    """Interval edges: ``pulses_per_stage`` equal intervals over the rest of each stage, s.

    With the current time before staging: [t0, t_stage] and [t_stage, t_f] are each
    cut into ``pulses_per_stage`` equal parts; after staging only [t0, t_f] is.
    """
    if pulses_per_stage < 1:
        raise ValueError(f"pulses_per_stage = {pulses_per_stage!r}: expected >= 1")
    k = int(pulses_per_stage)
    ts = data.t_stage_s
    spans = [(t0_s, ts), (ts, t_f_s)] if t0_s < ts else [(t0_s, t_f_s)]
    edges: list[float] = [float(t0_s)]
    for a, b in spans:
        edges.extend(float(a + (b - a) * (j + 1) / k) for j in range(k))
    return tuple(edges)


def gauss_legendre(a: float, b: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights of order ``n`` on [a, b]."""
    x, w = np.polynomial.legendre.leggauss(int(n))
    half = 0.5 * (b - a)
    return a + half * (x + 1.0), half * w


def average_pulses(path: Callable[[np.ndarray], dict[str, np.ndarray]], t_edges_s: Sequence[float],
                   data: VehicleData, frame: str = "local", n_nodes: int = 48) -> PulseSchedule:
    """Average the full model's aerodynamic force along a path over each interval. Eq. (6.6).

    Parameters
    ----------
    path : callable
        ``path(t_s)`` for an array of times returns a dict with arrays ``h_ft``,
        ``V_ft_s``, ``gamma_rad``, ``alpha_rad`` (the zeroth-order path and control
        along which the forces are averaged, e.g. the vacuum path).
    t_edges_s : sequence of float
        Interval edges, s.
    data : VehicleData
        The full vehicle (density, S, aerodynamic coefficients).
    frame : str
        ``"local"``: A_x, A_z; ``"body"``: A_A, A_N.
    n_nodes : int
        Gauss-Legendre nodes per interval.

    Returns
    -------
    PulseSchedule
        The averaged forces, lbf (factor 1/(t_{i+1} - t_i), ERRATA.md item 9).
    """
    if frame not in FRAMES:
        raise ValueError(f"frame = {frame!r}: expected one of {FRAMES}")
    k1, k2 = ("A_x_lbf", "A_z_lbf") if frame == "local" else ("A_A_lbf", "A_N_lbf")
    a1, a2 = [], []
    for a, b in zip(t_edges_s[:-1], t_edges_s[1:]):
        t, w = gauss_legendre(a, b, n_nodes)
        p = path(t)
        f = aerodynamic_force_components(p["h_ft"], p["V_ft_s"], p["gamma_rad"], p["alpha_rad"], data)
        a1.append(float(np.sum(w * f[k1]) / (b - a)))  # Eq. (6.6), ERRATA 9
        a2.append(float(np.sum(w * f[k2]) / (b - a)))
    return PulseSchedule(frame, tuple(float(t) for t in t_edges_s), tuple(a1), tuple(a2))


# ----------------------------------------------------------------------
# The zeroth-order problem re-solved with the pulses (6.10)-(6.11)

def to_bvp_pulses(schedule: PulseSchedule):
    """The same local-horizon forces as :class:`fmus.guidance.zeroth_order.PulseSchedule` (G0's arcs)."""
    from fmus.guidance.zeroth_order import PulseSchedule as ArcPulses

    if schedule.frame != "local":
        raise ValueError(f"to_bvp_pulses: frame {schedule.frame!r}; the closed-form arcs take local-horizon "
                         "A_x, A_z only")
    return ArcPulses(tuple(float(t) for t in schedule.t_edges_s[1:-1]), tuple(schedule.A1_lbf),
                     tuple(schedule.A2_lbf))


def vacuum_path_sampler(vacuum) -> Callable[[np.ndarray], dict[str, np.ndarray]]:
    """``path(t)`` for :func:`average_pulses` from a vacuum :class:`fmus.guidance.bvp.BVPResult`:
    states and the zeroth-order alpha along the vacuum zeroth-order path."""
    def path(t: np.ndarray) -> dict[str, np.ndarray]:
        s = vacuum.evaluate(np.asarray(t, dtype=float))
        return {"h_ft": s.h_ft, "V_ft_s": s.V_ft_s, "gamma_rad": s.gamma_rad, "alpha_rad": s.alpha_rad}
    return path


def solve_with_pulses(state, targets, data: VehicleData, vacuum, *, pulses_per_stage: int = 1,
                      n_nodes: int = 48, guess=None, tol=None, max_iter: int = 30, reaverage: int = 0,
                      relaxation: float = 1.0):
    """Average local-horizon pulses along the vacuum path (6.6) and re-solve the BVP with them (6.10)-(6.11).

    Parameters
    ----------
    state : fmus.guidance.bvp.BVPState
        Current state.
    targets : fmus.guidance.bvp.Targets
    data : VehicleData
    vacuum : fmus.guidance.bvp.BVPResult
        The converged vacuum solution from ``state``.
    pulses_per_stage : int
        Equal intervals over the remaining part of each stage.
    n_nodes : int
        Gauss-Legendre nodes per interval for the averages.
    guess : BVPResult or Unknowns, optional
        Warm start of the pulse problem (default: the vacuum solution).
    tol, max_iter
        Newton settings of :func:`fmus.guidance.bvp.solve`.
    reaverage : int
        Extra passes (an option beyond the report, section 6.2 discusses it): average
        the forces again along the last pulse path and re-solve, mixing old and new
        forces as ``(1 - relaxation) old + relaxation new``. 0: the report's method.
    relaxation : float
        Weight of the new averages in a re-averaging pass.

    Returns
    -------
    (BVPResult, PulseSchedule)
        The pulse problem's solution and the forces it carries (to be removed
        from the perturbation, Eq. 6.12).
    """
    from fmus.guidance import bvp

    edges = default_edges(state.t0_s, vacuum.t_f_s, data, pulses_per_stage)
    schedule = average_pulses(vacuum_path_sampler(vacuum), edges, data, "local", n_nodes)
    kw = {} if tol is None else {"tol": tol}
    sol = bvp.solve(state, targets, data, guess=vacuum if guess is None else guess,
                    pulses=to_bvp_pulses(schedule), max_iter=max_iter, **kw)
    for _ in range(int(reaverage)):
        if not sol.converged:
            break
        new = average_pulses(vacuum_path_sampler(sol), edges, data, "local", n_nodes)
        r = float(relaxation)
        schedule = PulseSchedule("local", edges,
                                 tuple((1 - r) * a + r * b for a, b in zip(schedule.A1_lbf, new.A1_lbf)),
                                 tuple((1 - r) * a + r * b for a, b in zip(schedule.A2_lbf, new.A2_lbf)))
        sol = bvp.solve(state, targets, data, guess=sol, pulses=to_bvp_pulses(schedule), max_iter=max_iter, **kw)
    return sol, schedule
