"""Closed-loop guidance orders with chapter 8 multipliers: ``first_ch8`` and ``first_pulse_ch8`` (Table 8.2).

The report's "new first" and "new pulse" rows of Table 8.2 (section 8.7): the
same closed loop as the orders ``first`` and ``first_pulse`` of
:mod:`fmus.guidance.first_order` -- the same zeroth-order solution (vacuum,
or re-solved with the same pulses, Eqs. 6.6, 6.10-6.11), the same
full-Hamiltonian control with the corrected multipliers (chapter 7) -- but the
first-order multipliers lambda_1(t) come from the expanded Euler-Lagrange
equations and the numerically integrated state-transition matrix,
:func:`fmus.guidance.chapter8.first_order_multipliers_ch8` (Eqs. 8.19-8.30),
instead of chapter 5's quadratures (Eqs. 2.39, 5.2-5.38, 6.13).

The two methods must agree (section 8.4: "the forcing terms and the transition
matrix used in the quadratures are the same"); tests/test_first_order.py shows
9-10 digits at 35 s and at staging, tests/test_chapter8_law.py the closed loops.
Only the cost differs (section 8.7: "the calculus of variations approach took a
longer amount of computation time"). By default (``method="collocation"``) each
update solves the linear problem on the closed-form zeroth-order path by
Gauss-Legendre collocation on fixed steps
(:mod:`fmus.guidance.chapter8_collocation`: the coefficients at every node in one
vectorised pass, all step propagators in one batched solve; multipliers within
~1e-10 of DOP853 at rtol 1e-12). ``method="dop853"`` integrates the 30-vector of
the zeroth-order path, three columns of Phi and the particular solution with
scipy at ``rtol`` as before, its absolute tolerances from the magnitudes of the
last update's solve (a loose extra pass when the horizon has changed by more than
10%): measured then (CPU per update, 400 steps per stage from 35 s) first_ch8
101 ms in stage 1 against 2.4 ms for first, tens of times the collocation's cost.

The strategies subclass :class:`~fmus.guidance.first_order.FirstOrderStrategy`
and :class:`~fmus.guidance.first_order.FirstPulseStrategy` and override only
their first-order hook; the chapter 8 result is converted to a
:class:`~fmus.guidance.first_order.FirstOrderResult` by
:func:`first_order_result_from_ch8` (the fields that chapter 8 does not compute,
the terminal term and dp/dx of the linear system 5.31, are NaN).

Units: minimum-time multipliers (H(t_f) = -1): lambda_V s/(ft/s), lambda_gamma
s/rad; times in s. No module-level mutable state.
"""
from __future__ import annotations

import math
import time
from typing import Optional

import numpy as np

from fmus.guidance import kernels, kernels_ch8
from fmus.guidance.bvp import BVPResult
from fmus.guidance.chapter8 import Chapter8Result, constants_from_bvp, first_order_multipliers_ch8
from fmus.guidance.chapter8_collocation import first_order_multipliers_ch8_collocation
from fmus.guidance.first_order import FirstOrderResult, FirstOrderStrategy, FirstPulseStrategy
from fmus.guidance.pulses import PulseSchedule
from fmus.vehicle.model import VehicleData

__all__ = ["FirstOrderCh8Strategy", "FirstPulseCh8Strategy", "first_order_result_from_ch8",
           "first_order_ch8_from_bvp", "DEFAULT_RTOL", "METHODS"]

#: Relative tolerance of the chapter 8 integration in the closed loop. Measured (400 steps per stage
#: from 35 s, chapter 5 on the same solution at every update): rtol 1e-8 gives lambda_V within 3e-9
#: and lambda_gamma within 1.2e-8 (relative) in stage 1, closed-loop final weights within 3e-6 lb of
#: the chapter 5 loops, for 2/3 of the cost of chapter 8's default 1e-11 (1196 against 1856
#: right-hand sides per stage-1 update with the loose pass; ~650 with reused magnitudes).
DEFAULT_RTOL = 1e-8

#: Ways of solving chapter 8's linear boundary-value problem (:func:`first_order_ch8_from_bvp`).
METHODS = ("collocation", "dop853")

#: The magnitudes of the last chapter 8 solve set the absolute tolerances of the next one (skipping
#: its loose pass) while the horizon t_f0 - t0 is within this factor of the one they were found for.
SCALE_REUSE_HORIZON_RATIO = 1.1

#: Points of the zeroth-order path at which u > 0 is checked (the frame map of chapter 8,
#: gamma = atan(-w/u), assumes it).
_PATH_CHECK_POINTS = 33


