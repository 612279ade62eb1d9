"""The Vehicle FMU's 3-D option (parameter model_3d) driven by fmpy.

References: the 2-D path of the same FMU (the report's case: equator, due east,
no Earth rate must give the same numbers), and fmus/vehicle/integrate3d.py run
in-process (the FMU is a thin adapter), whose physics tests/test_vehicle_model3d.py
checks against Newton's law in inertial coordinates.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard

from fmus.vehicle import integrate3d, model, model3d
from fmus.vehicle.model import VehicleData

D = VehicleData()
OUT = ["h_ft", "V_ft_s", "gamma_deg", "theta_deg", "weight_lb", "stage"]


def _grid():
    return np.concatenate((np.linspace(35.0, D.t_stage_s, 101), np.linspace(D.t_stage_s, 380.0, 101)[1:]))


def _alpha_deg(t, gamma_deg):
    """alpha = theta_p(t) - gamma with a linear pitch program (reaches 25,770 ft/s), deg."""
    return float(np.clip(58.0 - 88.0 * (t - 35.0) / 340.0 - gamma_deg, -11.0, 11.0))


def _fly(inst, bank_deg=0.0, names=OUT):
    grid = _grid()
    rows = [[inst.get(n) for n in names]]
    for a, b in zip(grid[:-1], grid[1:]):
        inst.set(alpha_deg=_alpha_deg(a, inst.get("gamma_deg")), bank_deg=bank_deg)
        inst.do_step(float(a), float(b - a))
        rows.append([inst.get(n) for n in names])
    return np.array(rows, dtype=float)


def test_report_case_through_the_3d_code_path_equals_the_2d_fmu(built_fmus, fmu_instance):
    two = fmu_instance(built_fmus["Vehicle"], "two_d")
    three = fmu_instance(built_fmus["Vehicle"], "three_d")
    two.initialize(35.0)
    three.initialize(35.0, {"model_3d": True, "launch_longitude_deg": -79.0})  # theta0_deg of the 2-D case
    y2, y3 = _fly(two), _fly(three)
    np.testing.assert_array_equal(y3, y2)  # the same floating-point numbers
    assert two.get("burning") is False and three.get("burning") is False  # both reached V_f
    for n in ("h_at_cutoff_ft", "gamma_at_cutoff_deg", "weight_at_cutoff_lb", "cutoff_time_out_s"):
        assert three.get(n) == two.get(n), n
    assert three.get("inclination_at_cutoff_deg") == pytest.approx(0.0, abs=1e-9)
    assert three.get("heading_deg") == pytest.approx(90.0, abs=1e-9)
    assert two.get("heading_deg") == 90.0 and two.get("latitude_deg") == 0.0


def test_rotating_flight_equals_the_in_process_3d_plant(built_fmus, fmu_instance):
    w = model3d.EARTH_RATE_RAD_S
    inst = fmu_instance(built_fmus["Vehicle"], "rotating")
    inst.initialize(35.0, {"model_3d": True, "launch_latitude_deg": 28.5, "launch_longitude_deg": -80.6,
                           "heading0_deg": 60.0, "earth_rate_rad_s": w})
    names = ["h_ft", "latitude_deg", "longitude_deg", "V_ft_s", "gamma_deg", "heading_deg", "mass_slug",
             "V_inertial_ft_s", "inclination_deg"]
    y_fmu = _fly(inst, bank_deg=5.0, names=names)
    s = integrate3d.initial_state(35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0,
                                  math.radians(58.0), math.radians(60.0),
                                  model.mass_from_weight_slug(3021107.44, D), D)
    grid = _grid()
    for k, (a, b) in enumerate(zip(grid[:-1], grid[1:])):
        s = integrate3d.step(s, float(b - a), math.radians(_alpha_deg(a, math.degrees(s.gamma_rad))),
                             math.radians(5.0), D, omega_rad_s=w, cutoff_velocity_ft_s=25770.0).state
        row = y_fmu[k + 1]
        np.testing.assert_allclose(row[[0, 3, 6]], [s.h_ft, s.V_ft_s, s.m_slug], rtol=1e-12)
        np.testing.assert_allclose(np.radians(row[[1, 2, 4, 5]]), [s.lat_rad, s.lon_rad, s.gamma_rad, s.chi_rad],
                                   rtol=1e-12, atol=1e-14)
        V_I, _, chi_I = model3d.inertial_velocity(s.h_ft, s.lat_rad, s.V_ft_s, s.gamma_rad, s.chi_rad, D, w)
        assert row[7] == pytest.approx(float(V_I), rel=1e-12)
        assert row[8] == pytest.approx(math.degrees(float(model3d.inclination_rad(s.lat_rad, chi_I))), abs=1e-9)
    # The cut-off is on the inertial speed (the orbit's), which Earth rotation makes larger than V.
    assert inst.get("burning") is False
    assert inst.get("V_inertial_at_cutoff_ft_s") == pytest.approx(25770.0, abs=1e-6)
    assert inst.get("V_at_cutoff_ft_s") < 25770.0 - 500.0


def test_bad_3d_parameter_and_bank_input_are_refused_by_name(built_fmus, fmu_instance):
    inst = fmu_instance(built_fmus["Vehicle"], "bad_latitude")
    inst.initialize(35.0, {"model_3d": True, "launch_latitude_deg": 95.0})
    with pytest.raises(FMICallException) as exc:
        inst.do_step(35.0, 0.5)
    assert exc.value.status == fmi2Discard
    assert any("launch_latitude_deg = 95.0" in m for _, _, m in inst.messages), inst.messages
    ok = fmu_instance(built_fmus["Vehicle"], "bad_bank")
    ok.initialize(35.0, {"model_3d": True})
    ok.set(bank_deg=float("nan"))
    with pytest.raises(FMICallException):
        ok.do_step(35.0, 0.5)
    assert any("input bank_deg = nan" in m for _, _, m in ok.messages), ok.messages
    assert ok.get("h_ft") == 9406.0  # state kept
