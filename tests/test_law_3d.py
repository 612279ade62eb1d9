"""The 3-D guidance law (Appendix A) and its Guidance FMU option: the 2-D special case reproduces
Table 7.1 (README) through the 3-D code path; the orbit plane is reached over the rotating Earth;
retargeting the inclination in flight."""
import math

import pytest

from fmus.guidance.bvp_3d import Targets3D
from fmus.guidance.law import GuidanceLaw
from fmus.guidance.law_3d import GuidanceLaw3D
from fmus.guidance.simulate_3d import fly_3d
from fmus.vehicle import integrate3d, model3d
from fmus.vehicle.model import VehicleData

D = VehicleData()
M0 = 3021107.44 / D.g_s_ft_s2
W = model3d.EARTH_RATE_RAD_S


def _start(lat_deg=0.0, chi_deg=90.0):
    return integrate3d.initial_state(35.0, 9406.0, math.radians(lat_deg), math.radians(-80.6), 660.0,
                                     math.radians(58.0), math.radians(chi_deg), M0, D)


def test_table_7_1_zeroth_row_through_the_3d_code_path():
    """Equator, heading 90 deg, no Earth rate, i = 0: the README's Table 7.1 zeroth-order row to the last digit."""
    law = GuidanceLaw3D("zeroth", Targets3D(), D, 0.0)
    r = fly_3d(law, _start(), D, 0.0)
    assert r.status == "ok"
    assert f"{r.t_f_s:.2f}" == "371.54"
    assert f"{r.weight_f_lb:,.0f}" == "322,720"
    assert f"{r.errors['gamma_err_deg']:.4f}" == "-0.2218"
    assert f"{r.errors['h_err_ft']:.2f}" == "36.93"
    assert r.errors["V_err_ft_s"] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("order", ["first", "first_pulse"])
def test_planar_first_orders_command_the_2d_alpha(order):
    """first / first_pulse: the 3-D law's alpha equals the 2-D law's at 35 s and at a stage-2 state (1e-6 deg),
    bank 0 (the closed loops give Table 7.1's rows: 369.85 s / 329,540 lb and 369.60 s / 330,552 lb)."""
    for t, h, V, g, m in ((35.0, 9406.0, 660.0, 58.0, M0), (250.0, 380000.0, 14000.0, 3.0, 25000.0)):
        two = GuidanceLaw(order, data=D).update(t, h, V, math.radians(g), m)
        three = GuidanceLaw3D(order, Targets3D(), D, 0.0).update(t, h, 0.0, 0.3, V, math.radians(g),
                                                                 math.radians(90.0), m)
        assert three.status == 0 and two.status == 0
        assert math.degrees(three.alpha_rad) == pytest.approx(math.degrees(two.alpha_rad), abs=1e-6)
        assert abs(three.bank_rad) < 1e-9
        assert three.t_f_pred_s == pytest.approx(two.t_f_pred_s, abs=1e-8)


def test_due_east_from_28_5_deg_reaches_the_plane_over_the_rotating_earth(due_east_zeroth_3d):
    """Zeroth order, 28.5 deg N due east to i = 28.5 deg over the rotating Earth: inclination within 1e-5 deg,
    inertial speed exact (cut-off), more payload than the non-rotating equatorial flight (322,720 lb).
    The flight: conftest's due_east_zeroth_3d (this law from _start(28.5), also test_guidance_fmu3d's reference)."""
    r = due_east_zeroth_3d
    assert r.status == "ok" and r.guidance_status_counts.get("fallback", 0) == 0
    assert abs(r.errors["inclination_err_deg"]) < 1e-5
    assert abs(r.errors["V_err_ft_s"]) < 1e-6
    assert r.weight_f_lb > 330000.0


def test_retargeting_the_inclination_in_flight():
    """From 28.5 deg N heading 45 deg to i = 51.6 deg, retargeted to 50 deg at 200 s: the new plane is reached."""
    law = GuidanceLaw3D("zeroth", Targets3D(inclination_rad=math.radians(51.6)), D, W)

    class Retarget:
        def __init__(self, inner):
            self.inner = inner

        def __getattr__(self, name):
            return getattr(self.inner, name)

        def update(self, t, *a, **k):
            if t >= 200.0 and self.inner.targets.inclination_rad != math.radians(50.0):
                self.inner.retarget(Targets3D(inclination_rad=math.radians(50.0)))
            return self.inner.update(t, *a, **k)

    r = fly_3d(Retarget(law), _start(28.5, 42.8), D, W)
    assert r.status == "ok"
    assert r.errors["inclination_deg"] == pytest.approx(50.0, abs=1e-4)


