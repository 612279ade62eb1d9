"""The built Guidance FMU driven by fmpy's FMU2Slave against GuidanceLaw in-process.

References: :class:`fmus.guidance.law.GuidanceLaw` called with the same states
at the same times (the FMU is a thin adapter, so the commands must be equal),
fmpy's validation, and the FMI error conventions of CONTRIBUTING.md.
"""
from __future__ import annotations

import math

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmus.guidance.bvp import Targets
from fmus.guidance.law import GuidanceLaw
from fmus.vehicle import integrate, model

DATA = model.VehicleData()


@pytest.fixture(scope="module")
def guidance_fmu(built_fmus):
    return built_fmus["Guidance"]


def _inputs(s: integrate.PlantState) -> dict:
    return dict(h_ft=s.h_ft, V_ft_s=s.V_ft_s, gamma_deg=math.degrees(s.gamma_rad),
                weight_lb=s.m_slug * DATA.g_s_ft_s2)


def test_fmu_alpha_equals_guidance_law_in_process(guidance_fmu, fmu_instance):
    """Closed loop through the FMU (plant in-process), 44 steps across staging; the same states fed to
    GuidanceLaw in-process (one update at initialization, one per step) give the same command."""
    inst = fmu_instance(guidance_fmu)
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                3021107.44 / DATA.g_s_ft_s2, DATA)
    inst.fmu.setupExperiment(startTime=35.0)
    inst.fmu.enterInitializationMode()
    inst.set(**_inputs(s))
    inst.fmu.exitInitializationMode()
    law = GuidanceLaw()
    inp = _inputs(s)  # the values the FMU received, converted back as the FMU does
    o = law.update(35.0, inp["h_ft"], inp["V_ft_s"], math.radians(inp["gamma_deg"]), inp["weight_lb"] / DATA.g_s_ft_s2)
    assert inst.get("alpha_deg") == pytest.approx(math.degrees(o.alpha_rad), abs=1e-12)
    assert inst.get("status") == 0
    grid = [35.0 + k * 3.0 for k in range(45)]  # 3-s steps to 167 s: staging at 153.54 s inside a step
    for t, t_next in zip(grid[:-1], grid[1:]):
        inp = _inputs(s)
        inst.set(**inp)
        inst.do_step(t, t_next - t)
        o = law.update(t, inp["h_ft"], inp["V_ft_s"], math.radians(inp["gamma_deg"]), inp["weight_lb"] / DATA.g_s_ft_s2)
        got = inst.get_many(["alpha_deg", "theta_p_deg", "lambda_V", "lambda_gamma", "lambda_h", "t_f_pred_s",
                             "weight_f_pred_lb", "status", "iterations"])
        assert got["alpha_deg"] == pytest.approx(math.degrees(o.alpha_rad), abs=1e-12), t
        assert got["theta_p_deg"] == pytest.approx(math.degrees(o.theta_p_rad), abs=1e-12)
        assert got["lambda_V"] == pytest.approx(o.lambda_V, rel=1e-12)
        assert got["lambda_gamma"] == pytest.approx(o.lambda_gamma, rel=1e-12)
        assert got["lambda_h"] == pytest.approx(o.lambda_h, rel=1e-12)
        assert got["t_f_pred_s"] == pytest.approx(o.t_f_pred_s, abs=1e-9)
        assert got["weight_f_pred_lb"] == pytest.approx(o.weight_f_pred_lb, abs=1e-6)
        assert got["status"] == o.status == 0 and got["iterations"] == o.iterations
        assert inst.get("update_time_s") > 0.0
        s = integrate.step(s, t_next - t, math.radians(got["alpha_deg"]), DATA).state
    assert s.stage == 2


def test_fmpy_validate_reports_no_problems(guidance_fmu):
    assert validate_fmu(str(guidance_fmu)) == []


