"""The vehicle plant as an FMI 2.0 co-simulation FMU (pythonfmu): class :class:`Vehicle`.

A thin adapter: the behaviour and the variable table are
:class:`fmus.vehicle.slave.VehicleSlave` (shared with the FMI 3.0 FMU,
``fmus/vehicle/vehicle_fmu3.py``); :class:`fmus.common.fmi.UnitSlave` puts them
on pythonfmu's ``Fmi2Slave`` (units, initial unknowns, FMU state).
"""
from __future__ import annotations

from fmus.common.requirements import require_host_packages

require_host_packages("Vehicle")

from pythonfmu.default_experiment import DefaultExperiment  # noqa: E402

from fmus.common.fmi import UnitSlave  # noqa: E402
from fmus.common.host import hold_slave_module_namespace  # noqa: E402
from fmus.vehicle.slave import DESCRIPTION, VehicleSlave  # noqa: E402

hold_slave_module_namespace(globals())  # pythonfmu 0.7.0 releases it once per instantiation (host.py item 3)

#: The slave captures and restores its whole state (orchestrator/build.py declares it to pythonfmu).
FMU_STATE_CAPABLE = True


class Vehicle(VehicleSlave, UnitSlave):
    """ALS two-stage vehicle of NASA CR-4568 (FMI 2.0 co-simulation)."""

    description = DESCRIPTION
    author = "als-hjb-guidance"
    default_experiment = DefaultExperiment(start_time=35.0, stop_time=370.0, step_size=0.5)
