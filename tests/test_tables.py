"""Tables 7.1, 7.2, 8.1, 8.2 (orchestrator/comparison/tables.py) against the report's published values and plain arithmetic."""
import csv
import io
import math

import pytest

from fmus.vehicle.model import VehicleData
from orchestrator.comparison import tables as tb


def _result(method, t_f, w, g=0.0, h=0.0, V=0.0, ct=1.0, n=800):
    return tb.MethodResult(method, t_f, w, g, h, V, compute_time_s=ct, n_updates=n, wall_time_s=2.0 * ct)


RESULTS = (
    _result("zeroth", 371.6, 322000.0, -0.2, 30.0, 0.0, 0.5),
    _result("first", 369.9, 329000.0, 0.03, -0.01, 0.0, 2.0),
    _result("first_pulse", 369.6, 330500.0, 1e-4, 1e-3, 0.0, 2.5),
    _result("shooting", 369.58, 330645.0, 1e-5, 0.2, 1e-6, 2.0, 0),
)


def _csv_rows(table):
    return list(csv.DictReader(io.StringIO(table.to_csv())))


def test_table_7_1_report_columns_are_the_published_values():
    # Table 7.1 of CR-4568 (zeroth 371.50 s / 322,861 lb / -0.24 deg / 35 ft; ...; shooting 369.57 / 330,678).
    rows = {r["method"]: r for r in _csv_rows(tb.table_7_1(RESULTS))}
    assert float(rows["zeroth order"]["t_f report [s]"]) == 371.50
    assert float(rows["zeroth order"]["weight_f report [lb]"]) == 322861.0
    assert float(rows["zeroth order"]["gamma err report [deg]"]) == -0.24
    assert float(rows["zeroth order"]["h err report [ft]"]) == 35.0  # ERRATA 8: the table, not the text's 40
    assert float(rows["first order"]["weight_f report [lb]"]) == 329293.0
    assert float(rows["first pulse"]["t_f report [s]"]) == 369.59
    assert float(rows["shooting"]["weight_f report [lb]"]) == 330678.0
    assert rows["shooting"]["gamma err report [deg]"] == ""  # the report gives no shooting errors


def test_table_7_1_gap_is_weight_minus_shooting_weight():
    rows = {r["method"]: r for r in _csv_rows(tb.table_7_1(RESULTS))}
    for r in RESULTS:
        row = rows[tb.LABELS[r.method]]
        assert float(row["gap to shooting [lb]"]) == pytest.approx(r.weight_f_lb - 330645.0, abs=1e-9)
        assert float(row["gap to shooting [%]"]) == pytest.approx(100 * (r.weight_f_lb - 330645.0) / 330645.0)
        assert float(row["t_f [s]"]) == r.t_f_s and float(row["weight_f [lb]"]) == r.weight_f_lb
        assert float(row["h err [ft]"]) == r.h_err_ft


def test_table_7_1_report_gap_zeroth_is_7817_lb():
    # 322,861 - 330,678 = -7,817 lb = -2.364 % of the shooting weight (report's Table 7.1 arithmetic).
    rows = {r["method"]: r for r in _csv_rows(tb.table_7_1(RESULTS))}
    assert float(rows["zeroth order"]["report gap [lb]"]) == -7817.0
    assert float(rows["zeroth order"]["report gap [%]"]) == pytest.approx(-2.3639, abs=1e-4)
    assert float(rows["first pulse"]["report gap [lb]"]) == -102.0


def test_table_7_1_without_shooting_has_no_gap_and_body_row_has_no_report_values():
    res = [_result("zeroth", 371.0, 1.0), _result("first_pulse_body", 369.6, 2.0)]
    rows = {r["method"]: r for r in _csv_rows(tb.table_7_1(res))}
    assert rows["zeroth order"]["gap to shooting [lb]"] == ""
    assert rows["first pulse (body axes)"]["t_f report [s]"] == ""


def test_table_7_2_ratio_to_shooting_solve_and_report_ratios():
    rows = {r["method"]: r for r in _csv_rows(tb.table_7_2(RESULTS))}
    assert float(rows["first order"]["ratio to shooting"]) == pytest.approx(2.0 / 2.0)
    assert float(rows["zeroth order"]["ratio to shooting"]) == pytest.approx(0.25)
    assert float(rows["zeroth order"]["per update [ms]"]) == pytest.approx(1e3 * 0.5 / 800)
    # Report: 49, 304, 344, 426 s on an IBM 3090.
    assert float(rows["zeroth order"]["report ratio"]) == pytest.approx(49 / 426)
    assert float(rows["first pulse"]["report CPU [s]"]) == 344.0


def test_table_8_1_places_values_by_initial_time():
    res = [tb.MultiplierResult("shooting", 35.0, -1.2754, -139.50),
           tb.MultiplierResult("shooting", 153.54, -0.815, -860.6),
           tb.MultiplierResult("hjb_first", 35.0, -2.25, -843.0, status="ok")]
    rows = {r["method"]: r for r in _csv_rows(tb.table_8_1(res))}
    assert float(rows["shooting"]["P_V 35 s [slug s/ft]"]) == -1.2754
    assert float(rows["shooting"]["P_gamma 153.54 s [slug/rad]"]) == -860.6
    assert float(rows["shooting"]["P_gamma 35 s report"]) == -139.48
    assert rows["HJB first (ch. 5)"]["P_V 153.54 s [slug s/ft]"] == ""
    assert "not computed" in rows["HJB first (ch. 5)"]["status"]
    assert float(rows["new pulse (ch. 8)"]["P_V 35 s report"]) == -1.3925


