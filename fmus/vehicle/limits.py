"""Range checks of the vehicle FMU's inputs and work parameters (plain functions, no FMU).

Each returns the checked value or raises ``ValueError`` with a one-line message naming
the variable, its value and what was expected; the FMU adapter logs it and refuses
(fmi2Discard), so any host gets the same answer.
"""
from __future__ import annotations

from typing import Any

from fmus.vehicle.integrate import check_finite

#: Largest accepted ``substeps`` (RK4 sub-steps per communication step). 1000 sub-steps
#: of the 800 report steps are 800,000 RK4 steps (about a minute); more is a typo or an
#: attack that would run for hours.
MAX_SUBSTEPS = 1000
#: Largest accepted |alpha_deg| input, deg (an angle of attack beyond it is no angle).
MAX_ALPHA_DEG = 180.0


def check_substeps(value: Any) -> int:
    """``substeps`` as an int in [1, MAX_SUBSTEPS]."""
    try:
        n = int(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"parameter substeps = {value!r}: expected an integer") from None
    if not 1 <= n <= MAX_SUBSTEPS:
        raise ValueError(f"parameter substeps = {n!r}: expected 1 <= substeps <= {MAX_SUBSTEPS}")
    return n


def check_alpha_input_deg(value: Any) -> float:
    """Input ``alpha_deg`` as a finite float with |alpha_deg| <= MAX_ALPHA_DEG, deg."""
    a = check_finite("input alpha_deg", value, "deg")
    if abs(a) > MAX_ALPHA_DEG:
        raise ValueError(f"input alpha_deg = {a!r} [deg]: expected |alpha_deg| <= {MAX_ALPHA_DEG:g}")
    return a
