"""Closed loop of the Vehicle and Guidance FMUs in their 3-D options (fmpy, a Gauss-Seidel loop with the
master's schedule), against the same loop run in-process (fmus.guidance.simulate_3d.fly_3d)."""
import math

import pytest

from fmus.guidance.bvp_3d import Targets3D
from fmus.guidance.law_3d import GuidanceLaw3D
from fmus.guidance.simulate_3d import fly_3d
from fmus.vehicle import integrate3d, model3d
from fmus.vehicle.model import VehicleData

W = model3d.EARTH_RATE_RAD_S
LAUNCH = {"model_3d": True, "launch_latitude_deg": 28.5, "launch_longitude_deg": -80.6, "heading0_deg": 90.0,
          "earth_rate_rad_s": W}
IN = ("h_ft", "V_ft_s", "gamma_deg", "weight_lb", "latitude_deg", "longitude_deg", "heading_deg")


def test_due_east_closed_loop_through_the_fmus_equals_the_in_process_loop(built_fmus, fmu_instance):
    veh = fmu_instance(built_fmus["Vehicle"], "vehicle")
    gui = fmu_instance(built_fmus["Guidance"], "guidance")
    veh.initialize(35.0, {**LAUNCH, "cutoff_velocity_ft_s": 25770.0})
    gui.initialize(35.0, {"model_3d": True, "inclination_f_deg": 28.5, "earth_rate_rad_s": W,
                          **{n: veh.get(n) for n in IN}})
    t, ts, n = 35.0, VehicleData().t_stage_s, 400

    def step(dt):
        nonlocal t
        gui.set(**{k: veh.get(k) for k in IN})
        gui.do_step(t, dt)
        veh.set(alpha_deg=gui.get("alpha_deg"), bank_deg=gui.get("bank_deg"))
        veh.do_step(t, dt)
        t += dt
        return not veh.get("burning")

    done = False
    for k in range(1, n + 1):
        if step((ts if k == n else 35.0 + k * (ts - 35.0) / n) - t):
            done = True
            break
    for j in range(n):
        if done:
            break
        done = step((gui.get("t_f_pred_s") - t) / (n - j))
    for _ in range(50):
        if done:
            break
        done = step(0.5)
    assert done
    d = VehicleData()
    law = GuidanceLaw3D("zeroth", Targets3D(inclination_rad=math.radians(28.5)), d, W)
    st = integrate3d.initial_state(35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0, math.radians(58.0),
                                   math.radians(90.0), 3021107.44 / d.g_s_ft_s2, d)
    ref = fly_3d(law, st, d, W)
    assert veh.get("cutoff_time_out_s") == pytest.approx(ref.t_f_s, abs=1e-6)
    assert veh.get("weight_at_cutoff_lb") == pytest.approx(ref.weight_f_lb, abs=1e-3)
    assert veh.get("inclination_at_cutoff_deg") == pytest.approx(28.5, abs=1e-5)
    assert gui.get("status") in (0, 3)
