"""The generic master (orchestrator/master/run.run_fixed) on FMUs that pythonfmu did not make.

C FMUs compiled by tests/cfmu (FMI 2.0 and 3.0, other variable names, no roles): an exactly
integrated oscillator and a gain with direct feedthrough. References: fmpy.simulate_fmu on the
same FMU and grid; the oscillator's closed form (theta0 cos(w t)); the gain's formula applied to
the recorded inputs (unit conversion deg/rad, LinearTransformation, parameter mapping).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from orchestrator import master, ssp
from orchestrator.master.recorder import read_csv
from tests import cfmu

pytestmark = pytest.mark.skipif(not cfmu.have_compiler(), reason="needs gcc on linux64")

NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
      'xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"')


@pytest.fixture(scope="session")
def cfmus(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.getbasetemp() / "c_fmus"
    return {"Osc": cfmu.build_c_fmu(cfmu.OSCILLATOR, "Osc", out),
            "Osc3": cfmu.build_c_fmu(cfmu.OSCILLATOR, "Osc3", out, fmi_version="3.0"),
            "Gain": cfmu.build_c_fmu(cfmu.GAIN, "Gain", out),
            "Gain3": cfmu.build_c_fmu(cfmu.GAIN, "Gain3", out, fmi_version="3.0")}


#: Connectors of the C test FMUs, declared without units (the units come from the FMUs).
CONNECTORS = {"osc": '<ssd:Connector name="theta" kind="output"><ssc:Real/></ssd:Connector>'
                     '<ssd:Connector name="torque" kind="input"><ssc:Real/></ssd:Connector>',
              "gain": '<ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>'
                      '<ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>'}


def component(name: str, fmu: str, connectors: str | None = None, bindings: str = "") -> str:
    connectors = CONNECTORS.get(name, "") if connectors is None else connectors
    return (f'<ssd:Component name="{name}" source="resources/{fmu}.fmu">'
            + (f"<ssd:Connectors>{connectors}</ssd:Connectors>" if connectors else "")
            + (f"<ssd:ParameterBindings>{bindings}</ssd:ParameterBindings>" if bindings else "")
            + "</ssd:Component>")


def inline(**values: float) -> str:
    rows = "".join(f'<ssv:Parameter name="{k}"><ssv:Real value="{v!r}"/></ssv:Parameter>' for k, v in values.items())
    return (f'<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="p">'
            f"<ssv:Parameters>{rows}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>")


def ssd(elements: str, connections: str = "", stop: float = 2.0, start: float = 0.0, annotation: str = "") -> str:
    ann = (f'<ssd:Annotations><ssc:Annotation type="org.als-hjb-guidance.master">{annotation}'
           "</ssc:Annotation></ssd:Annotations>") if annotation else ""
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssd:SystemStructureDescription {NS} version="1.0" name="foreign">'
            f'<ssd:System name="s"><ssd:Elements>{elements}</ssd:Elements>'
            + (f"<ssd:Connections>{connections}</ssd:Connections>" if connections else "")
            + f'</ssd:System><ssd:DefaultExperiment startTime="{start}" stopTime="{stop}">{ann}'
              "</ssd:DefaultExperiment></ssd:SystemStructureDescription>\n")


def scenario(folder: Path, fmus: dict, text: str, files: dict | None = None) -> Path:
    (folder / "resources").mkdir(parents=True, exist_ok=True)
    for name, path in fmus.items():
        (folder / "resources" / f"{name}.fmu").write_bytes(Path(path).read_bytes())
    for rel, body in (files or {}).items():
        (folder / rel).write_text(body)
    (folder / "s.ssd").write_text(text)
    return folder / "s.ssd"


def run(path: Path, tmp: Path, **kw):
    sc = master.load_scenario(path, tmp / "work", [])
    r = master.run_fixed(sc.structure, sc.model_descriptions, tmp / "out", settings=sc.settings, plot=False, **kw)
    header, data = read_csv(tmp / "out" / "trajectory.csv")
    return r, {h: data[:, i] for i, h in enumerate(header)}


OSC_TO_GAIN = ('<ssd:Connection startElement="osc" startConnector="theta" endElement="gain" endConnector="u"'
               ' {extra}>{inner}</ssd:Connection>')


@pytest.mark.parametrize("which", ["Osc", "Osc3"])
def test_oscillator_through_the_master_equals_fmpy_simulate_fmu(cfmus, tmp_path, which):
    """One FMU (FMI 2.0, and 3.0 through fmpy's FMU3Slave) from startTime to stopTime: the
    master's rows equal fmpy.simulate_fmu on the same grid (1e-9) and the closed form (1e-12)."""
    import fmpy

    path = scenario(tmp_path / "c", {which: cfmus[which]}, ssd(component("osc", which), stop=3.0))
    r, cols = run(path, tmp_path, step_size_s=0.01)
    assert r.status == "ok" and r.master == "gauss-seidel", r.message
    ref = fmpy.simulate_fmu(str(cfmus[which]), start_time=0.0, stop_time=3.0, step_size=0.01, output_interval=0.01,
                            output=["theta", "theta_dot"])
    assert len(ref) == len(cols["time [s]"]) == 301
    np.testing.assert_allclose(cols["time [s]"], ref["time"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(cols["osc.theta [rad]"], ref["theta"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(cols["osc.theta_dot [rad/s]"], ref["theta_dot"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(cols["osc.theta [rad]"], 0.5 * np.cos(2.0 * cols["time [s]"]), rtol=0, atol=1e-12)
    assert r.final_time_s == 3.0 and r.steps == {"fixed": 300}


def test_default_step_is_a_500th_of_the_experiment(cfmus, tmp_path):
    """No --step-size, no stepSize in the annotation or the FMU: (stop - start) / 500."""
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"]}, ssd(component("osc", "Osc"), start=1.0, stop=2.0))
    r, cols = run(path, tmp_path)
    assert r.status == "ok" and len(cols["time [s]"]) == 501
    assert cols["time [s]"][-1] == 2.0 and "(stopTime - startTime) / 500" in " ".join(r.notes)


def test_deg_rad_conversion_from_the_fmus_unit_definitions_and_declared_type(cfmus, tmp_path):
    """osc.theta [rad] -> gain.u (declaredType Angle, deg); the SSD declares no units: converted by
    180/pi from the FMUs' UnitDefinitions. The gain feeds through: y = k u in every row, t0 included
    (inputs propagated at initialization)."""
    conn = OSC_TO_GAIN.format(extra="", inner="")
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"], "Gain": cfmus["Gain"]},
                    ssd(component("osc", "Osc") + component("gain", "Gain", bindings=inline(k=3.0)), conn))
    r, cols = run(path, tmp_path, step_size_s=0.05)
    assert r.status == "ok", r.message
    np.testing.assert_allclose(cols["gain.y [deg]"], 3.0 * np.degrees(cols["osc.theta [rad]"]), rtol=1e-13, atol=1e-12)
    assert cols["gain.y [deg]"][0] == pytest.approx(3.0 * math.degrees(0.5), rel=1e-14)
    assert "(x 57.2957795131 + 0)" in r.scenario["connections"][0]


@pytest.mark.parametrize("suppress, expected", [
    ("true", lambda th: 2.0 * th + 1.0),                    # no unit conversion: 2 theta[rad] + 1
    ("false", lambda th: 2.0 * np.degrees(th) + 1.0),       # SSP 1.0: converted to deg first, then 2 x + 1
])
def test_linear_transformation_factor_2_offset_1(cfmus, tmp_path, suppress, expected):
    conn = OSC_TO_GAIN.format(extra=f'suppressUnitConversion="{suppress}"',
                              inner='<ssc:LinearTransformation factor="2" offset="1"/>')
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"], "Gain": cfmus["Gain"]},
                    ssd(component("osc", "Osc") + component("gain", "Gain"), conn))
    r, cols = run(path, tmp_path, step_size_s=0.1)
    assert r.status == "ok", r.message
    np.testing.assert_allclose(cols["gain.y [deg]"], expected(cols["osc.theta [rad]"]), rtol=1e-13, atol=1e-12)


SSM = """<?xml version="1.0" encoding="UTF-8"?>
<ssm:ParameterMapping xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0">
  <ssm:MappingEntry source="stiffness" target="w"><ssc:LinearTransformation factor="2" offset="0.5"/></ssm:MappingEntry>
  <ssm:MappingEntry source="start_angle_deg" target="theta0"/>
</ssm:ParameterMapping>
"""
SSV = """<?xml version="1.0" encoding="UTF-8"?>
<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="user">
  <ssv:Parameters>
    <ssv:Parameter name="stiffness"><ssv:Real value="1.25" unit="rad/s"/></ssv:Parameter>
    <ssv:Parameter name="start_angle_deg"><ssv:Real value="30" unit="deg"/></ssv:Parameter>
  </ssv:Parameters>
  <ssv:Units>
    <ssc:Unit name="rad/s"><ssc:BaseUnit rad="1" s="-1"/></ssc:Unit>
    <ssc:Unit name="deg"><ssc:BaseUnit rad="1" factor="0.017453292519943295"/></ssc:Unit>
  </ssv:Units>
</ssv:ParameterSet>
"""


def test_parameter_mapping_renames_converts_and_transforms(cfmus, tmp_path):
    """user.ssv (stiffness 1.25 rad/s, start_angle_deg 30 deg) through user.ssm: w = 2 x 1.25 + 0.5 = 3 rad/s,
    theta0 = 30 deg in rad; the oscillator then flies theta0 cos(3 t)."""
    binding = ('<ssd:ParameterBinding source="user.ssv">'
               '<ssd:ParameterMapping source="user.ssm"/></ssd:ParameterBinding>')
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"]}, ssd(component("osc", "Osc", bindings=binding)),
                    files={"user.ssv": SSV, "user.ssm": SSM})
    r, cols = run(path, tmp_path, step_size_s=0.02)
    assert r.status == "ok", r.message
    assert r.scenario["parameters_applied"]["osc"] == pytest.approx({"w": 3.0, "theta0": math.radians(30.0)}, rel=1e-15)
    np.testing.assert_allclose(cols["osc.theta [rad]"], math.radians(30.0) * np.cos(3.0 * cols["time [s]"]),
                               rtol=0, atol=1e-12)
    assert "user.ssm" in r.scenario["parameter_files"]


def test_inline_parameter_mapping(cfmus, tmp_path):
    entries = ('<ssm:ParameterMapping version="1.0"><ssm:MappingEntry source="gain_factor" target="k">'
               '<ssc:LinearTransformation factor="10"/></ssm:MappingEntry></ssm:ParameterMapping>')
    binding = inline(gain_factor=0.5).replace("</ssd:ParameterBinding>",
                                              f"<ssd:ParameterMapping>{entries}</ssd:ParameterMapping></ssd:ParameterBinding>")
    path = scenario(tmp_path / "c", {"Gain": cfmus["Gain"]}, ssd(component("gain", "Gain", bindings=binding)))
    r, _ = run(path, tmp_path, step_size_s=0.5)
    assert r.status == "ok", r.message
    assert r.scenario["parameters_applied"]["gain"] == {"k": 5.0}


def test_order_from_the_connection_graph_and_jacobi_delay(cfmus, tmp_path):
    """The gain is listed first but takes its input from the oscillator: Gauss-Seidel steps the
    oscillator first (y = k u of the same row); Jacobi gives each FMU the outputs of t_k (y lags a row)."""
    conn = OSC_TO_GAIN.format(extra="", inner="")
    text = ssd(component("gain", "Gain", bindings=inline(k=2.0)) + component("osc", "Osc"), conn)
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"], "Gain": cfmus["Gain"]}, text)
    r, cols = run(path, tmp_path, step_size_s=0.1)
    assert r.scenario["step_order"] == ["osc", "gain"]
    np.testing.assert_allclose(cols["gain.y [deg]"], 2.0 * np.degrees(cols["osc.theta [rad]"]), rtol=1e-13)
    rj, cj = run(path, tmp_path / "j", step_size_s=0.1, algorithm="jacobi")
    assert rj.status == "ok" and rj.master == "jacobi"
    np.testing.assert_allclose(cj["gain.y [deg]"][1:], 2.0 * np.degrees(cj["osc.theta [rad]"][:-1]), rtol=1e-13)
    np.testing.assert_allclose(cj["osc.theta [rad]"], cols["osc.theta [rad]"], rtol=0, atol=0)


def test_step_order_rule_for_cycles():
    """Topological order between cycles, SSD order inside one; an explicit order wins."""
    assert master.step_order(["a", "b", "c"], [("c", "b"), ("b", "a")]) == ["c", "b", "a"]
    assert master.step_order(["p", "c"], [("p", "c"), ("c", "p")]) == ["p", "c"]  # cycle: document order
    assert master.step_order(["x", "p", "c"], [("p", "c"), ("c", "p"), ("c", "x")]) == ["p", "c", "x"]
    assert master.step_order(["p", "c"], [("p", "c"), ("c", "p")], ["c", "p"]) == ["c", "p"]
    with pytest.raises(ValueError, match="every component once"):
        master.step_order(["p", "c"], [], ["c"])


def test_fmi3_and_fmi2_mixed_system_equals_the_fmi2_system(cfmus, tmp_path):
    conn = OSC_TO_GAIN.format(extra="", inner="")
    outs = []
    for osc, gain in (("Osc", "Gain"), ("Osc3", "Gain"), ("Osc", "Gain3")):
        path = scenario(tmp_path / osc / gain, {osc: cfmus[osc], gain: cfmus[gain]},
                        ssd(component("osc", osc) + component("gain", gain, bindings=inline(k=-1.5)), conn))
        r, cols = run(path, tmp_path / osc / gain, step_size_s=0.05)
        assert r.status == "ok", r.message
        outs.append(cols)
    for cols in outs[1:]:
        for key in ("osc.theta [rad]", "gain.y [deg]"):
            np.testing.assert_array_equal(cols[key], outs[0][key])


def test_cli_runs_a_foreign_ssd_to_stop_time(cfmus, tmp_path, capsys):
    from orchestrator import cli

    conn = OSC_TO_GAIN.format(extra="", inner="")
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"], "Gain": cfmus["Gain"]},
                    ssd(component("osc", "Osc") + component("gain", "Gain"), conn, stop=1.0))
    out = tmp_path / "out"
    code = cli.main(["run", str(path), "--out", str(out), "--step-size", "0.25", "--no-plot"])
    assert code == 0, capsys.readouterr()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "ok" and summary["final_time_s"] == 1.0 and summary["steps"] == {"fixed": 4}
    header = (out / "trajectory.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "time [s]" and "osc.theta [rad]" in header and "gain.y [deg]" in header
    assert cli.main(["run", str(path), "--out", str(out), "--steps-per-stage", "10"]) == 2  # not this schedule
    archive = ssp.pack_ssp(path, tmp_path / "foreign.ssp", [])  # and as an .ssp archive
    assert cli.main(["run", str(archive), "--out", str(tmp_path / "out2"), "--step-size", "0.25", "--no-plot"]) == 0
    assert json.loads((tmp_path / "out2" / "summary.json").read_text())["status"] == "ok"


def test_annotation_selects_step_and_algorithm(cfmus, tmp_path):
    ann = ('<m:MasterSettings xmlns:m="urn:als-hjb-guidance:master:1" schedule="fixed" stepSize="0.125" '
           'algorithm="jacobi"/>')
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"]}, ssd(component("osc", "Osc"), stop=1.0, annotation=ann))
    r, cols = run(path, tmp_path)
    assert r.master == "jacobi" and len(cols["time [s]"]) == 9


@pytest.mark.parametrize("inner, match", [
    ('<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>'
     "</ssc:BooleanMappingTransformation>", "only LinearTransformation"),
    ('<ssc:EnumerationMappingTransformation><ssc:MapEntry source="a" target="b"/>'
     "</ssc:EnumerationMappingTransformation>", "EnumerationMappingTransformation is not supported"),
])
def test_unsupported_transformations_are_refused_in_one_line_naming_the_element(cfmus, tmp_path, inner, match):
    conn = OSC_TO_GAIN.format(extra="", inner=inner)
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"], "Gain": cfmus["Gain"]},
                    ssd(component("osc", "Osc") + component("gain", "Gain"), conn))
    with pytest.raises(ssp.SSPError, match=match) as info:
        master.load_scenario(path, tmp_path / "w", [])
    assert "\n" not in str(info.value) and "(line " in str(info.value)


def test_no_stop_time_is_refused(cfmus, tmp_path):
    text = ssd(component("osc", "Osc")).replace(' stopTime="2.0"', "")
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"]}, text)
    sc = master.load_scenario(path, tmp_path / "w", [])
    with pytest.raises(master.MasterError, match="no stopTime"):
        master.run_fixed(sc.structure, sc.model_descriptions, tmp_path / "o", settings=sc.settings)


def test_fmi3_binary_variable_is_refused_naming_it(cfmus, tmp_path):
    """An FMI 3.0 variable the instance layer cannot carry (Binary) is refused when the scenario is read."""
    import zipfile

    src = zipfile.ZipFile(cfmus["Osc3"])
    md = src.read("modelDescription.xml").decode().replace(
        "  </ModelVariables>", '    <Binary name="blob" valueReference="9" causality="output"/>\n  </ModelVariables>')
    bad = tmp_path / "Osc3.fmu"
    with zipfile.ZipFile(bad, "w") as z:
        for info in src.infolist():
            z.writestr(info, md if info.filename == "modelDescription.xml" else src.read(info))
    path = scenario(tmp_path / "c", {"Osc3": bad}, ssd(component("osc", "Osc3", connectors="")))
    with pytest.raises(ssp.SSPError, match='<Binary name="blob">: output of type Binary is not supported'):
        master.load_scenario(path, tmp_path / "w", [])


def test_event_on_the_fixed_schedule(cfmus, tmp_path):
    """An Event in the annotation sets gain.k (tunable) at the first point t_k >= 0.5 s, before the steps at t_k."""
    ann = ('<m:MasterSettings xmlns:m="urn:als-hjb-guidance:master:1" schedule="fixed" stepSize="0.25">'
           '<m:Event time="0.5" component="gain" variable="k" value="4"/></m:MasterSettings>')
    conn = OSC_TO_GAIN.format(extra="", inner="")
    path = scenario(tmp_path / "c", {"Osc": cfmus["Osc"], "Gain": cfmus["Gain"]},
                    ssd(component("osc", "Osc") + component("gain", "Gain"), conn, stop=1.0, annotation=ann))
    r, cols = run(path, tmp_path)
    k = np.where(cols["time [s]"] > 0.5 + 1e-12, 4.0, 1.0)  # rows after the step that starts at 0.5 s
    np.testing.assert_allclose(cols["gain.y [deg]"], k * np.degrees(cols["osc.theta [rad]"]), rtol=1e-13)
    assert any("event applied at t = 0.5 s" in n for n in r.notes)
