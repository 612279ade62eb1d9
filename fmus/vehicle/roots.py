"""Brent's method for a bracketed scalar root, in plain Python (the plant's velocity cut-off).

The plant finds one root per flight (the piece length at which the RK4 step
reaches the cut-off velocity, :mod:`fmus.vehicle.integrate`). Importing
``scipy.optimize`` for it cost every process that flies the plant about 0.3 s
(a third of a 60-step closed-loop ``run``); this module has no import beyond
the standard library.

The iteration is Brent's (1973, ch. 4) in the arrangement of scipy's
``brentq``: the same bracket updates, inverse quadratic / secant steps,
bisection safeguard, tolerance ``delta = (xtol + rtol |x|) / 2`` and the same
floating-point operations in the same order, so the root, the iteration count
and the number of function calls are those of ``scipy.optimize.brentq`` with
the same arguments (tests/test_roots.py checks this bit for bit). Pure
function: no module-level mutable state.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Callable

__all__ = ["BrentResult", "brentq", "DEFAULT_XTOL", "DEFAULT_RTOL", "DEFAULT_MAXITER"]

#: Absolute tolerance on the root (scipy's default), in the units of x.
DEFAULT_XTOL = 2e-12
#: Relative tolerance on the root: four machine epsilons (scipy's default and smallest allowed).
DEFAULT_RTOL = 4 * sys.float_info.epsilon
#: Iteration limit (scipy's default).
DEFAULT_MAXITER = 100


@dataclass(frozen=True)
class BrentResult:
    """The outcome of :func:`brentq`.

    Attributes
    ----------
    root : float
        The root estimate (in the units of x).
    converged : bool
        True if the bracket shrank below the tolerance or f(root) == 0.
    iterations : int
        Iterations made.
    function_calls : int
        Evaluations of f.
    message : str
        ``"converged"`` or why not.
    """

    root: float
    converged: bool
    iterations: int
    function_calls: int
    message: str


def _value(f: Callable[[float], float], x: float) -> float:
    fx = float(f(x))
    if math.isnan(fx):
        raise ValueError(f"brentq: the function value at x = {x!r} is NaN; the root search cannot continue")
    return fx


def brentq(f: Callable[[float], float], a: float, b: float, xtol: float = DEFAULT_XTOL,
           rtol: float = DEFAULT_RTOL, maxiter: int = DEFAULT_MAXITER) -> BrentResult:
    """A root of ``f`` in the bracket [a, b] by Brent's method (scipy ``brentq`` semantics).

    Parameters
    ----------
    f : callable
        f(x) -> float; f(a) and f(b) must have opposite signs (or one be zero).
    a, b : float
        The bracket (either order).
    xtol, rtol : float
        The search stops when half the bracket is below ``(xtol + rtol |x|) / 2``;
        ``xtol > 0``, ``rtol >= 4 eps``.
    maxiter : int
        Iteration limit.

    Returns
    -------
    BrentResult

    Raises
    ------
    ValueError
        Bad tolerances, f(a) and f(b) of the same sign, or a NaN value of f.
    RuntimeError
        No convergence within ``maxiter`` iterations (as scipy with ``disp=True``).
    """
    if not xtol > 0.0:
        raise ValueError(f"brentq: xtol = {xtol!r} must be > 0")
    if rtol < DEFAULT_RTOL:
        raise ValueError(f"brentq: rtol = {rtol!r} must be >= {DEFAULT_RTOL!r} (4 machine epsilons)")
    xpre, xcur = float(a), float(b)
    xblk = fblk = spre = scur = 0.0
    fpre = _value(f, xpre)
    fcur = _value(f, xcur)
    calls = 2
    if fpre * fcur > 0.0:
        raise ValueError(f"brentq: f(a) = {fpre!r} and f(b) = {fcur!r} must have different signs "
                         f"(a = {xpre!r}, b = {xcur!r})")
    if fpre == 0.0:
        return BrentResult(xpre, True, 0, calls, "converged")
    if fcur == 0.0:
        return BrentResult(xcur, True, 0, calls, "converged")
    iterations = 0
    for _ in range(maxiter):
        iterations += 1
        if fpre != 0.0 and fcur != 0.0 and math.copysign(1.0, fpre) != math.copysign(1.0, fcur):
            # the root lies between xpre and xcur: xcur's counterpoint is xpre
            xblk, fblk = xpre, fpre
            spre = scur = xcur - xpre
        if abs(fblk) < abs(fcur):
            # keep the best estimate in xcur
            xpre, xcur, xblk = xcur, xblk, xcur
            fpre, fcur, fblk = fcur, fblk, fcur
        delta = (xtol + rtol * abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        if fcur == 0.0 or abs(sbis) < delta:
            return BrentResult(xcur, True, iterations, calls, "converged")
        if abs(spre) > delta and abs(fcur) < abs(fpre):
            if xpre == xblk:
                stry = -fcur * (xcur - xpre) / (fcur - fpre)  # secant
            else:
                dpre = (fpre - fcur) / (xpre - xcur)  # inverse quadratic interpolation
                dblk = (fblk - fcur) / (xblk - xcur)
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
            bound = abs(spre) if abs(spre) < 3 * abs(sbis) - delta else 3 * abs(sbis) - delta
            if 2 * abs(stry) < bound:
                spre, scur = scur, stry  # the interpolation step is short enough: take it
            else:
                spre = scur = sbis  # bisect
        else:
            spre = scur = sbis  # bisect
        xpre, fpre = xcur, fcur
        if abs(scur) > delta:
            xcur += scur
        else:
            xcur += delta if sbis > 0 else -delta
        fcur = _value(f, xcur)
        calls += 1
    raise RuntimeError(f"brentq: failed to converge after {iterations} iterations, value is {xcur!r}")
