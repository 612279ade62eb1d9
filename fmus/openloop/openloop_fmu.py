"""The shooting optimum as an open-loop command: FMI 2.0 co-simulation FMU (pythonfmu), class :class:`OpenLoop`.

A thin adapter: the behaviour and the variable table are
:class:`fmus.openloop.slave.OpenLoopSlave` (shared with the FMI 3.0 FMU,
``fmus/openloop/openloop_fmu3.py``); :class:`fmus.common.fmi.UnitSlave` puts them
on pythonfmu's ``Fmi2Slave`` (units, initial unknowns, FMU state).
"""
from __future__ import annotations

from fmus.common.requirements import require_host_packages

require_host_packages("OpenLoop")

from pythonfmu.default_experiment import DefaultExperiment  # noqa: E402

from fmus.common.fmi import UnitSlave  # noqa: E402
from fmus.common.host import hold_slave_module_namespace  # noqa: E402
from fmus.openloop.slave import CASE_PARAMETERS, DESCRIPTION, STATUS_FAILED, STATUS_OK, OpenLoopSlave  # noqa: E402,F401

hold_slave_module_namespace(globals())  # pythonfmu 0.7.0 releases it once per instantiation (host.py item 3)

#: The slave captures and restores its whole state (orchestrator/build.py declares it to pythonfmu).
FMU_STATE_CAPABLE = True


class OpenLoop(OpenLoopSlave, UnitSlave):
    """Open-loop playback of the shooting-optimal alpha(t) of NASA CR-4568 (FMI 2.0 co-simulation)."""

    description = DESCRIPTION
    author = "als-hjb-guidance"
    default_experiment = DefaultExperiment(start_time=35.0, stop_time=370.0, step_size=0.5)