def first_order_result_from_ch8(r8: Chapter8Result, t_f0_s: float) -> FirstOrderResult:
    """Chapter 8's result as a :class:`~fmus.guidance.first_order.FirstOrderResult`.

    Parameters
    ----------
    r8 : Chapter8Result
        From :func:`fmus.guidance.chapter8.first_order_multipliers_ch8`.
    t_f0_s : float
        The zeroth-order final time of the solution it was computed on, s.

    Returns
    -------
    FirstOrderResult
        ``P1_s`` = tau_1f (the first-order change of the final time, = eps P1, ERRATA 17),
        ``P1x`` = (lambda_V1, lambda_gamma1) (= eps P1x), ``lambda0`` = (lambda_V0, lambda_gamma0),
        ``lambda_corrected`` their sum; ``terminal_term`` and ``dp_dx`` (chapter 5 only) NaN;
        ``n_nodes`` 0 (no quadrature); status, message, nfev and wall time of the chapter 8 solve.
    """
    P1x = np.array([r8.lambda_V1, r8.lambda_gamma1], dtype=float)
    lam0 = np.array([r8.lambda_V0, r8.lambda_gamma0], dtype=float)
    ok = r8.status == "ok" and bool(np.all(np.isfinite(P1x))) and math.isfinite(r8.tau_1f_s)
    return FirstOrderResult(P1_s=float(r8.tau_1f_s), P1x=P1x, lambda0=lam0, lambda_corrected=lam0 + P1x,
                            terminal_term=np.full(2, np.nan), dp_dx=np.full((4, 2), np.nan), t_f0_s=float(t_f0_s),
                            n_nodes=0, status="ok" if ok else "failed",
                            message=f"chapter 8 (Eqs. 8.19-8.30): {r8.message}", nfev=int(r8.nfev),
                            wall_time_s=float(r8.wall_time_s))


def _failed(t_f0_s: float, message: str, wall_time_s: float) -> FirstOrderResult:
    nan2 = np.full(2, np.nan)
    return FirstOrderResult(P1_s=math.nan, P1x=nan2, lambda0=nan2, lambda_corrected=nan2, terminal_term=nan2,
                            dp_dx=np.full((4, 2), np.nan), t_f0_s=float(t_f0_s), n_nodes=0, status="failed",
                            message=message, nfev=0, wall_time_s=wall_time_s)


def first_order_ch8_from_bvp(bvp: BVPResult, data: VehicleData, pulses: Optional[PulseSchedule] = None,
                             rtol: float = DEFAULT_RTOL, magnitude_scale: Optional[np.ndarray] = None,
                             method: str = "collocation"
                             ) -> tuple[FirstOrderResult, Optional[Chapter8Result]]:
    """Chapter 8 first-order multipliers on a converged zeroth-order BVP solution. Eqs. (8.19)-(8.30).

    The counterpart of :func:`fmus.guidance.first_order.first_order_from_bvp`.

    Parameters
    ----------
    bvp : BVPResult
        Converged zeroth-order solution (vacuum, or with the pulses ``pulses``).
    data : VehicleData
        The full problem.
    pulses : PulseSchedule, optional
        The pulses the BVP was solved with (None: vacuum).
    rtol : float
        Relative tolerance of the chapter 8 integration.
    magnitude_scale : ndarray (30,), optional
        Passed on to :func:`~fmus.guidance.chapter8.first_order_multipliers_ch8` (a nearby
        result's ``magnitude_scale``: skips the loose pass).
    method : str
        ``"collocation"`` (default): :func:`fmus.guidance.chapter8_collocation.first_order_multipliers_ch8_collocation`
        (the closed-form zeroth-order path, the linear system by Gauss-Legendre collocation on fixed
        steps: multipliers within ~1e-10 of DOP853 at rtol 1e-11, tens of times cheaper);
        ``"dop853"``: :func:`fmus.guidance.chapter8.first_order_multipliers_ch8` with ``rtol``
        (everything integrated by scipy, the zeroth-order path too).

    Returns
    -------
    (FirstOrderResult, Chapter8Result or None)
        The converted result (status ``"failed"`` with the reason when the path has
        u <= 0 or lambda_u >= 0, or the integration fails; nothing raises), and
        chapter 8's own result (None if it was not computed).

    Raises
    ------
    ValueError
        If ``bvp`` did not converge.
    """
    if not bvp.converged:
        raise ValueError(f"first_order_ch8_from_bvp: the zeroth-order BVP did not converge ({bvp.message})")
    wall0 = time.perf_counter()
    t0, tf = bvp.state.t0_s, bvp.t_f_s
    if not bvp.c_u < 0.0:
        return _failed(tf, f"chapter 8: lambda_u = C_u = {bvp.c_u!r} >= 0 (expected < 0: thrust with a "
                           "forward component)", time.perf_counter() - wall0), None
    t_check = np.linspace(t0, tf, _PATH_CHECK_POINTS)
    u = kernels_ch8.path_u(bvp.path, t_check) if kernels.available() else bvp.path.states(t_check).u_ft_s
    if not np.all(np.asarray(u) > 0.0):
        return _failed(tf, "chapter 8: u <= 0 on the zeroth-order path (gamma = atan(-w/u) assumes u > 0)",
                       time.perf_counter() - wall0), None
    if method not in METHODS:
        raise ValueError(f"method = {method!r}: expected one of {METHODS}")
    try:
        with np.errstate(all="ignore"):
            if method == "collocation":
                r8 = first_order_multipliers_ch8_collocation(constants_from_bvp(bvp), data, bvp.path,
                                                             pulses=pulses)
            else:
                r8 = first_order_multipliers_ch8(constants_from_bvp(bvp), data, pulses=pulses, rtol=rtol,
                                                 magnitude_scale=magnitude_scale)
    except (RuntimeError, ValueError, FloatingPointError, np.linalg.LinAlgError) as exc:
        return _failed(tf, f"chapter 8: {type(exc).__name__}: {exc}", time.perf_counter() - wall0), None
    return first_order_result_from_ch8(r8, tf), r8


