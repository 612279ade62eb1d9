"""The HJB guidance as an FMI 2.0 co-simulation FMU (pythonfmu): class :class:`Guidance`.

A thin adapter: the behaviour and the variable table are
:class:`fmus.guidance.slave.GuidanceSlave` (shared with the FMI 3.0 FMU,
``fmus/guidance/guidance_fmu3.py``); :class:`fmus.common.fmi.UnitSlave` puts them
on pythonfmu's ``Fmi2Slave`` (units, initial unknowns, FMU state).
"""
from __future__ import annotations

from fmus.common.requirements import require_host_packages

require_host_packages("Guidance")

from pythonfmu.default_experiment import DefaultExperiment  # noqa: E402

from fmus.common.fmi import UnitSlave  # noqa: E402
from fmus.common.host import hold_slave_module_namespace  # noqa: E402
from fmus.guidance.slave import DESCRIPTION, GuidanceSlave  # noqa: E402

hold_slave_module_namespace(globals())  # pythonfmu 0.7.0 releases it once per instantiation (host.py item 3)

#: The slave captures and restores its whole state (orchestrator/build.py declares it to pythonfmu).
FMU_STATE_CAPABLE = True


class Guidance(GuidanceSlave, UnitSlave):
    """Approximate optimal HJB launch guidance of NASA CR-4568 (FMI 2.0 co-simulation)."""

    description = DESCRIPTION
    author = "als-hjb-guidance"
    default_experiment = DefaultExperiment(start_time=35.0, stop_time=372.0, step_size=0.5)
