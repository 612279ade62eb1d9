"""The FMU instance layer: one co-simulation instance driven through fmpy, by variable name."""
from __future__ import annotations

import math
import time
from ctypes import byref
from pathlib import Path
from typing import Any, Optional

from orchestrator.ssp import safe_extract

_STATUS_LABEL = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


class FmuComponent:
    """One co-simulation instance driven through fmpy's ``FMU2Slave``.

    Parameters
    ----------
    name : str
        Component (instance) name.
    fmu : Path
        The FMU file (unpacked with :func:`orchestrator.ssp.safe_extract`).
    model_description
        fmpy's model description of ``fmu``.
    workdir : Path
        Where to unpack it.
    logging_on : bool, optional
        ``loggingOn`` of the instantiation.
    log_sink : dict, optional
        ``instance name -> list of messages``, shared by the components of one
        run: pythonfmu 0.7.0 delivers every instance's log messages to the
        logger of the instance created last, so messages are routed by the
        instance name they carry, not by the callback that received them.

    Attributes
    ----------
    outputs : list
        The output variables (fmpy ``ModelVariable``), in model-description order.
    values : dict
        The latest output values read, by name.
    messages : list of (int, str, str)
        Log messages (fmi2Status, category, text) from the FMU.
    step_time_s : float
        Wall time spent in doStep, s.
    """

    def __init__(self, name: str, fmu: Path, model_description: Any, workdir: Path,
                 log_sink: Optional[dict[str, list[tuple[int, str, str]]]] = None, *,
                 logging_on: bool = True) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

        self.name = name
        self.fmu_path = Path(fmu)
        self.md = model_description
        self.variables = {v.name: v for v in model_description.modelVariables}
        self.outputs = [v for v in model_description.modelVariables if v.causality == "output"]
        self.values: dict[str, Any] = {}
        self._sink = {} if log_sink is None else log_sink
        self._sink.setdefault(name, [])
        self.step_time_s = 0.0
        self.steps = 0
        self._freed = False
        self._by_type: dict[str, list[Any]] = {}
        for v in self.outputs:
            self._by_type.setdefault(v.type, []).append(v)
        unzip = Path(workdir) / f"fmu_{name}"
        safe_extract(self.fmu_path, unzip)
        self.unzip_dir = unzip

        sink = self._sink

        def logger(component, instance, status, category, message):  # noqa: ARG001 (fmpy's signature)
            who = (instance or b"").decode("utf-8", "replace")
            sink.setdefault(who, []).append((int(status), (category or b"").decode("utf-8", "replace"),
                                             (message or b"").decode("utf-8", "replace")))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self._callbacks = cb  # keep the ctypes callbacks alive with the instance
        self._logger = logger
        self.slave = FMU2Slave(guid=model_description.guid, unzipDirectory=str(unzip),
                               modelIdentifier=model_description.coSimulation.modelIdentifier,
                               instanceName=name)
        self.slave.instantiate(callbacks=cb, loggingOn=logging_on)

    @property
    def messages(self) -> list[tuple[int, str, str]]:
        """Log messages (fmi2Status, category, text) this instance sent."""
        return self._sink.setdefault(self.name, [])

    # -- values ---------------------------------------------------------
    def set(self, name: str, value: Any) -> None:
        """Set one variable by name, by its declared type."""
        v = self.variables[name]
        vr = [v.valueReference]
        if v.type == "Real":
            self.slave.setReal(vr, [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            self.slave.setInteger(vr, [int(value)])
        elif v.type == "Boolean":
            self.slave.setBoolean(vr, [bool(value)])
        elif v.type == "String":
            self.slave.setString(vr, [str(value)])
        else:
            raise TypeError(f"{self.name}.{name}: type {v.type} not supported")

    def get(self, name: str) -> Any:
        """Read one variable by name."""
        v = self.variables[name]
        vr = [v.valueReference]
        if v.type == "Real":
            return float(self.slave.getReal(vr)[0])
        if v.type in ("Integer", "Enumeration"):
            return int(self.slave.getInteger(vr)[0])
        if v.type == "Boolean":
            return bool(self.slave.getBoolean(vr)[0])
        s = self.slave.getString(vr)[0]
        return s.decode("utf-8") if isinstance(s, bytes) else s

    def read_outputs(self) -> dict[str, Any]:
        """Read every output (one FMI call per type) into :attr:`values`; return it."""
        for typ, vs in self._by_type.items():
            vrs = [v.valueReference for v in vs]
            if typ == "Real":
                got = [float(x) for x in self.slave.getReal(vrs)]
            elif typ in ("Integer", "Enumeration"):
                got = [int(x) for x in self.slave.getInteger(vrs)]
            elif typ == "Boolean":
                got = [bool(x) for x in self.slave.getBoolean(vrs)]
            else:
                got = [x.decode("utf-8") if isinstance(x, bytes) else x for x in self.slave.getString(vrs)]
            for v, x in zip(vs, got):
                self.values[v.name] = x
        return self.values

    def first_nan(self) -> Optional[str]:
        """Name of the first Real output that is NaN, or None."""
        for v in self._by_type.get("Real", ()):
            if math.isnan(self.values[v.name]):
                return v.name
        return None

    def last_error(self) -> str:
        """The FMU's last log message of status warning or worse (or its last message)."""
        for status, _, text in reversed(self.messages):
            if status >= 1:
                return text
        return self.messages[-1][2] if self.messages else ""

    # -- life cycle -----------------------------------------------------
    def do_step(self, t: float, dt: float) -> None:
        t0 = time.perf_counter()
        try:
            self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        finally:
            self.step_time_s += time.perf_counter() - t0
            self.steps += 1

    def free(self) -> None:
        """Terminate (if possible) and free the instance (idempotent; never raises)."""
        if self._freed:
            return
        self._freed = True
        try:
            self.slave.terminate()
        except Exception:  # noqa: BLE001 (terminate after a failed step may be refused)
            pass
        try:
            self.slave.freeInstance()
        except Exception:  # noqa: BLE001
            pass
