"""Closing the gap of first_pulse to the shooting optimum: each variant's closed-loop final weight.

Run: ``python benchmarks/explore_gap.py [--steps 400] [--variants NAME ...]``. Each variant flies the
in-process closed loop of benchmarks/bench_first_order.py (:func:`fly`, RK4 plant, 400 steps per
stage, cut-off on velocity) from the chapter-7 state; the script prints its final weight, terminal
errors, gap to the shooting optimum (fmus/openloop/shooting.py), gain over first_pulse and wall
time. Variants are strategies of :mod:`fmus.guidance.experimental` (second-order term eps^2 P2x of
the HJB expansion, R2 derived from Eq. 2.11) or first_pulse itself. Not part of the test run.

Measured 2026-12-13 (python benchmarks/explore_gap.py, default scenario, 400 steps per stage, 2 shared
cores; about 1 min a flight with the second-order term; the last column lists non-converged updates):

    shooting optimum: 330645.2 lb (0)
    variant                               weight lb   gap lb   gain lb     dh ft    dV ft/s   dgam deg  wall s
    first_pulse (the report)               330552.5     92.7       0.0   -0.0104    0.0e+00   1.26e-04     4.1  {'frozen': 1}
    p2, always (no truncation)             324673.4   5971.8   -5879.1   -0.0044    0.0e+00  -8.06e-04    72.9  {'frozen': 1}
    p2, only while |P2x| < |P1x|           330394.4    250.8    -158.1   -0.0028    0.0e+00  -8.20e-04    69.6
    p2, t >= 65 s                          330582.2     63.0      29.7   -0.0024    0.0e+00  -8.17e-04    56.7
    p2, relative weight 0.25-0.5           330585.4     59.8      32.9   -0.0025    0.0e+00  -8.18e-04    70.0
    p2, relative weight 0.4-0.8            330592.2     53.0      39.7   -0.0026    0.0e+00  -8.18e-04    66.1
    p2, rel. 0.25-0.5, off last 10 s       330586.8     58.4      34.3   -0.0043    0.0e+00   3.45e-04    67.2  {'frozen': 1}
    p2, rel. 0.6-1.2, off last 10 s        330572.0     73.1      19.5   -0.0040    0.0e+00   3.34e-04    71.2  {'frozen': 1}
    p2 stage 1, rel. 0.3-0.6               330590.5     54.7      38.0   -0.0096    0.0e+00   8.46e-05    47.7  {'frozen': 1}
    p2 stage 1, rel. 0.5-1.0               330588.7     56.5      36.2   -0.0094    3.6e-12   7.58e-05    46.4  {'frozen': 1}
    p2 stage 1, rel. 0.4-0.8, 8/12 nodes   330593.6     51.6      41.1   -0.0095    3.6e-12   8.04e-05    46.8  {'frozen': 1}
    plus, 2 pulses per stage               330453.2    192.0     -99.3   -0.0093    0.0e+00   6.90e-05    48.0  {'frozen': 1}
    first_pulse_plus (4/6 nodes)           330594.0     51.1      41.5   -0.0095    0.0e+00   8.15e-05    25.0  {'frozen': 1}

(the table printed by this script; the last three rows from ``--variants``, gains against the first row;
first_pulse_plus is :class:`~fmus.guidance.experimental.FirstPulsePlusStrategy`.)
At 100 / 200 steps per stage (8/12 nodes): 330,586.9 / 330,591.5 lb, first_pulse 330,545.3 / 330,550.3 lb.
Other cases, 400 steps (ramp not re-tuned): h_f = 496,080 ft: shooting 329,872.2, plus 329,825.1,
first_pulse 329,783.6 lb; I_sp -1 % (425.7 s): shooting 323,379.9, plus 323,331.3, first_pulse
323,290.9 lb (terminal errors of plus within 0.01 ft, 0 ft/s, 6e-5 deg in both).

Open-loop diagnosis behind it (one update from states on the shooting optimum, errors against the
shooting costates): from 65 s on, t_f0 + eps P1 + eps^2 P2 is within 0.01-0.04 s of the optimal
369.578 s (t_f0 + eps P1: 1.3 s short), and the alpha of P0x + eps P1x + eps^2 P2x is within
-0.3..+0.1 deg of the optimum in 65-140 s (first_pulse +0.2..+1.7 deg); before ~58 s the series
diverges (relative size r of eps^2 P2x = 1.1 at 55 s, 16 at 35 s), so first_pulse is flown there,
where most of the remaining 51 lb is lost. Two or three pulses per stage do not make the series converge earlier.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.bench_first_order import fly  # noqa: E402
from fmus.guidance.experimental import FirstPulsePlusStrategy, SecondOrderPulseStrategy  # noqa: E402
from fmus.guidance.law import GuidanceLaw  # noqa: E402

#: name -> factory of a strategy (None: the report's first_pulse).
VARIANTS = {
    "first_pulse (the report)": None,
    "p2, always (no truncation)": lambda: SecondOrderPulseStrategy(truncation="none"),
    "p2, only while |P2x| < |P1x|": lambda: SecondOrderPulseStrategy(truncation="decreasing"),
    "p2, t >= 65 s": lambda: SecondOrderPulseStrategy(truncation="none", t_on_s=65.0),
    "p2, relative weight 0.25-0.5": lambda: SecondOrderPulseStrategy(r_lo=0.25, r_hi=0.5),
    "p2, relative weight 0.4-0.8": lambda: SecondOrderPulseStrategy(r_lo=0.4, r_hi=0.8),
    "p2, rel. 0.25-0.5, off last 10 s": lambda: SecondOrderPulseStrategy(r_lo=0.25, r_hi=0.5, ttg_off_s=10.0),
    "p2, rel. 0.6-1.2, off last 10 s": lambda: SecondOrderPulseStrategy(r_lo=0.6, r_hi=1.2, ttg_off_s=10.0),
    "p2 stage 1, rel. 0.3-0.6": lambda: SecondOrderPulseStrategy(r_lo=0.3, r_hi=0.6, p2_stages=(1,)),
    "p2 stage 1, rel. 0.5-1.0": lambda: SecondOrderPulseStrategy(r_lo=0.5, r_hi=1.0, p2_stages=(1,)),
    "p2 stage 1, rel. 0.4-0.8, 8/12 nodes": lambda: SecondOrderPulseStrategy(r_lo=0.4, r_hi=0.8, p2_stages=(1,)),
    "plus, 2 pulses per stage": lambda: FirstPulsePlusStrategy(pulses_per_stage=2),
    "first_pulse_plus (4/6 nodes)": FirstPulsePlusStrategy,
}


def main(argv=None) -> None:
    from fmus.openloop.shooting import ShootingProblem, solve_shooting

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=400, help="RK4 steps per stage")
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), help="variant names (default all)")
    a = ap.parse_args(argv)
    sh = solve_shooting(ShootingProblem())
    w_opt = float(sh.weight_f_lb)
    print(f"shooting optimum: {w_opt:.1f} lb ({sh.status})")
    print(f"{'variant':36s} {'weight lb':>10s} {'gap lb':>8s} {'gain lb':>9s} {'dh ft':>9s} {'dV ft/s':>10s} "
          f"{'dgam deg':>10s} {'wall s':>7s}")
    w_fp = math.nan
    for name in a.variants:
        make = VARIANTS[name]
        wall = time.perf_counter()
        try:
            f = fly("first_pulse", steps_per_stage=a.steps) if make is None else \
                fly(law=GuidanceLaw(strategy=make()), steps_per_stage=a.steps)
        except (RuntimeError, ValueError) as exc:
            print(f"{name:36s} failed after {time.perf_counter() - wall:.1f} s: {exc}")
            continue
        if make is None:
            w_fp = f.weight_f_lb
        bad = {k: v for k, v in f.statuses.items() if k != "converged"}
        print(f"{name:36s} {f.weight_f_lb:10.1f} {w_opt - f.weight_f_lb:8.1f} {f.weight_f_lb - w_fp:9.1f} "
              f"{f.dh_ft:9.4f} {f.dV_ft_s:10.1e} {f.dgamma_deg:10.2e} {f.wall_time_s:7.1f}  {bad or ''}")


if __name__ == "__main__":
    main()
