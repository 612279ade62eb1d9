"""What a guidance order is: :class:`OrderStrategy`, the command it forms (:class:`Control`), and the
zeroth-order strategy (:class:`ZerothOrderStrategy`).

The extension point of :class:`fmus.guidance.law.GuidanceLaw`: a strategy owns how the
boundary-value problem of its order is solved and how the command is formed from the
solution. The registry of the orders is :data:`fmus.guidance.orders.ORDERS`. This module
depends on the numerics only (bvp, frames, zeroth_order), never on the law or the
registry, so the strategies of :mod:`fmus.guidance.first_order`,
:mod:`fmus.guidance.chapter8_law` and :mod:`fmus.guidance.experimental` import it without
an import cycle. No module-level mutable state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Protocol

import numpy as np

from fmus.guidance import bvp
from fmus.guidance.bvp import BVPResult, BVPState, Targets, Tolerances
from fmus.vehicle.model import VehicleData

__all__ = ["Control", "OrderStrategy", "ZerothOrderStrategy", "zeroth_order_control"]


@dataclass(frozen=True)
class Control:
    """The command at one time from one solution.

    Attributes
    ----------
    alpha_rad, theta_p_rad : float
        Angle of attack and thrust pitch, rad.
    lambda_h, lambda_V, lambda_gamma : float
        Multipliers at the current state: s/ft, s^2/ft, s/rad.
    """

    alpha_rad: float
    theta_p_rad: float
    lambda_h: float
    lambda_V: float
    lambda_gamma: float


class OrderStrategy(Protocol):
    """How one guidance order solves its problem and forms its command (the extension point)."""

    name: str

    def solve(self, state: BVPState, targets: Targets, data: VehicleData, guess: Optional[BVPResult],
              tol: Tolerances, max_iter: int) -> BVPResult:
        """Solve the order's boundary-value problem from ``state``.

        ``guess``: the law's last good solution (the warm start), None at the
        first update or after :meth:`GuidanceLaw.reset`. A strategy may keep
        more (e.g. a history for a predictor) on its instance; the law calls
        its ``reset()`` if it has one.
        """
        ...

    def control(self, solution: BVPResult, t_s: float, h_ft: float, V_ft_s: float, gamma_rad: float,
                m_slug: float, data: VehicleData) -> Control:
        """The command at the current state from ``solution`` (solved at or before ``t_s``)."""
        ...


class ZerothOrderStrategy:
    """The zeroth-order law: vacuum BVP, pitch (4.25) with atan2 (ERRATA 15), alpha = theta_p - gamma."""

    name = "zeroth"

    #: Converged solutions kept for the warm-start predictor.
    HISTORY = 4

    def __init__(self, predictor_degree: int = 3) -> None:
        self.predictor_degree = int(predictor_degree)
        self._history: tuple[BVPResult, ...] = ()

    def reset(self) -> None:
        """Forget the solution history."""
        self._history = ()

    def solve(self, state: BVPState, targets: Targets, data: VehicleData, guess: Optional[BVPResult],
              tol: Tolerances, max_iter: int) -> BVPResult:
        """Newton from the extrapolated solution (:func:`fmus.guidance.bvp.extrapolate` of this
        strategy's last converged solutions), then from ``guess``, then the cold start."""
        if guess is None:
            self._history = ()
        elif not self._history or self._history[-1] is not guess:
            self._history = (guess,)
        guesses: list = []
        if guess is not None:
            pred = bvp.extrapolate(self._history, state.t0_s, self.predictor_degree) if self.predictor_degree > 0 else None
            if pred is not None and len(self._history) > 1:
                guesses.append(pred)
            guesses.append(guess)
        sol = bvp.solve(state, targets, data, guess=guesses or None, tol=tol, max_iter=max_iter)
        if sol.converged:
            self._history = (self._history + (sol,))[-self.HISTORY:]
        return sol

    def control(self, solution: BVPResult, t_s: float, h_ft: float, V_ft_s: float, gamma_rad: float,
                m_slug: float, data: VehicleData) -> Control:
        lu = solution.c_u
        lw = solution.c_w + solution.lambda_h * (t_s - solution.t0_s)  # Eq. (4.28)
        theta, alpha, lV, lg = zeroth_order_control(lu, lw, V_ft_s, gamma_rad)
        return Control(alpha, theta, solution.lambda_h, lV, lg)


def zeroth_order_control(lambda_u: float, lambda_w: float, V_ft_s: float, gamma_rad: float):
    """(theta_p, alpha, lambda_V, lambda_gamma) of one state, as floats: rad, rad, s^2/ft, s/rad.

    :func:`~fmus.guidance.zeroth_order.pitch_angle_rad` (4.25),
    :func:`~fmus.guidance.zeroth_order.angle_of_attack_rad` and
    :func:`~fmus.guidance.frames.cartesian_to_wind_multipliers` (4.12)-(4.13) on one float each,
    without their arrays: the same numpy arctan2, sin and cos (numpy's SIMD arctan2 need not
    round as math.atan2 does), the rest the same float operations.
    """
    lu, lw = float(lambda_u), float(lambda_w)
    theta = float(np.arctan2(lw, -lu))  # Eq. (4.25) with atan2 (ERRATA 15)
    sg, cg = float(np.sin(gamma_rad)), float(np.cos(gamma_rad))
    lV = lu * cg - lw * sg  # Eq. (4.12)
    lg = -float(V_ft_s) * (lu * sg + lw * cg)  # Eq. (4.13)
    a = theta - float(gamma_rad)
    alpha = (a + math.pi) % (2.0 * math.pi) - math.pi  # theta_p - gamma wrapped to [-pi, pi)
    return theta, alpha, lV, lg
