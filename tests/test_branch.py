"""What-if branches from a saved FMU state (orchestrator/master/branch.py; issue 11, report chapter 9).

References: a straight run of the same scenario (a branch that changes nothing
must equal it to the last bit, rows and terminal values), and a straight run
with a scenario event at the branch time (a branch that retargets must equal
it to the last bit), both flown without any FMU state.
"""
from __future__ import annotations

from dataclasses import replace

import pytest

from orchestrator import master
from orchestrator.master.branch import run_branches
from orchestrator.master.settings import Event
from tests.conftest_master import csv_rows_without_wall_times

STEPS = 60  # per stage: a short schedule keeps the test fast; the branch logic does not depend on it
T_BRANCH_S = 200.0


@pytest.fixture(scope="module")
def scenario(built_fmus, packed_scenarios, tmp_path_factory):
    work = tmp_path_factory.mktemp("branch_work")
    sc = master.load_scenario(built_fmus["Vehicle"].parent / "closed_loop.ssp", work)
    return sc, replace(sc.settings, steps_stage1=STEPS, steps_stage2=STEPS)


@pytest.fixture(scope="module")
def straight(scenario, tmp_path_factory):
    """The straight run of the scenario (no change): the reference of every branch without one; (result, CSV)."""
    sc, settings = scenario
    out = tmp_path_factory.mktemp("branch_straight")
    r = master.run_gauss_seidel(sc.structure, sc.model_descriptions, out, settings=settings, plot=False)
    return r, out / "trajectory.csv"


def _event_run(scenario, out, component, variable, value):
    """A straight run with a scenario event setting ``component.variable`` = ``value`` at the branch time;
    (result, CSV)."""
    sc, settings = scenario
    event = replace(settings, events=(Event(T_BRANCH_S, component, variable, value),))
    return (master.run_gauss_seidel(sc.structure, sc.model_descriptions, out, settings=event, plot=False),
            out / "trajectory.csv")




def test_branches_equal_straight_runs_with_and_without_the_change(scenario, straight, tmp_path):
    sc, settings = scenario
    branches = [{"guidance": {"h_f_ft": 486080.0}}, {"guidance": {"h_f_ft": 496080.0}},
                {"guidance": {"h_f_ft": 3.0e6}}]  # unreachable: the branch's verdict must say so
    res = run_branches(sc.structure, sc.model_descriptions, tmp_path / "br", branch_at_s=T_BRANCH_S,
                       branches=branches, settings=settings)
    assert [r.status for r in res] == ["ok", "ok", "missed_target"]
    assert res[2].verdict["met"] is False and "h_ft" in res[2].verdict["missed"]
    retarget = _event_run(scenario, tmp_path / "event", "guidance", "h_f_ft", 496080.0)
    for r, (ref, ref_csv), name in ((res[0], straight, "straight"), (res[1], retarget, "event")):
        assert (r.final_time_s, r.final_weight_lb, r.terminal_error) == \
            (ref.final_time_s, ref.final_weight_lb, ref.terminal_error), name
        assert (r.status, r.verdict) == (ref.status, ref.verdict), name  # judged as a straight run is
        rows, ref_rows = csv_rows_without_wall_times(tmp_path / "br" / f"branch_{res.index(r)}" / "trajectory.csv"), \
            csv_rows_without_wall_times(ref_csv)
        assert rows[0] == ref_rows[0]  # same columns
        tail = ref_rows[-(len(rows) - 1):]
        assert rows[1:] == tail, name  # every row from the branch point on, bit for bit
        assert float(rows[1][0]) >= T_BRANCH_S - 1e-9
    assert abs(res[1].terminal_error["h_ft"]) < 100.0  # against the new target, read back from the guidance
    prefix = csv_rows_without_wall_times(tmp_path / "br" / "prefix" / "trajectory.csv")
    assert float(prefix[-1][0]) == float(csv_rows_without_wall_times(tmp_path / "br" / "branch_0" / "trajectory.csv")[1][0])


