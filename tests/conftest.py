"""Shared fixtures: FMUs built once per test session, an fmpy driver, the vehicle reference.

Fixtures
--------
built_fmus (session)
    :class:`BuiltFMUs`, a dict ``model identifier -> Path`` (``"Vehicle"``,
    ``"Guidance"``, ``"OpenLoop"``) of the FMUs whose scripts exist, built by
    :func:`orchestrator.build.build_all`'s rules into a session temporary
    folder (so the run works from a clean clone). A script that fails to build
    does not stop the others: ``built_fmus.errors`` maps its script to the
    error, and ``built_fmus["X"]`` for a failed or missing FMU fails the test
    with that error.
fmu_instance
    A factory ``fmu_instance(path, name="instance") -> FmuInstance`` whose
    instances are freed at the end of the test.

Helpers (import from ``tests.conftest``)
----------------------------------------
FmuInstance
    Drives one FMU instance through fmpy's ``FMU2Slave`` by variable name and
    captures its log messages (``.messages``: list of (status, category, text)).
"""
from __future__ import annotations

import shutil
from ctypes import byref
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional

import pytest

from orchestrator import build


# ----------------------------------------------------------------------
# FMUs built once per session

class BuiltFMUs(dict):
    """``model identifier -> FMU path``; ``errors``: ``script -> build error``."""

    def __init__(self, fmus: Mapping[str, Path], errors: Mapping[Path, Exception]):
        super().__init__(fmus)
        self.errors = dict(errors)

    def __missing__(self, key: str) -> Path:
        if self.errors:
            details = "\n".join(f"{s}: {e}" for s, e in self.errors.items())
            pytest.fail(f"FMU {key!r} is not available; build errors:\n{details}")
        pytest.fail(f"FMU {key!r} is not available (its script does not exist); built: {sorted(self)}")


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory: pytest.TempPathFactory) -> BuiltFMUs:
    """Every FMU whose script exists, built once into a session temporary folder."""
    out = tmp_path_factory.mktemp("fmus")
    fmus: dict[str, Path] = {}
    errors: dict[Path, Exception] = {}
    for script in build.present_scripts():
        try:
            fmu = build.build_fmu(script, out)
        except build.BuildError as exc:
            errors[script] = exc
            continue
        fmus[fmu.stem] = fmu
    return BuiltFMUs(fmus, errors)


# ----------------------------------------------------------------------
# Driving an FMU with fmpy

class FmuInstance:
    """One co-simulation instance of an FMU, driven through fmpy's ``FMU2Slave`` by name.

    Parameters
    ----------
    path : Path
        The FMU file.
    instance_name : str, optional
        The instance name passed to ``fmi2Instantiate``.
    unzipdir : Path, optional
        Where to extract the FMU (default: a temporary folder removed by :meth:`free`).
    logging_on : bool, optional
        ``loggingOn`` of ``fmi2Instantiate``.

    Attributes
    ----------
    messages : list of (int, str, str)
        Log messages (fmi2Status, category, message) received from the FMU.
    model_description
        fmpy's model description.
    """

    def __init__(self, path: Path, instance_name: str = "instance", unzipdir: Optional[Path] = None,
                 logging_on: bool = True) -> None:
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy import calloc, free
        from fmpy.logging import addLoggerProxy

        self.path = Path(path)
        self.model_description = read_model_description(str(self.path))
        self._own_dir = unzipdir is None
        self.unzipdir = Path(extract(str(self.path), unzipdir=str(unzipdir) if unzipdir else None))
        self.variables = {v.name: v for v in self.model_description.modelVariables}
        self.messages: list[tuple[int, str, str]] = []

        def logger(component, instance, status, category, message):  # noqa: ARG001 (fmpy's signature)
            self.messages.append((int(status), (category or b"").decode("utf-8", "replace"),
                                  (message or b"").decode("utf-8", "replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._callbacks = cb  # keep the ctypes callbacks alive as long as the instance
        self._logger = logger
        self.fmu = FMU2Slave(guid=self.model_description.guid, unzipDirectory=str(self.unzipdir),
                             modelIdentifier=self.model_description.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)
        self._freed = False

    # -- values by name ------------------------------------------------
    def _vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise KeyError(f"{self.path.name} has no variable {name!r}") from None

    def set(self, **values: Any) -> None:
        """Set variables by name (Real, Integer, Boolean or String, by their declared type)."""
        for name, value in values.items():
            typ = self.variables[name].type if name in self.variables else None
            vr = [self._vr(name)]
            if typ == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif typ in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [int(value)])
            elif typ == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def get(self, name: str) -> Any:
        """One variable's value by name."""
        typ = self.variables[name].type if name in self.variables else None
        vr = [self._vr(name)]
        if typ == "Real":
            return self.fmu.getReal(vr)[0]
        if typ in ("Integer", "Enumeration"):
            return self.fmu.getInteger(vr)[0]
        if typ == "Boolean":
            return bool(self.fmu.getBoolean(vr)[0])
        value = self.fmu.getString(vr)[0]
        return value.decode("utf-8") if isinstance(value, bytes) else value

    def get_many(self, names: Iterable[str]) -> dict[str, Any]:
        """Several variables by name."""
        return {n: self.get(n) for n in names}

    # -- life cycle ----------------------------------------------------
    def initialize(self, start_time: float, parameters: Optional[Mapping[str, Any]] = None,
                   stop_time: Optional[float] = None) -> None:
        """setupExperiment, set ``parameters``, enter and exit initialization mode."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        if parameters:
            self.set(**parameters)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def do_step(self, t: float, dt: float) -> None:
        """fmi2DoStep; raises fmpy's ``FMICallException`` on a status other than OK."""
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)

    def free(self) -> None:
        """Terminate (if possible) and free the instance, remove its temporary folder."""
        if self._freed:
            return
        self._freed = True
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 (terminate after a failed step may be refused)
            pass
        self.fmu.freeInstance()
        if self._own_dir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def __enter__(self) -> "FmuInstance":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.free()


@pytest.fixture
def fmu_instance() -> Iterable[Callable[..., FmuInstance]]:
    """Factory of :class:`FmuInstance` objects freed at the end of the test."""
    made: list[FmuInstance] = []

    def make(path: Path, name: str = "instance", **kw: Any) -> FmuInstance:
        inst = FmuInstance(path, name, **kw)
        made.append(inst)
        return inst

    yield make
    for inst in reversed(made):
        inst.free()

