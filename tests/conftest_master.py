"""Fixtures of the master/SSP/CLI tests (import them into a test module: ``from tests.conftest_master import *``).

Fixtures
--------
test_fmus (session)
    ``dict name -> Path`` of the test-only FMUs of ``tests/fmus`` (``Command``),
    built by orchestrator.build into the session's base temporary folder; when
    several modules import this fixture, the later ones find the FMU up to date
    (build.py's rebuild rule) and do not rebuild it.

Helpers
-------
build_test_fmu(script, out_dir) -> Path
    Build a test FMU script (orchestrator.build ships the project's ``fmus`` with it).
command_ssd(...) -> str
    An SSD text: the real vehicle + the Command test controller.
make_scenario(folder, fmus, ssd_text, ...) -> Path
    The SSD, ``ssp/*.ssv`` and ``resources/*.fmu`` in one folder (an unpacked .ssp).
"""
from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path
from typing import Mapping, Optional

import pytest

REPO = Path(__file__).resolve().parent.parent
TEST_FMU_SCRIPTS = {"Command": REPO / "tests" / "fmus" / "command_fmu.py"}


def build_test_fmu(script: Path, out_dir: Path) -> Path:
    """Build a test FMU script with :func:`orchestrator.build.build_fmu` (ships the repo's ``fmus``)."""
    from orchestrator import build

    return build.build_fmu(script, out_dir)


