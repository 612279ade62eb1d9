"""Speed of the zeroth-order guidance: microseconds per warm GuidanceLaw update, cold BVP solve time.

    python benchmarks/bench_guidance.py [--steps 400] [--repeats 3] [--cold 20]

Warm updates: the report's closed loop (full model, 400 steps per stage,
cut-off on V) flown in-process with fmus.vehicle.integrate; each update after
the first is timed (perf_counter) and the median, 90th percentile and maximum
over all updates of all repeats are printed, with the Newton iterations.
Cold solves: bvp.solve without a guess from the default state and from states
along that loop (medians over ``--cold`` repeats). Also the closed-form path
evaluation alone. Printed, not asserted.
"""
from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmus.guidance import bvp  # noqa: E402
from fmus.guidance.law import GuidanceLaw  # noqa: E402
from fmus.vehicle import integrate, model  # noqa: E402


def closed_loop(steps: int, data: model.VehicleData):
    """One closed loop; returns (update wall times s, iterations, states (BVPState) of the updates, cut-off)."""
    law = GuidanceLaw(data=data)
    s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), math.radians(-79.0),
                                3021107.44 / data.g_s_ft_s2, data)
    times, its, states = [], [], []
    k1 = k2 = 0
    dt = None
    for _ in range(2 * steps + 50):
        w0 = time.perf_counter()
        o = law.update(s.t_s, s.h_ft, s.V_ft_s, s.gamma_rad, s.m_slug, stage=s.stage)
        times.append(time.perf_counter() - w0)
        its.append(o.iterations)
        states.append(o.solution.state)
        if s.stage == 1:
            dt = (data.t_stage_s - s.t_s) / (steps - k1)
            k1 += 1
        elif k2 < steps:
            dt = (o.t_f_pred_s - s.t_s) / (steps - k2)
            k2 += 1
        r = integrate.step(s, dt, o.alpha_rad, data, cutoff_velocity_ft_s=25770.0)
        if r.cutoff_state is not None:
            return times, its, states, r.cutoff_state
        s = r.state
    raise RuntimeError("no cut-off")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400, help="steps per stage")
    ap.add_argument("--repeats", type=int, default=3, help="closed loops flown")
    ap.add_argument("--cold", type=int, default=20, help="repeats of each cold solve")
    args = ap.parse_args(argv)
    data = model.VehicleData()

    warm, iters = [], []
    for _ in range(args.repeats):
        times, its, states, cut = closed_loop(args.steps, data)
        warm += times[1:]
        iters += its[1:]
    w = np.array(warm) * 1e6
    print(f"warm zeroth-order update (GuidanceLaw.update, full model, {args.steps} steps/stage, "
          f"{len(w)} updates): median {np.median(w):.0f} us, p90 {np.percentile(w, 90):.0f} us, "
          f"max {w.max():.0f} us; Newton iterations {np.bincount(iters).tolist()} (index = iterations)")
    print(f"closed loop: cut-off {cut.cutoff_time_s:.3f} s, weight {cut.m_slug * data.g_s_ft_s2:.0f} lb, "
          f"whole-flight guidance time {sum(times):.3f} s")

    picks = [0] + [int(np.argmin([abs(s.t0_s - t) for s in states])) for t in (100.0, 200.0, 300.0, 365.0)]
    for i in picks:
        st = states[i]
        walls, it = [], None
        for _ in range(args.cold):
            r = bvp.solve(st, data=data)
            walls.append(r.wall_time_s)
            it = r.iterations
        print(f"cold solve at t = {st.t0_s:7.2f} s: median {statistics.median(walls) * 1e3:.1f} ms "
              f"({it} Newton iterations, {r.nfev} path evaluations, {r.status})")

    r = bvp.solve(states[0], data=data)
    t = np.linspace(35.0, r.t_f_s, 1000)
    n = 200
    w0 = time.perf_counter()
    for _ in range(n):
        bvp.residual_and_jacobian(r.unknowns(), states[0], bvp.Targets(), data)
    print(f"residual + analytic Jacobian: {(time.perf_counter() - w0) / n * 1e6:.0f} us")
    w0 = time.perf_counter()
    for _ in range(n):
        r.evaluate(t)
    print(f"path evaluation at 1000 times (states, multipliers, pitch, H): {(time.perf_counter() - w0) / n * 1e6:.0f} us")


if __name__ == "__main__":
    main()
