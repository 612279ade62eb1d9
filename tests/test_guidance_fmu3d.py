"""The 3-D scenario ssp/closed_loop_3d.ssd through the orchestrator's master (Vehicle and Guidance FMUs in
their 3-D options), against the same closed loop run in-process (fmus.guidance.simulate_3d.fly_3d), and
in-flight retargeting of the inclination by a scenario event."""
import json
import re
import math
from pathlib import Path

import pytest

from fmus.guidance.bvp_3d import Targets3D
from fmus.guidance.law_3d import GuidanceLaw3D
from fmus.guidance.simulate_3d import fly_3d
from fmus.vehicle import integrate3d, model3d
from fmus.vehicle.model import VehicleData
from orchestrator import master, ssp

REPO = Path(__file__).resolve().parents[1]
W = model3d.EARTH_RATE_RAD_S


def _run(built_fmus, tmp_path, ssd: Path):
    structure, mds = ssp.read_scenario(ssd, tmp_path / "work", [Path(built_fmus["Guidance"]).parent])
    return master.run_gauss_seidel(structure, mds, tmp_path / "out", plot=False)


def test_closed_loop_3d_scenario_equals_the_in_process_loop(built_fmus, tmp_path):
    r = _run(built_fmus, tmp_path, REPO / "ssp" / "closed_loop_3d.ssd")
    assert r.status == "ok", r.message
    d = VehicleData()
    law = GuidanceLaw3D("zeroth", Targets3D(inclination_rad=math.radians(28.5)), d, W)
    st = integrate3d.initial_state(35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0, math.radians(58.0),
                                   math.radians(90.0), 3021107.44 / d.g_s_ft_s2, d)
    ref = fly_3d(law, st, d, W)
    assert r.final_time_s == pytest.approx(ref.t_f_s, abs=1e-6)
    assert r.final_weight_lb == pytest.approx(ref.weight_f_lb, abs=1e-3)
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["terminal_state"]["inclination_deg"] == pytest.approx(28.5, abs=1e-5)
    assert s["terminal_error"]["inclination_deg"] == pytest.approx(ref.errors["inclination_err_deg"], abs=1e-7)
    assert s["terminal_error"]["V_ft_s"] == pytest.approx(0.0, abs=1e-6)
    assert s["terminal_error"]["gamma_deg"] == pytest.approx(ref.errors["gamma_err_deg"], abs=1e-6)
    assert s["terminal_error"]["h_ft"] == pytest.approx(ref.errors["h_err_ft"], abs=1e-4)


def test_inclination_retargeted_by_a_scenario_event(built_fmus, tmp_path):
    """<m:Event time="200" component="guidance" variable="inclination_f_deg" value="29"/>: the plane moves."""
    text = (REPO / "ssp" / "closed_loop_3d.ssd").read_text()
    text, n = re.subn(r'"/>(\s*</ssc:Annotation>)', '">\n'
                      '          <m:Event time="200" component="guidance" variable="inclination_f_deg" value="29"/>\n'
                      '        </m:MasterSettings>\\1', text, count=1)
    assert n == 1
    ssd = tmp_path / "closed_loop_3d_retarget.ssd"
    ssd.write_text(text)
    for f in (REPO / "ssp").glob("*.ssv"):
        (tmp_path / f.name).write_text(f.read_text())
    r = _run(built_fmus, tmp_path, ssd)
    assert r.status == "ok", r.message
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert s["targets"]["inclination_deg"] == pytest.approx(29.0)
    assert s["terminal_state"]["inclination_deg"] == pytest.approx(29.0, abs=1e-4)
