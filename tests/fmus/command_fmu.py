"""Test-only controller FMU (class :class:`Command`): a constant command that can fail on purpose.

Used by tests/test_master.py to exercise the master before (and independently
of) the real guidance: it has the guidance's interface (inputs h_ft, V_ft_s,
gamma_deg, weight_lb; outputs alpha_deg and t_f_pred_s; parameters h_f_ft,
V_f_ft_s, gamma_f_deg) plus a few things a test needs to see what the master
did:

* ``alpha_command_deg`` and ``t_f_pred_command_s`` (parameters): the constant
  outputs alpha_deg and t_f_pred_s;
* ``fail_at_step`` (0: never) and ``fail_mode``: the fault injected at that
  doStep (1-based): ``"discard"`` logs an error and returns False
  (fmi2Discard); ``"exception"`` raises (pythonfmu answers fmi2Fatal; fmi2Error
  is unreachable from Python, the master's answer to it is tested with a fake
  slave); ``"nan"`` / ``"inf"`` output alpha_deg = NaN / inf; ``"hang"`` does
  not return for ``hang_s`` seconds (sleeping in slices: a hung FMU);
* ``step_sleep_s``: every doStep sleeps this long (a slow controller: for
  kills, signals and wall-time limits mid-run);
* ``seen_*`` outputs: the communication point and the inputs of the last
  doStep (to check the Gauss-Seidel order and the unit conversion);
  ``gamma_rad`` is an input in rad (a connection from a deg output must be
  converted); ``steps_done`` counts doSteps.

Not part of the product: built only by the tests (tests/conftest_master.py).
"""
from __future__ import annotations

import math
import time

from pythonfmu.enums import Fmi2Status

from fmus.common.fmi import UnitSlave
from fmus.common.host import hold_slave_module_namespace

hold_slave_module_namespace(globals())  # pythonfmu 0.7.0 releases it once per instantiation (host.py item 3)


class Command(UnitSlave):
    """Constant angle-of-attack command with a fixed predicted cut-off time (test FMU)."""

    description = "test-only constant command with injectable failures"
    author = "als-hjb-guidance tests"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        # Inputs (the guidance's, plus gamma in rad).
        self.h_ft = 0.0
        self.V_ft_s = 0.0
        self.gamma_deg = 0.0
        self.weight_lb = 0.0
        self.gamma_rad = 0.0
        self.add_real("h_ft", "input", "ft", "altitude")
        self.add_real("V_ft_s", "input", "ft/s", "speed")
        self.add_real("gamma_deg", "input", "deg", "flight-path angle")
        self.add_real("weight_lb", "input", "lb", "weight")
        self.add_real("gamma_rad", "input", "rad", "flight-path angle in rad (unit-conversion test)")
        # Parameters.
        self.alpha_command_deg = 0.0
        self.t_f_pred_command_s = 370.0
        self.fail_at_step = 0
        self.fail_mode = "discard"
        self.h_f_ft = 0.0
        self.V_f_ft_s = 0.0
        self.gamma_f_deg = 0.0
        self.add_real("alpha_command_deg", "parameter", "deg", "the constant alpha_deg output")
        self.add_real("t_f_pred_command_s", "parameter", "s", "the constant t_f_pred_s output")
        self.add_integer("fail_at_step", "parameter", "fail at this doStep (1-based; 0: never)")
        self.add_string("fail_mode", "parameter", "discard | exception | nan | inf | hang")
        self.hang_s = 3600.0
        self.step_sleep_s = 0.0
        self.add_real("hang_s", "parameter", "s", "how long fail_mode 'hang' blocks doStep")
        self.add_real("step_sleep_s", "parameter", "s", "every doStep sleeps this long (a slow controller)")
        self.add_real("h_f_ft", "parameter", "ft", "target altitude (terminal error)")
        self.add_real("V_f_ft_s", "parameter", "ft/s", "target speed (terminal error)")
        self.add_real("gamma_f_deg", "parameter", "deg", "target flight-path angle (terminal error)")
        # Outputs.
        self.alpha_deg = 0.0
        self.t_f_pred_s = 370.0
        self.steps_done = 0
        self.seen_time_s = -1.0
        self.seen_V_ft_s = -1.0
        self.seen_gamma_rad = -1.0
        self.add_real("alpha_deg", "output", "deg", "angle of attack command")
        self.add_real("t_f_pred_s", "output", "s", "predicted cut-off time")
        self.add_integer("steps_done", "output", "doSteps so far")
        self.add_real("seen_time_s", "output", "s", "currentCommunicationPoint of the last doStep")
        self.add_real("seen_V_ft_s", "output", "ft/s", "input V_ft_s at the last doStep")
        self.add_real("seen_gamma_rad", "output", "rad", "input gamma_rad at the last doStep")

    def exit_initialization_mode(self) -> None:
        self.alpha_deg = float(self.alpha_command_deg)
        self.t_f_pred_s = float(self.t_f_pred_command_s)

    def do_step(self, current_time: float, step_size: float) -> bool:
        if float(self.step_sleep_s) > 0.0:
            time.sleep(float(self.step_sleep_s))
        self.steps_done += 1
        self.seen_time_s = float(current_time)
        self.seen_V_ft_s = float(self.V_ft_s)
        self.seen_gamma_rad = float(self.gamma_rad)
        self.alpha_deg = float(self.alpha_command_deg)
        self.t_f_pred_s = float(self.t_f_pred_command_s)
        if int(self.fail_at_step) > 0 and self.steps_done == int(self.fail_at_step):
            mode = str(self.fail_mode)
            if mode == "discard":
                self.log(f"injected failure at doStep {self.steps_done} (t = {current_time!r} s)",
                         Fmi2Status.error)
                return False
            if mode == "exception":
                raise RuntimeError(f"injected exception at doStep {self.steps_done}")
            if mode == "nan":
                self.alpha_deg = math.nan
            if mode == "inf":
                self.alpha_deg = math.inf
            if mode == "hang":
                end = time.monotonic() + float(self.hang_s)
                while time.monotonic() < end:
                    time.sleep(0.05)
        return True
