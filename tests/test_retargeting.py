"""Scenario events and in-flight retargeting (report chapter 9, issue #7).

A scenario event (``<m:Event time= component= variable= value=/>`` in the SSD's
MasterSettings annotation) sets a tunable parameter or an input at a given time; the
Gauss-Seidel master applies it at the first communication point at or after that time.

References: the vehicle's backstop cut-off (an event on its ``cutoff_time_s`` input must
end the flight at exactly that time, the step it falls in being split by the plant), the
new target itself (the closed loop must reach the h_f set mid-flight), and a run flown
to the new target from the start (the same terminal state within tolerance).
"""
from __future__ import annotations


import numpy as np
from pathlib import Path

import pytest

from orchestrator import master, ssp
from orchestrator.ssp import SSPError
from tests.conftest_master import command_ssd, make_scenario, test_fmus  # noqa: F401

REPO = Path(__file__).resolve().parent.parent


def _ssd_with_events(events: str, steps: int = 20, **kw) -> str:
    text = command_ssd(master_attrs=f'stepsStage1="{steps}" stepsStage2="{steps}"', **kw)
    # Turn the empty MasterSettings element into one with Event children.
    old = f'stepsStage1="{steps}" stepsStage2="{steps}"/>'
    assert old in text
    return text.replace(old, f'stepsStage1="{steps}" stepsStage2="{steps}">{events}</m:MasterSettings>')


def _ev(time: str, component: str, variable: str, value: str) -> str:
    return (f'<m:Event time="{time}" component="{component}" variable="{variable}" value="{value}"/>')


@pytest.fixture
def fmus(built_fmus, test_fmus):  # noqa: F811
    return {"Vehicle": built_fmus["Vehicle"], "Command": test_fmus["Command"]}


def test_events_are_parsed_sorted_and_typed_by_the_fmu(fmus, tmp_path):
    ssd = make_scenario(tmp_path / "c", fmus, _ssd_with_events(
        _ev("150.5", "vehicle", "cutoff_time_s", "200") + _ev("100", "vehicle", "cutoff_time_s", "250.25")))
    evs = master.load_scenario(ssd, tmp_path / "w").settings.events
    assert [(e.time_s, e.component, e.variable, e.value) for e in evs] == [
        (100.0, "vehicle", "cutoff_time_s", 250.25), (150.5, "vehicle", "cutoff_time_s", 200.0)]
    assert all(isinstance(e.value, float) for e in evs)


@pytest.mark.parametrize("events, match", [
    (_ev("100", "nosuch", "h_f_ft", "1"), "not a component"),
    (_ev("100", "vehicle", "nosuch_ft", "1"), "no variable"),
    (_ev("100", "command", "alpha_command_deg", "1"), "only tunable parameters and inputs"),  # fixed
    (_ev("100", "vehicle", "h_ft", "1"), "only tunable"),  # an output
    (_ev("soon", "vehicle", "cutoff_time_s", "1"), "not a number"),
    (_ev("inf", "vehicle", "cutoff_time_s", "1"), "not finite"),
    (_ev("100", "vehicle", "cutoff_time_s", "abc"), "wrong type"),
    ('<m:Event time="100" component="vehicle" variable="cutoff_time_s"/>', "exactly the attributes"),
    ('<m:Retarget time="100"/>', "unknown element"),
])
def test_invalid_events_are_refused_naming_the_event(fmus, tmp_path, events, match):
    ssd = make_scenario(tmp_path / "c", fmus, _ssd_with_events(events))
    with pytest.raises(SSPError, match=match):
        master.load_scenario(ssd, tmp_path / "w")


