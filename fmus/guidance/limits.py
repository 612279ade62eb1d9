"""Range checks of the guidance FMU's state inputs (a plain function, no FMU).

:func:`check_state_inputs` returns the inputs as floats or raises ``ValueError`` with a
one-line message naming the input, its value and what was expected; the FMU adapter
logs it and refuses the step (fmi2Discard) with its outputs unchanged.
"""
from __future__ import annotations

import math
from typing import Any, Mapping

from fmus.vehicle.integrate import check_finite

#: The state inputs: name -> unit.
STATE_INPUT_UNITS = {"h_ft": "ft", "V_ft_s": "ft/s", "gamma_deg": "deg", "weight_lb": "lb"}
#: Largest accepted |gamma_deg|, deg.
MAX_GAMMA_DEG = 180.0


def state_inputs_ok(h_ft: Any, V_ft_s: Any, gamma_deg: Any, weight_lb: Any) -> bool:
    """True if :func:`check_state_inputs` accepts these inputs unchanged: four Python floats, finite,
    V > 0, weight > 0, |gamma| <= MAX_GAMMA_DEG (the per-step fast path; False: ask it for the message)."""
    return (type(h_ft) is float and type(V_ft_s) is float and type(gamma_deg) is float and type(weight_lb) is float
            and math.isfinite(h_ft) and math.isfinite(gamma_deg) and V_ft_s > 0.0 and weight_lb > 0.0
            and V_ft_s < math.inf and weight_lb < math.inf and abs(gamma_deg) <= MAX_GAMMA_DEG)


def check_state_inputs(values: Mapping[str, Any]) -> dict[str, float]:
    """``{h_ft, V_ft_s, gamma_deg, weight_lb}`` as floats: finite, V > 0, weight > 0, |gamma| <= 180 deg."""
    out = {name: check_finite(f"input {name}", values[name], unit) for name, unit in STATE_INPUT_UNITS.items()}
    if not out["V_ft_s"] > 0.0:
        raise ValueError(f"input V_ft_s = {out['V_ft_s']!r} [ft/s]: expected > 0")
    if not out["weight_lb"] > 0.0:
        raise ValueError(f"input weight_lb = {out['weight_lb']!r} [lb]: expected > 0")
    if abs(out["gamma_deg"]) > MAX_GAMMA_DEG:
        raise ValueError(f"input gamma_deg = {out['gamma_deg']!r} [deg]: expected |gamma_deg| <= {MAX_GAMMA_DEG:g}")
    return out