def test_model_description_units_descriptions_and_no_feedthrough(guidance_fmu):
    md = read_model_description(str(guidance_fmu))
    v = {x.name: x for x in md.modelVariables}
    for x in md.modelVariables:
        assert x.description, x.name
        if x.type == "Real":
            assert x.unit, x.name
    expected = {"h_ft": "ft", "V_ft_s": "ft/s", "gamma_deg": "deg", "weight_lb": "lb", "alpha_deg": "deg",
                "theta_p_deg": "deg", "lambda_V": "s2/ft", "lambda_gamma": "s/rad", "lambda_h": "s/ft",
                "t_f_pred_s": "s", "weight_f_pred_lb": "lb", "update_time_s": "s", "h_f_ft": "ft",
                "V_f_ft_s": "ft/s", "gamma_f_deg": "deg", "freeze_time_to_go_s": "s"}
    for name, unit in expected.items():
        assert v[name].unit == unit, name
    assert {x.name for x in md.modelVariables if x.causality == "input"} == {
        "h_ft", "V_ft_s", "gamma_deg", "weight_lb", "latitude_deg", "longitude_deg", "heading_deg"}  # + 3-D option
    assert v["order"].type == "String" and v["order"].start == "zeroth"
    assert v["status"].type == "Integer" and "0 converged" in v["status"].description \
        and "1 fallback" in v["status"].description and "2 failed" in v["status"].description
    assert all(o.dependencies == [] for o in md.outputs)
    assert "thrust_vac_per_engine_lbf" in v and "t_stage_s" in v  # vehicle data (register_vehicle_parameters)


@pytest.mark.parametrize("name,value", [("V_ft_s", float("nan")), ("weight_lb", -1.0), ("h_ft", float("inf")),
                                        ("gamma_deg", 400.0)])
def test_bad_input_is_an_error_naming_the_variable(guidance_fmu, fmu_instance, name, value):
    inst = fmu_instance(guidance_fmu)
    inst.initialize(35.0)
    alpha0 = inst.get("alpha_deg")
    inst.set(**{name: value})
    with pytest.raises(FMICallException, match="discard"):
        inst.do_step(35.0, 0.3)
    errors = [m for st, _, m in inst.messages if st == 3]  # fmi2Error
    assert errors and name in errors[-1] and repr(value) in errors[-1]
    assert inst.get("alpha_deg") == alpha0  # outputs unchanged
    inst.set(h_ft=9406.0, V_ft_s=660.0, gamma_deg=58.0, weight_lb=3021107.44)
    inst.do_step(35.0, 0.3)  # time did not advance on the refused step
    assert inst.get("status") == 0


def test_invalid_order_parameter_fails_initialization_naming_it(guidance_fmu, fmu_instance):
    inst = fmu_instance(guidance_fmu)
    inst.initialize(35.0, {"order": "second"})
    errors = [m for st, _, m in inst.messages if st == 3]
    assert errors and "order" in errors[0] and "'second'" in errors[0] and "'zeroth'" in errors[0]
    with pytest.raises(FMICallException, match="discard"):
        inst.do_step(35.0, 0.3)


def test_the_fmu_keeps_its_own_time(guidance_fmu, fmu_instance):
    inst = fmu_instance(guidance_fmu)
    inst.initialize(35.0)
    with pytest.raises(FMICallException, match="discard"):
        inst.do_step(36.0, 0.3)
    assert "currentCommunicationPoint" in inst.messages[-1][2]
    inst.do_step(35.0, 0.3)
    inst.do_step(35.3, 0.3)


def test_freeze_and_targets_parameters_reach_the_law(guidance_fmu, fmu_instance):
    inst = fmu_instance(guidance_fmu)
    inst.initialize(35.0, {"h_f_ft": 450000.0, "freeze_time_to_go_s": 400.0})
    law = GuidanceLaw(targets=Targets(h_f_ft=450000.0), freeze_time_to_go_s=400.0)
    o = law.update(35.0, 9406.0, 660.0, math.radians(58.0), 3021107.44 / DATA.g_s_ft_s2)
    assert inst.get("t_f_pred_s") == pytest.approx(o.t_f_pred_s, abs=1e-9)
    inst.do_step(35.0, 0.3)
    assert inst.get("status") == 3  # frozen: time-to-go < 400 s


# ----------------------------------------------------------------------
# The guidance's tunable isp_scale (telling it of an engine what-if, chapter 9)

