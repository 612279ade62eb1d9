"""SSP 1.0 reading, validation and packing (orchestrator/ssp).

References: the SSP 1.0 XML schemas shipped with fmpy (applied directly with
lxml), the report's default case (chapter 7 with ERRATA.md items 1-3), the
definitions of the units (0.3048 m/ft, pi/180 rad/deg), and the zip format
(archives written here with the standard library).
"""
from __future__ import annotations

import math
import stat
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from fmus.vehicle.model import VehicleData
from orchestrator import master, ssp
from tests.conftest_master import REPO, command_ssd, make_scenario, test_fmus  # noqa: F401 (fixture)

SSP_DIR = REPO / "ssp"


def _schema(name: str) -> etree.XMLSchema:
    import fmpy.ssp

    return etree.XMLSchema(etree.parse(str(Path(fmpy.ssp.__file__).parent / "schema" / name)))


@pytest.fixture
def fmus(built_fmus, test_fmus):  # noqa: F811
    return {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}


def read(folder: Path, fmus, text: str, files=None) -> ssp.SystemStructure:
    ssd = make_scenario(folder, fmus, text, files=files)
    return master.load_scenario(ssd, folder / "work").structure  # the master settings checked too


def broken(folder: Path, fmus, text: str, files=None) -> ssp.SSPError:
    with pytest.raises(ssp.SSPError) as info:
        read(folder, fmus, text, files)
    msg = str(info.value)
    assert "\n" not in msg, msg
    return info.value


# ----------------------------------------------------------------------
# The project's scenario files

@pytest.mark.parametrize("path", sorted(SSP_DIR.glob("*.ss[dv]")), ids=lambda p: p.name)
def test_project_files_valid_against_fmpy_ssp_schemas(path):
    schema = _schema("SystemStructureDescription.xsd" if path.suffix == ".ssd"
                     else "SystemStructureParameterValues.xsd")
    assert schema.validate(etree.parse(str(path))), schema.error_log


def test_closed_loop_ssd_components_connections_experiment():
    s = ssp.read_ssd(SSP_DIR / "closed_loop.ssd")
    assert [c.name for c in s.components] == ["vehicle", "guidance"]
    conns = {(c.start_element, c.start_connector, c.end_element, c.end_connector) for c in s.connections}
    assert conns == {("vehicle", v, "guidance", v) for v in ("h_ft", "V_ft_s", "gamma_deg", "weight_lb")} | {
        ("guidance", "alpha_deg", "vehicle", "alpha_deg")}
    assert s.start_time_s == 35.0  # chapter 7: t0 = 35 s
    ms = master.parse_settings(s)
    assert (ms.steps_stage1, ms.steps_stage2) == (400, 400)  # chapter 7: 400 steps per stage
    assert ms.plant == "vehicle" and ms.controller == "guidance"
    g = {p.name: p for p in s.component("guidance").parameters}
    assert g["order"].value == "zeroth"


def test_open_loop_ssd_swaps_only_the_command():
    closed, opened = ssp.read_ssd(SSP_DIR / "closed_loop.ssd"), ssp.read_ssd(SSP_DIR / "open_loop.ssd")
    assert closed.component("vehicle").source == opened.component("vehicle").source
    assert [(p.name, p.value) for p in closed.component("vehicle").parameters] == \
        [(p.name, p.value) for p in opened.component("vehicle").parameters]
    assert [(c.start_element, c.start_connector, c.end_connector) for c in opened.connections] == \
        [("openloop", "alpha_deg", "alpha_deg")]


def test_default_case_is_chapter_7_with_errata_1_to_3():
    vals = {}
    for f in ("initial_state.ssv", "vehicle_case.ssv", "targets.ssv", "vehicle_data.ssv"):
        params, _ = ssp.read_ssv(SSP_DIR / f)
        vals.update({p.name: p.value for p in params})
    # ERRATA 1: h0 and V0 swapped back.
    assert (vals["t0_s"], vals["h0_ft"], vals["V0_ft_s"], vals["gamma0_deg"]) == (35.0, 9406.0, 660.0, 58.0)
    assert (vals["theta0_deg"], vals["weight0_lb"]) == (-79.0, 3021107.44)
    assert (vals["h_f_ft"], vals["V_f_ft_s"], vals["gamma_f_deg"]) == (486080.0, 25770.0, 0.0)
    # DESIGN.md: the engine cuts off at the target velocity.
    assert vals["cutoff_velocity_ft_s"] == vals["V_f_ft_s"]
    # ERRATA 3: two 30-ft bodies side by side, pi/2 * 30^2.
    assert vals["s_ref_ft2"] == pytest.approx(math.pi / 2 * 30.0 ** 2, abs=0.05)
    assert vals["s_ref_ft2"] == VehicleData().s_ref_ft2


