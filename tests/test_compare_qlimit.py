"""The dynamic-pressure-limit comparison (orchestrator/comparison/qlimit.py, ``compare --q-max``) and
the summary's q fields (orchestrator/master/result.py).

References: the plant's own q_lbf_ft2 column of the run's CSV (the summary's peak must be its maximum,
at its time); the parameter set on the plant (the summary's limit); the run summaries behind every
table row; the in-process q-limited optimum (fmus.openloop.constrained, itself checked against the
direct method in tests/test_constrained.py) for the constrained optimum played back through the
OpenLoop and Vehicle FMUs, and a DOP853 re-flight of its alpha(t) on the full equations of motion.
"""
from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from orchestrator.comparison import pipeline as cmp
from orchestrator.comparison import qlimit as ql
from orchestrator.comparison import rundata
from orchestrator.comparison.runs import REPO_ROOT, run_scenario
from orchestrator.master import RunResult
from orchestrator.master.recorder import CsvRecorder, read_csv, write_summary

Q_MAX = 750.0
SSP = REPO_ROOT / "ssp"


def _fake_run(run_dir: Path, t_f: float, w_f: float, q_peak: float, t_peak: float, err=(0.5, 0.0, 1e-4),
              q_limit=Q_MAX, controller="guidance") -> Path:
    t = np.linspace(35.0, t_f, 41)
    q = q_peak * np.exp(-((t - t_peak) / 30.0) ** 2)
    with CsvRecorder(run_dir / "trajectory.csv", ["vehicle.q_lbf_ft2 [lbf/ft2]", f"{controller}.alpha_deg [deg]"]) as r:
        for tk, qk in zip(t, q):
            r.record(tk, [qk, 1.0])
    k = int(np.argmax(q))
    res = RunResult(status="ok", message="engine cut-off", final_time_s=t_f, final_weight_lb=w_f,
                    terminal_error={"h_ft": err[0], "V_ft_s": err[1], "gamma_deg": err[2]},
                    max_q_lbf_ft2=float(q[k]), max_q_time_s=float(t[k]), q_limit_lbf_ft2=q_limit)
    write_summary(run_dir / "summary.json", res.summary())
    return run_dir


def _rows(path: Path) -> dict:
    return {r["method"]: r for r in csv.DictReader(io.StringIO(path.read_text()))}


def test_qlimit_table_rows_equal_their_runs_summaries(tmp_path):
    cr = cmp.CompareResult(tmp_path, q_max_lbf_ft2=Q_MAX)
    cases = {"zeroth": (371.1, 324327.0, 727.0, 76.0), "first": (370.0, 328799.0, 729.0, 71.7),
             "first_pulse": (369.9, 329427.0, 738.0, 70.5), ql.CONSTRAINED: (369.75, 329944.0, 750.0, 67.9)}
    for key, (tf, w, qp, tq) in cases.items():
        d = _fake_run(tmp_path / "runs" / "qmax" / key, tf, w, qp, tq,
                      controller="openloop" if key == ql.CONSTRAINED else "guidance")
        cr.qlimit_runs[key] = rundata.load_run(d, ql.PREFIX + key)
    d = _fake_run(tmp_path / "runs" / "shooting", 369.58, 330645.0, 866.7, 70.6, q_limit=None, controller="openloop")
    cr.runs["shooting"] = rundata.load_run(d, "shooting")
    cr.methods["shooting"] = rundata.method_result(cr.runs["shooting"], 1.0)
    cmp.write_outputs(cr, progress=lambda s: None)
    rows = _rows(tmp_path / "table_qlimit.csv")
    ref = cr.qlimit_runs[ql.CONSTRAINED].summary["final_weight_lb"]
    runs = dict(cr.qlimit_runs, shooting=cr.runs["shooting"])
    assert list(rows) == [ql.LABELS[k] for k in ql.ROWS]
    for key, run in runs.items():
        s, row = run.summary, rows[ql.LABELS[key]]
        assert float(row["t_f [s]"]) == s["final_time_s"]
        assert float(row["weight_f [lb]"]) == s["final_weight_lb"]
        assert float(row["peak q [lbf/ft2]"]) == s["max_q_lbf_ft2"]
        assert float(row["t of peak q [s]"]) == s["max_q_time_s"]
        assert float(row["h err [ft]"]) == s["terminal_error"]["h_ft"]
        assert float(row["gamma err [deg]"]) == s["terminal_error"]["gamma_deg"]
        assert float(row["gap to constrained optimum [lb]"]) == s["final_weight_lb"] - ref
    assert float(rows["constrained shooting"]["gap to constrained optimum [lb]"]) == 0.0
    fig = next(f for f in cr.figures if f.number == "q-limit")
    assert fig.path.stat().st_size > 2000 and len(fig.curves) == 6  # five runs and the limit
    report = (tmp_path / "report.md").read_text()
    assert cr.tables["table_qlimit"].to_markdown() in report and f"]({fig.path.name})" in report
    assert json.loads(json.dumps(cr.summary()))["q_max_lbf_ft2"] == Q_MAX


