"""The verdict of a run (orchestrator/master/verdict.py): terminal errors against tolerances.

References: the report's Table 7.1 rows as produced (README): the zeroth-order row
(36.93 ft, -0.2218 deg) meets the zeroth-order defaults, the first-order rows
(-0.011 ft, 0.00015 deg) the first-order ones; the issue's unreachable target
(41,426 ft, 21.5 deg) misses both.
"""
from __future__ import annotations

import math

import pytest

from orchestrator.master.verdict import (FIRST_ORDER_TOLERANCES, default_tolerances, describe_missed, parse_tolerances,
                                  verdict)

ZEROTH_ROW = {"h_ft": 36.93, "V_ft_s": 0.0, "gamma_deg": -0.2218}
FIRST_ROW = {"h_ft": -0.011, "V_ft_s": 0.0, "gamma_deg": 0.00015}
UNREACHABLE = {"h_ft": 41426.0, "V_ft_s": 0.0, "gamma_deg": 21.5}


def test_table_7_1_zeroth_row_meets_the_zeroth_default_not_the_first_order_one():
    assert verdict(ZEROTH_ROW, default_tolerances("zeroth"))["met"] is True
    v = verdict(ZEROTH_ROW, default_tolerances("first"))
    assert v["met"] is False and v["missed"] == ["h_ft", "gamma_deg"]


@pytest.mark.parametrize("order", ["first", "first_pulse", "first_pulse_body", None])
def test_table_7_1_first_order_rows_meet_the_first_order_default(order):
    assert default_tolerances(order) == FIRST_ORDER_TOLERANCES
    assert verdict(FIRST_ROW, default_tolerances(order))["met"] is True


@pytest.mark.parametrize("order", ["zeroth", "first_pulse"])
def test_unreachable_target_is_missed_whatever_the_order(order):
    v = verdict(UNREACHABLE, default_tolerances(order))
    assert v["met"] is False and "h_ft" in v["missed"] and "gamma_deg" in v["missed"]
    assert "h_ft error 41426 outside" in describe_missed(v)


def test_unknown_or_nan_error_is_missed_and_nothing_known_is_not_judged():
    assert verdict({"h_ft": math.nan, "V_ft_s": 0.0, "gamma_deg": 0.0}, FIRST_ORDER_TOLERANCES)["missed"] == ["h_ft"]
    assert verdict({"h_ft": None, "V_ft_s": None, "gamma_deg": None}, FIRST_ORDER_TOLERANCES)["met"] is None
    assert verdict({}, FIRST_ORDER_TOLERANCES)["met"] is None


def test_parse_tolerances():
    assert parse_tolerances("h_ft=1 V_ft_s=0.1,gamma_deg=1e-3") == (("h_ft", 1.0), ("V_ft_s", 0.1),
                                                                     ("gamma_deg", 0.001))
    for bad in ("", "h_ft", "h_ft=x", "h_ft=-1", "h_ft=nan", "=1"):
        with pytest.raises(ValueError, match="tolerances"):
            parse_tolerances(bad)


def test_plane_tolerance_of_3d_runs_issue_14_goal():
    """Issue 14: first-order orders must meet the plane within 0.001 deg; zeroth is given 0.01 deg."""
    from orchestrator.master.verdict import plane_tolerance_deg

    assert plane_tolerance_deg("first_pulse") == 0.001
    assert plane_tolerance_deg(None) == 0.001
    assert plane_tolerance_deg("zeroth") == 0.01
    assert verdict({"h_ft": 0.0, "V_ft_s": 0.0, "gamma_deg": 0.0, "inclination_deg": 0.002},
                   {**FIRST_ORDER_TOLERANCES, "inclination_deg": plane_tolerance_deg("first")})["missed"] \
        == ["inclination_deg"]