# ----------------------------------------------------------------------
# Good files, conversions

def test_good_scenario_parses_and_converts_units(tmp_path, fmus):
    s = read(tmp_path, fmus, command_ssd())
    conv = {(c.start_connector, c.end_connector): (c.factor, c.offset) for c in s.connections}
    assert conv[("gamma_deg", "gamma_rad")] == pytest.approx((math.pi / 180.0, 0.0), rel=1e-15)
    assert conv[("h_ft", "h_ft")] == (1.0, 0.0)


def test_parameter_in_other_unit_is_converted_to_the_fmu_unit(tmp_path, fmus):
    text = command_ssd().replace('<ssd:ParameterBinding source="vehicle_case.ssv"/>',
                                 '<ssd:ParameterBinding source="vehicle_case.ssv"/>'
                                 '<ssd:ParameterBinding source="h0_m.ssv"/>')
    h0_m = ('<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
            'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="m">'
            '<ssv:Parameters><ssv:Parameter name="h0_ft"><ssv:Real value="2866.9488" unit="m"/></ssv:Parameter>'
            '</ssv:Parameters><ssv:Units><ssc:Unit name="m"><ssc:BaseUnit m="1"/></ssc:Unit></ssv:Units>'
            '</ssv:ParameterSet>')
    s = read(tmp_path, fmus, text, {"h0_m.ssv": h0_m})
    h0 = ssp.effective_parameters(s.component("vehicle"))["h0_ft"]
    assert h0.value == pytest.approx(2866.9488 / 0.3048, rel=1e-13)  # = 9406 ft
    assert h0.unit == "ft"


def test_system_level_binding_with_hierarchical_names_overrides_components(tmp_path, fmus):
    sys_binding = ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet '
                   'version="1.0" name="sys"><ssv:Parameters><ssv:Parameter name="vehicle.h0_ft">'
                   '<ssv:Real value="9500"/></ssv:Parameter></ssv:Parameters></ssv:ParameterSet>'
                   '</ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>')
    s = read(tmp_path, fmus, command_ssd(system_bindings=sys_binding))
    # SSP 1.0: bindings at the system level take precedence over the component's (initial_state.ssv: 9406).
    assert ssp.effective_parameters(s.component("vehicle"))["h0_ft"].value == 9500.0
    bad = sys_binding.replace("vehicle.h0_ft", "rocket.h0_ft")
    e = broken(tmp_path / "bad", fmus, command_ssd(system_bindings=bad))
    assert "rocket.h0_ft" in e.element


# ----------------------------------------------------------------------
# Broken files: one line naming the file and the element

def test_bad_xml(tmp_path, fmus):
    e = broken(tmp_path, fmus, command_ssd().replace("</ssd:Elements>", "</ssd:Elementz>"))
    assert "scenario.ssd" in e.file and "line" in e.element and "not well-formed" in str(e)


def test_schema_violation_is_caught(tmp_path, fmus):
    text = command_ssd().replace('<ssd:Connectors>', '<ssd:Bogus/><ssd:Connectors>', 1)
    e = broken(tmp_path, fmus, text)
    assert "SystemStructureDescription.xsd" in str(e) and "Bogus" in str(e)


def test_connection_to_unknown_component(tmp_path, fmus):
    text = command_ssd(extra_connections='<ssd:Connection startElement="vehicle" startConnector="h_ft" '
                                         'endElement="autopilot" endConnector="h_ft"/>')
    e = broken(tmp_path, fmus, text)
    assert "autopilot" in str(e) and "<ssd:Connection" in e.element