@pytest.fixture(scope="session")
def test_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The test-only FMUs, built once per session."""
    out = tmp_path_factory.getbasetemp() / "test_only_fmus"
    return {name: build_test_fmu(script, out) for name, script in TEST_FMU_SCRIPTS.items()}


def command_ssd(*, command_params: Mapping[str, object] = {}, vehicle_params: Mapping[str, object] = {},  # noqa: B006
                extra_connections: str = "", master_attrs: str = 'stepsStage1="400" stepsStage2="400"',
                command_connectors: str = "", start_time: str = "35.0", system_bindings: str = "",
                tolerances: str = "h_ft=1e9 V_ft_s=1e9 gamma_deg=1e9") -> str:
    """SSD text: the real Vehicle and the Command test controller, the report's default case.

    ``tolerances`` (MasterSettings, the verdict): wide by default, since a constant command does
    not reach the targets; "" for the master's defaults.

    ``command_params``/``vehicle_params`` go inline (Real unless the value is an
    int (Integer) or a str (String)); ``system_bindings`` is a system-level
    ``ssd:ParameterBindings`` element.
    """
    def inline(params: Mapping[str, object]) -> str:
        if not params:
            return ""
        rows = []
        for k, v in params.items():
            typ = "String" if isinstance(v, str) else "Integer" if isinstance(v, int) and not isinstance(v, bool) \
                else "Boolean" if isinstance(v, bool) else "Real"
            val = str(v).lower() if isinstance(v, bool) else str(v)
            rows.append(f'<ssv:Parameter name="{k}"><ssv:{typ} value="{val}"/></ssv:Parameter>')
        return ('<ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet version="1.0" name="inline">'
                f'<ssv:Parameters>{"".join(rows)}</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues>'
                '</ssd:ParameterBinding>')

    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" name="command_test">
  <ssd:System name="test">
    {system_bindings}
    <ssd:Elements>
      <ssd:Component name="vehicle" source="resources/Vehicle.fmu">
        <ssd:Connectors>
          <ssd:Connector name="alpha_deg" kind="input"><ssc:Real unit="deg"/></ssd:Connector>
          <ssd:Connector name="h_ft" kind="output"><ssc:Real unit="ft"/></ssd:Connector>
          <ssd:Connector name="V_ft_s" kind="output"><ssc:Real unit="ft/s"/></ssd:Connector>
          <ssd:Connector name="gamma_deg" kind="output"><ssc:Real unit="deg"/></ssd:Connector>
          <ssd:Connector name="weight_lb" kind="output"><ssc:Real unit="lb"/></ssd:Connector>
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="vehicle_data.ssv"/>
          <ssd:ParameterBinding source="initial_state.ssv"/>
          <ssd:ParameterBinding source="vehicle_case.ssv"/>
          {inline(vehicle_params)}
        </ssd:ParameterBindings>
      </ssd:Component>
      <ssd:Component name="command" source="resources/Command.fmu">
        <ssd:Connectors>
          <ssd:Connector name="h_ft" kind="input"><ssc:Real unit="ft"/></ssd:Connector>
          <ssd:Connector name="V_ft_s" kind="input"><ssc:Real unit="ft/s"/></ssd:Connector>
          <ssd:Connector name="gamma_deg" kind="input"><ssc:Real unit="deg"/></ssd:Connector>
          <ssd:Connector name="gamma_rad" kind="input"><ssc:Real unit="rad"/></ssd:Connector>
          <ssd:Connector name="weight_lb" kind="input"><ssc:Real unit="lb"/></ssd:Connector>
          <ssd:Connector name="alpha_deg" kind="output"><ssc:Real unit="deg"/></ssd:Connector>
          {command_connectors}
        </ssd:Connectors>
        <ssd:ParameterBindings>
          <ssd:ParameterBinding source="targets.ssv"/>
          {inline(command_params)}
        </ssd:ParameterBindings>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startElement="vehicle" startConnector="h_ft" endElement="command" endConnector="h_ft"/>
      <ssd:Connection startElement="vehicle" startConnector="V_ft_s" endElement="command" endConnector="V_ft_s"/>
      <ssd:Connection startElement="vehicle" startConnector="gamma_deg" endElement="command" endConnector="gamma_deg"/>
      <ssd:Connection startElement="vehicle" startConnector="gamma_deg" endElement="command" endConnector="gamma_rad"/>
      <ssd:Connection startElement="vehicle" startConnector="weight_lb" endElement="command" endConnector="weight_lb"/>
      <ssd:Connection startElement="command" startConnector="alpha_deg" endElement="vehicle" endConnector="alpha_deg"/>
      {extra_connections}
    </ssd:Connections>
  </ssd:System>
  <ssd:Units>
    <ssc:Unit name="ft"><ssc:BaseUnit m="1" factor="0.3048"/></ssc:Unit>
    <ssc:Unit name="ft/s"><ssc:BaseUnit m="1" s="-1" factor="0.3048"/></ssc:Unit>
    <ssc:Unit name="deg"><ssc:BaseUnit rad="1" factor="0.017453292519943295"/></ssc:Unit>
    <ssc:Unit name="rad"><ssc:BaseUnit rad="1"/></ssc:Unit>
    <ssc:Unit name="lb"><ssc:BaseUnit kg="1" factor="0.45359237"/></ssc:Unit>
    <ssc:Unit name="s"><ssc:BaseUnit s="1"/></ssc:Unit>
  </ssd:Units>
  <ssd:DefaultExperiment startTime="{start_time}">
    <ssd:Annotations>
      <ssc:Annotation type="org.als-hjb-guidance.master">
        <m:MasterSettings xmlns:m="urn:als-hjb-guidance:master:1" plant="vehicle" controller="command"{f' tolerances="{tolerances}"' if tolerances else ""} {master_attrs}/>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def make_scenario(folder: Path, fmus: Mapping[str, Path], ssd_text: str, name: str = "scenario.ssd",
                  files: Optional[Mapping[str, str]] = None) -> Path:
    """A scenario folder in the layout of an unpacked .ssp: the SSD, ssp/*.ssv, resources/*.fmu."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "resources").mkdir(exist_ok=True)
    for ssv in (REPO / "ssp").glob("*.ssv"):
        shutil.copy2(ssv, folder / ssv.name)
    for fmu in fmus.values():
        target = folder / "resources" / Path(fmu).name
        if target.exists():
            target.unlink()
        try:
            os.link(fmu, target)
        except OSError:
            shutil.copy2(fmu, target)
    for rel, text in (files or {}).items():
        (folder / rel).write_text(text, encoding="utf-8")
    ssd = folder / name
    ssd.write_text(ssd_text, encoding="utf-8")
    return ssd


def csv_rows_without_wall_times(path: Path) -> list:
    """A recorder CSV's rows (header first) without the guidance's ``update_time_s`` column (a wall time, the one
    column that differs between two runs of the same flight)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    drop = [i for i, name in enumerate(rows[0]) if "update_time_s" in name]
    return [[x for i, x in enumerate(row) if i not in drop] for row in rows]
