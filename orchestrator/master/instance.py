"""The FMU instance layer: one co-simulation instance driven through fmpy, by variable name."""
from __future__ import annotations

import math
import time
from ctypes import CFUNCTYPE, byref, c_double, c_int, c_size_t, c_void_p, cast
from pathlib import Path
from typing import Any, Optional

from orchestrator.ssp import safe_extract
from orchestrator.ssp.resolve import type_family as real_type

_STATUS_LABEL = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


class FmuComponent:
    """One co-simulation instance driven through fmpy's ``FMU2Slave`` (FMI 2.0) or ``FMU3Slave`` (FMI 3.0).

    Values are set and read by variable name in the FMI 2.0 type families (Real, Integer,
    Boolean, String); FMI 3.0 Float32/Float64 are Real, the integer types Integer. FMI 3.0
    scalars only (no arrays, clocks, binaries).

    Parameters
    ----------
    name : str
        Component (instance) name.
    fmu : Path
        The FMU file (unpacked with :func:`orchestrator.ssp.safe_extract`).
    model_description
        fmpy's model description of ``fmu``.
    workdir : Path
        Where to unpack it (``workdir/fmu_<name>``).
    log_sink : dict, optional
        ``instance name -> list of messages``, shared by the components of one
        run: pythonfmu 0.7.0 delivers every instance's log messages to the
        logger of the instance created last, so messages are routed by the
        instance name they carry, not by the callback that received them.
        (FMI 3.0 log messages carry no instance name: they go to this instance.)
    logging_on : bool, optional
        ``loggingOn`` of the instantiation.

    Attributes
    ----------
    fmi_version : str
        ``"2.0"`` or ``"3.0"``.
    outputs : list
        The output variables (fmpy ``ModelVariable``), in model-description order.
    values : dict
        The latest output values read, by name.
    messages : list of (int, str, str)
        Log messages (status, category, text) from the FMU.
    step_time_s : float
        Wall time spent in doStep, s.
    """

    #: fmpy's ctypes fmi2DoStep / fmi3DoStep, called directly (None: fmpy's doStep method; set by __init__).
    _raw_do_step: Any = None
    _raw_do_step3: Any = None
    #: A state of this instance was taken (:meth:`get_state`): from then on every doStep says
    #: noSetFMUStatePriorToCurrentPoint = false, since the master may set that earlier state again.
    may_roll_back: bool = False

    def __init__(self, name: str, fmu: Path, model_description: Any, workdir: Path,
                 log_sink: Optional[dict[str, list[tuple[int, str, str]]]] = None, *,
                 logging_on: bool = True) -> None:
        self.name = name
        self.fmu_path = Path(fmu)
        self.md = model_description
        self.fmi_version = "3.0" if str(model_description.fmiVersion).startswith("3") else "2.0"
        self.variables = {v.name: v for v in model_description.modelVariables}
        self.outputs = [v for v in model_description.modelVariables if v.causality == "output"]
        self.values: dict[str, Any] = {}
        self._sink = {} if log_sink is None else log_sink
        self._sink.setdefault(name, [])
        self.step_time_s = 0.0
        self.steps = 0
        self._freed = False
        self.may_roll_back = False
        self._by_type: dict[str, list[Any]] = {}
        for v in self.outputs:
            self._by_type.setdefault(v.type, []).append(v)
        unzip = Path(workdir) / f"fmu_{name}"
        safe_extract(self.fmu_path, unzip)
        self.unzip_dir = unzip
        if self.fmi_version == "3.0":
            self._instantiate3(unzip, logging_on)
        else:
            self._instantiate2(unzip, logging_on)
        self._accessors: dict[str, Any] = {}
        self._readers = [self._reader(typ, vs) for typ, vs in self._by_type.items()]
        # NaN check on the buffers just read (when every Real block has one), else on values.
        self._real_buffers = [r[2] for r in self._readers if r[3] and r[2] is not None]
        self._nan_fast = all(r[2] is not None for r in self._readers if r[3])
        if self.fmi_version == "2.0":
            self._raw_do_step = self._bare(self._raw("fmi2DoStep"))
        else:
            self._raw_do_step3 = self._raw("fmi3DoStep")
            if self._raw_do_step3 is not None:
                from fmpy.fmi3 import fmi3Boolean, fmi3Float64

                flags = [fmi3Boolean() for _ in range(3)]  # eventHandlingNeeded, terminateSimulation, earlyReturn
                last = fmi3Float64()
                self._no_prior3 = (fmi3Boolean(True), fmi3Boolean(False))  # noSetFMUStatePriorToCurrentPoint
                self._do_step3_out = (flags[1], self._no_prior3[0],
                                      tuple(byref(f) for f in flags) + (byref(last),), flags + [last])

    def _instantiate2(self, unzip: Path, logging_on: bool) -> None:
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
        from fmpy.logging import addLoggerProxy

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
        md = self.md
        self.slave = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self.slave.instantiate(callbacks=cb, loggingOn=logging_on)
        # The instance's fmi2Component for the hot calls (:meth:`_bare`): made once, as the instance is.
        self._handle2 = c_void_p(self.slave.component)

    def _instantiate3(self, unzip: Path, logging_on: bool) -> None:
        from fmpy.fmi3 import FMU3Slave

        messages = self._sink[self.name]

        def log_message(env, status, category, message):  # noqa: ARG001 (fmpy's signature)
            messages.append((int(status), (category or b"").decode("utf-8", "replace"),
                             (message or b"").decode("utf-8", "replace")))

        self._logger = log_message
        md = self.md
        self.slave = FMU3Slave(guid=md.guid, unzipDirectory=str(unzip),
                               modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        self.slave.instantiate(loggingOn=logging_on, logMessage=log_message)

    @property
    def messages(self) -> list[tuple[int, str, str]]:
        """Log messages (status, category, text) this instance sent."""
        return self._sink.setdefault(self.name, [])

    # -- values ---------------------------------------------------------
    def _raw(self, fname: str):
        """fmpy's ctypes function ``fname`` (argtypes set by fmpy), or None if this fmpy keeps none.

        The hot paths (doStep, reading the outputs, setting the inputs) call it directly with
        buffers allocated once: fmpy's per-call wrappers build two ctypes arrays and go through a
        logging dispatcher on every call. The status check is fmpy's: above warning raises
        ``FMICallException`` (with ``status``).
        """
        return getattr(self.slave, "_functions", {}).get(fname)

    def _bare(self, fn):
        """FMI 2.0: fmpy's ctypes function ``fn`` as a plain function pointer (status ``c_int``, no
        ``argtypes``), or None if ``fn`` is None.

        The hot calls pass arguments that are ctypes objects already (the instance handle
        ``_handle2``, value-reference and value arrays, ``c_size_t`` counts, ``c_double`` times), so ctypes
        has nothing to look up or convert: about 0.5 us less per call (2.0 against 1.5 us for
        a one-value fmi2GetReal of our Vehicle). Same C function, same arguments as fmpy passes.
        """
        if fn is None:
            return None
        return CFUNCTYPE(c_int)(cast(fn, c_void_p).value)

    def _reader(self, typ: str, vs: list):
        """(names, read(), buffer or None, is_real): one FMI call reading the outputs ``vs`` of type ``typ``."""
        names = [v.name for v in vs]
        vrs = [v.valueReference for v in vs]
        n = len(vrs)
        real = real_type(typ) == "Real"
        raw = None
        if self.fmi_version == "2.0" and typ in ("Real", "Integer", "Enumeration", "Boolean"):
            from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference

            fname, ctype = {"Real": ("fmi2GetReal", fmi2Real), "Integer": ("fmi2GetInteger", fmi2Integer),
                            "Enumeration": ("fmi2GetInteger", fmi2Integer),
                            "Boolean": ("fmi2GetBoolean", fmi2Boolean)}[typ]
            raw = self._bare(self._raw(fname))
            vr_arr = (fmi2ValueReference * n)(*vrs)
        elif self.fmi_version == "3.0" and typ in ("Float64", "Int32", "Int64", "Boolean", "Enumeration"):
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64, fmi3Int32, fmi3Int64, fmi3ValueReference

            fname, ctype = {"Float64": ("fmi3GetFloat64", fmi3Float64), "Int32": ("fmi3GetInt32", fmi3Int32),
                            "Int64": ("fmi3GetInt64", fmi3Int64), "Enumeration": ("fmi3GetInt64", fmi3Int64),
                            "Boolean": ("fmi3GetBoolean", fmi3Boolean)}[typ]
            raw = self._raw(fname)
            vr_arr = (fmi3ValueReference * n)(*vrs)
        if raw is None:  # fmpy's own method, one call per type
            acc = self._getter(typ)
            if acc is None:
                def read():
                    raise TypeError(f"{self.name}: outputs of type {typ} are not supported")
                return names, read, None, real
            fn, conv = acc
            return names, (lambda: [conv(x) for x in fn(vrs)]), None, real
        from fmpy.fmi1 import FMICallException

        buf = (ctype * n)()
        sl = self.slave  # FMI 3.0: its ``instance`` read at each call
        as_bool = real_type(typ) == "Boolean"
        if self.fmi_version == "2.0":
            h, n_c = self._handle2, c_size_t(n)

            def call():
                st = raw(h, vr_arr, n_c, buf)
                if st > 1:
                    raise FMICallException(function=fname, status=st)
        else:
            def call():
                st = raw(sl.component, vr_arr, n, buf, n)
                if st > 1:
                    raise FMICallException(function=fname, status=st)
        if as_bool:  # fmi2Boolean is an int
            def read():
                call()
                return [bool(x) for x in buf]
        elif self.fmi_version == "2.0":  # a ctypes array of c_double / c_int yields Python floats / ints
            def read():  # the call inlined: read every step
                st = raw(h, vr_arr, n_c, buf)
                if st > 1:
                    raise FMICallException(function=fname, status=st)
                return buf
        else:
            def read():
                st = raw(sl.component, vr_arr, n, buf, n)
                if st > 1:
                    raise FMICallException(function=fname, status=st)
                return buf
        return names, read, (buf if real else None), real

    def _setter(self, typ: str):
        sl = self.slave
        if self.fmi_version == "2.0":
            return {"Real": (sl.setReal, float), "Integer": (sl.setInteger, int), "Enumeration": (sl.setInteger, int),
                    "Boolean": (sl.setBoolean, bool), "String": (sl.setString, str)}.get(typ)
        fn = getattr(sl, f"set{typ}", None) if typ != "Enumeration" else sl.setInt64
        conv = {"Real": float, "Integer": int, "Boolean": bool, "String": str}.get(real_type(typ))
        return (fn, conv) if fn is not None and conv is not None else None

    def _getter(self, typ: str):
        sl = self.slave
        if self.fmi_version == "2.0":
            return {"Real": (sl.getReal, float), "Integer": (sl.getInteger, int), "Enumeration": (sl.getInteger, int),
                    "Boolean": (sl.getBoolean, bool), "String": (sl.getString, _text)}.get(typ)
        fn = getattr(sl, f"get{typ}", None) if typ != "Enumeration" else sl.getInt64
        conv = {"Real": float, "Integer": int, "Boolean": bool, "String": _text}.get(real_type(typ))
        return (fn, conv) if fn is not None and conv is not None else None

    def set(self, name: str, value: Any) -> None:
        """Set one variable by name, by its declared type."""
        v = self.variables[name]
        acc = self._accessors.get(v.type)
        if acc is None:
            acc = self._accessors[v.type] = self._setter(v.type)
        if acc is None:
            raise TypeError(f"{self.name}.{name}: type {v.type} not supported")
        fn, conv = acc
        fn([v.valueReference], [conv(value)])

    def batch_setter(self, names: list):
        """A function ``set(values)`` setting the variables ``names`` (one type family) in one FMI call.

        The values are converted as :meth:`set` converts them. Returns None where no direct
        call is available (another type, or an fmpy without its function table): then use
        :meth:`set` per variable.
        """
        vs = [self.variables[n] for n in names]
        typs = {v.type for v in vs}
        if len(typs) != 1:
            return None
        typ = typs.pop()
        n = len(vs)
        vrs = [v.valueReference for v in vs]
        if self.fmi_version == "2.0" and typ in ("Real", "Integer", "Boolean"):
            from fmpy.fmi2 import fmi2Boolean, fmi2Integer, fmi2Real, fmi2ValueReference

            fname, ctype, conv = {"Real": ("fmi2SetReal", fmi2Real, float),
                                  "Integer": ("fmi2SetInteger", fmi2Integer, int),
                                  "Boolean": ("fmi2SetBoolean", fmi2Boolean, bool)}[typ]
            vr_arr = (fmi2ValueReference * n)(*vrs)
        elif self.fmi_version == "3.0" and typ in ("Float64", "Int32", "Int64", "Boolean"):
            from fmpy.fmi3 import fmi3Boolean, fmi3Float64, fmi3Int32, fmi3Int64, fmi3ValueReference

            fname, ctype, conv = {"Float64": ("fmi3SetFloat64", fmi3Float64, float),
                                  "Int32": ("fmi3SetInt32", fmi3Int32, int),
                                  "Int64": ("fmi3SetInt64", fmi3Int64, int),
                                  "Boolean": ("fmi3SetBoolean", fmi3Boolean, bool)}[typ]
            vr_arr = (fmi3ValueReference * n)(*vrs)
        else:
            return None
        raw = self._raw(fname)
        if raw is None:
            return None
        from fmpy.fmi1 import FMICallException

        buf = (ctype * n)()
        sl = self.slave
        if self.fmi_version == "3.0":
            def set_values(values) -> None:
                buf[:] = [conv(x) for x in values]
                st = raw(sl.component, vr_arr, n, buf, n)
                if st > 1:
                    raise FMICallException(function=fname, status=st)
            return set_values
        bare, h, n_c = self._bare(raw), self._handle2, c_size_t(n)

        def set_values(values) -> None:
            buf[:] = [conv(x) for x in values]
            st = bare(h, vr_arr, n_c, buf)
            if st > 1:
                raise FMICallException(function=fname, status=st)
        return set_values

    def get(self, name: str) -> Any:
        """Read one variable by name."""
        v = self.variables[name]
        acc = self._getter(v.type)
        if acc is None:
            raise TypeError(f"{self.name}.{name}: type {v.type} not supported")
        fn, conv = acc
        return conv(fn([v.valueReference])[0])

    def read_outputs(self) -> dict[str, Any]:
        """Read every output (one FMI call per type, into buffers allocated once) into :attr:`values`; return it."""
        values = self.values
        for names, read, _, _ in self._readers:
            values.update(zip(names, read()))
        return values

    def first_nan(self) -> Optional[str]:
        """Name of the first Real output that is NaN, or None (of the values last read)."""
        if self._nan_fast:
            # sum() of the buffers is NaN if any value is (it may also be from inf - inf: then the
            # loop below finds no NaN); one C-level pass per buffer in the common case.
            for b in self._real_buffers:
                total = sum(b)
                if total != total:
                    break
            else:
                return None
        isnan = math.isnan
        for typ, vs in self._by_type.items():
            if real_type(typ) != "Real":
                continue
            for v in vs:
                if isnan(self.values[v.name]):
                    return v.name
        return None

    def last_error(self) -> str:
        """The FMU's last log message of status warning or worse (or its last message)."""
        for status, _, text in reversed(self.messages):
            if status >= 1:
                return text
        return self.messages[-1][2] if self.messages else ""

    # -- life cycle -----------------------------------------------------
    def setup_experiment(self, start_time_s: float, stop_time_s: Optional[float] = None) -> None:
        """FMI 2.0 ``setupExperiment`` (FMI 3.0 takes the times at :meth:`enter_initialization`)."""
        self._start, self._stop = start_time_s, stop_time_s
        if self.fmi_version == "2.0":
            self.slave.setupExperiment(startTime=start_time_s, stopTime=stop_time_s)

    def enter_initialization(self) -> None:
        if self.fmi_version == "2.0":
            self.slave.enterInitializationMode()
        else:
            self.slave.enterInitializationMode(startTime=getattr(self, "_start", 0.0),
                                               stopTime=getattr(self, "_stop", None))

    def exit_initialization(self) -> None:
        self.slave.exitInitializationMode()

    def do_step(self, t: float, dt: float) -> None:
        t0 = time.perf_counter()
        raw = self._raw_do_step
        if raw is not None:  # FMI 2.0: fmpy's function directly
            try:
                st = raw(self._handle2, c_double(t), c_double(dt), 0 if self.may_roll_back else 1)
                if st > 1:
                    from fmpy.fmi1 import FMICallException

                    raise FMICallException(function="fmi2DoStep", status=st)
            finally:
                self.step_time_s += time.perf_counter() - t0
                self.steps += 1
            return
        raw3 = self._raw_do_step3
        if raw3 is not None:  # FMI 3.0: the same, its four output arguments allocated once
            terminate, no_set_prior, refs, _ = self._do_step3_out
            if self.may_roll_back:
                no_set_prior = self._no_prior3[1]
            try:
                st = raw3(self.slave.component, t, dt, no_set_prior, *refs)
                if st > 1:
                    from fmpy.fmi1 import FMICallException

                    raise FMICallException(function="fmi3DoStep", status=st)
                if terminate.value:
                    raise RuntimeError(f"the FMU requested to terminate the simulation in doStep(t = {t!r} s)")
            finally:
                self.step_time_s += time.perf_counter() - t0
                self.steps += 1
            return
        try:
            out = self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=dt,
                                    noSetFMUStatePriorToCurrentPoint=not self.may_roll_back)
            if self.fmi_version == "3.0" and out is not None and out[1]:
                raise RuntimeError(f"the FMU requested to terminate the simulation in doStep(t = {t!r} s)")
        finally:
            self.step_time_s += time.perf_counter() - t0
            self.steps += 1

    def reset(self) -> None:
        """``fmi2Reset`` / ``fmi3Reset``: the instance as just instantiated, for another run.

        Clears what this object kept of the previous run (output values, log
        messages, step counters). Our FMUs' native wrappers (pythonfmu 0.7.0,
        pythonfmu3 0.3.4) make a new Python slave object on reset, so the
        instance holds exactly the start values again
        (tests/test_campaign_reuse.py checks that a reset instance flies
        bit-identical to a fresh one).
        """
        self.slave.reset()
        self.may_roll_back = False
        self.values = {}
        del self.messages[:]  # in place: the logger callbacks hold this list
        self.step_time_s = 0.0
        self.steps = 0

    # -- FMU state (FMI 2.0 and 3.0 spellings) --------------------------
    def get_state(self) -> Any:
        """``fmi2GetFMUstate`` / ``fmi3GetFMUState``: a new FMU state object (sets :attr:`may_roll_back`)."""
        sl = self.slave
        self.may_roll_back = True
        return sl.getFMUstate() if self.fmi_version == "2.0" else sl.getFMUState()

    def set_state(self, state: Any) -> None:
        sl = self.slave
        sl.setFMUstate(state) if self.fmi_version == "2.0" else sl.setFMUState(state)

    def free_state(self, state: Any) -> None:
        sl = self.slave
        sl.freeFMUstate(state) if self.fmi_version == "2.0" else sl.freeFMUState(state)

    def serialize_state(self, state: Any) -> bytes:
        sl = self.slave
        return sl.serializeFMUstate(state) if self.fmi_version == "2.0" else sl.serializeFMUState(state)

    def deserialize_state(self, data: bytes) -> Any:
        """A new FMU state object from the bytes of :meth:`serialize_state` (free it with :meth:`free_state`)."""
        sl = self.slave
        return sl.deSerializeFMUstate(data) if self.fmi_version == "2.0" else sl.deserializeFMUState(data)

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


def _text(x: Any) -> str:
    return x.decode("utf-8") if isinstance(x, bytes) else x

