"""The OpenLoop FMU (fmus/openloop/openloop_fmu.py), built by orchestrator.build and driven by fmpy.

References: fmpy's validator; the in-process shooting solution (the FMU's
outputs must be its step means and costates); the Vehicle FMU (the
colleague's plant, RK4 with alpha held) flown with the FMU's commands on 400
steps per stage with the stage-2 steps placed on the optimum's t_f: it must
cut off (on velocity) at the optimum's final time with small terminal errors
(from holding alpha's step mean over each step).
"""
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmus.openloop.io import cache_stem, load_or_solve
from fmus.openloop.shooting import STATUS_OK, ShootingProblem

P = ShootingProblem()
T_STAGE_S = P.data.t_stage_s
OUTPUTS = ("alpha_deg", "t_f_pred_s", "weight_f_pred_lb", "lambda_h", "lambda_V", "lambda_gamma", "status",
           "iterations")


@pytest.fixture(scope="session")
def openloop_cache(tmp_path_factory):
    """The session's cache folder, holding the default solution (solved once per session)."""
    cache = tmp_path_factory.getbasetemp() / "openloop_cache"
    res, _ = load_or_solve(P, cache)
    assert res.status == STATUS_OK, res.message
    return cache, res


def _info(inst):
    return [m[2] for m in inst.messages]


def test_fmpy_validate_reports_no_problems(built_fmus):
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(built_fmus["OpenLoop"])) == []


def test_model_description_units_descriptions_and_no_inputs(built_fmus):
    from fmpy import read_model_description
    md = read_model_description(str(built_fmus["OpenLoop"]))
    by_name = {v.name: v for v in md.modelVariables}
    for name in OUTPUTS:
        assert by_name[name].causality == "output"
    for name in ("t0_s", "h0_ft", "V0_ft_s", "gamma0_deg", "weight0_lb", "h_f_ft", "V_f_ft_s", "gamma_f_deg",
                 "cache_dir", "s_ref_ft2", "isp_s", "t_stage_s"):
        assert by_name[name].causality == "parameter"
    assert not [v for v in md.modelVariables if v.causality == "input"]
    for v in md.modelVariables:
        assert v.description
        if v.type == "Real":
            assert v.unit, v.name
    assert by_name["alpha_deg"].unit == "deg" and by_name["lambda_gamma"].unit == "s/rad"


def test_outputs_are_the_optimums_step_means_and_costates(built_fmus, fmu_instance, openloop_cache):
    cache, res = openloop_cache
    ol = fmu_instance(built_fmus["OpenLoop"], "ol")
    ol.initialize(P.t0_s, dict(cache_dir=str(cache)))
    assert any("loaded from the cache" in m for m in _info(ol))
    assert ol.get("status") == 0
    assert ol.get("alpha_deg") == pytest.approx(math.degrees(float(res.alpha(P.t0_s))), abs=1e-12)
    for t, dt in ((35.0, 0.3), (153.3, 0.5), (300.0, 0.54), (369.4, 1.0)):
        ol.do_step(t, dt)
        assert ol.get("alpha_deg") == pytest.approx(math.degrees(res.alpha_mean(t, t + dt)), abs=1e-12)
        lam = res.costates_at(t)
        assert (ol.get("lambda_h"), ol.get("lambda_V"), ol.get("lambda_gamma")) == pytest.approx(
            tuple(lam), rel=1e-12)
        assert ol.get("t_f_pred_s") == res.t_f_s and ol.get("weight_f_pred_lb") == res.weight_f_lb


