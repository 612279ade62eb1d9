"""The OpenLoop FMU's 3-D option played back into the Vehicle FMU's 3-D option (both through fmpy).

References: the in-process 3-D optimum (fmus/openloop/shooting3d.py; its own checks are in
tests/test_shooting3d.py) and its re-flight through the in-process RK4 plant (fly_open_loop):
the FMUs are thin adapters, so the cut-off must agree to round-off of the same arithmetic.
"""
import math
from pathlib import Path

import numpy as np
import pytest

from fmus.openloop.io import load_or_solve
from fmus.openloop.shooting import STATUS_OK, ShootingProblem
from fmus.openloop import openloop3d
from fmus.openloop.shooting3d import Problem3D, fly_open_loop

P = Problem3D()
LAUNCH = dict(model_3d=True, launch_latitude_deg=28.5, launch_longitude_deg=-80.6, heading0_deg=90.0,
              earth_rate_rad_s=P.omega_rad_s)


@pytest.fixture(scope="module")
def cached_optimum(tmp_path_factory):
    cache = tmp_path_factory.getbasetemp() / "openloop_cache"
    two_d, _ = load_or_solve(ShootingProblem(), cache)
    assert two_d.status == STATUS_OK
    r, _ = openloop3d.solve_cached(P, two_d, cache)  # (shared with tests/test_shooting3d.py)
    assert r.success, r.message
    return cache, r


def test_3d_open_loop_flies_the_3d_vehicle_fmu_to_the_orbit(built_fmus, fmu_instance, cached_optimum):
    cache, res = cached_optimum
    ol = fmu_instance(built_fmus["OpenLoop"], "ol3d")
    ol.initialize(P.t0_s, dict(LAUNCH, inclination_f_deg=28.5, cache_dir=str(cache)))
    assert ol.get("status") == 0, ol.messages
    assert ol.get("t_f_pred_s") == pytest.approx(res.t_f_s, abs=1e-8)
    veh = fmu_instance(built_fmus["Vehicle"], "veh3d")
    veh.initialize(P.t0_s, dict(LAUNCH, cutoff_velocity_ft_s=P.V_f_ft_s))
    ts = P.data.t_stage_s
    tf = ol.get("t_f_pred_s")
    grid = np.concatenate([np.linspace(P.t0_s, ts, 401), np.linspace(ts, tf, 401)[1:]])
    grid = np.concatenate([grid, grid[-1] + (grid[-1] - grid[-2]) * np.arange(1, 51)])
    for a, b in zip(grid[:-1], grid[1:]):
        ol.do_step(a, b - a)
        assert ol.get("alpha_deg") == pytest.approx(math.degrees(res.alpha_mean(a, b)), abs=1e-12)
        assert ol.get("bank_deg") == pytest.approx(math.degrees(res.bank_mean(a, b)), abs=1e-10)
        veh.set(alpha_deg=ol.get("alpha_deg"), bank_deg=ol.get("bank_deg"))
        veh.do_step(a, b - a)
        if not veh.get("burning"):
            break
    assert not veh.get("burning")
    flown = fly_open_loop(res)  # the same schedule in-process
    assert veh.get("cutoff_time_out_s") == pytest.approx(flown["t_f_s"], abs=1e-9)
    assert veh.get("weight_at_cutoff_lb") == pytest.approx(flown["weight_f_lb"], abs=1e-6)
    assert veh.get("h_at_cutoff_ft") == pytest.approx(flown["h_ft"], abs=1e-6)
    assert veh.get("inclination_at_cutoff_deg") == pytest.approx(flown["inclination_deg"], abs=1e-9)
    # and that is the orbit: measured dh +0.59 ft, d i -2e-6 deg
    assert abs(veh.get("h_at_cutoff_ft") - P.h_f_ft) < 2.0
    assert abs(veh.get("inclination_at_cutoff_deg") - 28.5) < 1e-4
    assert veh.get("V_inertial_at_cutoff_ft_s") == pytest.approx(P.V_f_ft_s, abs=1e-6)


def test_3d_open_loop_refuses_an_impossible_plane_by_name(built_fmus, fmu_instance, cached_optimum):
    ol = fmu_instance(built_fmus["OpenLoop"], "ol3d_bad")
    ol.initialize(P.t0_s, dict(LAUNCH, inclination_f_deg=0.0, cache_dir=str(cached_optimum[0])))
    assert ol.get("status") == 2
    assert any("incl_f_rad" in m and "3-D case" in m for _, _, m in ol.messages), ol.messages


def test_3d_open_loop_scenario_through_the_cli_equals_the_in_process_re_flight(tmp_path, built_fmus,
                                                                               cached_optimum):
    """ssp/open_loop_3d.ssd through the CLI: cut-off time, weight and the plant's cut-off orbit outputs."""
    import csv
    import json
    import os
    import subprocess
    import sys

    from tests.conftest_master import REPO

    cache, res = cached_optimum
    out = tmp_path / "ol3d"
    p = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(REPO / "ssp" / "open_loop_3d.ssd"),
                        "--fmu-dir", str(Path(built_fmus["Vehicle"]).parent), "--out", str(out), "--no-plot",
                        "--set", f"openloop.cache_dir={cache}"], cwd=tmp_path, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"), timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    s = json.loads((out / "summary.json").read_text())
    flown = fly_open_loop(res)  # the same 400 + 400 steps in-process
    assert s["final_time_s"] == pytest.approx(flown["t_f_s"], abs=1e-9)
    assert s["final_weight_lb"] == pytest.approx(flown["weight_f_lb"], abs=1e-6)
    with open(out / "trajectory.csv") as fh:
        last = list(csv.DictReader(fh))[-1]
    assert float(last["vehicle.inclination_at_cutoff_deg [deg]"]) == pytest.approx(flown["inclination_deg"], abs=1e-9)
    assert float(last["vehicle.V_inertial_at_cutoff_ft_s [ft/s]"]) == pytest.approx(P.V_f_ft_s, abs=1e-6)
    assert float(last["vehicle.gamma_inertial_at_cutoff_deg [deg]"]) == pytest.approx(
        flown["dgamma_inertial_deg"], abs=1e-9)
