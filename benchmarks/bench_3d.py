"""Speed of the 3-D option (issue 14): plant step 3-D vs 2-D in-process, 3-D shooting cold vs warm.

    python benchmarks/bench_3d.py [--repeats 5]

Ratios in the same run: the 3-D RK4 step (rotating Earth, bank) against the 2-D one on the report's
grid (800 steps, a pitch program); the 3-D optimum from the 2-D one (continuation) against a warm start
from its own solution (what the OpenLoop FMU's cache gives). Printed, not asserted.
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

from fmus.openloop.shooting import solve_shooting  # noqa: E402
from fmus.openloop.shooting3d import Problem3D, solve_shooting_3d  # noqa: E402
from fmus.vehicle import integrate, integrate3d, model, model3d  # noqa: E402


def _grid():
    d = model.VehicleData()
    return np.concatenate([np.linspace(35.0, d.t_stage_s, 401), np.linspace(d.t_stage_s, 369.6, 401)[1:]])


def time_plants(repeats: int) -> tuple[float, float]:
    """(s per 2-D step, s per 3-D step), medians over ``repeats``."""
    d = model.VehicleData()
    m0 = model.mass_from_weight_slug(3021107.44, d)
    grid = _grid()

    def alpha(t, gamma):  # a linear pitch program 58 -> -30 deg (reaches orbital speed)
        return min(0.2, max(-0.2, math.radians(58.0 - 88.0 * (t - 35.0) / 340.0) - gamma))
    t2, t3 = [], []
    for _ in range(repeats):
        s = integrate.initial_state(35.0, 9406.0, 660.0, math.radians(58.0), 0.0, m0, d)
        w0 = time.perf_counter()
        for a, b in zip(grid[:-1], grid[1:]):
            s = integrate.step(s, b - a, alpha(a, s.gamma_rad), d).state
        t2.append((time.perf_counter() - w0) / (grid.size - 1))
        s3 = integrate3d.initial_state(35.0, 9406.0, math.radians(28.5), 0.0, 660.0, math.radians(58.0),
                                       math.radians(90.0), m0, d)
        w0 = time.perf_counter()
        for a, b in zip(grid[:-1], grid[1:]):
            s3 = integrate3d.step(s3, b - a, alpha(a, s3.gamma_rad), 0.05, d,
                                  omega_rad_s=model3d.EARTH_RATE_RAD_S).state
        t3.append((time.perf_counter() - w0) / (grid.size - 1))
    return statistics.median(t2), statistics.median(t3)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    t2, t3 = time_plants(args.repeats)
    print(f"plant step in-process: 2-D {t2 * 1e6:.1f} us, 3-D {t3 * 1e6:.1f} us (ratio {t3 / t2:.2f})")
    two_d = solve_shooting(sample=False)
    cold = solve_shooting_3d(Problem3D(), two_d=two_d, sample=False)
    warm = solve_shooting_3d(Problem3D(), guess=(cold.lam0, cold.t_f_s), sample=False)
    print(f"3-D shooting (28.5 N due east): from the 2-D optimum {cold.wall_time_s:.2f} s "
          f"({cold.iterations} Newton iterations, {cold.nfev} rhs calls); warm {warm.wall_time_s:.2f} s "
          f"({warm.iterations} iterations); 2-D solve {two_d.wall_time_s:.2f} s; "
          f"ratio cold / 2-D {cold.wall_time_s / two_d.wall_time_s:.2f}")


if __name__ == "__main__":
    main()
