"""Speed of the vehicle plant: microseconds per fmi2DoStep through fmpy and per advance() in-process.

    python benchmarks/bench_vehicle.py [--steps 800] [--repeats 7]

Both fly the report's grid (400 steps per stage, 35 s -> 369.6 s) with a
varying alpha; the numbers are medians over the repeats of the mean time per
step. The FMU is built into a temporary folder. Printed, not asserted.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmus.vehicle import model  # noqa: E402
from fmus.vehicle.integrate import advance, initial_state  # noqa: E402
from orchestrator import build  # noqa: E402
from tests.conftest import FmuInstance, alpha_schedule_deg  # noqa: E402


def report_grid() -> np.ndarray:
    d = model.VehicleData()
    return np.concatenate([np.linspace(35.0, d.t_stage_s, 401), np.linspace(d.t_stage_s, 369.6, 401)[1:]])


def time_in_process(grid: np.ndarray, alphas_deg: np.ndarray, substeps: int) -> float:
    d = model.VehicleData()
    s = initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                      model.mass_from_weight_slug(3021107.44, d), d)
    alphas = [math.radians(a) for a in alphas_deg]
    steps = [(float(a), float(b - a)) for a, b in zip(grid[:-1], grid[1:])]
    t0 = time.perf_counter()
    for (t, dt), alpha in zip(steps, alphas):
        s = advance(replace(s, t_s=t), dt, alpha, d, substeps=substeps, cutoff_velocity_ft_s=25770.0)
    return (time.perf_counter() - t0) / len(steps)


def time_fmu(fmu: Path, grid: np.ndarray, alphas_deg: np.ndarray, substeps: int) -> float:
    with FmuInstance(fmu, "bench", logging_on=False) as inst:
        inst.initialize(35.0, {"substeps": substeps})
        vr_alpha = [inst.variables["alpha_deg"].valueReference]
        steps = [(float(a), float(b - a)) for a, b in zip(grid[:-1], grid[1:])]
        f = inst.fmu
        t0 = time.perf_counter()
        for (t, dt), alpha in zip(steps, alphas_deg):
            f.setReal(vr_alpha, [float(alpha)])
            f.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        return (time.perf_counter() - t0) / len(steps)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--substeps", type=int, default=1)
    args = p.parse_args(argv)
    grid = report_grid()
    alphas = alpha_schedule_deg(grid[:-1])
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build.build_fmu(build.REPO_ROOT / "fmus/vehicle/vehicle_fmu.py", Path(tmp))
        py = [time_in_process(grid, alphas, args.substeps) for _ in range(args.repeats)]
        fm = [time_fmu(fmu, grid, alphas, args.substeps) for _ in range(args.repeats)]
    py_us, fm_us = 1e6 * statistics.median(py), 1e6 * statistics.median(fm)
    print(f"steps per run: {len(grid) - 1}, substeps: {args.substeps}, repeats: {args.repeats}")
    print(f"advance() in-process : {py_us:8.1f} us/step (median)")
    print(f"fmi2DoStep via fmpy  : {fm_us:8.1f} us/step (median, incl. one setReal)")
    print(f"ratio FMU / in-process: {fm_us / py_us:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
