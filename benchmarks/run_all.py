"""The benchmark suite: guidance update cost, plant doStep cost, closed-loop speed, shooting solve times.

    python benchmarks/run_all.py [--quick] [--orders zeroth,first,first_pulse,first_pulse_body]
                                 [--repeats N] [--steps-per-stage N] [--out results/benchmarks.json]

Measured in one process, one after the other (so that the ratios compare
numbers measured on the same machine in the same state), medians over the
repeats:

1. **guidance update** per order: wall time of one ``GuidanceLaw.update``
   along the in-process closed loop of :func:`benchmarks.bench_first_order.fly`
   (median and 90th percentile over every update of the flight);
2. **plant doStep**: one ``fmi2DoStep`` of the Vehicle FMU through fmpy and
   one ``advance()`` in-process on the report's 800-step grid
   (:func:`benchmarks.bench_vehicle.time_fmu`, :func:`~benchmarks.bench_vehicle.time_in_process`);
3. **closed loop through the FMUs and the master** per order (and the open
   loop): wall time, real-time factor (flight seconds per wall second), time in
   the controller's and the plant's doStep
   (:func:`orchestrator.comparison.runs.run_scenario`, what ``run`` does);
4. **shooting**: cold solve (zeroth-order start) and warm re-solve
   (from a state on the optimum at ``--warm-time`` s, perturbed by
   dh = 50 ft, dV = 2 ft/s, dgamma = 0.02 deg -- about what one closed-loop
   step moves the state off the last prediction -- started from the optimum's
   costates and t_f there);
5. **ratio** of one guidance update (median) to one warm shooting re-solve (median).

``--quick``: 1 repeat, 100 steps per stage for the flights, the plant on the
full grid once; about a minute on 2 cores. Not part of the test run.
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402


from orchestrator.comparison.orders import CHAPTER_7_ORDERS as ORDERS  # noqa: E402 (a selection of fmus.guidance.law.ORDERS)


def _median(xs):
    xs = [x for x in xs if x is not None and math.isfinite(x)]
    return statistics.median(xs) if xs else math.nan


def bench_guidance_updates(orders, steps_per_stage: int, repeats: int) -> dict:
    """Per-update cost of each order along its in-process closed loop (bench_first_order.fly)."""
    from benchmarks.bench_first_order import fly

    out = {}
    for order in orders:
        try:
            meds, p90s, walls, fl = [], [], [], None
            for _ in range(repeats):
                fl = fly(order, steps_per_stage=steps_per_stage)
                ut = np.asarray(fl.update_times_s)
                meds.append(float(np.median(ut)))
                p90s.append(float(np.percentile(ut, 90)))
                walls.append(fl.wall_time_s)
            out[order] = {"status": "ok", "update_median_s": _median(meds), "update_p90_s": _median(p90s),
                          "updates": fl.n_updates, "flight_wall_s": _median(walls),
                          "real_time_factor": (fl.t_f_s - 35.0) / _median(walls), "t_f_s": fl.t_f_s,
                          "weight_f_lb": fl.weight_f_lb, "statuses": fl.statuses}
        except Exception as exc:  # noqa: BLE001 -- an order that is not there yet is reported, not fatal
            out[order] = {"status": "failed", "message": f"{type(exc).__name__}: {exc}"}
    return out


def bench_plant(repeats: int) -> dict:
    """Vehicle FMU doStep vs advance() in-process (bench_vehicle), s per step."""
    from benchmarks.bench_vehicle import report_grid, time_fmu, time_in_process
    from orchestrator import build
    from tests.conftest import alpha_schedule_deg

    grid = report_grid()
    alphas = alpha_schedule_deg(grid[:-1])
    with tempfile.TemporaryDirectory() as tmp:
        fmu = build.build_fmu(build.REPO_ROOT / "fmus/vehicle/vehicle_fmu.py", Path(tmp))
        py = [time_in_process(grid, alphas, 1) for _ in range(repeats)]
        fm = [time_fmu(fmu, grid, alphas, 1) for _ in range(repeats)]
    return {"steps": len(grid) - 1, "doStep_fmu_s": _median(fm), "advance_in_process_s": _median(py),
            "ratio_fmu_to_in_process": _median(fm) / _median(py)}


def bench_closed_loop(orders, steps_per_stage: int, repeats: int, build_dir: Path) -> dict:
    """Closed loops (and the open loop) through the master and the FMUs, from the packed .ssp archives.

    Each run is :func:`orchestrator.comparison.runs.run_scenario` (what ``python -m
    orchestrator run`` does, no plot) with ``steps_per_stage`` steps per stage;
    the numbers come from the master's summary (wall time, time in the
    controller's and the plant's doStep).
    """
    from orchestrator import build, ssp
    from orchestrator.comparison.runs import run_scenario

    build.build_all(build_dir)
    packed, _ = ssp.pack_all(build_dir)
    names = {p.name: p for p in packed}
    jobs = []
    if "closed_loop.ssp" in names:
        jobs += [(o, names["closed_loop.ssp"], {"guidance": {"order": o}}) for o in orders]
    if "open_loop.ssp" in names:
        jobs.append(("shooting (open loop)", names["open_loop.ssp"], {}))
    out = {}
    for name, path, ov in jobs:
        rs = []
        try:
            for _ in range(repeats):
                with tempfile.TemporaryDirectory(prefix="bench_") as tmp:
                    w0 = time.perf_counter()
                    s = run_scenario(path, Path(tmp), overrides=ov, steps_stage1=steps_per_stage,
                                     steps_stage2=steps_per_stage)
                    s["outer_wall_s"] = time.perf_counter() - w0
                rs.append(s)
        except Exception as exc:  # noqa: BLE001 -- e.g. an order the guidance FMU does not offer
            out[name] = {"status": "failed", "message": f"{type(exc).__name__}: {exc}"}
            continue
        r = rs[0]
        steps = sum(r["steps"].values())
        wall = _median([x["outer_wall_s"] for x in rs])
        sim = r["final_time_s"] - 35.0 if r["status"] == "ok" else math.nan
        out[name] = {"status": r["status"], "message": r["message"], "t_f_s": r["final_time_s"],
                     "weight_f_lb": r["final_weight_lb"], "steps": steps, "wall_s": wall,
                     "controller_doStep_s": _median([x["guidance_time_s"] for x in rs]),
                     "plant_doStep_s": _median([x["plant_time_s"] for x in rs]),
                     "real_time_factor": sim / wall,
                     "controller_per_step_ms": 1e3 * _median([x["guidance_time_s"] for x in rs]) / max(steps, 1)}
    return out


def bench_shooting(repeats: int, warm_time_s: float) -> dict:
    """Shooting solve cold and warm re-solve from a perturbed state on the optimum, s."""
    from fmus.openloop import shooting
    from fmus.vehicle import model

    prob = shooting.ShootingProblem()
    cold = [shooting.solve_shooting(prob) for _ in range(repeats)]
    opt = cold[-1]
    if not opt.success:
        return {"status": "failed", "message": opt.message}
    h, V, g = (float(x) for x in opt.states_at(warm_time_s))
    d = prob.data
    m = model.mass_slug(warm_time_s, prob.t0_s, model.mass_from_weight_slug(prob.weight0_lb, d), d)
    wprob = replace(prob, t0_s=warm_time_s, h0_ft=h + 50.0, V0_ft_s=V + 2.0, gamma0_rad=g + math.radians(0.02),
                    weight0_lb=float(model.weight_lb(m, d)))
    guess = shooting.ShootingGuess(tuple(float(v) for v in opt.costates_at(warm_time_s)), float(opt.t_f_s), "warm")
    warm = [shooting.solve_shooting(wprob, guess) for _ in range(repeats)]
    return {"status": "ok" if all(w.success for w in warm) else "failed",
            "cold_s": _median([r.wall_time_s for r in cold]), "cold_iterations": opt.iterations,
            "cold_nfev": opt.nfev, "warm_s": _median([r.wall_time_s for r in warm]),
            "warm_iterations": warm[-1].iterations, "warm_nfev": warm[-1].nfev, "warm_time_s": warm_time_s,
            "warm_message": warm[-1].message}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1 repeat, 100 steps per stage")
    ap.add_argument("--orders", default=",".join(ORDERS))
    ap.add_argument("--repeats", type=int, default=None, help="repeats (default 3, --quick 1)")
    ap.add_argument("--steps-per-stage", type=int, default=None, help="flights' steps per stage (default 400)")
    ap.add_argument("--warm-time", type=float, default=100.0, help="time of the warm shooting re-solve, s")
    ap.add_argument("--build", type=Path, default=REPO / "build")
    ap.add_argument("--out", type=Path, default=None, help="also write the numbers as JSON here")
    args = ap.parse_args(argv)
    repeats = args.repeats or (1 if args.quick else 3)
    steps = args.steps_per_stage or (100 if args.quick else 400)
    orders = [o for o in args.orders.split(",") if o]
    t0 = time.perf_counter()
    res: dict = {"repeats": repeats, "steps_per_stage": steps}
    print(f"benchmarks: repeats {repeats}, {steps} steps per stage, orders {', '.join(orders)}", flush=True)

    res["shooting"] = sh = bench_shooting(repeats, args.warm_time)
    print(f"[{time.perf_counter() - t0:6.1f} s] shooting: cold {sh.get('cold_s', math.nan):.3f} s "
          f"({sh.get('cold_iterations')} it), warm re-solve at {args.warm_time:g} s {sh.get('warm_s', math.nan):.3f} s "
          f"({sh.get('warm_iterations')} it) [{sh['status']}]", flush=True)
    res["guidance"] = gu = bench_guidance_updates(orders, steps, repeats)
    for o, r in gu.items():
        if r["status"] == "ok":
            print(f"[{time.perf_counter() - t0:6.1f} s] guidance {o:17s} update median {1e3 * r['update_median_s']:7.2f} ms "
                  f"(p90 {1e3 * r['update_p90_s']:7.2f} ms), {r['updates']} updates, in-process flight "
                  f"{r['flight_wall_s']:6.2f} s, RTF {r['real_time_factor']:6.1f}", flush=True)
        else:
            print(f"[{time.perf_counter() - t0:6.1f} s] guidance {o:17s} {r['message']}", flush=True)
    res["plant"] = pl = bench_plant(repeats)
    print(f"[{time.perf_counter() - t0:6.1f} s] plant: fmi2DoStep {1e6 * pl['doStep_fmu_s']:.1f} us, advance() "
          f"{1e6 * pl['advance_in_process_s']:.1f} us (ratio {pl['ratio_fmu_to_in_process']:.2f})", flush=True)
    res["closed_loop"] = cl = bench_closed_loop(orders, steps, repeats, args.build)
    for name, r in cl.items():
        if r["status"] == "ok":
            print(f"[{time.perf_counter() - t0:6.1f} s] co-simulation {name:20s} wall {r['wall_s']:6.2f} s, RTF "
                  f"{r['real_time_factor']:6.1f}, controller {r['controller_doStep_s']:6.2f} s "
                  f"({r['controller_per_step_ms']:.2f} ms/step), plant {r['plant_doStep_s']:.3f} s, "
                  f"{r['steps']} steps", flush=True)
        else:
            print(f"[{time.perf_counter() - t0:6.1f} s] co-simulation {name:20s} {r['status']}: {r['message']}",
                  flush=True)
    warm = sh.get("warm_s", math.nan)
    res["ratio_update_to_warm_shooting"] = {o: r["update_median_s"] / warm for o, r in gu.items()
                                            if r["status"] == "ok"}
    print("ratio of one guidance update (median) to one warm shooting re-solve (median):")
    for o, x in res["ratio_update_to_warm_shooting"].items():
        print(f"  {o:17s} {x:.4f}  ({1e3 * gu[o]['update_median_s']:.2f} ms / {1e3 * warm:.1f} ms)")
    res["total_s"] = time.perf_counter() - t0
    print(f"total {res['total_s']:.1f} s")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(res, indent=2, default=str) + "\n")
        print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
