"""fmus/vehicle/roots.py: Brent's method in plain Python against scipy.optimize.brentq (the reference).

Same root to the last bit, same iteration count and number of function calls, on classic test
functions (polynomials with simple and multiple roots, transcendental, steep and flat functions,
roots at a bracket end) and on the plant's own cut-off function (the RK4 piece length at which V
reaches the cut-off velocity, from a state of the default closed loop).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq as scipy_brentq

from fmus.vehicle import integrate, integrate3d, model, model3d
from fmus.vehicle.model import VehicleData
from fmus.vehicle.roots import DEFAULT_RTOL, BrentResult, brentq

CASES = [
    ("x^2 - 2", lambda x: x * x - 2.0, 0.0, 2.0),
    ("x^2 - 2 reversed bracket", lambda x: x * x - 2.0, 2.0, 0.0),
    ("cubic", lambda x: x ** 3 - 2.0 * x - 5.0, 2.0, 3.0),
    ("cos x - x", lambda x: math.cos(x) - x, 0.0, 1.0),
    ("exp(x) - 10", lambda x: math.exp(x) - 10.0, -5.0, 10.0),
    ("steep atan", lambda x: math.atan(1e4 * (x - 0.3)), -1.0, 1.0),
    ("flat cubic x^3 - 0.001", lambda x: x ** 3 - 1e-3, -1.0, 0.7),
    ("shallow line", lambda x: 1e-3 * (x - 0.31), -1.0, 2.0),
    ("log", lambda x: math.log(x), 0.1, 20.0),
    ("root at the left end", lambda x: x, 0.0, 1.0),
    ("root at the right end", lambda x: x - 1.0, 0.0, 1.0),
    ("Wilkinson-like", lambda x: np.prod([x - k for k in range(1, 8)]), 2.5, 3.7),
    ("sin far bracket", math.sin, 3.0, 4.0),
]


def _scipy(f, a, b, **kw):
    x, info = scipy_brentq(f, a, b, full_output=True, **kw)
    return x, info.iterations if info.converged else None, info.function_calls


@pytest.mark.parametrize("name, f, a, b", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("xtol", [2e-12, 1e-12, 1e-6, 5e-324])
def test_same_root_iterations_and_calls_as_scipy_brentq(name, f, a, b, xtol):
    r = brentq(f, a, b, xtol=xtol)
    x, iterations, calls = _scipy(f, a, b, xtol=xtol)
    assert r.converged and r.message == "converged"
    assert r.root == x or (r.root == 0.0 and x == 0.0), (name, r.root, x)  # bit for bit
    assert math.copysign(1.0, r.root) == math.copysign(1.0, x)
    assert r.function_calls == calls
    if r.iterations:  # scipy leaves the count of an immediate return undefined
        assert r.iterations == iterations


def test_rtol_and_maxiter_as_scipy():
    f = CASES[2][1]
    for rtol in (DEFAULT_RTOL, 1e-10, 1e-3):
        assert brentq(f, 2.0, 3.0, rtol=rtol).root == scipy_brentq(f, 2.0, 3.0, rtol=rtol)
    with pytest.raises(RuntimeError, match="failed to converge after 3 iterations"):
        brentq(f, 2.0, 3.0, xtol=1e-15, maxiter=3)
    with pytest.raises(RuntimeError):
        scipy_brentq(f, 2.0, 3.0, xtol=1e-15, maxiter=3)
    # A triple root that neither reaches within 100 iterations: the same last value in the message.
    g = lambda x: (x - 1.0) ** 3  # noqa: E731
    x, info = scipy_brentq(g, 0.0, 3.0, full_output=True, disp=False)
    assert not info.converged and info.iterations == 100
    with pytest.raises(RuntimeError, match=f"after 100 iterations, value is {x!r}$"):
        brentq(g, 0.0, 3.0)


def test_bad_input_is_refused_naming_what():
    with pytest.raises(ValueError, match="different signs"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
    with pytest.raises(ValueError, match="xtol"):
        brentq(math.sin, 3.0, 4.0, xtol=0.0)
    with pytest.raises(ValueError, match="rtol"):
        brentq(math.sin, 3.0, 4.0, rtol=1e-17)
    with pytest.raises(ValueError, match="NaN"):
        brentq(lambda x: math.nan if x > 0.5 else x - 0.7, 0.0, 1.0)


#: Angle of attack of the flights to the cut-off, rad.
ALPHA = math.radians(5.0)


def _via_scipy(f, a, b, xtol):
    x, info = scipy_brentq(f, a, b, xtol=xtol, full_output=True)
    return BrentResult(x, info.converged, info.iterations, info.function_calls, "converged")


def _last_step_before(speed_ft_s, d, three_d=False):
    """The state at the start of the 0.5 s step in which the cut-off speed ``speed_ft_s`` is reached (the
    Earth-relative speed in 2-D, the inertial one in 3-D) at alpha = 5 deg (a climbing flight that reaches
    28,000 ft/s), from the chapter-7 initial state."""
    if three_d:
        s = integrate3d.initial_state(35.0, 9406.0, math.radians(28.5), math.radians(-80.6), 660.0,
                                      math.radians(58.0), math.radians(90.0), 3021107.44 / d.g_s_ft_s2, d)
        step = lambda st: integrate3d.step(st, 0.5, ALPHA, 0.0, d, model3d.EARTH_RATE_RAD_S,  # noqa: E731
                                           cutoff_velocity_ft_s=speed_ft_s)
    else:
        s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                    model.mass_from_weight_slug(3021107.44, d), d)
        step = lambda st: integrate.step(st, 0.5, ALPHA, d, cutoff_velocity_ft_s=speed_ft_s)  # noqa: E731
    while True:
        r = step(s)
        if r.cutoff_state is not None:
            return s
        s = r.state


@pytest.mark.parametrize("three_d", [False, True], ids=["2d", "3d"])
@pytest.mark.parametrize("v_cut", [9000.0, 20000.0, 24000.0])
def test_the_plants_cut_off_equals_the_one_found_by_scipy_brentq_bit_for_bit(monkeypatch, v_cut, three_d):
    """integrate.step's velocity cut-off (speed(RK4(y0, tau)) - V_cut, xtol CUTOFF_XTOL_S; the 3-D plant
    through the same event loop) with roots.brentq and with scipy.optimize.brentq: the same cut-off
    state, time, counts and event message."""
    d = VehicleData()
    s = _last_step_before(v_cut, d, three_d)
    if three_d:
        fly = lambda: integrate3d.step(s, 0.5, ALPHA, 0.0, d, model3d.EARTH_RATE_RAD_S,  # noqa: E731
                                       cutoff_velocity_ft_s=v_cut)
    else:
        fly = lambda: integrate.step(s, 0.5, ALPHA, d, cutoff_velocity_ft_s=v_cut)  # noqa: E731
    ours = fly()
    monkeypatch.setattr(integrate, "brentq", _via_scipy)
    ref = fly()
    assert ours.cutoff_state is not None and ref.cutoff_state is not None
    assert ours.cutoff_state == ref.cutoff_state and ours.state == ref.state
    assert (ours.iterations, ours.nfev, ours.message) == (ref.iterations, ref.nfev, ref.message)
    assert ours.iterations > 0 and s.t_s < ours.cutoff_state.t_s < s.t_s + 0.5