def test_a_branch_on_a_fixed_parameter_is_refused_before_flying(scenario, tmp_path):
    sc, settings = scenario
    with pytest.raises(master.MasterError, match=r"vehicle\.isp_s is a fixed parameter; a branch can set only"):
        run_branches(sc.structure, sc.model_descriptions, tmp_path / "br", branch_at_s=T_BRANCH_S,
                     branches=[{"vehicle": {"isp_s": 425.0}}], settings=settings)
    assert not (tmp_path / "br").exists()


def test_engine_what_if_branch_equals_the_run_with_the_same_event_and_isp_scale_one_the_straight_run(scenario,
                                                                                                    straight, tmp_path):
    """vehicle.isp_scale (a tunable plant parameter; fmus/vehicle/model.with_isp_scale): the 1 % I_sp loss at
    200 s equals a straight run with a scenario event setting it at 200 s, to the last bit; 1.0 equals the
    straight run; the guidance (nominal model) adapts by feedback and the vehicle ends lighter."""
    sc, settings = scenario
    res = run_branches(sc.structure, sc.model_descriptions, tmp_path / "br", branch_at_s=T_BRANCH_S,
                       branches=[{"vehicle": {"isp_scale": 1.0}}, {"vehicle": {"isp_scale": 0.99}}],
                       settings=settings)
    degraded = _event_run(scenario, tmp_path / "event", "vehicle", "isp_scale", 0.99)
    for r, (ref, ref_csv), name in ((res[0], straight, "straight"), (res[1], degraded, "event")):
        assert (r.status, r.final_time_s, r.final_weight_lb, r.terminal_error, r.verdict) == \
            (ref.status, ref.final_time_s, ref.final_weight_lb, ref.terminal_error, ref.verdict), name
        rows = csv_rows_without_wall_times(tmp_path / "br" / f"branch_{res.index(r)}" / "trajectory.csv")
        assert rows[1:] == csv_rows_without_wall_times(ref_csv)[-(len(rows) - 1):], name
    assert res[1].status == "ok"
    # 1 % less thrust after 200 s at the same mass flow: a later cut-off, and a vehicle lighter by exactly the
    # propellant that the unchanged stage-2 flow (3 x 580,110 lbf / 430 s = 4,047.28 lb/s) burns meanwhile.
    from fmus.vehicle.model import VehicleData

    dt_s = res[1].final_time_s - straight[0].final_time_s
    assert 0.3 < dt_s < 2.0
    assert straight[0].final_weight_lb - res[1].final_weight_lb == pytest.approx(
        dt_s * VehicleData().weight_flow_lb_s(2), rel=1e-8)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_do_step_says_no_earlier_state_until_a_state_is_taken(request, tmp_path, version):
    """FMI 2.0 / 3.0 doStep's noSetFMUStatePriorToCurrentPoint: true on a straight run (the FMU may
    forget the past), false once the master holds an FMU state it may set again (branches, prefixes),
    true again after a reset. Observed on the FMI call itself (the argument fmpy's function receives)."""
    from fmpy import read_model_description

    from orchestrator.master.instance import FmuComponent

    fmu = request.getfixturevalue("built_fmus" if version == "2.0" else "built_fmus3")["Vehicle"]
    comp = FmuComponent("vehicle", fmu, read_model_description(str(fmu)), tmp_path, {})
    seen = []
    name = "_raw_do_step" if version == "2.0" else "_raw_do_step3"
    raw = getattr(comp, name)
    assert raw is not None  # fmpy's function table: the fast path is the one exercised

    def spy(component, t, dt, no_set_prior, *rest):
        seen.append(bool(no_set_prior if version == "2.0" else no_set_prior.value))
        return raw(component, t, dt, no_set_prior, *rest)

    setattr(comp, name, spy)
    try:
        comp.setup_experiment(35.0)
        comp.enter_initialization()
        comp.exit_initialization()
        comp.do_step(35.0, 0.5)
        state = comp.get_state()
        comp.do_step(35.5, 0.5)
        comp.set_state(state)
        comp.do_step(35.5, 0.5)
        comp.free_state(state)
        comp.reset()
        comp.setup_experiment(35.0)
        comp.enter_initialization()
        comp.exit_initialization()
        comp.do_step(35.0, 0.5)
    finally:
        comp.free()
    assert seen == [True, False, False, True]
