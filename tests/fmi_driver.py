"""A small fmpy driver for FMI 2.0 and FMI 3.0 co-simulation FMUs, by variable name (tests only).

Used to fly the closed loop of FMI 3.0 FMUs with the master's staged-ascent
schedule (orchestrator.master.stage1_times / stage2_step) while the master runs
FMI 2.0 only, and to fly the same schedule on the FMI 2.0 FMUs for comparison.
"""
from __future__ import annotations

import math
import shutil
from pathlib import Path
from typing import Any, Mapping, Optional



class Fmu:
    """One instance of an FMI 2.0 or 3.0 co-simulation FMU (fmpy), values by name."""

    def __init__(self, path: Path, name: str) -> None:
        from fmpy import extract, read_model_description

        self.path = Path(path)
        self.md = read_model_description(str(self.path))
        self.version = self.md.fmiVersion
        self.unzipdir = extract(str(self.path))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        kw = dict(guid=self.md.guid, unzipDirectory=self.unzipdir,
                  modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        if self.version == "3.0":
            from fmpy.fmi3 import FMU3Slave, fmi3LogMessageCallback

            def log(env, status, category, message):  # noqa: ARG001 (fmpy's signature)
                self.messages.append((int(status), (message or b"").decode("utf-8", "replace")))

            self._cb = fmi3LogMessageCallback(log)
            self.fmu = FMU3Slave(**kw)
            self.fmu.instantiate(loggingOn=True, logMessage=self._cb)
        else:
            from fmpy.fmi2 import FMU2Slave

            self.fmu = FMU2Slave(**kw)
            self.fmu.instantiate()

    def _typ(self, name: str) -> str:
        return self.vars[name].type

    def set(self, **values: Any) -> None:
        for name, value in values.items():
            vr, typ = [self.vars[name].valueReference], self._typ(name)
            if typ in ("Real", "Float64"):
                (self.fmu.setFloat64 if self.version == "3.0" else self.fmu.setReal)(vr, [float(value)])
            elif typ in ("Integer", "Int32"):
                (self.fmu.setInt32 if self.version == "3.0" else self.fmu.setInteger)(vr, [int(value)])
            elif typ == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])

    def get(self, name: str) -> Any:
        vr, typ = [self.vars[name].valueReference], self._typ(name)
        if typ in ("Real", "Float64"):
            return (self.fmu.getFloat64 if self.version == "3.0" else self.fmu.getReal)(vr)[0]
        if typ in ("Integer", "Int32"):
            return (self.fmu.getInt32 if self.version == "3.0" else self.fmu.getInteger)(vr)[0]
        if typ == "Boolean":
            return bool(self.fmu.getBoolean(vr)[0])
        v = self.fmu.getString(vr)[0]
        return v.decode() if isinstance(v, bytes) else v

    def outputs(self, skip: tuple[str, ...] = ("update_time_s",)) -> dict[str, Any]:
        return {n: self.get(n) for n, v in self.vars.items() if v.causality == "output" and n not in skip}

    def initialize(self, start_time: float, parameters: Optional[Mapping[str, Any]] = None) -> None:
        if self.version == "3.0":
            if parameters:
                self.set(**parameters)
            self.fmu.enterInitializationMode(startTime=start_time)
        else:
            self.fmu.setupExperiment(startTime=start_time)
            if parameters:
                self.set(**parameters)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def do_step(self, t: float, dt: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)

    def get_state(self):
        return self.fmu.getFMUState() if self.version == "3.0" else self.fmu.getFMUstate()

    def set_state(self, state) -> None:
        (self.fmu.setFMUState if self.version == "3.0" else self.fmu.setFMUstate)(state)

    def free(self) -> None:
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001
            pass
        self.fmu.freeInstance()
        shutil.rmtree(self.unzipdir, ignore_errors=True)


def ssd_parameters(ssd: Path) -> dict[str, dict[str, Any]]:
    """component -> {parameter: value} bound by the SSD (inline values and its .ssv files)."""
    from orchestrator.ssp import effective_parameters, read_ssd

    structure = read_ssd(Path(ssd))
    return {c.name: {n: p.value for n, p in effective_parameters(c).items()} for c in structure.components}


def fly_closed_loop(vehicle_fmu: Path, guidance_fmu: Path, order: str, ssd: Path,
                    steps_per_stage: int = 400, max_extra: int = 50) -> dict[str, float]:
    """The report's closed loop with the master's schedule (Gauss-Seidel, 400 steps per stage, stage 2 from
    the predicted cut-off, cut-off on velocity inside a step); the terminal values at cut-off."""
    from orchestrator.master import stage1_times, stage2_step

    params = ssd_parameters(ssd)
    params["guidance"]["order"] = order
    v, g = Fmu(vehicle_fmu, "vehicle"), Fmu(guidance_fmu, "guidance")
    try:
        t0 = float(params["vehicle"].get("t0_s", 35.0))
        v.initialize(t0, params["vehicle"])
        g.initialize(t0, params["guidance"])
        t = t0

        def one_step(dt: float, t_next: Optional[float] = None) -> bool:
            nonlocal t
            g.set(**{n: v.get(n) for n in ("h_ft", "V_ft_s", "gamma_deg", "weight_lb")})
            g.do_step(t, dt)
            v.set(alpha_deg=g.get("alpha_deg"))
            v.do_step(t, dt)
            t = t + dt if t_next is None else t_next
            return not v.get("burning")

        done = False
        for t_next in stage1_times(t0, v.get("t_stage_s"), steps_per_stage):
            if one_step(t_next - t, t_next):
                done = True
                break
        last = math.nan
        if not done:
            for j in range(steps_per_stage):
                dt = stage2_step(g.get("t_f_pred_s"), t, steps_per_stage - j)
                if not (math.isfinite(dt) and dt > 1e-9):
                    break
                last = dt
                if one_step(dt):
                    done = True
                    break
        for _ in range(max_extra if not done else 0):
            if one_step(last):
                done = True
                break
        assert done, "no cut-off"
        p = params["guidance"]
        return {"t_f_s": v.get("cutoff_time_out_s"), "weight_f_lb": v.get("weight_at_cutoff_lb"),
                "dh_ft": v.get("h_at_cutoff_ft") - float(p.get("h_f_ft", 486080.0)),
                "dV_ft_s": v.get("V_at_cutoff_ft_s") - float(p.get("V_f_ft_s", 25770.0)),
                "dgamma_deg": v.get("gamma_at_cutoff_deg") - float(p.get("gamma_f_deg", 0.0))}
    finally:
        v.free()
        g.free()
