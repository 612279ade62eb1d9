"""Guidance orders first_ch8 / first_pulse_ch8 (fmus/guidance/chapter8_law.py): chapter 8 multipliers in the loop.

References: the chapter 5 orders first / first_pulse (the quadratures 2.39, 5.2-5.38, 6.13, an
independent method that must give the same multipliers, section 8.4) on the same states and in the
same closed loop (Table 8.2: "the results are the same for the two perturbation methods"), the
Table 7.1 bounds on the terminal errors, and the plant's actual cut-off time for the predicted
cut-off time (ERRATA 17).
"""
from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import math
import multiprocessing

import numpy as np
import pytest

from fmus.guidance import chapter8 as c8
from fmus.guidance import chapter8_law as c8l
from fmus.guidance import law as law_mod
from fmus.guidance.law import GuidanceLaw
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

D = VehicleData()
X35 = (35.0, 9406.0, 660.0, math.radians(58.0), 3021107.44 / 32.174)  # ERRATA 1
# State at 153.54 s on the shooting optimum (tests/test_chapter8.py), mass after the drop: an input.
XSTAGE = (153.54, 188702.162, 8704.01725, 0.293694415, float(model.mass_slug(153.54, 35.0, X35[4], D)))
PAIRS = (("first_ch8", "first"), ("first_pulse_ch8", "first_pulse"))
#: Weight flow of stage 2, lb/s (ERRATA 7): converts a final-time difference into a weight difference.
FLOW2_LB_S = D.weight_flow_lb_s(2)


def test_orders_are_registered_in_the_guidance_law():
    assert law_mod.ORDERS["first_ch8"] is c8l.FirstOrderCh8Strategy
    assert law_mod.ORDERS["first_pulse_ch8"] is c8l.FirstPulseCh8Strategy
    for order in ("first_ch8", "first_pulse_ch8"):
        assert GuidanceLaw(order).order == order


@pytest.mark.parametrize("new, hjb", PAIRS)
@pytest.mark.parametrize("x", [X35, XSTAGE], ids=["35s", "staging"])
def test_one_update_equals_chapter_5_section_8_4(new, hjb, x):
    """Section 8.4 / Table 8.1: the Euler-Lagrange expansion and the HJB quadratures give the same
    first-order multipliers. One update of each order from the same state: the same zeroth-order
    solution and prediction, multipliers within 1e-7 (relative; measured 1e-9 to 4e-9), eps P1 =
    tau_1f within 1e-6 s, and the same full-Hamiltonian alpha within 1e-7 rad."""
    a, b = GuidanceLaw(new), GuidanceLaw(hjb)
    oa, ob = a.update(*x), b.update(*x)
    assert oa.status_name == ob.status_name == "converged", (oa.message, ob.message)
    assert oa.t_f_pred_s == ob.t_f_pred_s and oa.weight_f_pred_lb == ob.weight_f_pred_lb
    ra, rb = a.strategy.last_first_order, b.strategy.last_first_order
    assert a.strategy.last_ch8 is not None and ra.message.startswith("chapter 8") and ra.n_nodes == 0
    assert oa.lambda_V == pytest.approx(ob.lambda_V, rel=1e-7)
    assert oa.lambda_gamma == pytest.approx(ob.lambda_gamma, rel=1e-7)
    assert ra.P1_s == pytest.approx(rb.P1_s, abs=1e-6)
    assert oa.alpha_rad == pytest.approx(ob.alpha_rad, abs=1e-7)


def test_reused_magnitudes_agree_with_the_loose_pass():
    """chapter8.first_order_multipliers_ch8 with the magnitudes of a nearby solve (no loose pass, as
    the closed loop does it) against the default two-pass solve on the same solution: within 1e-7."""
    law = GuidanceLaw("first")
    near = c8.first_order_multipliers_ch8(c8.constants_from_bvp(law.update(*X35).solution), D)
    x = (36.0, 9950.0, 672.0, math.radians(57.7), X35[4] - 13490.93 / 32.174)
    c = c8.constants_from_bvp(law.update(*x).solution)
    two_pass = c8.first_order_multipliers_ch8(c, D, rtol=1e-8)
    reused = c8.first_order_multipliers_ch8(c, D, rtol=1e-8, magnitude_scale=near.magnitude_scale)
    assert reused.nfev < 0.7 * two_pass.nfev
    assert reused.lambda_V == pytest.approx(two_pass.lambda_V, rel=1e-7)
    assert reused.lambda_gamma == pytest.approx(two_pass.lambda_gamma, rel=1e-7)
    assert reused.tau_1f_s == pytest.approx(two_pass.tau_1f_s, abs=1e-6)
    with pytest.raises(ValueError, match="magnitude_scale"):
        c8.first_order_multipliers_ch8(c, D, magnitude_scale=np.ones(6))


