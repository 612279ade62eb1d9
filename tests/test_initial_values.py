"""Initial values by the FMI 2.0 rules (issue 11): calculated outputs, their dependencies, their values.

References: the FMI 2.0 standard (section 2.2.8: outputs with initial =
"calculated" have no start value and are InitialUnknowns; their values in
initialization mode are computed from the parameters), the parameters
themselves (the vehicle's initial state), an in-process guidance law on the
same state (the guidance's first solution), and the values after
exitInitializationMode, for parameters that are not the defaults.
"""
from __future__ import annotations

import math

import pytest

from fmus.vehicle import model

#: Non-default cases: (start time, parameters, inputs) per FMU.
CASES = {
    "Vehicle": (40.0, {"t0_s": 40.0, "h0_ft": 10000.0, "V0_ft_s": 700.0, "gamma0_deg": 57.0,
                       "theta0_deg": -78.0, "weight0_lb": 3.0e6, "s_ref_ft2": 1500.0}, {"alpha_deg": 2.0}),
    "Guidance": (40.0, {"order": "first_pulse", "h_f_ft": 496080.0, "isp_s": 425.0},
                 {"h_ft": 10000.0, "V_ft_s": 700.0, "gamma_deg": 57.0, "weight_lb": 3.0e6}),
    "OpenLoop": (35.0, {"h0_ft": 9600.0, "h_f_ft": 488000.0}, {}),
}


def _outputs(inst):
    return {v.name: inst.get(v.name) for v in inst.model_description.modelVariables if v.causality == "output"}


@pytest.mark.parametrize("kind", ["Vehicle", "Guidance", "OpenLoop"])
def test_calculated_outputs_are_initial_unknowns_with_their_dependencies(kind, built_fmus):
    """Every output is either initial="calculated" without a start value and an InitialUnknown that depends
    on every parameter (and, where said, every input), or initial="exact" with a start value; no
    start value is a build-time measurement (the guidance's update_time_s is calculated)."""
    import zipfile
    import xml.etree.ElementTree as ET

    with zipfile.ZipFile(built_fmus[kind]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    svs = root.findall("ModelVariables/ScalarVariable")
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}
    params = {index[sv.get("name")] for sv in svs if sv.get("causality") == "parameter"}
    inputs = {index[sv.get("name")] for sv in svs if sv.get("causality") == "input"}
    unknowns = {int(u.get("index")): {int(d) for d in u.get("dependencies").split()}
                for u in root.findall("ModelStructure/InitialUnknowns/Unknown")}
    outputs = [sv for sv in svs if sv.get("causality") == "output"]
    assert outputs
    n_calc = 0
    for sv in outputs:
        typ = next(iter(sv))
        i = index[sv.get("name")]
        if sv.get("initial") == "calculated":
            n_calc += 1
            assert typ.get("start") is None, sv.get("name")
            assert unknowns[i] >= params and unknowns[i] <= params | inputs, sv.get("name")
        else:
            assert sv.get("initial") == "exact" and typ.get("start") is not None and i not in unknowns
    assert set(unknowns) == {index[sv.get("name")] for sv in outputs if sv.get("initial") == "calculated"}
    assert n_calc >= 6
    if kind == "Guidance":
        assert next(sv for sv in outputs if sv.get("name") == "update_time_s").get("initial") == "calculated"
        assert unknowns[index["alpha_deg"]] == params | inputs


@pytest.mark.parametrize("kind", ["Vehicle", "Guidance", "OpenLoop"])
def test_fmpy_validate_reports_no_problems(kind, built_fmus):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(built_fmus[kind])) == []


@pytest.mark.parametrize("kind", ["Vehicle", "Guidance", "OpenLoop"])
def test_values_in_initialization_mode_equal_those_after_it_for_non_default_parameters(
        kind, built_fmus, fmu_instance):
    """Every output read in initialization mode equals its value after exitInitializationMode (the
    guidance's update_time_s, a wall time, excepted), for parameters and inputs that are not the
    defaults, and the values are what those parameters give."""
    start, params, inputs = CASES[kind]
    inst = fmu_instance(built_fmus[kind], f"init_{kind}")
    inst.fmu.setupExperiment(startTime=start)
    inst.set(**params, **inputs)
    inst.fmu.enterInitializationMode()
    during = _outputs(inst)
    inst.fmu.exitInitializationMode()
    after = _outputs(inst)
    assert not [m for m in inst.messages if m[0] >= 3], inst.messages
    during.pop("update_time_s", None)
    after.pop("update_time_s", None)
    assert during == after
    if kind == "Vehicle":
        data = model.VehicleData(s_ref_ft2=1500.0)
        assert (during["h_ft"], during["V_ft_s"], during["time_s"]) == (10000.0, 700.0, 40.0)
        assert during["gamma_deg"] == pytest.approx(57.0, rel=1e-15)
        assert during["weight_lb"] == pytest.approx(3.0e6, rel=1e-15)
        lift, drag = model.aero_forces_lbf(10000.0, 700.0, math.radians(2.0), data)
        assert during["lift_lbf"] == pytest.approx(float(lift), rel=1e-12) and during["lift_lbf"] != 0.0
        assert during["drag_lbf"] == pytest.approx(float(drag), rel=1e-12)
        assert during["burning"] is True and during["cutoff_time_out_s"] == -1.0
    elif kind == "Guidance":
        from fmus.guidance.bvp import Targets
        from fmus.guidance.law import GuidanceLaw

        data = model.VehicleData(isp_s=425.0)
        law = GuidanceLaw("first_pulse", Targets(h_f_ft=496080.0), data)
        ref = law.update(40.0, 10000.0, 700.0, math.radians(57.0), 3.0e6 / data.g_s_ft_s2)
        assert during["status"] == 0
        assert during["alpha_deg"] == pytest.approx(math.degrees(ref.alpha_rad), abs=1e-9)
        assert during["t_f_pred_s"] == pytest.approx(ref.t_f_pred_s, abs=1e-9)
    else:
        assert during["status"] == 0 and during["t_f_pred_s"] > 300.0
        assert during["alpha_deg"] != 0.0


def test_vehicle_initial_values_follow_a_parameter_changed_in_initialization_mode(built_fmus, fmu_instance):
    """The issue's example: h0_ft = 10000 set in initialization mode reads 10000 there (not the default 9406)."""
    inst = fmu_instance(built_fmus["Vehicle"], "init_h0")
    inst.fmu.setupExperiment(startTime=35.0)
    inst.fmu.enterInitializationMode()
    assert inst.get("h_ft") == 9406.0
    inst.set(h0_ft=10000.0)
    assert inst.get("h_ft") == 10000.0
    inst.fmu.exitInitializationMode()
    assert inst.get("h_ft") == 10000.0
