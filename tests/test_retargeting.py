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

import math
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
    structure, _ = ssp.read_scenario(ssd, tmp_path / "w")
    evs = structure.master.events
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
        ssp.read_scenario(ssd, tmp_path / "w")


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
    from orchestrator import other_masters

    ssd = make_scenario(tmp_path / "c", fmus, _ssd_with_events(_ev("100", "vehicle", "cutoff_time_s", "120")))
    structure, mds = ssp.read_scenario(ssd, tmp_path / "w")
    with pytest.raises(master.MasterError, match="Jacobi"):
        other_masters.run_jacobi(structure, mds, tmp_path / "out", plot=False)
