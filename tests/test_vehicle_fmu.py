"""The built Vehicle FMU driven by fmpy's FMU2Slave.

References: advance() run in-process (the FMU is a thin adapter: equal to
round-off), and scipy's DOP853 on the same alpha schedule within the RK4 bound
derived in tests/test_integrate.py (Richardson on step halving).
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Discard

from fmus.vehicle import model
from fmus.vehicle.integrate import advance, initial_state
from fmus.vehicle.model import VehicleData
from tests.conftest import THETA0_DEG

D = VehicleData()
STATE_OUTPUTS = ["h_ft", "V_ft_s", "gamma_deg", "theta_deg", "mass_slug"]
ERROR = 3  # fmi2Error: the status of the log messages of a refused step


@pytest.fixture
def vehicle(built_fmus, fmu_instance):
    """A factory of Vehicle instances, initialized at t0 = 35 s with optional parameters."""
    def make(name="vehicle", start_time=35.0, **parameters):
        inst = fmu_instance(built_fmus["Vehicle"], name)
        inst.initialize(start_time, parameters)
        return inst
    return make


def fly(inst, grid, alphas_deg):
    """doStep over ``grid`` with alpha per step; return the state outputs at every point."""
    out = [[inst.get(n) for n in STATE_OUTPUTS]]
    for a, b, alpha in zip(grid[:-1], grid[1:], alphas_deg):
        inst.set(alpha_deg=float(alpha))
        inst.do_step(float(a), float(b - a))
        out.append([inst.get(n) for n in STATE_OUTPUTS])
    return np.array(out)


def as_fmu_units(y):
    """(h, V, gamma rad, theta rad, m) -> (h, V, gamma deg, theta deg, m) as the FMU outputs them."""
    y = np.array(y, dtype=float)
    y[..., 2:4] = np.degrees(y[..., 2:4])
    return y


def in_process(y0, grid, alphas_deg, substeps=1, **kw):
    s = initial_state(grid[0], *y0, D)
    out = [s.y()]
    for a, b, alpha in zip(grid[:-1], grid[1:], alphas_deg):
        s = advance(replace(s, t_s=float(a)), float(b - a), math.radians(float(alpha)), D,
                    substeps=substeps, **kw)
        out.append(s.y())
    return np.array(out)


# ----------------------------------------------------------------------
@pytest.fixture(scope="module")
def fmu_flight(built_fmus, vehicle_reference):
    """The FMU flown on the reference schedule (one instance for the module's checks)."""
    from tests.conftest import FmuInstance

    ref = vehicle_reference
    with FmuInstance(built_fmus["Vehicle"], "flight") as inst:
        inst.initialize(35.0)
        y = fly(inst, ref.grid, ref.alphas_deg)
        final = inst.get_many(["stage", "burning", "weight_lb", "downrange_ft", "time_s", "thrust_lbf",
                               "lift_lbf", "drag_lbf", "q_lbf_ft2", "mach", "cutoff_time_out_s"])
        messages = list(inst.messages)
    return y, final, messages


def test_fmu_equals_advance_in_process_to_round_off(vehicle_reference, fmu_flight):
    ref = vehicle_reference
    y_fmu, final, _ = fmu_flight
    y_py = as_fmu_units(in_process(ref.y0, ref.grid, ref.alphas_deg))
    np.testing.assert_allclose(y_fmu, y_py, rtol=1e-13, atol=1e-12)
    assert final["stage"] == 2 and final["burning"] is True
    assert final["time_s"] == 300.0


@pytest.mark.parametrize("when", ["i150", "i300"])
def test_fmu_matches_dop853_at_150_and_300_s_within_rk4_bound(vehicle_reference, fmu_flight, when):
    ref = vehicle_reference
    i = getattr(ref, when)
    y_fmu = fmu_flight[0][i]
    y_ref = as_fmu_units(ref.states[i])
    y_half = as_fmu_units(in_process(ref.y0, ref.grid[:i + 1], ref.alphas_deg[:i], substeps=2)[-1])
    # Bound of tests/test_integrate.py: 1.5 (16/15) |y_h - y_h/2| + 10 rtol_ref |y| + round-off.
    bound = 1.5 * (16 / 15) * np.abs(y_fmu - y_half) + 1e-10 * np.abs(y_ref) + 1e-12 * np.array(
        [1e6, 3e4, 60.0, 60.0, 1e5])
    assert np.all(np.abs(y_fmu - y_ref) <= bound), f"{np.abs(y_fmu - y_ref)} > {bound}"


def test_fmu_derived_outputs_at_300_s_from_model_functions(vehicle_reference, fmu_flight):
    ref = vehicle_reference
    y, final, messages = fmu_flight
    h, V, gamma_deg, theta_deg, m = y[-1]
    alpha = math.radians(ref.alphas_deg[-1])  # forces at the end of the step with its alpha
    lift, drag = model.aero_forces_lbf(h, V, alpha, D)
    assert final["lift_lbf"] == pytest.approx(lift, rel=1e-12)
    assert final["drag_lbf"] == pytest.approx(drag, rel=1e-12)
    assert final["thrust_lbf"] == pytest.approx(model.thrust_lbf(h, 3, D), rel=1e-12)
    assert final["q_lbf_ft2"] == pytest.approx(0.5 * model.density_slug_ft3(h, D) * V * V, rel=1e-12)
    assert final["mach"] == pytest.approx(V / model.speed_of_sound_ft_s(h, D), rel=1e-12)
    assert final["weight_lb"] == pytest.approx(m * 32.174, rel=1e-14)
    assert final["downrange_ft"] == pytest.approx(D.r_e_ft * math.radians(theta_deg - THETA0_DEG), rel=1e-9)
    assert final["cutoff_time_out_s"] == -1.0
    # Weight after staging: Table 3.1 / ERRATA item 2 flows (closed form (3.28) with the drop).
    assert final["weight_lb"] == pytest.approx(1205010.0 - 4047.28 * (300.0 - 153.54), abs=25.0)
    assert any("staging at t = 153.54 s" in msg for _, _, msg in messages)


def test_initial_values_are_the_initial_state(built_fmus, fmu_instance):
    """Outputs read in initialization mode (FMI 2.0 initial="calculated") are the default initial state;
    the model description gives start values only to the exact ones (no cut-off yet)."""
    from fmpy import read_model_description

    md = read_model_description(str(built_fmus["Vehicle"]))
    declared = {v.name: (v.initial, v.start) for v in md.modelVariables if v.causality == "output"}
    assert declared["h_ft"] == ("calculated", None) and declared["stage"] == ("calculated", None)
    assert declared["cutoff_time_out_s"] == ("exact", "-1.0") or float(declared["cutoff_time_out_s"][1]) == -1.0
    inst = fmu_instance(built_fmus["Vehicle"], "initial")
    inst.fmu.setupExperiment(startTime=35.0)
    inst.fmu.enterInitializationMode()
    start = inst.get_many(declared)
    m0 = model.mass_from_weight_slug(3021107.44, D)
    assert start["h_ft"] == 9406.0 and start["V_ft_s"] == 660.0
    assert start["gamma_deg"] == pytest.approx(58.0, rel=1e-15)
    assert start["theta_deg"] == pytest.approx(-79.0, rel=1e-15)
    assert start["weight_lb"] == pytest.approx(3021107.44, rel=1e-15)
    assert start["mass_slug"] == pytest.approx(m0, rel=1e-15)
    assert start["downrange_ft"] == 0.0 and start["time_s"] == 35.0
    assert start["stage"] == 1 and start["burning"] is True
    assert start["cutoff_time_out_s"] == -1.0
    assert start["V_at_cutoff_ft_s"] == 0.0 and start["weight_at_cutoff_lb"] == 0.0
    assert start["thrust_lbf"] == pytest.approx(model.thrust_lbf(9406.0, 10, D), rel=1e-12)


def test_velocity_cutoff_through_the_fmu(vehicle):
    inst = vehicle("cut", cutoff_velocity_ft_s=3000.0)
    t, dt = 35.0, 1.0
    while inst.get("burning"):
        inst.set(alpha_deg=5.0)
        inst.do_step(t, dt)
        t += dt
        assert t < 153.0
    t_c = inst.get("cutoff_time_out_s")
    assert t - dt < t_c < t and inst.get("thrust_lbf") == 0.0
    m_c = inst.get("mass_slug")
    assert m_c == pytest.approx(model.mass_slug(t_c, 35.0, model.mass_from_weight_slug(3021107.44, D), D),
                                rel=1e-12)
    # The state at the cut-off instant: V = V_cut (located inside the step), weight there.
    assert inst.get("V_at_cutoff_ft_s") == pytest.approx(3000.0, rel=1e-9)
    assert inst.get("weight_at_cutoff_lb") == pytest.approx(m_c * D.g_s_ft_s2, rel=1e-14)
    assert inst.get("V_ft_s") != inst.get("V_at_cutoff_ft_s")  # the coast after it, to the step's end
    h_c, gamma_c = inst.get("h_at_cutoff_ft"), inst.get("gamma_at_cutoff_deg")
    inst.do_step(t, dt)  # the coast goes on: no mass flow
    assert inst.get("mass_slug") == m_c and inst.get("time_s") == t + dt
    assert (inst.get("h_at_cutoff_ft"), inst.get("gamma_at_cutoff_deg")) == (h_c, gamma_c)


# ----------------------------------------------------------------------
# Bad input: doStep discards, the log names the variable and the value, the state is kept

def _refused(inst, t, dt, words):
    before = [inst.get(n) for n in STATE_OUTPUTS + ["time_s"]]
    n_msgs = len(inst.messages)
    with pytest.raises(FMICallException) as exc:
        inst.do_step(t, dt)
    assert exc.value.status == fmi2Discard
    new = inst.messages[n_msgs:]
    assert any(status == ERROR and all(w in msg for w in words) for status, _, msg in new), new
    assert [inst.get(n) for n in STATE_OUTPUTS + ["time_s"]] == before
    return new


@pytest.mark.parametrize("alpha, words", [(math.nan, ["alpha_deg", "nan"]), (math.inf, ["alpha_deg", "inf"]),
                                          (-math.inf, ["alpha_deg", "-inf"]), (400.0, ["alpha_deg", "400.0"])])
def test_bad_alpha_discards_with_message_and_keeps_state(vehicle, alpha, words):
    inst = vehicle()
    inst.set(alpha_deg=2.0)
    inst.do_step(35.0, 0.5)
    inst.set(alpha_deg=alpha)
    _refused(inst, 35.5, 0.5, words)
    # Recovers: a good input continues from the kept state, as advance() does.
    inst.set(alpha_deg=2.0)
    inst.do_step(35.5, 0.5)
    y0 = np.array([9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                   model.mass_from_weight_slug(3021107.44, D)])
    expected = as_fmu_units(in_process(y0, np.array([35.0, 35.5, 36.0]), [2.0, 2.0])[-1])
    np.testing.assert_allclose([inst.get(n) for n in STATE_OUTPUTS], expected, rtol=1e-14)


@pytest.mark.parametrize("parameters, words", [
    (dict(h0_ft=math.nan), ["h0_ft", "nan"]),
    (dict(s_ref_ft2=math.nan), ["s_ref_ft2", "nan"]),
    (dict(weight0_lb=-1000.0), ["weight0_lb", "-1000.0"]),
    (dict(isp_s=0.0), ["isp_s", "0.0"]),
    (dict(substeps=0), ["substeps", "0"]),
    (dict(substeps=10**9), ["substeps", "1000000000", "<= 1000"]),  # issue 15: unbounded work
])
def test_bad_parameter_discards_every_step_with_message(vehicle, parameters, words):
    inst = vehicle("bad", **parameters)
    assert any(s == ERROR and all(w in m for w in words) for s, _, m in inst.messages), inst.messages
    _refused(inst, 35.0, 0.5, words)


def test_out_of_range_alpha_at_initialization_gives_finite_outputs_then_discards(vehicle):
    """Issue 15: alpha_deg = 1e300 set before initialization put inf forces in the outputs."""
    inst = vehicle("big", alpha_deg=1e300)
    assert all(math.isfinite(inst.get(n)) for n in ("lift_lbf", "drag_lbf", "thrust_lbf"))
    _refused(inst, 35.0, 0.5, ["alpha_deg", "1e+300", "<= 180"])


def test_start_time_other_than_t0_discards(vehicle):
    inst = vehicle("t", start_time=0.0)
    _refused(inst, 0.0, 0.5, ["startTime = 0.0", "t0_s = 35.0"])


def test_step_far_below_ground_discards(vehicle):
    inst = vehicle("dive", gamma0_deg=-80.0)
    inst.set(alpha_deg=0.0)
    _refused(inst, 35.0, 30.0, ["h_ft", "below the ground"])
    inst.do_step(35.0, 0.5)  # a short step is fine (h about 9000 ft)
    assert 0.0 < inst.get("h_ft") < 9406.0


def test_wrong_communication_point_discards(vehicle):
    inst = vehicle()
    _refused(inst, 36.0, 0.5, ["currentCommunicationPoint = 36.0", "t = 35.0"])


# ----------------------------------------------------------------------
# Instances

def test_two_instances_in_one_process_do_not_interfere(vehicle):
    a = vehicle("a")
    b = vehicle("b", h0_ft=12000.0)
    y0 = np.array([9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                   model.mass_from_weight_slug(3021107.44, D)])
    grid = np.linspace(35.0, 45.0, 21)
    for t0, t1 in zip(grid[:-1], grid[1:]):  # interleaved steps with different inputs
        a.set(alpha_deg=1.0)
        b.set(alpha_deg=7.0)
        a.do_step(t0, t1 - t0)
        b.do_step(t0, t1 - t0)
    ya = [a.get(n) for n in STATE_OUTPUTS]
    yb = [b.get(n) for n in STATE_OUTPUTS]
    ea = as_fmu_units(in_process(y0, grid, [1.0] * 20)[-1])
    y0b = y0.copy()
    y0b[0] = 12000.0
    eb = as_fmu_units(in_process(y0b, grid, [7.0] * 20)[-1])
    np.testing.assert_allclose(ya, ea, rtol=1e-14)
    np.testing.assert_allclose(yb, eb, rtol=1e-14)
    assert abs(ya[2] - yb[2]) > 1.0  # really different flights


def test_free_and_instantiate_again(built_fmus, fmu_instance):
    from tests.conftest import FmuInstance

    results = []
    for k in range(2):
        inst = FmuInstance(built_fmus["Vehicle"], f"again{k}")
        assert inst.get("h_ft") == 9406.0  # fresh start values
        inst.initialize(35.0)
        inst.set(alpha_deg=3.0)
        inst.do_step(35.0, 1.0)
        results.append([inst.get(n) for n in STATE_OUTPUTS])
        inst.free()
    assert results[0] == results[1]


def test_log_messages_reach_the_instance_that_sent_them(vehicle):
    # pythonfmu 0.7.0 hands every message to the logger of the instance created
    # last; the test driver (like the master) routes them by instance name.
    first = vehicle("first")
    second = vehicle("second")
    first.set(alpha_deg=math.nan)
    _refused(first, 35.0, 0.5, ["alpha_deg", "nan"])
    assert not any(status == ERROR for status, _, _ in second.messages), second.messages


def test_data_that_break_the_scalar_model_are_refused_not_raised():
    """rho_s = 0 or 5e-324, h_s = 1e-300, h0 = 1e300 made math (not numpy) raise inside the adapter.

    An exception escaping a pythonfmu 0.7.0 slave is fmi2Fatal and corrupts its reference counts (a
    segfault at a later garbage collection, seen in tests/test_hardening.py with CI=true): every such
    case must end in a logged refusal instead.
    """
    from fmus.vehicle.vehicle_fmu import Vehicle

    for name, value in [("rho_s_slug_ft3", 0.0), ("rho_s_slug_ft3", 5e-324), ("h_s_ft", 1e-300),
                        ("h0_ft", 1e300)]:
        v = Vehicle(instance_name="v", resources=None)
        setattr(v, name, value)
        v.enter_initialization_mode()
        v.exit_initialization_mode()
        t, ok = 35.0, True
        for _ in range(5):
            ok = v.do_step(t, 30.0)  # raises on the defect
            if ok is False:
                break
            t += 30.0
        assert ok is False, (name, value)
