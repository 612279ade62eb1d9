"""The Vehicle FMU's tunable ``isp_scale`` (engine what-if, report chapter 9), FMI 2.0 and FMI 3.0.

References: the in-process plant (:func:`fmus.vehicle.integrate.step`, 2-D, and
:func:`fmus.vehicle.integrate3d.step`, 3-D) flown with the nominal data up to
the switch time and with :func:`fmus.vehicle.model.with_isp_scale`'s data from
it on (the FMU is a thin adapter: equal to the last bit); the model's thrust
formula (section 3.2) for the published ``thrust_lbf``; the same FMU flown
straight for the FMU-state round trips.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from fmus.vehicle import integrate3d, model
from fmus.vehicle.integrate import initial_state, step
from tests.conftest import alpha_schedule_deg
from tests.fmi_driver import Fmu

D = model.VehicleData()
K = 0.99  # a 1 % I_sp loss
T_SWITCH_S = 200.0
#: 0.5 s steps from 35 s (the step 153.5 -> 154.0 s straddles staging at 153.54 s) to 320 s.
GRID = 35.0 + 0.5 * np.arange(571)
#: Reached at about 296 s on this schedule: the velocity cut-off happens after the switch, then a coast.
V_CUT_FT_S = 17000.0
DISCARD = 2  # fmi2Discard == fmi3Discard
ERROR = 3  # fmi2Error == fmi3Error: the status of the log message of a refused step
OUT = ("time_s", "h_ft", "V_ft_s", "gamma_deg", "theta_deg", "mass_slug", "weight_lb", "stage", "burning",
       "thrust_lbf", "cutoff_time_out_s", "weight_at_cutoff_lb")


@pytest.fixture(params=["fmi2", "fmi3"])
def vehicle_fmu(request, built_fmus, built_fmus3):
    """The built Vehicle FMU of one FMI version."""
    return (built_fmus if request.param == "fmi2" else built_fmus3)["Vehicle"]


def _instance(path, name, **parameters):
    inst = Fmu(path, name)
    inst.initialize(35.0, dict(cutoff_velocity_ft_s=V_CUT_FT_S, **parameters))
    return inst


def _outputs(inst):
    return tuple(inst.get(n) for n in OUT)


def _fly(inst, grid, switch=None):
    """doStep along ``grid`` (alpha from the test schedule); ``switch = (t, k)`` sets isp_scale = k before the
    step that starts at t. The outputs after every step."""
    rows = []
    for a, b in zip(grid[:-1], grid[1:]):
        if switch is not None and a == switch[0]:
            inst.set(isp_scale=switch[1])
        inst.set(alpha_deg=float(alpha_schedule_deg(a)))
        inst.do_step(float(a), float(b - a))
        rows.append(_outputs(inst))
    return rows


def _in_process(grid, switch_t_s=None, k=K, scaled_from_t0=False, back_at_s=math.inf):
    """The 2-D plant in-process with the data of ``with_isp_scale(D, k)`` from ``switch_t_s`` on (nominal again
    from ``back_at_s`` on)."""
    scaled = model.with_isp_scale(D, k)
    s = initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                      model.mass_from_weight_slug(3021107.44, D), D)
    cut = None
    rows = []
    for a, b in zip(grid[:-1], grid[1:]):
        data = scaled if scaled_from_t0 or (switch_t_s is not None and switch_t_s <= a < back_at_s) else D
        r = step(replace(s, t_s=float(a)), float(b - a), math.radians(float(alpha_schedule_deg(a))), data,
                 cutoff_velocity_ft_s=V_CUT_FT_S)
        s = r.state
        cut = r.cutoff_state if r.cutoff_state is not None else cut
        thrust = float(model.thrust_lbf(s.h_ft, data.engines(s.stage), data)) if s.burning else 0.0
        rows.append((s.t_s, s.h_ft, s.V_ft_s, math.degrees(s.gamma_rad), math.degrees(s.theta_rad), s.m_slug,
                     float(model.weight_lb(s.m_slug, D)), s.stage, s.burning, thrust,
                     -1.0 if cut is None else cut.cutoff_time_s,
                     0.0 if cut is None else float(model.weight_lb(cut.m_slug, D))))
    return rows


# ----------------------------------------------------------------------
def test_isp_scale_set_at_200_s_equals_the_in_process_plant_switching_data_at_200_s(vehicle_fmu):
    """Re-fly: set isp_scale = 0.99 between the steps at 200 s; every output equals the in-process plant that
    flies with_isp_scale(D, 0.99) from 200 s on, to the last bit, through staging, the cut-off and the coast."""
    inst = _instance(vehicle_fmu, "isp_switch")
    try:
        fmu = _fly(inst, GRID, switch=(T_SWITCH_S, K))
        ref = _in_process(GRID, T_SWITCH_S)
        assert fmu == ref
        info = [m for m in inst.messages if "isp_scale = 0.99 from this step on" in m[-1]]
        assert len(info) <= 1  # FMI 2.0 here has no logger callback (fmpy prints); FMI 3.0 collects it
        assert not [m for m in inst.messages if m[0] >= ERROR], inst.messages
    finally:
        inst.free()
    nominal = _in_process(GRID)
    i200 = int(np.searchsorted(GRID, T_SWITCH_S))  # rows[i] is the state at GRID[i + 1]
    assert fmu[:i200] == nominal[:i200]  # identical before the switch
    assert fmu[i200][2] < nominal[i200][2]  # 1 % less vacuum thrust: slower from the first step on
    assert fmu[i200][5] == pytest.approx(nominal[i200][5], rel=1e-15)  # the same mass flow
    # V_cut is reached later. Independent estimate: the speed lost from 200 s is (1 - k) I_sp g_s ln(m_200 / m_cut)
    # (the rocket equation of the lost thrust at the same mass flow), made up at the acceleration near cut-off.
    m200, m_cut = nominal[i200 - 1][5], nominal[-1][11] / D.g_s_ft_s2
    dv_lost_ft_s = (1.0 - K) * D.isp_s * D.g_s_ft_s2 * math.log(m200 / m_cut)
    j = max(i for i, row in enumerate(fmu) if row[8])  # the last burning row
    accel_ft_s2 = (fmu[j][2] - fmu[j - 1][2]) / 0.5
    assert fmu[-1][10] - nominal[-1][10] == pytest.approx(dv_lost_ft_s / accel_ft_s2, rel=0.05)  # 0.75 s


def test_isp_scale_set_before_initialization_applies_from_t0(vehicle_fmu):
    inst = Fmu(vehicle_fmu, "isp_t0")
    try:  # the thrust read in initialization mode is already the scaled one (a calculated output)
        inst.set(isp_scale=K, cutoff_velocity_ft_s=V_CUT_FT_S)
        if inst.version == "3.0":
            inst.fmu.enterInitializationMode(startTime=35.0)
        else:
            inst.fmu.setupExperiment(startTime=35.0)
            inst.fmu.enterInitializationMode()
        during = inst.get("thrust_lbf")
        inst.fmu.exitInitializationMode()
        assert during == inst.get("thrust_lbf") == float(model.thrust_lbf(9406.0, 10, model.with_isp_scale(D, K)))
        grid = GRID[:200]
        assert _fly(inst, grid) == _in_process(grid, scaled_from_t0=True)
    finally:
        inst.free()


def test_isp_scale_one_set_in_flight_changes_nothing(vehicle_fmu):
    inst = _instance(vehicle_fmu, "isp_one")
    try:
        assert _fly(inst, GRID[:400], switch=(T_SWITCH_S, 1.0)) == _in_process(GRID[:400])
    finally:
        inst.free()


def _serialize(inst, state):
    return inst.fmu.serializeFMUState(state)  # fmpy: the FMI 3.0 spelling on both versions


def _deserialize(inst, blob):
    return inst.fmu.deserializeFMUState(blob)


def test_fmu_state_round_trip_carries_a_changed_isp_scale(vehicle_fmu):
    """States taken before the change, with the change pending (set, no step yet) and after it: each restores
    its own isp_scale and data (in memory and serialized), and the steps that follow are those of a straight
    flight with that history."""
    i200 = int(np.searchsorted(GRID, T_SWITCH_S))
    tail = GRID[i200:i200 + 7]
    ref_nominal = _in_process(GRID[:i200 + 7])[i200:]
    ref_scaled = _in_process(GRID[:i200 + 7], T_SWITCH_S)[i200:]
    inst = _instance(vehicle_fmu, "isp_state")
    try:
        _fly(inst, GRID[:i200 + 1])
        before = inst.get_state()
        inst.set(isp_scale=K)
        pending = inst.get_state()
        assert _fly(inst, tail[:3]) == ref_scaled[:2]
        after = inst.get_state()  # isp_scale 0.99 applied by the step at 200 s
        assert _fly(inst, tail[2:]) == ref_scaled[2:]
        for label, state in (("before", before), ("pending", pending), ("after", after)):
            for restored in (state, _deserialize(inst, _serialize(inst, state))):
                inst.set_state(restored)
                if label == "before":
                    assert inst.get("isp_scale") == 1.0
                    assert _fly(inst, tail) == ref_nominal, label
                elif label == "pending":
                    assert inst.get("isp_scale") == K
                    assert _fly(inst, tail) == ref_scaled, label
                else:
                    assert inst.get("isp_scale") == K
                    assert _fly(inst, tail[2:]) == ref_scaled[2:], label
        # back to 1.0 from the saved 0.99: the nominal data again (from the nominal data, not compounded)
        inst.set_state(after)
        inst.set(isp_scale=1.0)
        assert _fly(inst, tail[2:]) == _in_process(GRID[:i200 + 7], T_SWITCH_S, back_at_s=tail[2])[i200 + 2:]
        assert not [m for m in inst.messages if m[0] >= ERROR], inst.messages
    finally:
        inst.free()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 0.0, -0.5, 1.6])
def test_bad_isp_scale_discards_the_step_names_it_and_keeps_the_state(built_fmus, built_fmus3, fmu_instance, bad):
    """FMI 2.0 (the master's instance layer, which collects the log) and FMI 3.0: the step is discarded, the
    error names isp_scale, its value and the range, the outputs stay; a good value then continues exactly."""
    from tests.conftest import FmuInstance  # noqa: F401 (the type of fmu_instance's instances)

    i = 40
    ref = _in_process(GRID[:i + 3], GRID[i])
    v2 = fmu_instance(built_fmus["Vehicle"], "isp_bad2")
    v2.initialize(35.0, {"cutoff_velocity_ft_s": V_CUT_FT_S})
    v3 = _instance(built_fmus3["Vehicle"], "isp_bad3")
    try:
        for inst in (v2, v3):
            _fly(inst, GRID[:i + 1])
            before = _outputs(inst)
            n = len(inst.messages)
            inst.set(isp_scale=bad)
            inst.set(alpha_deg=float(alpha_schedule_deg(GRID[i])))
            for _ in range(2):  # refused again while the value stays bad
                with pytest.raises(FMICallException) as exc:
                    inst.do_step(float(GRID[i]), 0.5)
                assert exc.value.status == DISCARD
            new = [m[-1] for m in inst.messages[n:] if m[0] == ERROR]
            assert len(new) == 2 and all("isp_scale" in m and repr(float(bad)) in m and "0 < isp_scale <= 1.5" in m
                                         for m in new), new
            assert _outputs(inst) == before
            assert inst.get("isp_scale") != inst.get("isp_scale") if math.isnan(bad) else inst.get("isp_scale") == bad
            assert _fly(inst, GRID[i:i + 3], switch=(GRID[i], K)) == ref[i:]
    finally:
        v3.free()


def test_bad_isp_scale_at_initialization_fails_it_naming_the_parameter(built_fmus, fmu_instance):
    inst = fmu_instance(built_fmus["Vehicle"], "isp_bad_init")
    inst.initialize(35.0, {"isp_scale": 2.0})
    words = ["initialization failed", "parameter isp_scale = 2.0", "0 < isp_scale <= 1.5"]
    assert any(s == ERROR and all(w in m for w in words) for s, _, m in inst.messages), inst.messages
    with pytest.raises(FMICallException):
        inst.do_step(35.0, 0.5)


def test_isp_scale_in_the_3d_path_equals_the_in_process_3d_plant(vehicle_fmu):
    """model_3d: the same switch at 200 s over a rotating Earth, against integrate3d.step with the scaled data."""
    w = 7.292115e-5
    inst = Fmu(vehicle_fmu, "isp_3d")
    names = ("time_s", "h_ft", "latitude_deg", "longitude_deg", "V_ft_s", "gamma_deg", "heading_deg", "mass_slug")
    try:
        inst.initialize(35.0, {"model_3d": True, "launch_latitude_deg": 28.5, "launch_longitude_deg": -80.6,
                               "heading0_deg": 60.0, "earth_rate_rad_s": w, "bank_deg": 3.0})
        s = integrate3d.initial_state(35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0,
                                      math.radians(58.0), math.radians(60.0),
                                      model.mass_from_weight_slug(3021107.44, D), D)
        scaled = model.with_isp_scale(D, K)
        grid = GRID[:500]
        for a, b in zip(grid[:-1], grid[1:]):
            if a == T_SWITCH_S:
                inst.set(isp_scale=K)
            alpha = float(alpha_schedule_deg(a))
            inst.set(alpha_deg=alpha)
            inst.do_step(float(a), float(b - a))
            data = scaled if a >= T_SWITCH_S else D
            s = integrate3d.step(integrate3d.PlantState3D(float(a), *[getattr(s, f) for f in (
                "h_ft", "lat_rad", "lon_rad", "V_ft_s", "gamma_rad", "chi_rad", "m_slug", "stage", "burning",
                "cutoff_time_s")]), float(b - a), math.radians(alpha), math.radians(3.0), data, omega_rad_s=w,
                cutoff_velocity_ft_s=25770.0).state
            assert tuple(inst.get(n) for n in names) == (
                s.t_s, s.h_ft, math.degrees(s.lat_rad), math.degrees(s.lon_rad), s.V_ft_s, math.degrees(s.gamma_rad),
                math.degrees(s.chi_rad), s.m_slug), a
        assert inst.get("thrust_lbf") == float(model.thrust_lbf(s.h_ft, 3, scaled))
    finally:
        inst.free()


def test_a_state_of_the_layout_before_isp_scale_is_refused_in_process():
    """Layout version 1 (no _nominal_data, _isp_scale) is refused, naming both versions; nothing changes."""
    from fmus.common import state as fmu_state
    from fmus.vehicle.vehicle_fmu import Vehicle

    v = Vehicle(instance_name="v_layout")
    v.setup_experiment(35.0)
    v.exit_initialization_mode()
    payload = {"variables": {var.name: getattr(v, var.name) for var in v.VARIABLES if var.name != "isp_scale"},
               "internal": {a: getattr(v, a) for a in ("_start_time_s", "_data", "_state", "_cutoff_state",
                                                       "_error", "_initialized")}}
    old = fmu_state.pack("Vehicle", 1, payload, v._fingerprint())
    before = v._capture_state()
    why = v._restore_state(old)
    assert "Vehicle FMU state layout version 1, this FMU reads version 2" in why
    assert v._capture_state() == before
    assert v.do_step(35.0, 0.5) is False
    assert v._restore_state(before) is None and v.do_step(35.0, 0.5) is True