def test_specs_set_the_limit_on_the_guidance_the_command_and_the_plant(tmp_path):
    specs, notes = ql.qlimit_specs(600.0, {"closed_loop_qmax": tmp_path / "c.ssp", "open_loop_qmax": tmp_path / "o.ssp"},
                                   tmp_path)
    assert not notes
    by = {s.method: s for s in specs}
    assert set(by) == {ql.PREFIX + o for o in ql.QLIMIT_ORDERS} | {ql.PREFIX + ql.CONSTRAINED}
    assert by["qmax_first_pulse"].overrides == {"guidance": {"order": "first_pulse", "q_max_lbf_ft2": 600.0},
                                                "vehicle": {"q_max_lbf_ft2": 600.0}}
    assert by["qmax_constrained_shooting"].overrides["openloop"] == {"q_max_lbf_ft2": 600.0}
    with pytest.raises(ValueError, match="q_max_lbf_ft2"):
        ql.qlimit_specs(0.0, {}, tmp_path)


def test_cli_rejects_a_non_positive_q_max_with_exit_code_2(capsys):
    from orchestrator import cli

    assert cli.main(["compare", "--q-max", "-5", "--out", "unused"]) == 2
    assert "--q-max" in capsys.readouterr().err


def _plant_q(out: Path) -> tuple[np.ndarray, np.ndarray]:
    header, data = read_csv(out / "trajectory.csv")
    return data[:, 0], data[:, header.index("vehicle.q_lbf_ft2 [lbf/ft2]")]


def test_summary_peak_q_is_the_plants_column_and_the_limit_its_parameter(built_fmus, tmp_path):
    build_dir = built_fmus["Vehicle"].parent
    built_fmus["Guidance"]
    s = run_scenario(SSP / "closed_loop.ssd", tmp_path / "a", steps_stage1=60, steps_stage2=60, fmu_dirs=(build_dir,))
    t, q = _plant_q(tmp_path / "a")
    assert s["status"] == "ok"
    assert s["max_q_lbf_ft2"] == float(np.max(q)) and s["max_q_time_s"] == float(t[np.argmax(q)])
    assert s["q_limit_lbf_ft2"] is None  # no limit in closed_loop.ssd (vehicle q_max_lbf_ft2 = 0)
    # A limit set on the plant only (reporting parameter): the summary reports it; the guidance is unconstrained,
    # so the flight is the same to the last digit.
    s2 = run_scenario(SSP / "closed_loop.ssd", tmp_path / "b", steps_stage1=60, steps_stage2=60,
                      fmu_dirs=(build_dir,), overrides={"vehicle": {"q_max_lbf_ft2": 900.0}})
    assert s2["q_limit_lbf_ft2"] == 900.0
    assert (s2["final_weight_lb"], s2["max_q_lbf_ft2"]) == (s["final_weight_lb"], s["max_q_lbf_ft2"])