def test_event_on_vehicle_backstop_cutoff_input_ends_flight_at_that_time(fmus, tmp_path):
    """Event at 100 s sets the vehicle's backstop cut-off input to 123.4 s: cut-off at 123.4 s.

    Reference: the plant splits the step at the backstop time, so the final time is the
    event's value to round-off, although 123.4 s is no communication point.
    """
    ssd = make_scenario(tmp_path / "c", fmus, _ssd_with_events(_ev("100", "vehicle", "cutoff_time_s", "123.4")))
    structure, mds = ssp.read_scenario(ssd, tmp_path / "w")
    grid = master.stage1_times(35.0, 153.54, 20)
    assert not any(abs(t - 123.4) < 1e-6 for t in grid)
    r = master.run_gauss_seidel(structure, mds, tmp_path / "out", plot=False)
    assert r.status == "ok", r.message
    assert r.final_time_s == pytest.approx(123.4, abs=1e-9)
    applied = [n for n in r.notes if n.startswith("event applied")]
    assert len(applied) == 1 and "vehicle.cutoff_time_s = 123.4" in applied[0]
    t_applied = float(applied[0].split("t = ")[1].split(" s")[0])
    assert t_applied == min(t for t in grid if t >= 100.0)  # the first point at/after the event


def test_event_after_the_end_is_reported_not_silently_dropped(fmus, tmp_path):
    ssd = make_scenario(tmp_path / "c", fmus, _ssd_with_events(
        _ev("100", "vehicle", "cutoff_time_s", "120") + _ev("500", "vehicle", "cutoff_time_s", "600")))
    structure, mds = ssp.read_scenario(ssd, tmp_path / "w")
    r = master.run_gauss_seidel(structure, mds, tmp_path / "out", plot=False)
    assert r.status == "ok"
    assert any("not applied" in n and "500" in n for n in r.notes)


def test_jacobi_master_refuses_events_rather_than_ignoring_them(fmus, tmp_path):

    ssd = make_scenario(tmp_path / "c", fmus, _ssd_with_events(_ev("100", "vehicle", "cutoff_time_s", "120")))
    structure, mds = ssp.read_scenario(ssd, tmp_path / "w")
    with pytest.raises(master.MasterError, match="Jacobi"):
        master.run_jacobi(structure, mds, tmp_path / "out", plot=False)


# ----------------------------------------------------------------------
# Closed loop with the real Guidance FMU: retargeting and guidance failures

H_F_FT, H_NEW_FT = 486080.0, 496080.0  # Table 7.1's target, and 10,000 ft higher


def _closed_loop(folder: Path, built_fmus, *, events: str = "", order: str = "zeroth") -> Path:
    """ssp/closed_loop.ssd with ``events`` in its MasterSettings and the guidance ``order``."""
    fmus = {"Vehicle": built_fmus["Vehicle"], "Guidance": built_fmus["Guidance"]}
    text = (REPO / "ssp" / "closed_loop.ssd").read_text()
    assert 'controller="guidance"/>' in text and '<ssv:String value="zeroth"/>' in text
    text = text.replace('controller="guidance"/>', f'controller="guidance">{events}</m:MasterSettings>')
    text = text.replace('<ssv:String value="zeroth"/>', f'<ssv:String value="{order}"/>')
    return make_scenario(folder, fmus, text, name="closed_loop.ssd")


def _run(ssd: Path, work: Path, steps: int, overrides=None):
    from dataclasses import replace

    structure, mds = ssp.read_scenario(ssd, work / "w")
    over = ssp.check_overrides(structure, mds, overrides or {})
    return master.run_gauss_seidel(structure, mds, work / "out", overrides=over, plot=False,
                                   settings=replace(master.settings_of(structure, mds), steps_stage1=steps, steps_stage2=steps))


