"""The Gauss-Seidel master and the Jacobi master (orchestrator/master/run.py) and their schedules (orchestrator/master/schedules.py).

Plant: the real Vehicle FMU. Controller: the test-only Command FMU
(tests/fmus/command_fmu.py): constant alpha, fixed t_f_pred_s, failures on
demand, and outputs echoing what it received at each doStep. References:
the report's staging time (153.54 s, chapter 7 / ERRATA 7), the step sizes
the DESIGN.md rule gives in closed form, the echoed inputs (Gauss-Seidel
order), math.radians (unit conversion), the closed-form mass of
fmus.vehicle.model.mass_slug (final weight), hashlib (FMU hashes).
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from orchestrator import master, ssp
from orchestrator.master import recorder
from tests.conftest_master import command_ssd, make_scenario, test_fmus  # noqa: F401 (fixture)
from fmus.vehicle import model

#: Staging time of the report (chapter 7: "The time-to-stage was fixed at 153.54 seconds").
T_STAGE_REPORT_S = 153.54
#: Constant alpha of the test controller (keeps the vehicle flying to cut-off), deg.
ALPHA_DEG = 5.0
#: A fixed prediction earlier than the cut-off with ALPHA_DEG (checked in the test): forces extra steps.
TF_EARLY_S = 366.0


def _fmus(built_fmus, test_fmus):  # noqa: F811
    return {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}


def run_command(tmp: Path, fmus, *, settings_changes=None, jacobi=False, **ssd_kw):
    ssd = make_scenario(tmp / "scenario", fmus, command_ssd(**ssd_kw))
    structure, mds = ssp.read_scenario(ssd, tmp / "work")
    settings = replace(master.settings_of(structure, mds), **(settings_changes or {}))
    out = tmp / "out"
    if jacobi:
        r = master.run_jacobi(structure, mds, out, settings=settings, plot=False)
    else:
        r = master.run_gauss_seidel(structure, mds, out, settings=settings, plot=False)
    header, data = recorder.read_csv(out / "trajectory.csv")
    col = {h.split(" [")[0]: i for i, h in enumerate(header)}
    return r, header, data, col, structure


@pytest.fixture(scope="module")
def baseline(built_fmus, test_fmus, tmp_path_factory):  # noqa: F811
    """One 800-step run: constant alpha, fixed t_f_pred before the cut-off (so extra steps follow)."""
    tmp = tmp_path_factory.mktemp("baseline")
    return run_command(tmp, _fmus(built_fmus, test_fmus),
                       command_params={"alpha_command_deg": ALPHA_DEG, "t_f_pred_command_s": TF_EARLY_S})


def test_stage1_steps_land_on_report_staging_time(baseline):
    r, header, data, col, _ = baseline
    t = data[:, 0]
    assert model.VehicleData().t_stage_s == T_STAGE_REPORT_S
    assert r.staging_time_s == T_STAGE_REPORT_S  # read from the plant's t_stage_s parameter
    assert r.steps["stage1"] == 400
    assert t[400] == T_STAGE_REPORT_S  # exactly, not within a rounding of sums
    dt1 = np.diff(t[:401])
    np.testing.assert_allclose(dt1, (T_STAGE_REPORT_S - 35.0) / 400, rtol=0, atol=1e-12)
    # The plant's own clock and stage agree: staged at the end of step 400, not before.
    np.testing.assert_allclose(data[:401, col["vehicle.time_s"]], t[:401], rtol=0, atol=1e-9)
    stage = data[:, col["vehicle.stage"]]
    assert np.all(stage[:400] == 1) and np.all(stage[400:] == 2)


def test_stage2_steps_rederived_from_fixed_t_f_pred_end_on_it(baseline):
    r, header, data, col, _ = baseline
    t = data[:, 0]
    assert r.steps["stage2"] == 400
    # Precondition of this test: the engine still burned at the predicted time.
    assert data[800, col["vehicle.burning"]] == 1.0, "cut-off before TF_EARLY_S: choose an earlier one"
    # dt_k = (t_f - t_k)/(steps left) with a constant t_f is a constant (t_f - t_stage)/400.
    np.testing.assert_allclose(np.diff(t[400:801]), (TF_EARLY_S - T_STAGE_REPORT_S) / 400, rtol=0, atol=1e-9)
    assert t[800] == pytest.approx(TF_EARLY_S, abs=1e-9)
    # Then the last step size is kept until the cut-off, and the run ends at the first point after it.
    assert r.steps["extra"] >= 1
    np.testing.assert_allclose(np.diff(t[800:]), (TF_EARLY_S - T_STAGE_REPORT_S) / 400, rtol=0, atol=1e-9)
    assert data[-1, col["vehicle.burning"]] == 0.0 and np.all(data[:-1, col["vehicle.burning"]] == 1.0)
    assert any("extra step" in n for n in r.notes)
    assert r.status == "ok"


def test_csv_rows_equal_communication_points(baseline):
    r, header, data, col, _ = baseline
    assert data.shape[0] == r.rows == 1 + r.steps["stage1"] + r.steps["stage2"] + r.steps["extra"]
    assert np.all(np.diff(data[:, 0]) > 0)
    # Every output of every FMU is a column, named component.variable [unit].
    assert "vehicle.h_ft [ft]" in header and "command.alpha_deg [deg]" in header
    assert "vehicle.burning [1]" in header and "command.steps_done [1]" in header
    assert data[-1, col["command.steps_done"]] == data.shape[0] - 1


def test_gauss_seidel_controller_sees_plant_state_at_t_k(baseline):
    """Step k: the controller's doStep(t_k) gets the plant outputs of t_k (no one-step delay)."""
    r, header, data, col, _ = baseline
    t = data[:, 0]
    np.testing.assert_array_equal(data[1:, col["command.seen_time_s"]], t[:-1])
    np.testing.assert_array_equal(data[1:, col["command.seen_V_ft_s"]], data[:-1, col["vehicle.V_ft_s"]])
    # Connection vehicle.gamma_deg [deg] -> command.gamma_rad [rad]: converted with the SSD units.
    np.testing.assert_allclose(data[1:, col["command.seen_gamma_rad"]],
                               np.radians(data[:-1, col["vehicle.gamma_deg"]]), rtol=1e-14, atol=0)