def test_constrained_optimum_played_back_through_the_fmus_and_re_flown(built_fmus, tmp_path, tmp_path_factory, touch,
                                                                        unconstrained):
    """The q-limited optimum, solved inside the OpenLoop FMU and flown by the Vehicle FMU (400 steps/stage)."""
    build_dir = built_fmus["Vehicle"].parent
    built_fmus["OpenLoop"]
    cache = tmp_path_factory.getbasetemp() / "openloop_cache"  # the session's (conftest ``unconstrained``)
    s = run_scenario(SSP / "open_loop_qmax.ssd", tmp_path / "ol", fmu_dirs=(build_dir,),
                     overrides={"openloop": {"cache_dir": str(cache)}})
    assert s["status"] == "ok", s["message"]
    assert s["q_limit_lbf_ft2"] == Q_MAX
    # Measured: t_f 369.75126 s (optimum 369.75160), 329,945.3 lb (+1.4 lb), peak q 750.007 at 67.89 s,
    # dh -22.1 ft, dgamma -3.2e-4 deg; the altitude error is the hold of the step-mean alpha (second order:
    # 1600 steps per stage give -1.4 ft).
    assert s["final_time_s"] == pytest.approx(touch.t_f_s, abs=1e-2)
    assert s["final_weight_lb"] == pytest.approx(touch.weight_f_lb, abs=5.0)
    assert s["max_q_lbf_ft2"] <= Q_MAX * 1.0001
    assert s["max_q_lbf_ft2"] >= Q_MAX * 0.995  # it does use the limit
    assert s["max_q_time_s"] == pytest.approx(touch.t1_s, abs=0.5)
    assert abs(s["terminal_error"]["h_ft"]) < 50.0 and abs(s["terminal_error"]["gamma_deg"]) < 1e-3
    # Re-fly the played-back alpha(t) on the full equations (DOP853, not the plant's RK4) from the initial state.
    from fmus.vehicle import model

    pb = touch.playback()
    P = touch.problem
    assert pb.weight_f_lb == touch.weight_f_lb and pb.t_f_s == touch.t_f_s
    y = np.asarray(P.y0, float)
    for seg in P.segments():
        a, b = seg.t_start_s, min(seg.t_end_s, touch.t_f_s)
        edges = sorted({a, b} | ({touch.t1_s} if a < touch.t1_s < b else set()))
        for lo, hi in zip(edges[:-1], edges[1:]):
            def f(t, x, seg=seg, lo=lo, hi=hi):
                d = model.equations_of_motion(x[0], x[1], x[2], seg.mass_slug(t),
                                              float(pb.alpha(min(max(t, lo + 1e-9), hi - 1e-9))), seg.n_engines, P.data)
                return [d[0], d[1], d[2]]
            y = solve_ivp(f, (lo, hi), y, method="DOP853", rtol=1e-11, atol=[1e-6, 1e-7, 1e-11]).y[:, -1]
        if b >= touch.t_f_s:
            break
    assert abs(y[0] - P.h_f_ft) < 0.5
    assert abs(y[1] - P.V_f_ft_s) < 0.01
    assert abs(math.degrees(y[2] - P.gamma_f_rad)) < 1e-5


@pytest.mark.parametrize("params, expected", [
    (dict(q_max_lbf_ft2=-1.0), "q_max_lbf_ft2 = -1.0"),
    (dict(q_max_lbf_ft2=750.0, model_3d=True), "2-D only"),
])
def test_openloop_refuses_a_bad_limit_before_solving(built_fmus, fmu_instance, params, expected):
    from fmpy.fmi1 import FMICallException

    ol = fmu_instance(built_fmus["OpenLoop"], "ol_q")
    ol.initialize(35.0, params)
    assert ol.get("status") == 2
    errors = [m[2] for m in ol.messages if m[0] >= 3]
    assert errors and expected in errors[0]
    with pytest.raises(FMICallException):
        ol.do_step(35.0, 0.3)