@pytest.mark.parametrize("order, steps, tol_h_ft, tol_gamma_deg, agree_h_ft, agree_gamma_deg", [
    # zeroth order: Table 7.1's accuracy (35 ft, 0.24 deg); first_pulse: a few ft at 100 steps.
    ("zeroth", 60, 100.0, 0.3, 5.0, 0.01),
    ("first_pulse", 100, 5.0, 0.1, 0.5, 0.005),
])
def test_h_f_changed_mid_flight_is_reached_as_if_targeted_from_the_start(
        built_fmus, tmp_path, order, steps, tol_h_ft, tol_gamma_deg, agree_h_ft, agree_gamma_deg):
    """Event at 200 s: h_f 486,080 -> 496,080 ft. The closed loop re-solves and reaches the new
    target; reference: the same closed loop given h_f = 496,080 ft from the start (feedback
    forgets the past, so both must end alike). Measured (100 steps): zeroth 36.1 vs 37.6 ft,
    -0.157 vs -0.160 deg; first_pulse 1.35 vs 1.33 ft, 0.0500 vs 0.0492 deg."""
    ev = f'<m:Event time="200" component="guidance" variable="h_f_ft" value="{H_NEW_FT}"/>'
    moved = _run(_closed_loop(tmp_path / "a", built_fmus, events=ev, order=order), tmp_path / "a", steps)
    ref = _run(_closed_loop(tmp_path / "b", built_fmus, order=order), tmp_path / "b", steps,
               {"guidance": {"h_f_ft": H_NEW_FT}})
    for r in (moved, ref):
        # at 60-100 steps per stage the errors exceed the default verdict tolerances (1 ft, 0.001 deg for
        # first_pulse): a reached cut-off either way; the accuracy is checked below against this test's own
        assert r.status in ("ok", "missed_target"), r.message
        assert r.targets["h_ft"] == H_NEW_FT  # read back from the guidance at the end
        # converged at every step (3: frozen, the end game of closed_loop.ssd's freeze_time_to_go_s)
        assert set(r.controller_status_counts) <= {"0", "3"}
    assert any("event applied" in n and "h_f_ft = 496080.0" in n for n in moved.notes)
    e, e_ref = moved.terminal_error, ref.terminal_error
    assert abs(e["h_ft"]) <= tol_h_ft and abs(e["gamma_deg"]) <= tol_gamma_deg and abs(e["V_ft_s"]) <= 0.1
    assert abs(moved.terminal_state["h_ft"] - H_F_FT) > 9000.0  # not the old target
    assert abs(e["h_ft"] - e_ref["h_ft"]) <= agree_h_ft
    assert abs(e["gamma_deg"] - e_ref["gamma_deg"]) <= agree_gamma_deg
    assert moved.final_weight_lb == pytest.approx(ref.final_weight_lb, rel=5e-4)


def _column(result, name: str):
    from orchestrator.master import recorder

    header, data = recorder.read_csv(Path(result.files["csv"]))
    col = next(i for i, h in enumerate(header) if h.startswith(name + " "))
    return data[:, 0], data[:, col]


def test_unreachable_target_mid_flight_falls_back_to_last_good_solution_alpha_finite(built_fmus, tmp_path):
    """Event at 340 s: h_f = 3,000,000 ft cannot be reached. Documented fallback (law.py):
    status 1, the last good solution's open-loop law is flown; alpha is never NaN; the flight
    ends at the velocity cut-off (a reason is logged, the run is not an FMI error)."""
    ev = '<m:Event time="340" component="guidance" variable="h_f_ft" value="3000000"/>'
    r = _run(_closed_loop(tmp_path / "a", built_fmus, events=ev), tmp_path / "a", 40)
    assert r.status == "missed_target", r.message  # issue 15: an unreachable target is not a success
    assert r.verdict["met"] is False and "h_ft" in r.verdict["missed"]
    assert r.controller_status_counts.get("1", 0) >= 1 and "2" not in r.controller_status_counts
    t, status = _column(r, "guidance.status")
    _, alpha = _column(r, "guidance.alpha_deg")
    assert np.all(np.isfinite(alpha))
    assert np.all(status[t < 340.0] == 0) and np.all(status[t > 345.0] == 1)
    assert abs(r.terminal_error["V_ft_s"]) <= 0.1  # still cut off on velocity


def test_unreachable_target_from_the_start_is_a_clear_failed_run(built_fmus, tmp_path):
    """V_f = 80,000 ft/s: no solution at all (law status 2: alpha = 0, never NaN; multipliers
    and predictions NaN, as law.py documents). The master stops cleanly at once, naming the
    NaN output of the guidance; the rows so far stay on disk.

    (h_f = 3,000,000 ft is no such case: this vehicle model has no dry mass, so the BVP
    converges with a positive predicted weight and the plant then flies to m < 0.)"""
    r = _run(_closed_loop(tmp_path / "a", built_fmus), tmp_path / "a", 10, {"guidance": {"V_f_ft_s": 80000.0}})
    assert r.status == "failed"
    assert r.failure["component"] == "guidance" and r.failure["kind"] == "nan", r.failure
    _, alpha = _column(r, "guidance.alpha_deg")
    _, status = _column(r, "guidance.status")
    assert alpha.size >= 1 and np.all(alpha == 0.0) and np.all(status == 2)
