"""Our closed-loop SSP in two co-simulation engines we did not write: Ecos (ecospy) and libcosim (libcosimpy).

References: the target itself (h_f, V_f, gamma_f of ssp/targets.ssv), our
master's Table 7.1 zeroth row (README: 371.54 s, 322,720 lb), and the same
engine run with one parameter changed in an .ssv of the archive (the engine
must fly differently: the parameter set is applied by the engine itself).
Both engines step every component and then pass the connections (a one-step
delay), so the terminal errors are not the master's; the tolerances say how
close a fixed-step Jacobi-type master gets (tests/engines.py, ssp/README.md).

On CI (CI=true) a missing engine is a failure, elsewhere a skip.
"""
from __future__ import annotations

import os

import pytest

from tests import engines

STEP_S = 0.5
#: Stated tolerances for a plain fixed-step engine at 0.5 s (zeroth order).
TOL_DH_FT, TOL_DGAMMA_DEG, TOL_TF_S, TOL_WEIGHT_REL = 100.0, 0.3, 0.5, 2e-3
MASTER_ZEROTH = (371.54, 322720.0)  # README Table 7.1


def _require(module: str):
    try:
        return __import__(module)
    except (ImportError, OSError) as exc:  # ecospy raises OSError without Debian's libtbb12
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"{module} is not usable on CI: {exc} (.ci/run installs it)")
        pytest.skip(f"{module} not usable here: {exc}")


@pytest.fixture(scope="module")
def closed_loop_ssp(built_fmus, packed_scenarios):
    """build/closed_loop.ssp packed with this session's FMUs (conftest packed_scenarios)."""
    packed, skipped = packed_scenarios
    path = built_fmus["Vehicle"].parent / "closed_loop.ssp"
    assert path in packed, skipped
    return path


def _on_target(r):
    assert engines.finite(r)
    assert abs(r["dh_ft"]) <= TOL_DH_FT, r
    assert abs(r["dgamma_deg"]) <= TOL_DGAMMA_DEG, r
    assert abs(r["dV_ft_s"]) < 1e-6, r  # cut-off on velocity, located inside the step


@pytest.mark.parametrize("engine", ["ecos", "libcosim"])
def test_engine_flies_closed_loop_ssp_to_the_target(engine, closed_loop_ssp):
    """build/closed_loop.ssp (zeroth order) at a fixed 0.5 s step from t0 = 35 s: on target within the stated
    tolerances, and within 0.5 s / 0.2 % of our master's Table 7.1 row."""
    _require("ecospy" if engine == "ecos" else "libcosimpy")
    r = engines.run_ecos(closed_loop_ssp, STEP_S) if engine == "ecos" else \
        engines.run_libcosim(closed_loop_ssp, STEP_S)
    _on_target(r)
    assert abs(r["t_f_s"] - MASTER_ZEROTH[0]) <= TOL_TF_S, r
    assert abs(r["weight_f_lb"] / MASTER_ZEROTH[1] - 1.0) <= TOL_WEIGHT_REL, r


def test_ecos_applies_a_changed_targets_ssv_and_flies_to_the_new_target(closed_loop_ssp, tmp_path):
    """targets.ssv with h_f_ft = 496,080 ft, applied by Ecos as the named parameter set 'targets':
    the guidance reads it and the vehicle ends within the tolerance of the new altitude."""
    _require("ecospy")
    changed = engines.with_changed_ssv(closed_loop_ssp, tmp_path / "h_f.ssp", "targets.ssv", "h_f_ft", 496080.0)
    new = {"h_f_ft": 496080.0, "V_f_ft_s": 25770.0, "gamma_f_deg": 0.0}
    r = engines.run_ecos(changed, STEP_S, parameter_set="targets", targets=new)
    _on_target(r)  # errors against 496,080 ft: 10,000 ft above the default target


def test_libcosim_applies_a_changed_default_parameter_set_and_flies_differently(closed_loop_ssp, tmp_path):
    """vehicle_data.ssv (the first binding of both components: libcosim's default set) with
    s_ref_ft2 = 1600 ft^2: more drag, a lighter vehicle at cut-off, still on target."""
    _require("libcosimpy")
    changed = engines.with_changed_ssv(closed_loop_ssp, tmp_path / "s_ref.ssp", "vehicle_data.ssv", "s_ref_ft2",
                                       1600.0)
    r = engines.run_libcosim(changed, STEP_S)
    _on_target(r)
    assert r["weight_f_lb"] < MASTER_ZEROTH[1] - 500.0, r