def test_a_failed_chapter_8_solve_is_a_fallback_naming_it(monkeypatch):
    """An integration failure in chapter 8 is not an exception out of the law: the update falls back
    on the last good solution (status 1) with the reason in its message; alpha stays finite."""
    law = GuidanceLaw("first_ch8")
    first = law.update(*X35)
    assert first.status_name == "converged"

    def broken(*args, **kwargs):
        raise RuntimeError("chapter 8 integration failed on [35.5, 153.54] s: step size too small")

    monkeypatch.setattr(c8l, "first_order_multipliers_ch8", broken)  # method "dop853"
    monkeypatch.setattr(c8l, "first_order_multipliers_ch8_collocation", broken)  # method "collocation" (default)
    out = law.update(35.5, 9600.0, 665.0, math.radians(57.9), X35[4] - 0.5 * 13490.93 / 32.174)
    assert out.status_name == "fallback" and "chapter 8" in out.message and "step size" in out.message
    assert math.isfinite(out.alpha_rad)


def test_a_path_with_forward_thrust_reversed_is_reported_not_integrated():
    """C_u >= 0 (the pitch law's quadrant, ERRATA 15, would be wrong): status failed with the reason."""
    sol = GuidanceLaw("zeroth").update(*X35).solution
    res, r8 = c8l.first_order_ch8_from_bvp(dataclasses.replace(sol, c_u=-sol.c_u), D)
    assert res.status == "failed" and "C_u" in res.message and r8 is None


def test_reset_keeps_the_tolerance_and_forgets_the_magnitudes():
    st = c8l.FirstPulseCh8Strategy(rtol=1e-9, method="dop853")
    GuidanceLaw(strategy=st).update(*XSTAGE)
    assert st._scale is not None
    st.reset()
    assert st.rtol == 1e-9 and st.method == "dop853" and st._scale is None and st.last_ch8 is None
    with pytest.raises(ValueError, match="rtol"):
        c8l.FirstOrderCh8Strategy(rtol=0.0)
    with pytest.raises(ValueError, match="method"):
        c8l.FirstOrderCh8Strategy(method="rk4")


@pytest.mark.parametrize("order", ["first_ch8", "first_pulse_ch8"])
def test_collocation_and_dop853_methods_give_the_same_update(order):
    """The closed-loop default (collocation) against the integrated reference (DOP853, rtol 1e-11) on
    one update at staging: the same command and multipliers."""
    cls = c8l.FirstOrderCh8Strategy if order == "first_ch8" else c8l.FirstPulseCh8Strategy
    a = GuidanceLaw(strategy=cls()).update(*XSTAGE)
    b = GuidanceLaw(strategy=cls(rtol=1e-11, method="dop853")).update(*XSTAGE)
    assert a.status_name == b.status_name == "converged"
    assert a.lambda_V == pytest.approx(b.lambda_V, rel=1e-9)
    assert a.lambda_gamma == pytest.approx(b.lambda_gamma, rel=1e-9)
    assert a.alpha_rad == pytest.approx(b.alpha_rad, abs=1e-9)


@pytest.mark.parametrize("new, hjb", PAIRS)
def test_guidance_fmu_accepts_the_order(new, hjb):
    """The Guidance slave (in-process) with order = first_ch8 / first_pulse_ch8 initialises and steps;
    its command equals the chapter 5 law's on the same state (1e-6 deg); its order description names
    every order of law.ORDERS."""
    from fmus.guidance.guidance_fmu import Guidance

    g = Guidance(instance_name="g")
    g.order = new
    g.setup_experiment(35.0, None, None)
    g.exit_initialization_mode()
    assert g._error is None and g.status == 0
    assert g.do_step(35.0, 0.3)
    ref = GuidanceLaw(hjb).update(*X35)
    assert g.alpha_deg == pytest.approx(math.degrees(ref.alpha_rad), abs=1e-6)
    desc = next(v.get("description") for v in g.to_xml().iter("ScalarVariable") if v.get("name") == "order")
    assert all(o in desc for o in law_mod.ORDERS), desc


# ----------------------------------------------------------------------
# Closed loops: GuidanceLaw + the RK4 plant, 400 steps per stage, cut-off on velocity (Table 8.2)

