"""The guidance and vehicle slaves' per-step glue without an FMU (fmus/guidance/slave.py,
fmus/vehicle/slave.py): the retargeting check kept from step to step, the state inputs' fast path."""
from __future__ import annotations

import copy
import math

import pytest

from fmus.guidance.slave import GuidanceSlave
from fmus.vehicle.slave import VehicleSlave


class _Base:
    """Stands in for the FMI base class: registers nothing, keeps the log."""

    def __init__(self, **kwargs):
        self.vars, self.log = {}, []

    def _register_var(self, var, getter=None):
        pass

    def _log_error(self, message):
        self.log.append(("error", message))

    def _log_warning(self, message):
        self.log.append(("warning", message))

    def _log_info(self, message):
        self.log.append(("info", message))


class _Guidance(GuidanceSlave, _Base):
    pass


class _Vehicle(VehicleSlave, _Base):
    pass


@pytest.fixture
def guidance():
    g = _Guidance()
    g.setup_experiment(35.0)
    g.exit_initialization_mode()
    assert g._error is None and g.log == []
    return g


def _targets_logged(g):
    return [m for lvl, m in g.log if "new targets" in m]


def test_retarget_seen_at_every_change_also_back_to_a_value_seen_before(guidance):
    g, law = guidance, guidance._law
    first = law.targets
    g._retarget(35.0)
    assert law.targets is first and _targets_logged(g) == []
    g.h_f_ft = 496080.0
    g._retarget(36.0)
    assert law.targets.h_f_ft == 496080.0 and len(_targets_logged(g)) == 1
    g._retarget(37.0)  # unchanged: nothing
    assert len(_targets_logged(g)) == 1
    g.h_f_ft = 486080.0
    g._retarget(38.0)
    assert law.targets == first and len(_targets_logged(g)) == 2


def test_retarget_non_finite_target_refused_every_time_naming_it(guidance):
    g = guidance
    g._retarget(35.0)
    g.V_f_ft_s = math.nan
    for _ in range(2):
        with pytest.raises(ValueError, match="V_f_ft_s = nan"):
            g._retarget(36.0)


def test_retarget_checks_again_after_the_law_was_replaced(guidance):
    """A law restored from an FMU state (a new object) with other targets gets the parameters' targets
    at the next step, as before the check was kept from step to step."""
    g = guidance
    g._retarget(35.0)
    restored = copy.deepcopy(g._law)
    restored.targets = type(restored.targets)(400000.0, 25000.0, 0.0)
    g._law = restored
    g._retarget(36.0)
    assert g._law.targets == g._targets() and len(_targets_logged(g)) == 1


def test_inputs_fast_path_equals_the_checked_path(guidance):
    g = guidance
    g.h_ft, g.V_ft_s, g.gamma_deg, g.weight_lb = 12345.678, 987.654, 45.5, 2.9e6
    fast = g._inputs()
    g.h_ft = 12345  # an int: the checked path (float() of it)
    slow = g._inputs()
    assert fast == (12345.678, 987.654, math.radians(45.5), 2.9e6 / g._data.g_s_ft_s2)
    assert slow == (12345.0,) + fast[1:]
    g.gamma_deg = 181.0
    with pytest.raises(ValueError, match="input gamma_deg = 181.0"):
        g._inputs()


def test_vehicle_step_from_its_own_time_equals_a_step_from_a_restarted_state():
    """doStep at the vehicle's own time reuses its state object; at a time within TIME_TOL_S it restarts
    there: both give what integrate.step gives from that state."""
    from fmus.vehicle.integrate import PlantState, step

    v = _Vehicle()
    v.setup_experiment(35.0)
    v.exit_initialization_mode()
    s0 = v._state
    v.alpha_deg = 1.5
    assert v.do_step(35.0, 0.3) is True
    want = step(s0, 0.3, math.radians(1.5), v._data, cutoff_time_s=1e9)
    assert v._state == want.state
    s1 = v._state
    t = s1.t_s + 5e-7
    assert v.do_step(t, 0.3) is True
    restarted = PlantState(t, s1.h_ft, s1.V_ft_s, s1.gamma_rad, s1.theta_rad, s1.m_slug, s1.stage, s1.burning,
                           s1.cutoff_time_s)
    assert v._state == step(restarted, 0.3, math.radians(1.5), v._data, cutoff_time_s=1e9).state
