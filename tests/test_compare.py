"""The comparison (orchestrator/comparison): tables and report against the run summaries that produced them.

Two levels:

* small fake run folders (the master's summary layout, :class:`orchestrator.master.RunResult`,
  and the recorder's CSV) check the reading, the row extraction and the outputs;
* one real comparison per session (:func:`real_compare`, through the FMUs and
  the SSP archives, with fewer steps per stage to stay cheap) checks that every
  row equals its run's summary.json, that a single ``run`` gives the same
  numbers, that every figure is written, and the shooting rows of Table 8.1
  against the report.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from orchestrator.comparison import case as cmp_case
from orchestrator.comparison import pipeline as cmp
from orchestrator.comparison import orders as cmp_orders
from orchestrator.comparison import rundata
from orchestrator.comparison import tables as tb
from orchestrator.master import RunResult
from orchestrator.master.recorder import CsvRecorder, write_summary


# ----------------------------------------------------------------------
# Fake run folders

def fake_run(run_dir: Path, method: str, t_f: float, w_f: float, *, controller: str = "guidance",
             err=(1.5, 0.0, -0.01), n: int = 21, update_time: float = 0.002) -> Path:
    """A run folder as the master writes it: trajectory.csv + summary.json."""
    t = np.linspace(35.0, t_f, n)
    cols = ["vehicle.h_ft [ft]", "vehicle.V_ft_s [ft/s]", "vehicle.gamma_deg [deg]", "vehicle.q_lbf_ft2 [lbf/ft2]",
            f"{controller}.alpha_deg [deg]", f"{controller}.lambda_V [s2/ft]", f"{controller}.lambda_gamma [s/rad]",
            f"{controller}.status [1]"]
    if controller == "guidance":
        cols += ["guidance.theta_p_deg [deg]", "guidance.update_time_s [s]"]
    with CsvRecorder(run_dir / "trajectory.csv", cols) as rec:
        for k, tk in enumerate(t):
            row = [1e4 + 1e3 * k, 660.0 + 100 * k, 58.0 - 2.5 * k, 500.0, 0.1 * k, -0.01 - 1e-4 * k, -1.1 + 0.01 * k, 0]
            if controller == "guidance":
                row += [58.0 - 2.0 * k, update_time]
            rec.record(tk, row)
    r = RunResult(status="ok", message="engine cut-off", final_time_s=t_f, final_weight_lb=w_f,
                  terminal_error={"h_ft": err[0], "V_ft_s": err[1], "gamma_deg": err[2]},
                  steps={"stage1": n // 2, "stage2": n - 1 - n // 2, "extra": 0}, rows=n, wall_time_s=3.0,
                  guidance_time_s=1.0)
    write_summary(run_dir / "summary.json", r.summary())
    return run_dir


def test_method_result_is_the_masters_summary(tmp_path):
    d = fake_run(tmp_path / "zeroth", "zeroth", 371.25, 322500.5, err=(33.0, 1e-7, -0.23))
    r = rundata.method_result(rundata.load_run(d, "zeroth"))
    s = json.loads((d / "summary.json").read_text())
    assert (r.t_f_s, r.weight_f_lb) == (s["final_time_s"], s["final_weight_lb"])
    assert (r.h_err_ft, r.V_err_ft_s, r.gamma_err_deg) == (33.0, 1e-7, -0.23)
    assert r.n_updates == 20 and r.status == "ok" and r.wall_time_s == 3.0


def test_compute_time_is_the_guidance_update_time_without_the_initial_row(tmp_path):
    d = fake_run(tmp_path / "first", "first", 370.0, 329000.0, n=11, update_time=0.25)
    run = rundata.load_run(d, "first")
    # 11 rows: the first holds the value after initialisation, 10 updates follow.
    assert rundata.controller_update_time_s(run) == pytest.approx(10 * 0.25)
    assert rundata.method_result(run).compute_time_s == pytest.approx(2.5)


def test_shooting_compute_time_is_the_given_solve_time(tmp_path):
    d = fake_run(tmp_path / "shooting", "shooting", 369.58, 330645.0, controller="openloop")
    r = rundata.method_result(rundata.load_run(d, "shooting"), compute_time_s=1.75)
    assert r.compute_time_s == 1.75 and r.n_updates == 0


def test_controller_outputs_are_plotted_at_the_time_they_were_computed(tmp_path):
    # Master semantics: row k+1 holds the controller output computed from the state at t_k.
    d = fake_run(tmp_path / "z", "zeroth", 300.0, 1.0, n=5)
    run = rundata.load_run(d, "zeroth")
    tr = rundata.run_traces(run)
    t = run.time_s
    np.testing.assert_array_equal(tr["alpha_deg"][0], t[:-1])
    np.testing.assert_allclose(tr["alpha_deg"][1], [0.1, 0.2, 0.3, 0.4])
    np.testing.assert_array_equal(tr["h_ft"][0], t)  # plant outputs at their own points


def test_open_loop_theta_p_is_gamma_plus_alpha(tmp_path):
    d = fake_run(tmp_path / "s", "shooting", 300.0, 1.0, controller="openloop", n=4)
    tr = rundata.run_traces(rundata.load_run(d, "shooting"))
    gamma = 58.0 - 2.5 * np.arange(3)
    alpha = 0.1 * np.arange(1, 4)
    np.testing.assert_allclose(tr["theta_p_deg"][1], gamma + alpha)
    assert set(tr) >= {"lambda_V", "lambda_gamma", "q_lbf_ft2", "V_ft_s"}


def _rows(path: Path) -> dict[str, dict]:
    return {r["method"]: r for r in csv.DictReader(io.StringIO(path.read_text()))}


def test_outputs_from_fake_runs_equal_their_summaries(tmp_path):
    cr = cmp.CompareResult(tmp_path)
    for m, tf, w in (("zeroth", 371.4, 322800.0), ("first", 369.9, 329300.0), ("shooting", 369.58, 330645.0)):
        d = fake_run(tmp_path / "runs" / m, m, tf, w, controller="openloop" if m == "shooting" else "guidance")
        cr.runs[m] = rundata.load_run(d, m)
        cr.methods[m] = rundata.method_result(cr.runs[m], 2.0 if m == "shooting" else None)
    cr.multipliers = [tb.MultiplierResult("shooting", 35.0, -1.2754, -139.5)]
    cr.available_orders = ("zeroth", "first")
    cmp.write_outputs(cr, progress=lambda s: None)
    rows = _rows(tmp_path / "table_7_1.csv")
    for m, run in cr.runs.items():
        s = run.summary
        row = rows[tb.LABELS[m]]
        assert float(row["t_f [s]"]) == s["final_time_s"]
        assert float(row["weight_f [lb]"]) == s["final_weight_lb"]
        assert float(row["h err [ft]"]) == s["terminal_error"]["h_ft"]
        assert float(row["gap to shooting [lb]"]) == s["final_weight_lb"] - cr.runs["shooting"].summary["final_weight_lb"]
    report = (tmp_path / "report.md").read_text()
    assert cr.tables["table_7_1"].to_markdown() in report
    assert cr.tables["table_8_2"].to_markdown() in report
    assert "1,205,012.6 lb" in report  # staging weight derived from the model (ERRATA 2)
    for f in cr.figures:
        assert f.path.stat().st_size > 2000
        assert f"]({f.path.name})" in report
    assert len(cr.figures) == 13


def test_cli_rejects_an_unknown_order_with_exit_code_2(capsys):
    from orchestrator import cli

    assert cli.main(["compare", "--orders", "zeroth,second", "--out", "unused"]) == 2
    assert "second" in capsys.readouterr().err


def test_scenario_case_is_the_ssp_parameter_files():
    # ERRATA 1-3 as bound by ssp/*.ssv: h0 = 9406 ft, V0 = 660 ft/s, gamma0 = 58 deg, S = 1413.7 ft^2.
    c = cmp_case.scenario_case()
    assert (c.t0_s, c.h0_ft, c.V0_ft_s, c.weight0_lb) == (35.0, 9406.0, 660.0, 3021107.44)
    assert c.gamma0_rad == pytest.approx(math.radians(58.0))
    assert (c.h_f_ft, c.V_f_ft_s, c.gamma_f_rad) == (486080.0, 25770.0, 0.0)
    assert c.data.s_ref_ft2 == 1413.7


# ----------------------------------------------------------------------
# One real comparison per session (through the FMUs and the SSP archives)

#: Fewer steps than the report's 400 per stage keep the session cheap; the README's
#: command runs the full one.
STEPS = 60
ORDERS = ("zeroth", "first", "first_pulse", "first_ch8", "first_pulse_ch8")
#: Orders of Table 7.1 (the chapter 8 orders are Table 8.2's).
ORDERS_7 = tuple(o for o in ORDERS if o not in cmp_orders.CHAPTER_8_ORDERS)


@pytest.fixture(scope="session")
def real_compare(built_fmus, tmp_path_factory):
    for name in ("Vehicle", "Guidance", "OpenLoop"):
        built_fmus[name]  # fails the test with the build error if an FMU is missing
    build_dir = built_fmus["Vehicle"].parent
    out = tmp_path_factory.mktemp("compare")
    cr = cmp.compare(out, orders=ORDERS, steps_stage1=STEPS, steps_stage2=STEPS, build_dir=build_dir, jobs=2,
                     progress=lambda s: None)
    return cr, build_dir


@pytest.mark.slow
def test_every_row_of_table_7_1_is_its_runs_summary(real_compare):
    cr, _ = real_compare
    rows = _rows(cr.out_dir / "table_7_1.csv")
    rows8 = _rows(cr.out_dir / "table_8_2.csv")
    assert set(cr.methods) == set(ORDERS) | {"shooting"}
    for m in cr.methods:
        s = json.loads((cr.out_dir / "runs" / m / "summary.json").read_text())
        # at 60 steps per stage the first orders end ~0.003 deg off: outside the 0.001 deg verdict, a finished flight
        assert s["status"] in ("ok", "missed_target"), s["message"]
        if m in cmp_orders.CHAPTER_8_ORDERS:  # Table 8.2's new rows, not in Table 7.1
            assert tb.LABELS[m] not in rows
            row = rows8[tb.LABELS[tb.ORDER_TO_TABLE_8_2[m]]]
        else:
            row = rows[tb.LABELS[m]]
        assert float(row["t_f [s]"]) == s["final_time_s"]
        assert float(row["weight_f [lb]"]) == s["final_weight_lb"]
        assert float(row["gamma err [deg]"]) == s["terminal_error"]["gamma_deg"]
        assert float(row["h err [ft]"]) == s["terminal_error"]["h_ft"]
        assert s["steps"]["stage1"] == STEPS


@pytest.mark.slow
def test_single_run_equals_the_compare_row(real_compare, tmp_path):
    from orchestrator import cli

    cr, build_dir = real_compare
    out = tmp_path / "single"
    code = cli.main(["run", str(build_dir / "closed_loop.ssp"), "--out", str(out), "--set", "guidance.order=first",
                     "--steps-per-stage", str(STEPS), "--no-plot"])
    assert code in (0, 3)  # 3: missed target, the 0.001 deg verdict at 60 steps per stage (issue 15)
    s = json.loads((out / "summary.json").read_text())
    row = cr.methods["first"]
    assert (s["final_time_s"], s["final_weight_lb"]) == (row.t_f_s, row.weight_f_lb)
    assert s["terminal_error"]["gamma_deg"] == row.gamma_err_deg


@pytest.mark.slow
def test_every_figure_is_written_and_not_empty(real_compare):
    cr, _ = real_compare
    numbers = [f.number for f in cr.figures]
    assert numbers == ["7.4", "7.5", "7.6", "7.7", "7.8", "7.9", "7.10", "7.11", "8.4", "8.5", "8.6", "8.2", "8.3"]
    for f in cr.figures:
        assert f.path.is_file() and f.path.read_bytes()[:4] == b"\x89PNG" and f.path.stat().st_size > 5000
    closed = {f.number: f for f in cr.figures}
    assert len(closed["7.4"].curves) == len(ORDERS_7) + 1  # every method of chapter 7 overlaid
    assert set(closed["8.4"].curves) == {"new first (closed loop)", "new pulse (closed loop)",
                                         "HJB first (closed loop)", "HJB pulse (closed loop)", tb.LABELS["shooting"]}


@pytest.mark.slow
def test_report_and_summary_carry_the_tables(real_compare):
    cr, _ = real_compare
    report = (cr.out_dir / "report.md").read_text()
    summary = json.loads((cr.out_dir / "summary.json").read_text())
    for name, t in cr.tables.items():
        assert t.to_markdown() in report
        assert (cr.out_dir / f"{name}.csv").read_text() == t.to_csv()
        assert len(summary["tables"][name]["rows"]) == len(t.rows)
    for m, r in cr.methods.items():
        assert summary["methods"][m]["weight_f_lb"] == r.weight_f_lb


@pytest.mark.slow
def test_table_8_1_shooting_row_report_errata_4(real_compare):
    # Report Table 8.1 shooting: P_V -1.2752, P_gamma -139.48 at 35 s; -0.8151, -860.63 at 153.54 s.
    cr, _ = real_compare
    by = {(m.method, round(m.t0_s, 2)): m for m in cr.multipliers}
    s35, sst = by[("shooting", 35.0)], by[("shooting", 153.54)]
    assert s35.P_V == pytest.approx(-1.2752, rel=2e-3)
    assert s35.P_gamma == pytest.approx(-139.48, rel=2e-3)
    assert sst.P_V == pytest.approx(-0.8151, rel=2e-3)
    assert sst.P_gamma == pytest.approx(-860.63, rel=2e-3)


@pytest.mark.slow
@pytest.mark.parametrize("new, hjb", [("first_ch8", "first"), ("first_pulse_ch8", "first_pulse")])
def test_table_8_2_new_rows_through_the_fmus_equal_the_hjb_rows(real_compare, new, hjb):
    """Table 8.2 (report: new - HJB = +2 lb, 0.00 s): the chapter 8 orders run through the Guidance FMU
    give the closed loop of the chapter 5 orders (multipliers agree to 8-9 digits: within 1e-3 lb and
    1e-3 lb / 4,047 lb/s in time; here with 60 steps per stage), and their rows are their summaries."""
    cr, _ = real_compare
    rows = _rows(cr.out_dir / "table_8_2.csv")
    a, b = cr.methods[new], cr.methods[hjb]
    assert a.weight_f_lb == pytest.approx(b.weight_f_lb, abs=1e-3)
    assert a.t_f_s == pytest.approx(b.t_f_s, abs=1e-3 / 4047.28)
    row = rows[tb.LABELS[tb.ORDER_TO_TABLE_8_2[new]]]
    s = json.loads((cr.out_dir / "runs" / new / "summary.json").read_text())
    assert float(row["weight_f [lb]"]) == s["final_weight_lb"] and float(row["t_f [s]"]) == s["final_time_s"]
    assert float(row["compute time [s]"]) == a.compute_time_s > b.compute_time_s  # section 8.7: ch. 8 took longer
    assert row["status"] == "ok"