class _Chapter8Correction:
    """Mixin: the first-order hook of :class:`~fmus.guidance.first_order.FirstOrderStrategy` by chapter 8.

    Keeps ``rtol`` across :meth:`reset` and the last :class:`~fmus.guidance.chapter8.Chapter8Result`
    in ``last_ch8`` (instance state only). The magnitudes of the last good solve are reused for the
    absolute tolerances of the next (no loose pass) while the horizon stays within
    :data:`SCALE_REUSE_HORIZON_RATIO` of theirs.
    """

    def __init__(self, *args, rtol: float = DEFAULT_RTOL, method: str = "collocation", **kwargs) -> None:
        super().__init__(*args, **kwargs)
        r = float(rtol)
        if not (math.isfinite(r) and 0.0 < r < 1.0):
            raise ValueError(f"rtol = {rtol!r}: expected a number in (0, 1)")
        if method not in METHODS:
            raise ValueError(f"method = {method!r}: expected one of {METHODS}")
        self.rtol = r
        self.method = method
        self.last_ch8: Optional[Chapter8Result] = None
        self._scale: Optional[tuple[float, np.ndarray]] = None  # (horizon s, magnitudes)

    def reset(self) -> None:
        """Forget the warm starts (``rtol`` kept)."""
        rtol, method = self.rtol, self.method
        super().reset()  # re-runs __init__ with the base class's arguments
        self.rtol, self.method = rtol, method

    def _first_order(self, sol, data: VehicleData, pulses: Optional[PulseSchedule]) -> FirstOrderResult:
        horizon = sol.t_f_s - sol.state.t0_s
        scale = None
        if self._scale is not None and horizon > 0.0:
            ratio = horizon / self._scale[0]
            if 1.0 / SCALE_REUSE_HORIZON_RATIO <= ratio <= SCALE_REUSE_HORIZON_RATIO:
                scale = self._scale[1]
        res, r8 = first_order_ch8_from_bvp(sol, data, pulses=pulses, rtol=self.rtol, magnitude_scale=scale,
                                           method=self.method)
        self.last_ch8 = r8
        if res.status == "ok" and r8 is not None and scale is None and r8.magnitude_scale is not None:
            self._scale = (horizon, r8.magnitude_scale)
        return res


class FirstOrderCh8Strategy(_Chapter8Correction, FirstOrderStrategy):
    """Order ``"first_ch8"`` (Table 8.2 "new first"): as ``"first"``, multipliers from chapter 8.

    Parameters
    ----------
    *args, **kwargs
        Those of :class:`~fmus.guidance.first_order.FirstOrderStrategy`.
    rtol : float, optional
        Relative tolerance of the chapter 8 integration with ``method="dop853"`` (:data:`DEFAULT_RTOL`).
    method : str, optional
        ``"collocation"`` (default) or ``"dop853"`` (:func:`first_order_ch8_from_bvp`).
    """

    name = "first_ch8"


class FirstPulseCh8Strategy(_Chapter8Correction, FirstPulseStrategy):
    """Order ``"first_pulse_ch8"`` (Table 8.2 "new pulse"): as ``"first_pulse"`` (same pulses, same
    re-solved zeroth-order problem), multipliers from chapter 8 with the pulses moved into the
    perturbation (8.30's G with g = f_full - f_zeroth - pulses).

    Parameters
    ----------
    *args, **kwargs
        Those of :class:`~fmus.guidance.first_order.FirstPulseStrategy`.
    rtol : float, optional
        Relative tolerance of the chapter 8 integration with ``method="dop853"`` (:data:`DEFAULT_RTOL`).
    method : str, optional
        ``"collocation"`` (default) or ``"dop853"`` (:func:`first_order_ch8_from_bvp`).
    """

    name = "first_pulse_ch8"
