"""The FMI 3.0 FMUs (pythonfmu3; fmus/*/*_fmu3.py over the same slaves as the FMI 2.0 ones).

References: the FMI 2.0 FMUs flown on the same schedule (Table 7.1 must be
identical to the last bit), the README's Table 7.1 (the master's numbers),
fmpy's validation, and the FMI 3.0 rules for initial values and FMU state.
"""
from __future__ import annotations

import pytest

from tests.fmi_driver import Fmu, fly_closed_loop
from orchestrator.ssp import SSP_DIR

SSD = SSP_DIR / "closed_loop.ssd"

#: README Table 7.1 (the master, 400 steps per stage): t_f s, weight lb, gamma err deg, h err ft.
TABLE_7_1 = {"zeroth": (371.54, 322720.0, -0.2218, 36.93), "first_pulse": (369.60, 330552.0, 0.00012, -0.010)}


@pytest.mark.parametrize("kind", ["Vehicle", "Guidance", "OpenLoop"])
def test_fmpy_validate_reports_no_problems_fmi3(kind, built_fmus3):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built_fmus3[kind])) == []
    md = read_model_description(str(built_fmus3[kind]))
    assert md.fmiVersion == "3.0" and md.coSimulation.canGetAndSetFMUstate  # fmpy's spelling
    assert md.coSimulation.canSerializeFMUstate
    assert "numpy and scipy" in md.description


def test_fmi3_declares_the_same_variables_as_fmi2(built_fmus, built_fmus3):
    """One table: same names, causalities, units and initial kinds (plus FMI 3.0's independent time)."""
    from fmpy import read_model_description

    for kind in ("Vehicle", "Guidance", "OpenLoop"):
        v2 = {v.name: (v.causality, v.unit, v.initial) for v in
              read_model_description(str(built_fmus[kind])).modelVariables}
        v3 = {v.name: (v.causality, v.unit, v.initial) for v in
              read_model_description(str(built_fmus3[kind])).modelVariables if v.name != "time"}
        assert v2 == v3, kind


@pytest.mark.parametrize("order", ["zeroth", "first_pulse"])
def test_table_7_1_identical_between_fmi2_and_fmi3(order, built_fmus, built_fmus3):
    """The closed loop with the master's schedule: FMI 3.0 equals FMI 2.0 to the last bit, and both are
    the README's Table 7.1 row."""
    r2 = fly_closed_loop(built_fmus["Vehicle"], built_fmus["Guidance"], order, SSD)
    r3 = fly_closed_loop(built_fmus3["Vehicle"], built_fmus3["Guidance"], order, SSD)
    assert r3 == r2
    t_f, w, dg, dh = TABLE_7_1[order]
    assert round(r2["t_f_s"], 2) == t_f and round(r2["weight_f_lb"]) == w
    assert r2["dgamma_deg"] == pytest.approx(dg, abs=6e-5) and r2["dh_ft"] == pytest.approx(dh, abs=6e-3)
    assert r2["dV_ft_s"] == 0.0


@pytest.mark.parametrize("kind, params, inputs", [
    ("Vehicle", {"t0_s": 40.0, "h0_ft": 10000.0, "V0_ft_s": 700.0}, {"alpha_deg": 2.0}),
    ("Guidance", {"order": "first_pulse", "h_f_ft": 496080.0}, {"h_ft": 10000.0, "V_ft_s": 700.0}),
])
def test_fmi3_values_in_initialization_mode_equal_those_after_it(kind, params, inputs, built_fmus3):
    inst = Fmu(built_fmus3[kind], f"init3_{kind}")
    try:
        inst.set(**params, **inputs)
        inst.fmu.enterInitializationMode(startTime=40.0)
        during = inst.outputs()
        inst.fmu.exitInitializationMode()
        assert inst.outputs() == during
        if kind == "Vehicle":
            assert during["h_ft"] == 10000.0 and during["time_s"] == 40.0
        else:
            assert during["status"] == 0 and during["t_f_pred_s"] > 300.0
    finally:
        inst.free()


@pytest.mark.parametrize("kind", ["Vehicle", "Guidance"])
def test_fmi3_state_get_step_set_step_again_is_bit_identical(kind, built_fmus3):
    """Get at t, step on, set back (in memory and through serialize/deserialize), step again: identical."""
    inst = Fmu(built_fmus3[kind], f"state3_{kind}")
    try:
        inst.initialize(35.0, {"order": "first_pulse"} if kind == "Guidance" else None)
        for k in range(3):
            inst.do_step(35.0 + 0.5 * k, 0.5)
        state = inst.get_state()
        blob = inst.fmu.serializeFMUState(state)
        ref = []
        for k in range(3, 6):
            inst.do_step(35.0 + 0.5 * k, 0.5)
            ref.append(inst.outputs())
        for restored in (state, inst.fmu.deserializeFMUState(blob)):
            inst.set_state(restored)
            again = []
            for k in range(3, 6):
                inst.do_step(35.0 + 0.5 * k, 0.5)
                again.append(inst.outputs())
            assert again == ref
        assert not [m for m in inst.messages if m[0] >= 2], inst.messages
    finally:
        inst.free()


def test_closed_loop_3d_identical_between_fmi2_and_fmi3(built_fmus, built_fmus3, tmp_path):
    """The 3-D option (issue 14) is in the one table: the FMI 3.0 FMUs fly ssp/closed_loop_3d.ssd (first
    pulse, 28.5 deg N into 28.5 deg over the rotating Earth) to the same bits as the FMI 2.0 ones (on a
    60-step-per-stage grid: the same code paths at a seventh of the cost), and at 400 steps per stage give
    the 3-D table's row (README: 361.010767 s, 365,320.5 lb)."""
    from orchestrator.comparison.runs import run_scenario

    ssd = SSP_DIR / "closed_loop_3d.ssd"
    first_pulse = {"guidance": {"order": "first_pulse"}}
    runs = {}
    for label, fmus in (("fmi2", built_fmus), ("fmi3", built_fmus3)):
        s = run_scenario(ssd, tmp_path / label, overrides=first_pulse, steps_stage1=60, steps_stage2=60,
                         fmu_dirs=(fmus["Vehicle"].parent,))
        assert s["status"] in ("ok", "missed_target"), (label, s["message"])  # the verdict's 0.001 deg on 60 steps
        runs[label] = (s["status"], s["final_time_s"], s["final_weight_lb"], s["terminal_error"])
    assert runs["fmi3"] == runs["fmi2"]
    s = run_scenario(ssd, tmp_path / "fmi3_400", overrides=first_pulse, fmu_dirs=(built_fmus3["Vehicle"].parent,))
    assert s["status"] == "ok", s["message"]
    t_f, w = s["final_time_s"], s["final_weight_lb"]
    assert round(t_f, 6) == 361.010767 and round(w, 1) == 365320.5