def test_final_weight_at_cutoff_matches_closed_form_mass(baseline):
    """Final weight = w0 - flow1 (t_s - t0) - drop - flow2 (t_c - t_s) (Table 3.1, ERRATA 2, 7)."""
    r = baseline[0]
    data = model.VehicleData()
    m0 = model.mass_from_weight_slug(3021107.44, data)
    w_ref = float(model.weight_lb(model.mass_slug(r.final_time_s, 35.0, m0, data), data))
    assert r.final_weight_lb == pytest.approx(w_ref, abs=0.01)
    # ERRATA 2: 1,205,010 lb right after staging, then 4,047.28 lb/s (ERRATA 7).
    assert r.final_weight_lb == pytest.approx(1205010.0 - 4047.28 * (r.final_time_s - 153.54), abs=50.0)


def test_terminal_error_measured_at_cutoff_against_controller_targets(baseline):
    r, header, data, col, _ = baseline
    assert r.terminal_state_source == "plant cut-off-state outputs"
    assert r.targets == {"h_ft": 486080.0, "V_ft_s": 25770.0, "gamma_deg": 0.0}  # targets.ssv (chapter 7)
    # Cut-off on velocity (DESIGN.md): V at the cut-off is the target; the end of the step is not.
    assert r.terminal_error["V_ft_s"] == pytest.approx(0.0, abs=1e-6)
    assert data[-1, col["vehicle.V_ft_s"]] != pytest.approx(25770.0, abs=1e-3)
    assert data[-2, 0] < r.final_time_s <= data[-1, 0]
    assert r.final_time_s == data[-1, col["vehicle.cutoff_time_out_s"]]


