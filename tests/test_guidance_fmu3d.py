"""The 3-D scenario ssp/closed_loop_3d.ssd through the orchestrator's master (Vehicle and Guidance FMUs in
their 3-D options), against the same closed loop run in-process (fmus.guidance.simulate_3d.fly_3d), and
in-flight retargeting of the inclination by a scenario event."""
import json
import re
from pathlib import Path

import pytest

from orchestrator import master, ssp

REPO = Path(__file__).resolve().parents[1]


def _run(built_fmus, tmp_path, ssd: Path):
    structure, mds = ssp.read_scenario(ssd, tmp_path / "work", [Path(built_fmus["Guidance"]).parent])
    return master.run_gauss_seidel(structure, mds, tmp_path / "out", plot=False)


def test_closed_loop_3d_scenario_equals_the_in_process_loop(built_fmus, tmp_path, due_east_zeroth_3d):
    """Reference: fly_3d of GuidanceLaw3D("zeroth", Targets3D(inclination 28.5 deg)) from 28.5 deg N, 80.6 deg W,
    heading 90 deg (conftest's due_east_zeroth_3d, flown once per session)."""
    r = _run(built_fmus, tmp_path, REPO / "ssp" / "closed_loop_3d.ssd")
    assert r.status == "ok", r.message
    ref = due_east_zeroth_3d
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