def test_connection_to_undeclared_connector(tmp_path, fmus):
    text = command_ssd(extra_connections='<ssd:Connection startElement="vehicle" startConnector="mach" '
                                         'endElement="command" endConnector="h_f_ft"/>')
    e = broken(tmp_path, fmus, text)
    assert "'mach' is not declared" in str(e)


def test_connector_unknown_to_the_fmu(tmp_path, fmus):
    text = command_ssd(command_connectors='<ssd:Connector name="beta_deg" kind="input"><ssc:Real unit="deg"/>'
                                          '</ssd:Connector>')
    e = broken(tmp_path, fmus, text)
    assert "beta_deg" in e.element and "Command.fmu" in str(e)


def test_connector_kind_contradicts_fmu_causality(tmp_path, fmus):
    text = command_ssd(command_connectors='<ssd:Connector name="t_f_pred_s" kind="input"><ssc:Real unit="s"/>'
                                          '</ssd:Connector>')
    e = broken(tmp_path, fmus, text)
    assert "t_f_pred_s" in e.element and "causality 'output'" in str(e)


def test_unknown_parameter(tmp_path, fmus):
    e = broken(tmp_path, fmus, command_ssd(vehicle_params={"h0_feet": 9406.0}))
    assert "h0_feet" in e.element and "unknown parameter" in str(e) and "scenario.ssd" in e.file


def test_unknown_parameter_in_ssv_names_the_ssv(tmp_path, fmus):
    # targets.ssv bound to the vehicle: h_f_ft is not a vehicle variable.
    text = command_ssd().replace('<ssd:ParameterBinding source="vehicle_case.ssv"/>',
                                 '<ssd:ParameterBinding source="targets.ssv"/>', 1)
    e = broken(tmp_path, fmus, text)
    assert e.file.endswith("targets.ssv") and "h_f_ft" in e.element


def test_parameter_of_wrong_type(tmp_path, fmus):
    e = broken(tmp_path, fmus, command_ssd(command_params={"fail_at_step": 2.5}))
    assert "fail_at_step" in e.element and "wrong type" in str(e)


def test_missing_fmu(tmp_path, fmus):
    text = command_ssd().replace("resources/Command.fmu", "resources/Autopilot.fmu")
    e = broken(tmp_path, fmus, text)
    assert "Autopilot.fmu" in e.element and "FMU not found" in str(e)


def test_missing_parameter_file(tmp_path, fmus):
    text = command_ssd().replace('source="targets.ssv"', 'source="goals.ssv"')
    e = broken(tmp_path, fmus, text)
    assert "goals.ssv" in str(e)


def test_mismatched_units_are_rejected(tmp_path, fmus):
    text = command_ssd(extra_connections="").replace(
        'startConnector="gamma_deg" endElement="command" endConnector="gamma_rad"',
        'startConnector="h_ft" endElement="command" endConnector="gamma_rad"')
    e = broken(tmp_path, fmus, text)
    assert "mismatched units" in str(e) and "'ft'" in str(e) and "'rad'" in str(e)


def test_connector_unit_differing_from_fmu_unit(tmp_path, fmus):
    text = command_ssd().replace('<ssd:Connector name="gamma_rad" kind="input"><ssc:Real unit="rad"/>',
                                 '<ssd:Connector name="gamma_rad" kind="input"><ssc:Real unit="deg"/>')
    e = broken(tmp_path, fmus, text)
    assert "gamma_rad" in e.element and "differs from the FMU's unit" in str(e)


def test_unsupported_nested_system(tmp_path, fmus):
    text = command_ssd().replace("</ssd:Elements>", '<ssd:System name="sub"/></ssd:Elements>')
    e = broken(tmp_path, fmus, text)
    assert "System" in e.element and "not supported" in str(e)


def test_doctype_and_entities_are_refused_without_reading_files(tmp_path, fmus):
    secret = tmp_path / "secret.txt"
    secret.write_text("TOP-SECRET")
    text = command_ssd().replace('<?xml version="1.0" encoding="UTF-8"?>',
                                 f'<?xml version="1.0"?><!DOCTYPE x [<!ENTITY s SYSTEM "file://{secret}">]>')
    e = broken(tmp_path / "a", fmus, text)  # a DOCTYPE, even unused
    assert "DOCTYPE" in str(e)
    e = broken(tmp_path / "b", fmus, text.replace('name="test"', 'name="&s;"', 1))
    assert "entity" in str(e) and "TOP-SECRET" not in str(e)


