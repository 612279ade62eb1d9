"""Hand-checked facts of the chapter 3 vehicle (report sections 3.2-3.5, Table 3.1)."""
import numpy as np
import pytest

from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

D = VehicleData()


def test_staging_time_from_booster_propellant_section_3_4():
    assert D.staging_time_from_propellant_s() == pytest.approx(153.54, abs=0.005)


def test_flow_rates_errata_item_7():
    assert D.weight_flow_lb_s(1) == pytest.approx(13490.93, abs=0.01)
    assert D.weight_flow_lb_s(2) == pytest.approx(4047.28, abs=0.01)


def test_weights_before_and_after_staging_section_3_4():
    # From lift-off weight (Table 3.1), 10-engine flow until 153.54 s.
    m_liftoff = model.mass_from_weight_slug(D.liftoff_weight_lb, D)
    m35 = model.mass_slug(35.0, 0.0, m_liftoff, D)
    assert model.weight_lb(m35, D) == pytest.approx(3021107.44, abs=1.0)
    before = model.weight_lb(model.mass_slug(D.t_stage_s - 1e-9, 0.0, m_liftoff, D), D)
    after = model.weight_lb(model.mass_slug(D.t_stage_s, 0.0, m_liftoff, D), D)
    assert before == pytest.approx(1421890.0, abs=25.0)
    assert after == pytest.approx(1205010.0, abs=25.0)


def test_sea_level_thrust_of_ten_engines():
    expected = 10 * (580110.0 - 2116.24 * 5814.8 / 144.0)
    assert model.thrust_lbf(0.0, 10, D) == pytest.approx(expected, rel=1e-12)
    assert expected == pytest.approx(4_946_550.5, abs=1.0)  # 15% below vacuum
    assert model.thrust_lbf(0.0, 10, D.replace(back_pressure=False)) == 5801100.0


def test_atmosphere_sea_level_and_one_altitude():
    assert model.density_slug_ft3(0.0, D) == pytest.approx(0.002377)
    assert model.pressure_lbf_ft2(0.0, D) == pytest.approx(2116.24)
    assert model.speed_of_sound_ft_s(0.0, D) == pytest.approx(1116.4, abs=0.1)
    h = 47600.0  # two density scale heights
    assert model.density_slug_ft3(h, D) == pytest.approx(0.002377 * np.exp(-2.0), rel=1e-12)
    p = 2116.24 * np.exp(-h / 23200.0)
    assert model.pressure_lbf_ft2(h, D) == pytest.approx(p, rel=1e-12)
    assert model.speed_of_sound_ft_s(h, D) == pytest.approx(
        np.sqrt(1.4 * p / (0.002377 * np.exp(-2.0))), rel=1e-12)


def test_aero_polynomials_take_degrees_errata_item_5():
    cl, cd = model.aero_coefficients(np.deg2rad(np.array([-5.0, 5.0])), D)
    np.testing.assert_allclose(cl, [-0.174743, 0.224879], atol=1e-6)
    np.testing.assert_allclose(cd, [0.2011 + 0.001811 * 25] * 2, rtol=1e-12)


def test_vacuum_flat_earth_limit_is_eqs_3_24_to_3_28():
    v = D.vacuum_flat_earth()
    h, V, g, m, a = 1e5, 5000.0, 0.3, 50000.0, 0.05
    hd, Vd, gd, thd, md = model.equations_of_motion(h, V, g, m, a, 3, v)
    T = 3 * 580110.0
    assert hd == pytest.approx(V * np.sin(g))
    assert Vd == pytest.approx(T / m * np.cos(a) - 32.174 * np.sin(g))
    assert gd == pytest.approx(T / (m * V) * np.sin(a) - 32.174 / V * np.cos(g))
    assert thd == pytest.approx(V * np.cos(g) / 2.09256725e7)
    assert md == pytest.approx(-T / (430.0 * 32.174))


def test_equations_of_motion_broadcast_on_arrays():
    h = np.linspace(1e4, 4e5, 7)
    out = model.equations_of_motion(h, 3000.0, 0.5, 60000.0, 0.01, 10, D)
    for o in out[1:4]:  # (h_dot and m_dot do not depend on h)
        assert np.shape(o) == (7,)
    scalar = model.equations_of_motion(h[3], 3000.0, 0.5, 60000.0, 0.01, 10, D)
    for o, s in zip(out[1:4], scalar[1:4]):
        assert o[3] == pytest.approx(s, rel=1e-14)


def test_equations_of_motion_are_complex_step_safe():
    # d(V_dot)/d(alpha) by complex step against central differences.
    args = (2e4, 1500.0, 0.8, 70000.0)
    step = 1e-30
    cs = model.equations_of_motion(*args, 0.02 + 1j * step, 10, D)[1].imag / step
    fd = (model.equations_of_motion(*args, 0.02 + 1e-6, 10, D)[1]
          - model.equations_of_motion(*args, 0.02 - 1e-6, 10, D)[1]) / 2e-6
    assert cs == pytest.approx(fd, rel=1e-6)