def test_open_loop_flies_the_vehicle_fmu_to_the_optimum(built_fmus, fmu_instance, openloop_cache):
    """400 steps per stage, stage-2 steps on t_f_pred_s; the plant cuts off on velocity."""
    ol = fmu_instance(built_fmus["OpenLoop"], "ol")
    ol.initialize(P.t0_s)  # cold: solves at initialization from its own parameters (no cache)
    assert ol.get("status") == 0
    assert any("solved in" in m for m in _info(ol))
    veh = fmu_instance(built_fmus["Vehicle"], "veh")  # (after: fmpy's logger proxy goes to the last instance)
    res = openloop_cache[1]
    tf = ol.get("t_f_pred_s")
    assert tf == pytest.approx(res.t_f_s, abs=1e-8)  # the FMU's own solve = the in-process one
    veh.initialize(P.t0_s, dict(cutoff_velocity_ft_s=P.V_f_ft_s))
    grid = np.concatenate([np.linspace(P.t0_s, T_STAGE_S, 401), np.linspace(T_STAGE_S, tf, 401)[1:]])
    for a, b in zip(grid[:-1], grid[1:]):
        ol.do_step(a, b - a)
        veh.set(alpha_deg=ol.get("alpha_deg"))
        veh.do_step(a, b - a)
    t, extra = grid[-1], 0
    while veh.get("burning") and extra < 100:  # V_f is reached just after t_f (hold error): 0.01-s steps
        ol.do_step(t, 0.01)
        veh.set(alpha_deg=ol.get("alpha_deg"))
        veh.do_step(t, 0.01)
        t += 0.01
        extra += 1
    assert not veh.get("burning")
    t_cut = veh.get("cutoff_time_out_s")
    dh = veh.get("h_at_cutoff_ft") - P.h_f_ft
    dV = veh.get("V_at_cutoff_ft_s") - P.V_f_ft_s
    dg = veh.get("gamma_at_cutoff_deg") - math.degrees(P.gamma_f_rad)
    dw = veh.get("weight_at_cutoff_lb") - res.weight_f_lb
    # Measured: t_cut - t_f = +5.6e-6 s, dh = +0.41 ft, dgamma = +1.6e-5 deg, dweight = -0.02 lb.
    assert t_cut == pytest.approx(tf, abs=1e-3)
    assert abs(dV) < 1e-6
    assert abs(dh) < 2.0
    assert abs(dg) < 1e-3
    assert abs(dw) < 4047.3 * 1e-3


def test_cache_is_used_only_on_an_exact_parameter_match(built_fmus, fmu_instance, openloop_cache):
    cache, res = openloop_cache
    ol = fmu_instance(built_fmus["OpenLoop"], "ol")
    # S changed by one part in 1e12: a different case, so it is solved, not loaded.
    s_ref = P.data.s_ref_ft2 * (1 + 1e-12)
    ol.initialize(P.t0_s, dict(cache_dir=str(cache), s_ref_ft2=s_ref))
    assert ol.get("status") == 0
    assert any("solved in" in m for m in _info(ol)) and not any("from the cache" in m for m in _info(ol))
    assert cache_stem(cache, P.replace(data=P.data.replace(s_ref_ft2=s_ref))).with_suffix(".json").is_file()
    assert ol.get("t_f_pred_s") == pytest.approx(res.t_f_s, abs=1e-6)


def test_failure_gives_status_2_an_error_naming_the_case_and_discard(built_fmus, fmu_instance):
    ol = fmu_instance(built_fmus["OpenLoop"], "ol")
    ol.initialize(P.t0_s, dict(V_f_ft_s=1.0e6))  # no zeroth-order solution: no start (fails in ~3 s)
    assert ol.get("status") == 2
    errors = [m for m in ol.messages if m[0] >= 3]  # fmi2Error
    assert errors and "V_f_ft_s = 1000000.0" in errors[0][2] and "shooting failed" in errors[0][2]
    with pytest.raises(FMICallException):
        ol.do_step(P.t0_s, 0.3)
    bad = fmu_instance(built_fmus["OpenLoop"], "bad")
    bad.initialize(P.t0_s, dict(gamma0_deg=float("nan")))
    assert bad.get("status") == 2
    assert any("gamma0_deg" in m[2] for m in bad.messages if m[0] >= 3)
    with pytest.raises(FMICallException):
        bad.do_step(P.t0_s, 0.3)