def test_bad_order_and_inclination_are_refused_by_name():
    with pytest.raises(ValueError, match="order"):
        GuidanceLaw3D("first_ch8")
    with pytest.raises(ValueError, match="inclination"):
        GuidanceLaw3D("zeroth", Targets3D(inclination_rad=4.0))
    with pytest.raises(ValueError, match="lat_rad"):
        GuidanceLaw3D().update(35.0, 9406.0, math.nan, 0.0, 660.0, 1.0, 1.5, M0)


def test_guidance_fmu_3d_option_equals_the_law_and_leaves_2d_unchanged():
    from fmus.guidance.guidance_fmu import Guidance

    g = Guidance(instance_name="g3")
    g.model_3d, g.inclination_f_deg, g.earth_rate_rad_s = True, 28.5, W
    g.latitude_deg, g.longitude_deg, g.heading_deg = 28.5, -80.6, 90.0
    g.setup_experiment(35.0, None, None)
    g.exit_initialization_mode()
    assert g._error is None and g.status == 0
    ref = GuidanceLaw3D("zeroth", Targets3D(inclination_rad=math.radians(28.5)), D, W).update(
        35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0, math.radians(58.0), math.radians(90.0), M0)
    assert g.alpha_deg == pytest.approx(math.degrees(ref.alpha_rad), abs=1e-9)
    assert g.bank_deg == pytest.approx(math.degrees(ref.bank_rad), abs=1e-9)
    assert g.do_step(35.0, 0.3)
    g.inclination_f_deg = float("nan")
    assert g.do_step(35.3, 0.3) is False  # refused, named in the log
    two = Guidance(instance_name="g2")
    two.setup_experiment(35.0, None, None)
    two.exit_initialization_mode()
    ref2 = GuidanceLaw("zeroth", data=D).update(35.0, 9406.0, 660.0, math.radians(58.0), M0)
    assert two.alpha_deg == pytest.approx(math.degrees(ref2.alpha_rad), abs=1e-12) and two.bank_deg == 0.0


def test_a_first_update_far_from_the_flight_does_not_poison_the_node():
    """An FMU initialised with default inputs (equator) before the plant's state arrives: the next update,
    from 28.5 deg N, starts afresh (node through the current position) and converges."""
    law = GuidanceLaw3D("zeroth", Targets3D(inclination_rad=math.radians(28.5)), D, W)
    law.update(35.0, 9406.0, 0.0, 0.0, 660.0, math.radians(58.0), math.radians(90.0), M0)
    out = law.update(35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0, math.radians(58.0),
                     math.radians(90.0), M0)
    fresh = GuidanceLaw3D("zeroth", Targets3D(inclination_rad=math.radians(28.5)), D, W).update(
        35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0, math.radians(58.0), math.radians(90.0), M0)
    assert out.status == 0
    assert out.alpha_rad == pytest.approx(fresh.alpha_rad, abs=1e-9) and out.node_rad == pytest.approx(fresh.node_rad)


def test_campaign_tolerances_read_the_3d_terminal_errors():
    """A 3-D run's terminal errors (inertial V and gamma as the master reports them, and the inclination) are
    checked against the campaign's tolerances (1 ft, 0.1 ft/s, 0.001 deg, plane 0.001 deg); a 2-D run as before."""
    from orchestrator.campaign.summary import _checked, _terminal

    three = {"terminal_error": {"h_ft": -0.01, "V_ft_s": 0.0, "gamma_deg": -7e-5, "inclination_deg": 2e-8}}
    two = {"terminal_error": {"h_ft": -0.01, "V_ft_s": 0.0, "gamma_deg": 1e-4}}
    assert _checked(three) == ["h_ft", "V_ft_s", "gamma_deg", "inclination_deg"]
    assert _checked(two) == ["h_ft", "V_ft_s", "gamma_deg"]
    assert _terminal(three, "gamma_deg") == -7e-5 and _terminal(three, "inclination_deg") == 2e-8
    assert _terminal(two, "inclination_deg") is None