def test_gravity_inverse_square_section_3_5():
    # g = g_s r_e^2 / (r_e + h)^2: a quarter of g_s one Earth radius up; g_s on the flat Earth.
    assert model.gravity_ft_s2(D.r_e_ft, D) == pytest.approx(32.174 / 4.0, rel=1e-14)
    h = 486080.0  # the report's final altitude h_f (chapter 7)
    assert model.gravity_ft_s2(h, D) == pytest.approx(32.174 * (2.09256725e7 / (2.09256725e7 + h)) ** 2,
                                                      rel=1e-14)
    assert model.gravity_ft_s2(h, D) == pytest.approx(30.73, abs=0.005)  # 4.5% below g_s
    assert model.gravity_ft_s2(h, D.replace(spherical_earth=False)) == 32.174


def test_staging_drop_is_the_booster_inert_weight_table_3_1():
    # 1,421,890 lb before, 1,205,010 lb after (ERRATA item 2): the drop is 216,880 lb.
    assert model.weight_lb(D.staging_drop_mass_slug, D) == pytest.approx(1421890.0 - 1205010.0, rel=1e-12)


# ----------------------------------------------------------------------
# Engine what-if (model.with_isp_scale): an I_sp change at unchanged mass flow, Eqs. (3.7)-(3.8)

@pytest.mark.parametrize("k", [0.99, 0.9, 0.5, 1.01, 1.5, 0.123456789])
def test_isp_scale_keeps_the_mass_flow_of_eqs_3_7_3_8(k):
    s = model.with_isp_scale(D, k)
    for stage in (1, 2):  # sigma' T_vac' = (1 / (k I_sp g_s)) (k T_vac) = sigma T_vac
        assert s.mass_flow_slug_s(stage) == pytest.approx(D.mass_flow_slug_s(stage), rel=1e-15, abs=0.0)
        assert s.weight_flow_lb_s(stage) == pytest.approx(D.weight_flow_lb_s(stage), rel=1e-15, abs=0.0)
    # The mass rate of the equations of motion (3.7) and the staging time from the propellant (section 3.4)
    m_dot = model.equations_of_motion(1e5, 8000.0, 0.3, 4e4, 0.02, 3, s)[4]
    assert m_dot == pytest.approx(-D.mass_flow_slug_s(2), rel=1e-15, abs=0.0)
    assert s.staging_time_from_propellant_s() == pytest.approx(D.staging_time_from_propellant_s(), rel=1e-15)


@pytest.mark.parametrize("k", [0.99, 0.9, 1.2])
def test_isp_scale_scales_vacuum_thrust_and_isp_but_not_the_back_pressure_loss_section_3_2(k):
    s = model.with_isp_scale(D, k)
    assert s.isp_s == 430.0 * k and s.thrust_vac_per_engine_lbf == 580110.0 * k
    for stage in (1, 2):
        assert s.thrust_vac_lbf(stage) == pytest.approx(k * D.thrust_vac_lbf(stage), rel=1e-15)
    for n in (10, 3):
        for h in (0.0, 30000.0, 3e5):  # T = n (k T_vac,e - p A_e): the loss against nominal is (1 - k) n T_vac,e
            loss = model.thrust_lbf(h, n, D) - model.thrust_lbf(h, n, s)
            assert loss == pytest.approx((1.0 - k) * n * 580110.0, rel=1e-9)
        # vacuum limit: the thrust itself scales by k
        assert model.thrust_lbf(0.0, n, s.replace(back_pressure=False)) == pytest.approx(
            k * model.thrust_lbf(0.0, n, D.replace(back_pressure=False)), rel=1e-15)
    changed = {f for f, *_ in VehicleData.field_specs() if getattr(s, f) != getattr(D, f)}
    assert changed == {"isp_s", "thrust_vac_per_engine_lbf"}


def test_isp_scale_one_is_the_nominal_data_bit_for_bit():
    s = model.with_isp_scale(D, 1.0)
    assert s == D
    assert all(repr(getattr(s, f)) == repr(getattr(D, f)) for f, *_ in VehicleData.field_specs())
    # and from dispersed data too (x * 1.0 == x for every float)
    d = D.replace(isp_s=430.123456789, thrust_vac_per_engine_lbf=581234.56789)
    assert model.with_isp_scale(d, 1.0) == d


@pytest.mark.parametrize("bad", [0.0, -0.99, float("nan"), float("inf"), -float("inf"), 1.5000000001, 99.0])
def test_bad_isp_scale_is_refused_naming_it_the_value_and_the_range(bad):
    with pytest.raises(ValueError) as info:
        model.with_isp_scale(D, bad)
    msg = str(info.value)
    assert "isp_scale" in msg and repr(float(bad)) in msg and "0 < isp_scale <= 1.5" in msg
    assert model.with_isp_scale(D, model.ISP_SCALE_MAX).isp_s == 430.0 * 1.5  # the bound itself is valid
