"""Reading values through our FMI glue (fmus/common/slave.py ``_table_values``, fmus/common/fmi.py, fmi3.py).

Reference: the base classes' own per-variable loops (pythonfmu's ``Fmi2Slave.get_real`` ...,
pythonfmu3's ``Fmi3Slave.get_float64`` ...), called on the same instance: the one-pass read of
the table's variables must return the same values, and every list it does not take (an unknown
value reference, a variable of another type, FMI 3.0's ``time``, any read before initialization)
must behave as the base class does, errors included.
"""
from __future__ import annotations

import math

import pytest
from pythonfmu import Fmi2Slave
from pythonfmu.variables import Boolean as Boolean2
from pythonfmu.variables import Integer, Real
from pythonfmu3 import Fmi3Slave
from pythonfmu3.variables import Boolean as Boolean3
from pythonfmu3.variables import Float64, Int32

FMI2 = {"get_real": Real, "get_integer": Integer, "get_boolean": Boolean2}
FMI3 = {"get_float64": Float64, "get_int32": Int32, "get_boolean": Boolean3}


def _instances():
    from fmus.guidance.guidance_fmu import Guidance
    from fmus.guidance.guidance_fmu3 import Guidance as Guidance3
    from fmus.openloop.openloop_fmu import OpenLoop
    from fmus.openloop.openloop_fmu3 import OpenLoop as OpenLoop3
    from fmus.vehicle.vehicle_fmu import Vehicle
    from fmus.vehicle.vehicle_fmu3 import Vehicle as Vehicle3

    return [(Vehicle, Fmi2Slave, FMI2), (Guidance, Fmi2Slave, FMI2), (OpenLoop, Fmi2Slave, FMI2),
            (Vehicle3, Fmi3Slave, FMI3), (Guidance3, Fmi3Slave, FMI3), (OpenLoop3, Fmi3Slave, FMI3)]


def _same(a, b) -> bool:
    return len(a) == len(b) and all(type(x) is type(y) and (x == y or (x != x and y != y)) for x, y in zip(a, b))


def _initialized(cls, fmi3: bool):
    s = cls(instance_name="glue")
    if fmi3:  # pythonfmu3 calls setup_experiment(start_time) from fmi3EnterInitializationMode
        s.setup_experiment(35.0)
    else:
        s.setup_experiment(35.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    return s


@pytest.mark.parametrize("k", range(6), ids=["vehicle2", "guidance2", "openloop2", "vehicle3", "guidance3",
                                             "openloop3"])
def test_table_values_equal_the_base_class_loop(k):
    cls, base, getters = _instances()[k]
    fmi3 = base is Fmi3Slave
    before = cls(instance_name="before")  # before initialization: the base class reads (and computes)
    s = _initialized(cls, fmi3)
    for slave in (before, s):
        for name, var_class in getters.items():
            vrs = [vr for vr, v in slave.vars.items() if type(v) is var_class]
            assert vrs, name
            for sel in (vrs, vrs[::-1], vrs[:1], []):  # the master's list, another order, one, none
                assert _same(getattr(slave, name)(sel), getattr(base, name)(slave, sel)), (name, sel)
    if getters is FMI2:  # a step later the same (the cached reader reads the new values)
        s.do_step(35.0, 0.25)
        vrs = [vr for vr, v in s.vars.items() if type(v) is Real]
        assert _same(s.get_real(vrs), Fmi2Slave.get_real(s, vrs))


@pytest.mark.parametrize("k", range(6), ids=["vehicle2", "guidance2", "openloop2", "vehicle3", "guidance3",
                                             "openloop3"])
def test_lists_the_table_path_does_not_take_behave_as_the_base_class(k):
    cls, base, getters = _instances()[k]
    s = _initialized(cls, base is Fmi3Slave)
    real_name = "get_float64" if base is Fmi3Slave else "get_real"
    real_class = getters[real_name]
    reals = [vr for vr, v in s.vars.items() if type(v) is real_class]
    others = [vr for vr, v in s.vars.items() if type(v) is not real_class]
    unknown = max(s.vars) + 1000
    for bad, exc in (([reals[0], others[0]], TypeError), ([unknown], KeyError)):
        for _ in range(2):  # the refusal is cached: the second call must raise the same
            with pytest.raises(exc) as ours:
                getattr(s, real_name)(bad)
            with pytest.raises(exc) as theirs:
                getattr(base, real_name)(s, bad)
            assert str(ours.value) == str(theirs.value)
    if base is Fmi3Slave:  # FMI 3.0's independent variable is not in the table: the base class reads it
        t = [vr for vr, v in s.vars.items() if v.name == "time"]
        assert t and s.get_float64(t) == Fmi3Slave.get_float64(s, t) and math.isfinite(s.get_float64(t)[0])


def test_a_unit_slave_without_a_table_reads_through_pythonfmu():
    """tests/fmus/command_fmu.py's Command is a UnitSlave without SlaveCore (as a user's slave may be)."""
    import importlib.util

    from tests.conftest_master import REPO

    spec = importlib.util.spec_from_file_location("command_fmu_glue", REPO / "tests" / "fmus" / "command_fmu.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    s = mod.Command(instance_name="cmd")
    s.setup_experiment(35.0, None, None)
    s.enter_initialization_mode()
    s.exit_initialization_mode()
    reals = [vr for vr, v in s.vars.items() if type(v) is Real]
    assert reals and _same(s.get_real(reals), Fmi2Slave.get_real(s, reals))
