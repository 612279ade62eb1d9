"""The optional compiled first-order kernel (fmus/guidance/kernels.py) against the numpy path.

Reference: :func:`fmus.guidance.first_order.first_order_correction` with ``ALS_GUIDANCE_JIT=0``
(the numpy path, itself checked against finite differences and chapter 8 in test_first_order.py):
P1, P1x and lambda0 to 1e-12 relative at states in stage 1, just before staging and in stage 2, for
the orders first (vacuum), first_pulse (local pulses) and first_pulse_body (body pulses), and with
the perturbation switches off (no atmosphere; flat Earth). The closed loop with the kernel gives
Table 7.1's first_pulse row to the printed digits, as the numpy path does. Skipped without numba
(the ``[fast]`` extra); the fallback tests run either way.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmus.guidance import bvp, kernels
from fmus.guidance import first_order as fo
from fmus.guidance import pulses as pu
from fmus.vehicle.model import VehicleData
from tests.conftest import needs_numba

import fmus.guidance.law  # noqa: E402,F401  (with first_order, pulses and kernels above: the guidance)

#: Whether numba was imported once this module's imports (the guidance, the kernel module) were done.
_NUMBA_AT_IMPORT = "numba" in sys.modules

REPO = Path(__file__).resolve().parent.parent
D = VehicleData()
TARGETS = bvp.Targets()



def _problem(sol, frame, data=D):
    st = sol.state
    if frame == "vacuum":
        return sol, None
    if frame == "local":
        s, sched = pu.solve_with_pulses(st, TARGETS, data, sol)
    else:
        s, sched = pu.solve_with_body_pulses(st, TARGETS, data, sol)
    assert s.converged, s.message
    return s, sched


def _both(monkeypatch, sol, sched, data=D):
    st = sol.state
    dp = fo.constant_sensitivities(sol)
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    ref = fo.first_order_correction(sol.path, data, st.V0_ft_s, st.gamma0_rad, dp, pulses=sched)
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    got = fo.first_order_correction(sol.path, data, st.V0_ft_s, st.gamma0_rad, dp, pulses=sched)
    return got, ref


def _assert_equal(got, ref):
    assert got.message.endswith("(compiled)") and not ref.message.endswith("(compiled)")
    assert got.P1_s == pytest.approx(ref.P1_s, rel=1e-12, abs=0.0)
    np.testing.assert_allclose(got.P1x, ref.P1x, rtol=1e-12, atol=0.0)
    np.testing.assert_allclose(got.lambda0, ref.lambda0, rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(got.terminal_term, ref.terminal_term, rtol=1e-12, atol=0.0)
    np.testing.assert_array_equal(got.dp_dx, ref.dp_dx)


@needs_numba
@pytest.mark.parametrize("frame", ["vacuum", "local", "body"])  # orders first, first_pulse, first_pulse_body
@pytest.mark.parametrize("where", ["stage1", "near_staging", "stage2"])
def test_kernel_equals_the_numpy_first_order_correction(monkeypatch, vacuum_bvp_states, where, frame):
    sol, sched = _problem(vacuum_bvp_states[where], frame)
    got, ref = _both(monkeypatch, sol, sched)
    _assert_equal(got, ref)


@needs_numba
@pytest.mark.parametrize("switch", ["atmosphere", "spherical_earth", "back_pressure"])
def test_kernel_equals_the_numpy_path_with_a_perturbation_switched_off(monkeypatch, vacuum_bvp_states, switch):
    """The switches are read by the compiled model at run time: each one off changes P1x and the kernel
    follows the numpy path (vacuum: no lift and drag; flat Earth: g = g_s, no V/r)."""
    data = D.replace(**{switch: False})
    sol = vacuum_bvp_states["stage1"]
    got, ref = _both(monkeypatch, sol, None, data)
    _assert_equal(got, ref)
    full, _ = _both(monkeypatch, sol, None, D)
    assert abs(got.P1x[0] - full.P1x[0]) > 1e-6 * abs(full.P1x[0])  # the switch mattered


def test_switch_off_runs_the_numpy_path(monkeypatch, vacuum_bvp_states):
    """ALS_GUIDANCE_JIT=0 (or numba absent) leaves the numpy path: kernels.available() is False."""
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    assert not kernels.available()
    sol = vacuum_bvp_states["stage1"]
    st = sol.state
    r = fo.first_order_correction(sol.path, D, st.V0_ft_s, st.gamma0_rad, fo.constant_sensitivities(sol))
    assert r.status == "ok" and not r.message.endswith("(compiled)")
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    monkeypatch.setattr(kernels, "_numba_installed", lambda: False)
    assert not kernels.available()


def test_import_does_not_import_numba():
    """Importing the guidance (and the kernel module) does not import numba: processes that never fly a
    first-order law do not pay for it. (Checked on what this module's imports left at collection time,
    before any test ran a kernel.)"""
    assert not _NUMBA_AT_IMPORT


@needs_numba
def test_compiled_kernel_is_found_again_from_a_copy_of_the_sources_elsewhere(tmp_path, vacuum_bvp_states, monkeypatch):
    """The disk cache is keyed by content, not by the source's path: a copy of the package in a new
    directory (as a Guidance FMU extracted by fmpy to a new temporary directory) loads the kernel
    this process compiled (or loaded) instead of compiling it again."""
    import shutil

    cache = kernels.cache_dir()
    if cache is None:
        pytest.skip("compiled-kernel cache switched off (ALS_GUIDANCE_JIT_CACHE=)")
    sol, sched = _problem(vacuum_bvp_states["stage1"], "local")
    got, ref = _both(monkeypatch, sol, sched)  # compiles into (or loads from) the cache
    _assert_equal(got, ref)
    if not any(cache.glob("*.nbc")):
        pytest.skip(f"compiled-kernel cache {cache} not writable")
    copy = tmp_path / "elsewhere"
    shutil.copytree(REPO / "fmus", copy / "fmus", ignore=shutil.ignore_patterns("__pycache__", "*.fmu"))
    # The BVP solved on the numpy path (the switch is read per call): with the kernels on it would run
    # kernels_law's compiled Newton, which this test's process did not compile (tests/test_kernels_law.py
    # checks that one); the claim here is about the first-order kernel this process compiled or loaded.
    code = ("import math, os, fmus.guidance.kernels as k, fmus.guidance.bvp as b, fmus.guidance.first_order as fo;"
            "from fmus.vehicle.model import VehicleData as V;"
            "os.environ[k.ENV_SWITCH] = '0';"
            "r = b.solve(b.BVPState(35.0, 9406.0, 660.0, math.radians(58.0), 3021107.44 / 32.174), b.Targets(), V());"
            "os.environ[k.ENV_SWITCH] = '1';"
            "s = r.state; assert k.__file__.startswith(%r), k.__file__;"
            "f = fo.first_order_correction(r.path, V(), s.V0_ft_s, s.gamma0_rad, fo.constant_sensitivities(r));"
            "assert f.message.endswith('(compiled)'); print(repr(f.P1x[0]))" % str(copy))
    env = dict(os.environ, NUMBA_DEBUG_CACHE="1", PYTHONPATH=str(copy), PYTHONDONTWRITEBYTECODE="1")
    env.pop(kernels.ENV_SWITCH, None)
    p = subprocess.run([sys.executable, "-c", code], cwd=copy, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "data loaded from" in p.stdout and "data saved to" not in p.stdout, p.stdout


@needs_numba
def test_table_7_1_first_pulse_row_with_the_kernel(monkeypatch):
    """The in-process first_pulse closed loop (benchmarks/bench_first_order.fly, 400 steps per stage)
    with the kernel: Table 7.1's printed t_f 369.60 s, the weight within 1 lb of the printed 330,552 lb
    (this loop sizes each stage-2 step from the same update's prediction, the master from the previous
    one: 330,552.5 lb here) and gamma within the printed 0.0001x deg. Through the FMUs the row is checked
    to every printed digit by tests/test_table_7_1_3d.py and test_fmi3.py, with the kernel wherever numba
    is installed (CI installs the [fast] extra)."""
    sys.path.insert(0, str(REPO))
    from benchmarks.bench_first_order import fly

    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    jit = fly("first_pulse")
    assert jit.statuses.get("converged", 0) > 0 and set(jit.statuses) <= {"converged", "frozen"}, jit.statuses
    assert f"{jit.t_f_s:.2f}" == "369.60"
    assert abs(jit.weight_f_lb - 330552.0) < 1.0
    assert f"{jit.dgamma_deg:.4f}" == "0.0001"


@needs_numba
@pytest.mark.parametrize("frame", ["local", "body"])
@pytest.mark.parametrize("where", ["stage1", "near_staging", "stage2"])
def test_kernel_pulse_averages_equal_average_pulses(monkeypatch, vacuum_bvp_states, where, frame):
    """The compiled time averages (6.6) along the vacuum path against pulses.average_pulses with
    vacuum_path_sampler (the numpy path): 1e-12 relative, one and two pulses per stage."""
    sol = vacuum_bvp_states[where]
    for per_stage in (1, 2):
        edges = pu.default_edges(sol.state.t0_s, sol.t_f_s, D, per_stage)
        ref = pu.average_pulses(pu.vacuum_path_sampler(sol), edges, D, frame, 48)
        rules = [pu.gauss_legendre(a, b, 48) for a, b in zip(edges[:-1], edges[1:])]
        a1, a2 = kernels.average_pulses_along(sol.path, edges, np.concatenate([r[0] for r in rules]),
                                              np.concatenate([r[1] for r in rules]), 48, D, frame)
        np.testing.assert_allclose(a1, ref.A1_lbf, rtol=1e-12, atol=0.0)
        np.testing.assert_allclose(a2, ref.A2_lbf, rtol=1e-12, atol=0.0)
    monkeypatch.setenv(kernels.ENV_SWITCH, "1")
    got = pu._average_along(sol, edges, D, frame, 48)
    assert got.frame == ref.frame and got.t_edges_s == ref.t_edges_s
    np.testing.assert_allclose(got.A1_lbf, ref.A1_lbf, rtol=1e-12, atol=0.0)


def test_a_failing_kernel_falls_back_to_numpy_with_a_warning(monkeypatch, vacuum_bvp_states):
    """Any failure of the optional kernel (e.g. an incompatible numba) is a RuntimeWarning naming it, and
    the numpy path's answer."""
    def broken(*args):
        raise TypeError("no such signature")

    monkeypatch.setattr(kernels, "available", lambda: True)
    monkeypatch.setattr(kernels, "first_order_sums", broken)
    sol = vacuum_bvp_states["stage1"]
    st = sol.state
    dp = fo.constant_sensitivities(sol)
    with pytest.warns(RuntimeWarning, match="no such signature.*numpy path"):
        got = fo.first_order_correction(sol.path, D, st.V0_ft_s, st.gamma0_rad, dp)
    monkeypatch.setenv(kernels.ENV_SWITCH, "0")
    monkeypatch.setattr(kernels, "available", lambda: False)
    ref = fo.first_order_correction(sol.path, D, st.V0_ft_s, st.gamma0_rad, dp)
    assert got.P1_s == ref.P1_s and np.array_equal(got.P1x, ref.P1x) and got.message == ref.message


def test_vehicle_data_reaches_the_compiled_loops_as_plain_tuples():
    """The loops get VehicleData as plain tuples of floats, ints and bools (kernels._data_tuples) and make the
    namedtuple inside: numba's C-level argument typing cannot tell two namedtuple classes of one name apart
    (the source tree's and an FMU's copy of this module in one process), a plain tuple it types exactly."""
    full, zeroth = kernels._data_tuples(D)
    for t, data in ((full, D), (zeroth, D.vacuum_flat_earth())):
        assert type(t) is tuple and kernels.VehicleDataTuple(*t) == kernels.data_tuple(data)
        assert {type(v) for v in t} <= {float, int, bool}