@pytest.fixture(scope="module")
def flights(closed_loop_flights):
    """first_ch8 and first_pulse_ch8 in two worker processes (about 55 s and 80 s of CPU), first and
    first_pulse in this process meanwhile (recording their predictions; the session's flights, shared
    with tests/test_first_order.py)."""
    from benchmarks.bench_first_order import fly

    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        futures = {o: pool.submit(fly, o) for o in ("first_pulse_ch8", "first_ch8") if o not in closed_loop_flights}
        out, rec = {}, {}
        for order in ("first", "first_pulse"):
            out[order] = closed_loop_flights[order]
            rec[order] = closed_loop_flights.recording(order)
        for o, f in futures.items():
            closed_loop_flights.put(o, f.result())
        out.update({o: closed_loop_flights[o] for o in ("first_pulse_ch8", "first_ch8")})
    return out, rec


@pytest.mark.slow
@pytest.mark.parametrize("new, hjb", PAIRS)
def test_table_8_2_new_rows_equal_the_hjb_rows(flights, new, hjb):
    """Table 8.2 (report: new first 369.91 s / 329,295 lb, HJB first 369.91 / 329,293; new pulse
    369.59 / 330,578, HJB pulse 369.59 / 330,576): the two methods give the same closed loop.

    Tolerance: the multipliers agree to 8-9 digits at every update (measured 1.5e-9 in lambda_V,
    1.2e-8 in lambda_gamma in stage 1), so the commands agree to ~1e-9 rad and the flights to far
    below 1e-3 lb of final weight (measured 3e-6 lb); 1e-3 lb is 2.5e-7 s of stage-2 burn."""
    out, _ = flights
    a, b = out[new], out[hjb]
    assert a.weight_f_lb == pytest.approx(b.weight_f_lb, abs=1e-3)
    assert a.t_f_s == pytest.approx(b.t_f_s, abs=1e-3 / FLOW2_LB_S)
    assert a.n_updates == b.n_updates
    assert a.statuses.get("failed", 0) == 0


@pytest.mark.slow
@pytest.mark.parametrize("order", ["first_ch8", "first_pulse_ch8"])
def test_table_8_2_new_rows_terminal_errors(flights, order):
    """Table 8.2 B.C. errors of the new rows (report 0.0026 / 0.0014 deg, 0.219 / -0.144 ft), with the
    Table 7.1 bounds of the HJB rows: |dh| <= 1 ft, |dV| <= 0.1 ft/s, |dgamma| <= 0.001 deg."""
    f = flights[0][order]
    assert abs(f.dh_ft) <= 1.0
    assert abs(f.dV_ft_s) <= 0.1
    assert abs(f.dgamma_deg) <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("order", ["first", "first_pulse"])
def test_errata_17_t_f0_plus_P1_predicts_the_closed_loop_cut_off_worse_than_t_f0_late(flights, order):
    """ERRATA 17: t_f0 + eps P1 estimates the *optimal* final time (368.2 s at staging against 369.6 s).
    As the closed loop's cut-off prediction (which sizes the stage-2 steps) it is better in stage 1
    (35 s), about as far off at staging (both ~1.4 s, opposite signs), and worse from 300 s to the
    end, where the step sizing needs it: so t_f_pred_s stays the zeroth-order t_f. Reference: the
    plant's cut-off time of the same flight."""
    out, rec = flights
    t_cut = out[order].t_f_s
    rows = np.array(rec[order].rows)
    t, tf0, p1 = rows[:, 0], rows[:, 1], rows[:, 2]
    # P1 belongs to the solution whose t_f is predicted (at every converged update with a first-order result)
    has_p1 = np.isfinite(rows[:, 3])
    assert np.count_nonzero(has_p1) > 0.9 * len(t)
    assert np.array_equal(rows[has_p1, 3], tf0[has_p1])
    err0, err1 = np.abs(tf0 - t_cut), np.abs(tf0 + p1 - t_cut)

    def at(tq):
        return int(np.argmin(np.abs(t - tq)))

    i35, ist = at(35.0), at(153.54)
    assert err1[i35] < err0[i35]
    assert 1.0 < err0[ist] < 2.0 and 1.0 < err1[ist] < 2.0
    late = (t >= 300.0) & np.isfinite(p1)
    assert np.all(err0[late] < err1[late])
    for tq in (300.0, 360.0, 369.0):
        assert err0[at(tq)] < err1[at(tq)]
    # The planned stage-2 steps end at the prediction of the last-but-one update: t_f0 is within
    # 10 ms of the cut-off there, t_f0 + eps P1 is not closer.
    j = len(t) - 2
    assert err0[j] < 0.01 and err1[j] > err0[j]