def _guidance(fmu_instance, guidance_fmu, name, s, **parameters):
    inst = fmu_instance(guidance_fmu, name)
    inst.fmu.setupExperiment(startTime=s.t_s)
    inst.set(order="first_pulse", **parameters)
    inst.fmu.enterInitializationMode()
    inst.set(**_inputs(s))
    inst.fmu.exitInitializationMode()
    return inst


GUIDANCE_OUT = ["alpha_deg", "theta_p_deg", "lambda_V", "lambda_gamma", "lambda_h", "t_f_pred_s", "weight_f_pred_lb",
                "status", "iterations"]


def test_isp_scale_equals_the_guidance_given_the_scaled_vehicle_data_parameters(guidance_fmu, fmu_instance):
    """Reference: the same FMU with the fixed vehicle-data parameters isp_s and thrust_vac_per_engine_lbf set to
    with_isp_scale's values; isp_scale = 0.99 from t0 gives the same commands to the last bit, and other
    commands than the nominal guidance (a 1 % I_sp loss costs about 7,300 lb of predicted final weight)."""
    scaled = model.with_isp_scale(DATA, 0.99)
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                3021107.44 / DATA.g_s_ft_s2, DATA)
    told = _guidance(fmu_instance, guidance_fmu, "told", s, isp_scale=0.99)
    given = _guidance(fmu_instance, guidance_fmu, "given", s, isp_s=scaled.isp_s,
                      thrust_vac_per_engine_lbf=scaled.thrust_vac_per_engine_lbf)
    nominal = _guidance(fmu_instance, guidance_fmu, "nominal", s)
    for k in range(4):
        t = 35.0 + 3.0 * k
        outs = []
        for inst in (told, given, nominal):
            inst.set(**_inputs(s))
            inst.do_step(t, 3.0)
            outs.append(inst.get_many(GUIDANCE_OUT))
        assert outs[0] == outs[1], t
        assert outs[0]["status"] == 0 and outs[0]["alpha_deg"] != outs[2]["alpha_deg"]
        assert outs[2]["weight_f_pred_lb"] - outs[0]["weight_f_pred_lb"] == pytest.approx(7300.0, abs=300.0)
        s = integrate.advance(s, 3.0, math.radians(outs[0]["alpha_deg"]), scaled)


def test_isp_scale_set_in_flight_reaches_the_law_from_the_next_update(guidance_fmu, fmu_instance):
    """Reference: GuidanceLaw in-process whose data become with_isp_scale(DATA, 0.99) before the update at 41 s;
    a NaN first is refused naming isp_scale and the range, with the outputs kept."""
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                3021107.44 / DATA.g_s_ft_s2, DATA)
    inst = _guidance(fmu_instance, guidance_fmu, "switch", s)
    law = GuidanceLaw("first_pulse")
    inp = _inputs(s)
    law.update(35.0, inp["h_ft"], inp["V_ft_s"], math.radians(inp["gamma_deg"]), inp["weight_lb"] / DATA.g_s_ft_s2)
    for k in range(4):
        t = 35.0 + 3.0 * k
        inp = _inputs(s)
        inst.set(**inp)
        if t == 41.0:
            before = inst.get_many(GUIDANCE_OUT)
            inst.set(isp_scale=float("nan"))
            n = len(inst.messages)
            with pytest.raises(FMICallException):
                inst.do_step(t, 3.0)
            assert any(st == 3 and "isp_scale = nan" in m and "0 < isp_scale <= 1.5" in m
                       for st, _, m in inst.messages[n:]), inst.messages[n:]
            assert inst.get_many(GUIDANCE_OUT) == before
            inst.set(isp_scale=0.99)
            law.data = model.with_isp_scale(DATA, 0.99)
        inst.do_step(t, 3.0)
        o = law.update(t, inp["h_ft"], inp["V_ft_s"], math.radians(inp["gamma_deg"]), inp["weight_lb"] / DATA.g_s_ft_s2)
        got = inst.get_many(GUIDANCE_OUT)
        assert (got["alpha_deg"], got["t_f_pred_s"], got["weight_f_pred_lb"]) == \
            (math.degrees(o.alpha_rad), o.t_f_pred_s, o.weight_f_pred_lb), t
        s = integrate.advance(s, 3.0, o.alpha_rad, DATA)
