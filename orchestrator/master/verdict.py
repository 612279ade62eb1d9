"""The verdict of a run: terminal errors against the scenario's tolerances (pure functions).

Every summary carries a verdict: ``met`` is True when every terminal error with a target
lies within its tolerance, False when one does not (the run's status is then
``missed_target``), None when there is nothing to judge (the run failed before the
cut-off, or no target is known).

Default tolerances (used where the scenario's master annotation gives no ``tolerances``):

* the first-order orders (``first``, ``first_pulse``, ... and any other controller):
  |dh| <= 1 ft, |dV| <= 0.1 ft/s, |dgamma| <= 0.001 deg (the first-order closed loop ends
  within 0.011 ft and 0.00015 deg, Table 7.1 as produced; the dispersion campaign's
  first_pulse runs within these in 50 of 50 draws);
* ``zeroth``: |dh| <= 100 ft, |dV| <= 0.1 ft/s, |dgamma| <= 0.5 deg. The zeroth-order law
  neglects the aerodynamic forces and the Earth's curvature; its errors are of first order
  in them: Table 7.1's zeroth row ends 36.93 ft and -0.2218 deg off (report: 35 ft,
  -0.24 deg); under the default dispersions (ssp/dispersions/default.json, 30 draws,
  seed 1) it ends within 43.9 ft and 0.241 deg (mean 37.4 ft, -0.223 deg). 100 ft and
  0.5 deg are about twice the largest of those, while an unreachable target (h_f = 3e6 ft:
  41,426 ft and 21.5 deg off) or a diverging guidance is still reported as missed. The velocity
  tolerance is the same: the engine is cut on velocity, the velocity error is ~0.

The orbit plane of a 3-D run is judged where the run reports ``inclination_deg`` (where the
scenario's ``targets`` role names it), with :func:`plane_tolerance_deg`: 0.001 deg for the
first-order orders (issue 14's goal; first_pulse ends within 2e-7 deg from 28.5 deg N, due east
and into 51.6 deg), 0.01 deg for ``zeroth`` (it ends within 1.4e-5 deg: the plane is a condition
of the zeroth-order boundary-value problem itself, so its error stays small).
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional

#: Tolerances of the first-order orders (and the default of any controller), FMU units.
FIRST_ORDER_TOLERANCES: Mapping[str, float] = {"h_ft": 1.0, "V_ft_s": 0.1, "gamma_deg": 0.001}
#: Tolerances of the zeroth-order guidance (see the module docstring for why).
ZEROTH_ORDER_TOLERANCES: Mapping[str, float] = {"h_ft": 100.0, "V_ft_s": 0.1, "gamma_deg": 0.5}
#: Default tolerances by the controller's ``order`` parameter; other orders: FIRST_ORDER_TOLERANCES.
DEFAULT_TOLERANCES_BY_ORDER: Mapping[str, Mapping[str, float]] = {"zeroth": ZEROTH_ORDER_TOLERANCES}


#: Default tolerance of the orbit plane (inclination, deg) by guidance order; others: 0.001 deg.
PLANE_TOLERANCE_DEG_BY_ORDER: Mapping[str, float] = {"zeroth": 0.01}


def plane_tolerance_deg(order: Optional[str]) -> float:
    """The default inclination tolerance, deg, of a 3-D run flown by guidance order ``order``."""
    return PLANE_TOLERANCE_DEG_BY_ORDER.get(order or "", 0.001)


def parse_tolerances(text: str) -> tuple[tuple[str, float], ...]:
    """``"h_ft=1 V_ft_s=0.1 gamma_deg=0.001"`` (spaces or commas) -> ((name, tolerance), ...).

    Raises
    ------
    ValueError
        An item that is not ``name=number`` or a tolerance that is not a number >= 0.
    """
    out = []
    for item in text.replace(",", " ").split():
        name, eq, raw = item.partition("=")
        if not eq or not name:
            raise ValueError(f"tolerances: {item!r}: expected name=number (e.g. h_ft=1)")
        try:
            tol = float(raw)
        except ValueError:
            raise ValueError(f"tolerances: {item!r}: {raw!r} is not a number") from None
        if not tol >= 0.0:  # NaN too
            raise ValueError(f"tolerances: {item!r}: expected a tolerance >= 0")
        out.append((name, tol))
    if not out:
        raise ValueError(f"tolerances = {text!r}: expected name=number items")
    return tuple(out)


def default_tolerances(order: Optional[str]) -> dict[str, float]:
    """The default tolerances for a controller of guidance order ``order`` (None: not a guidance)."""
    return dict(DEFAULT_TOLERANCES_BY_ORDER.get(order or "", FIRST_ORDER_TOLERANCES))


def verdict(terminal_error: Mapping[str, Optional[float]], tolerances: Mapping[str, float],
            source: str = "") -> dict[str, Any]:
    """Judge terminal errors against tolerances.

    Parameters
    ----------
    terminal_error : mapping
        Variable -> plant value at the cut-off minus its target (None: unknown), FMU units.
    tolerances : mapping
        Variable -> largest accepted |error|. A variable with an error but no tolerance is
        not judged; a tolerance with an unknown error counts as missed (nothing to show).
    source : str, optional
        Where the tolerances come from (for the summary).

    Returns
    -------
    dict
        ``met`` (True/False; None if no error is known at all), ``tolerances``,
        ``checks`` (variable -> error, tolerance, met), ``missed`` (variables), ``source``.
    """
    checks: dict[str, dict[str, Any]] = {}
    known = [v for v in terminal_error.values() if v is not None]
    for var, tol in tolerances.items():
        err = terminal_error.get(var)
        ok = err is not None and math.isfinite(err) and abs(err) <= tol
        checks[var] = {"error": err, "tolerance": float(tol), "met": bool(ok)}
    missed = [v for v, c in checks.items() if not c["met"]]
    met: Optional[bool] = None if not known or not checks else not missed
    return {"met": met, "tolerances": {k: float(v) for k, v in tolerances.items()}, "checks": checks,
            "missed": missed, "source": source}


def not_judged(reason: str) -> dict[str, Any]:
    """The verdict of a run that has nothing to judge (failed before the cut-off)."""
    return {"met": None, "tolerances": {}, "checks": {}, "missed": [], "source": reason}


def describe_missed(v: Mapping[str, Any]) -> str:
    """One line: which terminal errors exceed their tolerances."""
    parts = []
    for var in v.get("missed", []):
        c = v["checks"][var]
        e = c["error"]
        parts.append(f"{var} error {'unknown' if e is None else format(e, '.6g')} outside +-{c['tolerance']:g}")
    return "target missed: " + "; ".join(parts) if parts else "target met"
