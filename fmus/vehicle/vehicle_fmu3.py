"""The Vehicle FMU as an FMI 3.0 co-simulation FMU (pythonfmu3): class :class:`Vehicle`.

A thin adapter over the same behaviour and variable table as the FMI 2.0 FMU
(:class:`fmus.vehicle.slave.VehicleSlave`); :class:`fmus.common.fmi3.UnitSlave3` puts them on
pythonfmu3's ``Fmi3Slave`` (units, initial unknowns, FMU state).
"""
from __future__ import annotations

from fmus.common.requirements import require_host_packages

require_host_packages("Vehicle")

from pythonfmu3 import Fmi3Slave  # noqa: E402
from pythonfmu3.default_experiment import DefaultExperiment  # noqa: E402

from fmus.common.fmi3 import UnitSlave3  # noqa: E402
from fmus.vehicle.slave import DESCRIPTION, VehicleSlave  # noqa: E402

#: The slave captures and restores its whole state (orchestrator/build.py declares it to pythonfmu3).
FMU_STATE_CAPABLE = True


class Vehicle(VehicleSlave, UnitSlave3, Fmi3Slave):
    """Vehicle of NASA CR-4568 (FMI 3.0 co-simulation; pythonfmu3 finds the class by this line)."""

    author = "als-hjb-guidance"

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.description = DESCRIPTION
        self.default_experiment = DefaultExperiment(start_time=35.0, stop_time=370.0, step_size=0.5)
