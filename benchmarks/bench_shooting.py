"""Shooting solve time: cold (zeroth-order start) and warm (from the converged solution of a nearby case).

Cold: no guess (the closed-form zeroth-order BVP of fmus.guidance.bvp, then
Newton on the full problem; continuation only if that fails). Warm: started
from the converged default solution, on the default case perturbed by
V0 + 1 ft/s, gamma0 + 0.05 deg, h0 + 20 ft. Also the direct method warm
(from the shooting alpha) for comparison. Printed, and written to
``<out>.json``.

    /work/venv/bin/python benchmarks/bench_shooting.py [--repeat 3] [--out results/bench_shooting]
"""
from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from fmus.openloop.direct import DirectOptions, solve_direct
from fmus.openloop.shooting import ShootingProblem, solve_shooting


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("results/bench_shooting"))
    a = ap.parse_args()
    p = ShootingProblem()
    near = p.replace(V0_ft_s=p.V0_ft_s + 1.0, gamma0_rad=p.gamma0_rad + math.radians(0.05), h0_ft=p.h0_ft + 20.0)
    rows = {"cold": [], "warm": [], "cold_with_sampling": [], "direct_warm": []}
    ref = None
    for _ in range(a.repeat):
        t = time.perf_counter()
        r = solve_shooting(p, sample=False)
        rows["cold"].append(dict(wall_s=time.perf_counter() - t, iterations=r.iterations, nfev=r.nfev,
                                 status=r.status))
        t = time.perf_counter()
        ref = solve_shooting(p)
        rows["cold_with_sampling"].append(dict(wall_s=time.perf_counter() - t, iterations=ref.iterations,
                                               nfev=ref.nfev, status=ref.status))
        t = time.perf_counter()
        w = solve_shooting(near, ref.guess, sample=False)
        rows["warm"].append(dict(wall_s=time.perf_counter() - t, iterations=w.iterations, nfev=w.nfev,
                                 status=w.status))
    t = time.perf_counter()
    d = solve_direct(p, ref.alpha, ref.t_f_s, DirectOptions(intervals_per_stage=20, substeps=6, ftol=1e-12))
    rows["direct_warm"].append(dict(wall_s=time.perf_counter() - t, iterations=d.iterations, nfev=d.nfev,
                                    njev=d.njev, status=d.status, t_f_minus_shooting_s=d.t_f_s - ref.t_f_s))
    summary = {k: dict(median_wall_s=float(np.median([x["wall_s"] for x in v])),
                       min_wall_s=float(np.min([x["wall_s"] for x in v])), runs=v) for k, v in rows.items()}
    for k, v in summary.items():
        r0 = v["runs"][0]
        print(f"{k:20s} median {v['median_wall_s']:6.2f} s  min {v['min_wall_s']:6.2f} s  "
              f"iterations {r0['iterations']}  nfev {r0.get('nfev')}  status {r0['status']}")
    print(f"t_f = {ref.t_f_s:.6f} s, weight = {ref.weight_f_lb:.1f} lb")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.with_suffix(".json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
