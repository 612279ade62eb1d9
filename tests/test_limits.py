"""Range checks of the FMUs' inputs and work parameters, without FMUs (issue 15).

fmus/vehicle/limits.py and fmus/guidance/limits.py: each bad value is refused with one
line naming the variable, the value and what was expected; good values pass unchanged.
"""
from __future__ import annotations

import math

import pytest

from fmus.guidance.limits import check_state_inputs
from fmus.vehicle.limits import MAX_SUBSTEPS, check_alpha_input_deg, check_substeps


@pytest.mark.parametrize("n", [1, 4, MAX_SUBSTEPS])
def test_substeps_in_range_pass(n):
    assert check_substeps(n) == n


@pytest.mark.parametrize("n, words", [(0, ["= 0:", "1 <= substeps"]), (-3, ["-3"]), (MAX_SUBSTEPS + 1, ["1001", "<= 1000"]),
                                      (10**9, ["1000000000"]), ("x", ["'x'", "integer"])])
def test_substeps_out_of_range_refused_naming_the_value(n, words):
    with pytest.raises(ValueError) as e:
        check_substeps(n)
    msg = str(e.value)
    assert msg.startswith("parameter substeps = ") and "\n" not in msg
    assert all(w in msg for w in words), msg


@pytest.mark.parametrize("a", [0.0, -180.0, 180.0, 3.25])
def test_alpha_in_range_passes(a):
    assert check_alpha_input_deg(a) == a


@pytest.mark.parametrize("a, word", [(math.nan, "nan"), (math.inf, "inf"), (1e300, "1e+300"),
                                     (-180.0000001, "-180.0000001"), ("abc", "'abc'")])
def test_alpha_out_of_range_refused_naming_the_value(a, word):
    with pytest.raises(ValueError, match="input alpha_deg") as e:
        check_alpha_input_deg(a)
    assert word in str(e.value) and "expected" in str(e.value)


GOOD = {"h_ft": 9406.0, "V_ft_s": 660.0, "gamma_deg": 58.0, "weight_lb": 3021107.44}


def test_guidance_state_inputs_in_range_pass():
    assert check_state_inputs(GOOD) == GOOD


@pytest.mark.parametrize("name, value, words", [
    ("h_ft", math.nan, ["h_ft", "nan", "finite"]), ("V_ft_s", 0.0, ["V_ft_s", "0.0", "> 0"]),
    ("V_ft_s", -math.inf, ["V_ft_s", "-inf"]), ("weight_lb", -1.0, ["weight_lb", "-1.0", "> 0"]),
    ("gamma_deg", 181.0, ["gamma_deg", "181.0", "<= 180"]), ("gamma_deg", "n/a", ["gamma_deg", "'n/a'"]),
])
def test_guidance_state_inputs_out_of_range_refused_naming_the_input(name, value, words):
    with pytest.raises(ValueError) as e:
        check_state_inputs({**GOOD, name: value})
    assert str(e.value).startswith(f"input {name} = ") and all(w in str(e.value) for w in words), str(e.value)


@pytest.mark.parametrize("name", ["h_ft", "V_ft_s", "gamma_deg", "weight_lb"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1.0, 180.0, -180.0,
                                   180.00000000000003, 1e308, 5, True, "1.0", None])
def test_guidance_state_inputs_fast_check_accepts_exactly_what_the_checker_passes_unchanged(name, value):
    """state_inputs_ok (the guidance FMU's per-step fast path) is True only where check_state_inputs
    accepts the inputs and returns them unchanged (the same float objects' values and types)."""
    from fmus.guidance.limits import state_inputs_ok

    inputs = {**GOOD, name: value}
    try:
        out = check_state_inputs(inputs)
        unchanged = all(type(inputs[k]) is float and out[k] == inputs[k] for k in GOOD)
    except ValueError:
        unchanged = False
    assert state_inputs_ok(inputs["h_ft"], inputs["V_ft_s"], inputs["gamma_deg"], inputs["weight_lb"]) is unchanged