def test_table_8_1_unit_factor_errata_4_is_stage_2_mass_flow():
    # ERRATA 4: P_x = 125.79 slug/s x minimum-time costate; that is sigma T_vac,2 of the model.
    assert VehicleData().mass_flow_slug_s(2) == pytest.approx(125.79, abs=0.005)


def test_table_8_2_maps_orders_and_says_what_is_missing():
    t = tb.table_8_2([RESULTS[1], RESULTS[2], RESULTS[3]], available_orders=("zeroth", "first", "first_pulse"))
    rows = {r["method"]: r for r in _csv_rows(t)}
    assert float(rows["HJB first (ch. 5)"]["weight_f [lb]"]) == 329000.0
    assert float(rows["HJB pulse (ch. 5-6)"]["t_f [s]"]) == 369.6
    assert rows["new first (ch. 8)"]["weight_f [lb]"] == "" and rows["new first (ch. 8)"]["status"] == "not run"
    assert float(rows["new first (ch. 8)"]["weight_f report [lb]"]) == 329295.0
    assert any("chapter 8" in n for n in t.notes)


def test_markdown_has_every_row_and_nan_as_dash():
    t = tb.table_7_1(RESULTS)
    md = t.to_markdown()
    lines = [ln for ln in md.splitlines() if ln.startswith("| ")]
    assert len(lines) == 1 + len(RESULTS)
    assert "| shooting |" in md
    assert all(len(ln.split("|")) == len(t.headers) + 2 for ln in lines)
    assert " - |" in md  # shooting report errors
    text = t.to_text()
    assert "zeroth order" in text and "371.60" in text


def test_csv_keeps_full_precision():
    r = _result("shooting", 369.578324704170, 330645.18038974, 1.234567890123e-7)
    row = _csv_rows(tb.table_7_1([r]))[0]
    assert float(row["t_f [s]"]) == 369.578324704170
    assert float(row["gamma err [deg]"]) == 1.234567890123e-7
    assert math.isnan(float("nan"))


def test_table_8_2_new_rows_are_the_chapter_8_orders_beside_the_report():
    # Table 8.2 of CR-4568: new first 369.91 s / 329,295 lb / 0.0026 deg / .219 ft; new pulse 369.59 /
    # 330,578 / .0014 / -.144; HJB first 329,293 lb, HJB pulse 330,576 lb (new - HJB = +2 lb in both).
    res = [RESULTS[1], RESULTS[2], RESULTS[3],
           _result("first_ch8", 369.9, 329000.25, 0.031, -0.012, 0.0, 60.0, 801),
           _result("first_pulse_ch8", 369.6, 330500.5, 2e-4, 2e-3, 0.0, 80.0, 801)]
    t = tb.table_8_2(res, available_orders=("zeroth", "first", "first_pulse", "first_ch8", "first_pulse_ch8"))
    rows = {r["method"]: r for r in _csv_rows(t)}
    new = rows["new first (ch. 8)"]
    assert float(new["weight_f [lb]"]) == 329000.25 and float(new["h err [ft]"]) == -0.012
    assert float(new["weight_f report [lb]"]) == 329295.0 and float(new["h err report [ft]"]) == 0.219
    assert float(rows["new pulse (ch. 8)"]["gamma err report [deg]"]) == 0.0014
    assert float(rows["new pulse (ch. 8)"]["t_f [s]"]) == 369.6
    assert float(new["gap to shooting [lb]"]) == pytest.approx(329000.25 - 330645.0)
    assert float(new["report gap [lb]"]) == 329295.0 - 330678.0
    assert float(new["per update [ms]"]) == pytest.approx(1e3 * 60.0 / 801)
    assert float(rows["HJB first (ch. 5)"]["compute time [s]"]) == 2.0
    assert rows["shooting"]["compute time [s]"] == ""  # the solve time is Table 7.2's
    assert all(r["status"] == "ok" for r in rows.values())
    first = next(n for n in t.notes if n.startswith("new first (ch. 8) minus HJB first"))
    assert "+0.25 lb" in first and "x30" in first and "report +0.00 s, +2 lb" in first
    assert not any(n.startswith("Not run") for n in t.notes)


def test_table_8_2_says_which_chapter_8_order_is_missing_and_why():
    t = tb.table_8_2([RESULTS[1], RESULTS[3]], available_orders=("zeroth", "first", "first_pulse", "first_ch8"))
    offered = next(n for n in t.notes if n.startswith("Not run in this comparison"))
    assert "'first_ch8'" in offered and "'first_pulse'" in offered and "'first_pulse_ch8'" not in offered
    absent = next(n for n in t.notes if n.startswith("Not run: "))
    assert "'first_pulse_ch8'" in absent