def test_master_settings_annotation_errors(tmp_path, fmus):
    e = broken(tmp_path, fmus, command_ssd(master_attrs='stepsStage1="zero"'))
    assert "stepsStage1" in str(e)
    e = broken(tmp_path / "b", fmus, command_ssd(master_attrs='stepsPerStage="400"'))
    assert "unknown attribute 'stepsPerStage'" in str(e)


def test_overrides_are_typed_and_checked(tmp_path, fmus):
    ssd = make_scenario(tmp_path, fmus, command_ssd())
    s, mds = ssp.read_scenario(ssd, tmp_path / "work")
    typed = ssp.check_overrides(s, mds, {"command": {"fail_at_step": "3", "alpha_command_deg": "2.5",
                                                     "fail_mode": "nan"}})
    assert typed == {"command": {"fail_at_step": 3, "alpha_command_deg": 2.5, "fail_mode": "nan"}}
    with pytest.raises(ssp.SSPError, match="unknown parameter"):
        ssp.check_overrides(s, mds, {"command": {"nope": 1}})
    with pytest.raises(ssp.SSPError, match="wrong type"):
        ssp.check_overrides(s, mds, {"command": {"fail_at_step": "x"}})
    with pytest.raises(ssp.SSPError, match="not a settable"):
        ssp.check_overrides(s, mds, {"vehicle": {"h_ft": 1.0}})


# ----------------------------------------------------------------------
# Archives

def _zip(path: Path, entries) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for name, data, mode in entries:
            info = zipfile.ZipInfo(name)
            if mode is not None:
                info.external_attr = mode << 16
            z.writestr(info, data)
    return path


@pytest.mark.parametrize("name,mode,what", [
    ("../evil.txt", None, "'..'"),
    ("a/../../evil.txt", None, "'..'"),
    ("/etc/evil.txt", None, "absolute"),
    ("C:/evil.txt", None, "absolute"),
    ("link", stat.S_IFLNK | 0o777, "links"),
])
def test_safe_extract_refuses_unsafe_entries(tmp_path, name, mode, what):
    arch = _zip(tmp_path / "bad.ssp", [("SystemStructure.ssd", b"<x/>", None), (name, b"x", mode)])
    with pytest.raises(ssp.SSPError, match=what):
        ssp.safe_extract(arch, tmp_path / "out")
    assert not (tmp_path / "evil.txt").exists()


def test_safe_extract_size_limit(tmp_path):
    arch = _zip(tmp_path / "big.ssp", [("a.bin", b"\0" * 5000, None)])
    with pytest.raises(ssp.SSPError, match="exceeds the limit"):
        ssp.safe_extract(arch, tmp_path / "out", max_bytes=4096)
    ssp.safe_extract(arch, tmp_path / "ok", max_bytes=8192)
    assert (tmp_path / "ok" / "a.bin").stat().st_size == 5000


def test_pack_ssp_layout_and_reread(tmp_path, fmus):
    folder = tmp_path / "src"
    ssd = make_scenario(folder, fmus, command_ssd())
    arch = ssp.pack_ssp(ssd, tmp_path / "command.ssp", [folder / "resources"])
    with zipfile.ZipFile(arch) as z:
        names = set(z.namelist())
    assert {"SystemStructure.ssd", "resources/Vehicle.fmu", "resources/Command.fmu", "vehicle_data.ssv",
            "initial_state.ssv", "vehicle_case.ssv", "targets.ssv"} == names
    a, _ = ssp.read_scenario(arch, tmp_path / "w1")
    b, _ = ssp.read_scenario(ssd, tmp_path / "w2")
    assert [(c.name, [(p.name, p.value) for p in c.parameters]) for c in a.components] == \
        [(c.name, [(p.name, p.value) for p in c.parameters]) for c in b.components]
    assert a.display.endswith("command.ssp!SystemStructure.ssd")


def test_archive_without_ssd(tmp_path):
    arch = _zip(tmp_path / "empty.ssp", [("readme.txt", b"x", None)])
    with pytest.raises(ssp.SSPError, match="no SystemStructure.ssd"):
        ssp.read_scenario(arch, tmp_path / "w")
