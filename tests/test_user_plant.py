"""A user's own plant FMU flown with our guidance (ssp/user_plant.ssd, ssp/examples/user_plant_fmu.py).

The plant has other names and SI units; the SSD maps the staged-ascent roles to its variables,
converts units on the connections and maps the parameter sets onto its names. Reference: the
same closed loop with our Vehicle FMU (ssp/closed_loop.ssd). The two plants integrate the same
equations; they differ only where pounds meet kilograms: the Vehicle's mass is W / g_s with the
report's g_s = 32.174 ft/s^2, the user plant's W x 0.45359237 kg (lb -> kg, i.e. g = 32.17405
ft/s^2), 1.5e-6 less for the same weight in lb. Measured at 100 steps per stage, zeroth order:
371.686720 s, 322,107.84 lb against 371.687704 s, 322,107.93 lb.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from orchestrator import master
from tests.conftest_master import REPO

STEPS = 100


def _fly(ssd: Path, fmu_dir: Path, tmp: Path, order: str):
    sc = master.load_scenario(ssd, tmp / "w", [fmu_dir])
    comps = {c.name for c in sc.structure.components}
    settings = master.MasterSettings(**{**vars(sc.settings), "steps_stage1": STEPS, "steps_stage2": STEPS})
    return master.run_gauss_seidel(sc.structure, sc.model_descriptions, tmp / "out", settings=settings,
                                   overrides={"guidance": {"order": order}} if "guidance" in comps else {}, plot=False)


def test_user_plant_with_other_names_and_si_units_flies_the_closed_loop_of_the_vehicle(built_fmus, tmp_path):
    fmu_dir = built_fmus["UserPlant"].parent
    built_fmus["Vehicle"], built_fmus["Guidance"]  # noqa: B018 (fail clearly if they did not build)
    mine = _fly(REPO / "ssp" / "user_plant.ssd", fmu_dir, tmp_path / "user", "zeroth")
    ref = _fly(REPO / "ssp" / "closed_loop.ssd", fmu_dir, tmp_path / "ref", "zeroth")
    assert mine.status == "ok" and ref.status == "ok", (mine.message, ref.message)
    assert mine.terminal_state_source == "plant cut-off-state outputs"
    # Roles mapped in the annotation: plant 'rocket', staging at its t_sep, burning = engine_on.
    assert mine.staging_time_s == 153.54 and mine.steps == ref.steps
    # Same flight to the lb/kg difference (module docstring): ms, a fraction of a lb.
    assert mine.final_time_s == pytest.approx(ref.final_time_s, abs=5e-3)
    assert mine.final_weight_lb == pytest.approx(ref.final_weight_lb, abs=1.0)
    # Terminal errors in the guidance's target units (ft, deg), converted from m and rad.
    assert mine.terminal_error["alt"] == pytest.approx(ref.terminal_error["h_ft"], abs=0.5)
    assert mine.terminal_error["fpa"] == pytest.approx(ref.terminal_error["gamma_deg"], abs=1e-3)
    assert mine.terminal_error["vel"] == pytest.approx(0.0, abs=1e-6)
    applied = mine.scenario["parameters_applied"]["rocket"]
    assert applied["alt0"] == pytest.approx(9406.0 * 0.3048, rel=1e-15)  # h0_ft mapped onto alt0, ft -> m
    assert applied["ref_area"] == pytest.approx(1413.7 * 0.3048 ** 2, rel=1e-15)  # s_ref_ft2 -> ref_area, m2
    print(f"\nuser plant: {mine.final_time_s:.6f} s, {mine.final_weight_lb:.2f} lb; vehicle: "
          f"{ref.final_time_s:.6f} s, {ref.final_weight_lb:.2f} lb")


def test_user_plant_roles_missing_are_named(built_fmus, tmp_path):
    """Without the role mapping the staged schedule names the attribute to set."""
    text = (REPO / "ssp" / "user_plant.ssd").read_text().replace('burningOutput="engine_on"', "")
    ssd = tmp_path / "user_plant.ssd"
    ssd.write_text(text)
    for f in ("initial_state.ssv", "vehicle_case.ssv", "vehicle_data.ssv", "targets.ssv", "user_plant.ssm"):
        (tmp_path / f).write_text((REPO / "ssp" / f).read_text())
    sc = master.load_scenario(ssd, tmp_path / "w", [built_fmus["UserPlant"].parent])
    with pytest.raises(master.MasterError, match="'burning'.*MasterSettings"):
        master.run_gauss_seidel(sc.structure, sc.model_descriptions, tmp_path / "out", settings=sc.settings, plot=False)