def test_summary_json_provenance(baseline):
    r = baseline[0]
    s = json.loads(Path(r.files["summary"]).read_text())
    for key in ("status", "message", "final_time_s", "final_weight_lb", "terminal_error", "steps",
                "wall_time_s", "guidance_time_s", "scenario", "fmus", "versions"):
        assert key in s
    assert set(s["terminal_error"]) == {"h_ft", "V_ft_s", "gamma_deg"}
    for comp, info in s["fmus"].items():
        path = r.scenario and Path(info["file"])
        assert info["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert {"python", "numpy", "scipy", "fmpy", "pythonfmu"} <= set(s["versions"])
    assert s["scenario"]["parameters_applied"]["vehicle"]["h0_ft"] == 9406.0  # ERRATA 1
    assert 0.0 < s["guidance_time_s"] < s["wall_time_s"]


def test_cutoff_before_planned_steps_ends_the_run(built_fmus, test_fmus, tmp_path):  # noqa: F811
    r, header, data, col, _ = run_command(tmp_path, _fmus(built_fmus, test_fmus),
                                          command_params={"alpha_command_deg": ALPHA_DEG,
                                                          "t_f_pred_command_s": 400.0})
    assert r.status == "ok"
    assert r.steps["stage2"] < 400 and r.steps["extra"] == 0
    assert data.shape[0] == 1 + r.steps["stage1"] + r.steps["stage2"]
    assert data[-1, col["vehicle.burning"]] == 0.0 and data[-2, col["vehicle.burning"]] == 1.0


@pytest.mark.parametrize("mode,kind", [("discard", "fmi2Discard"), ("exception", "fmi2Fatal"), ("nan", "nan")])
def test_controller_failing_at_step_n_leaves_n_rows_and_failed_summary(built_fmus, test_fmus, tmp_path,  # noqa: F811
                                                                       mode, kind):
    n = 37
    r, header, data, col, _ = run_command(tmp_path, _fmus(built_fmus, test_fmus),
                                          command_params={"alpha_command_deg": ALPHA_DEG, "fail_at_step": n,
                                                          "fail_mode": mode})
    assert r.status == "failed"
    assert data.shape[0] == n == r.rows  # t_0 .. t_{n-1}
    s = json.loads(Path(r.files["summary"]).read_text())
    assert s["status"] == "failed"
    f = s["failure"]
    assert f["component"] == "command" and f["kind"] == kind
    assert f["time_s"] == pytest.approx(data[-1, 0], abs=0)  # the step that starts at the last row failed
    if mode == "nan":
        assert f["variable"] == "alpha_deg"
    if mode == "discard":
        assert "injected failure at doStep 37" in f["message"]  # the FMU's own log line


def test_engine_still_burning_after_extra_steps_fails(built_fmus, test_fmus, tmp_path):  # noqa: F811
    r, header, data, col, _ = run_command(tmp_path, _fmus(built_fmus, test_fmus),
                                          command_params={"alpha_command_deg": ALPHA_DEG,
                                                          "t_f_pred_command_s": 300.0},
                                          settings_changes={"max_extra_steps": 3})
    assert r.status == "failed" and r.failure["kind"] == "no-cutoff"
    assert r.steps == {"stage1": 400, "stage2": 400, "extra": 3}
    assert data.shape[0] == 804 and np.all(data[:, col["vehicle.burning"]] == 1.0)


def test_start_time_differs_from_plant_t0_is_refused(built_fmus, test_fmus, tmp_path):  # noqa: F811
    r, header, data, col, _ = run_command(tmp_path, _fmus(built_fmus, test_fmus), start_time="40.0")
    assert r.status == "failed" and r.failure["kind"] in ("configuration", "initialization")
    assert "t0_s" in r.message and "40.0" in r.message
    assert data.shape[0] == 0 and len(header) > 1  # the CSV exists, with its header only


def test_start_in_stage2_uses_controller_prediction_from_initialization(built_fmus, test_fmus, tmp_path):  # noqa: F811
    """t0 after staging: no stage-1 steps; the first stage-2 step uses the prediction set at initialization."""
    data = model.VehicleData()
    w2 = 1205010.0 - 4047.28 * 10.0  # ERRATA 2 and 7: 10 s after staging
    r, header, d, col, _ = run_command(
        tmp_path, _fmus(built_fmus, test_fmus), start_time=repr(data.t_stage_s + 10.0),
        vehicle_params={"t0_s": data.t_stage_s + 10.0, "weight0_lb": w2, "h0_ft": 200000.0,
                        "V0_ft_s": 9000.0, "gamma0_deg": 15.0},
        command_params={"alpha_command_deg": 0.0, "t_f_pred_command_s": 200.0},
        settings_changes={"steps_stage2": 50, "max_extra_steps": 0})
    assert r.steps["stage1"] == 0 and r.steps["stage2"] == 50
    assert r.status == "failed" and r.failure["kind"] == "no-cutoff"  # still burning at 200 s: allowed 0 extra
    np.testing.assert_allclose(np.diff(d[:, 0]), (200.0 - data.t_stage_s - 10.0) / 50, rtol=0, atol=1e-9)


def test_jacobi_master_constant_steps_to_cutoff(built_fmus, test_fmus, tmp_path):  # noqa: F811
    r, header, data, col, _ = run_command(tmp_path, _fmus(built_fmus, test_fmus), jacobi=True,
                                          command_params={"alpha_command_deg": ALPHA_DEG})
    assert r.status == "ok" and r.master == "jacobi"
    t = data[:, 0]
    np.testing.assert_allclose(np.diff(t), 0.5, rtol=0, atol=1e-9)
    assert data[-1, col["vehicle.burning"]] == 0.0 and data[-2, col["vehicle.burning"]] == 1.0
    # Jacobi: the controller also got the outputs of the previous point.
    np.testing.assert_array_equal(data[1:, col["command.seen_V_ft_s"]], data[:-1, col["vehicle.V_ft_s"]])
    assert r.steps["stage1"] + r.steps["stage2"] == data.shape[0] - 1


# ----------------------------------------------------------------------
# The step rules as pure functions (DESIGN.md), for any times and step counts

from hypothesis import given, settings, strategies as st  # noqa: E402


@settings(max_examples=200, deadline=None)
@given(t0=st.floats(0.0, 150.0), span=st.floats(1e-3, 200.0), n=st.integers(1, 2000))
def test_stage1_times_equal_steps_last_exactly_on_staging(t0, span, n):
    ts = t0 + span
    times = master.stage1_times(t0, ts, n)
    assert len(times) == n and times[-1] == ts
    steps = np.diff([t0] + times)
    assert np.all(steps > 0)
    np.testing.assert_allclose(steps, span / n, rtol=1e-9, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(t=st.floats(100.0, 200.0), ahead=st.floats(1.0, 300.0), n=st.integers(1, 1000))
def test_stage2_rule_with_constant_prediction_sums_to_it(t, ahead, n):
    """dt_k = (t_f - t_k)/(steps left): n steps end on t_f (to rounding), all equal."""
    tf = t + ahead
    steps = []
    for j in range(n):
        dt = master.stage2_step(tf, t, n - j)
        steps.append(dt)
        t += dt
    assert t == pytest.approx(tf, rel=1e-12)
    np.testing.assert_allclose(steps, ahead / n, rtol=1e-9)
    assert master.stage1_times(200.0, 153.54, 400) == []  # t0 after staging: no stage 1


def test_jacobi_closed_loop_zeroth_reaches_target_less_precisely(built_fmus, tmp_path):
    """Plain 0.5 s Jacobi master (one-step delay) on the real closed loop: still on target.

    Against Table 7.1's zeroth-order row (371.50 s, -0.24 deg, 35 ft) with wider
    tolerances than the Gauss-Seidel master's (0.5 s, 0.1 deg, 30 ft).
    """
    from tests.conftest_master import REPO

    structure, mds = ssp.read_scenario(REPO / "ssp" / "closed_loop.ssd", tmp_path / "work",
                                       [Path(built_fmus["Guidance"]).parent])
    r = master.run_jacobi(structure, mds, tmp_path / "out", plot=False)
    assert r.status == "ok", r.message
    assert r.final_time_s == pytest.approx(371.50, abs=0.5)
    assert r.terminal_error["gamma_deg"] == pytest.approx(-0.24, abs=0.1)
    assert r.terminal_error["h_ft"] == pytest.approx(35.0, abs=30.0)
    assert r.terminal_error["V_ft_s"] == pytest.approx(0.0, abs=1e-6)
    header, data = recorder.read_csv(tmp_path / "out" / "trajectory.csv")
    np.testing.assert_allclose(np.diff(data[:, 0]), 0.5, rtol=0, atol=1e-9)
    print(f"\nJacobi 0.5 s zeroth: {r.final_time_s:.3f} s, {r.final_weight_lb:.0f} lb, "
          f"dgamma {r.terminal_error['gamma_deg']:.4f} deg, dh {r.terminal_error['h_ft']:.2f} ft")


def test_a_run_without_csv_gives_the_summary_of_one_with(built_fmus, test_fmus, tmp_path):  # noqa: F811
    """write_csv=False (a campaign's scratch run): the same outcome, rows and peak dynamic pressure as the
    run that writes its CSV -- whose peak is the CSV's column read back (numpy.max, first time of it) --
    and no CSV, no plot; a stale CSV in the folder is removed."""
    fmus = _fmus(built_fmus, test_fmus)
    ssd = make_scenario(tmp_path / "scenario", fmus,
                        command_ssd(command_params={"alpha_command_deg": ALPHA_DEG, "t_f_pred_command_s": TF_EARLY_S}))
    structure, mds = ssp.read_scenario(ssd, tmp_path / "work")
    with_csv = master.run_gauss_seidel(structure, mds, tmp_path / "a", plot=False)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "trajectory.csv").write_text("stale\n")
    without = master.run_gauss_seidel(structure, mds, tmp_path / "b", plot=True, write_csv=False)
    header, data = recorder.read_csv(tmp_path / "a" / "trajectory.csv")
    q = data[:, header.index("vehicle.q_lbf_ft2 [lbf/ft2]")]
    assert with_csv.status == "ok" and with_csv.max_q_lbf_ft2 == float(np.max(q)) > 0.0
    assert with_csv.max_q_time_s == float(data[np.argmax(q), 0])
    a, b = with_csv.summary(), without.summary()
    for key in ("status", "message", "final_time_s", "final_weight_lb", "terminal_error", "terminal_state", "steps",
                "rows", "max_q_lbf_ft2", "max_q_time_s", "verdict", "controller_status_counts"):
        assert b[key] == a[key], key
    assert a["rows"] == data.shape[0]
    assert "csv" not in b["files"] and "plot" not in b["files"]
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["summary.json"]
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["max_q_lbf_ft2"] == a["max_q_lbf_ft2"]
