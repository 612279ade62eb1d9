"""Host requirements of the FMUs (fmus/common/host.py): a Python with numpy and scipy, said once and clearly.

Reference: a host Python in which scipy cannot be imported (blocked in a child
process): instantiating the FMU must fail with one logged error that names
scipy and what to install, before any numerics module is imported.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from fmus.common import requirements as host


def test_missing_packages_names_exactly_the_missing_ones():
    assert host.missing_packages(["numpy", "scipy"]) == []
    assert host.missing_packages(["numpy", "no_such_package_for_als"]) == ["no_such_package_for_als"]
    with pytest.raises(ImportError, match=r"Vehicle\.fmu needs a Python with numpy and no_such_package_for_als.*"
                                          r"missing .*: no_such_package_for_als"):
        host.require_host_packages("Vehicle", ["numpy", "no_such_package_for_als"])


_CHILD = textwrap.dedent('''
    import sys
    sys.modules["scipy"] = None          # this host has no scipy
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    path = sys.argv[1]
    md = read_model_description(path)
    messages = []
    def logger(component, instance, status, category, message):
        messages.append(message.decode("utf-8", "replace"))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="no_scipy")
    try:
        from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \\
            fmi2CallbackFreeMemoryTYPE
        from fmpy import calloc, free
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        fmu.instantiate(callbacks=cb, loggingOn=True)
        print("INSTANTIATED")
    except Exception as exc:
        print("FAILED:", exc)
    for m in messages:
        print("LOG:", m.replace(chr(10), " "))
''')


@pytest.mark.parametrize("kind", ["Vehicle", "Guidance"])
def test_instantiation_without_scipy_fails_with_one_clear_error(kind, built_fmus):
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(built_fmus[kind])], capture_output=True, text=True,
                          timeout=120)
    out = proc.stdout
    assert "INSTANTIATED" not in out, out
    assert "FAILED:" in out, (out, proc.stderr[-2000:])
    logs = [line for line in out.splitlines() if line.startswith("LOG:")]
    clear = [line for line in logs if f"{kind}.fmu needs a Python with numpy and scipy" in line and "scipy" in line
             and "pip install scipy" in line]
    assert len(clear) == 1, logs
