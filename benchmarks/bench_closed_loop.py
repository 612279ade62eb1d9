"""Speed of the co-simulation through the master: wall time, real-time factor, time per step.

Usage::

    python benchmarks/bench_closed_loop.py [SCENARIO ...] [--orders zeroth,first,first_pulse]
                                           [--repeat N] [--build DIR] [--jacobi]

Without a scenario: builds the FMUs and packs ``ssp/*.ssd`` into ``--build``
(default ``build``), then runs ``closed_loop.ssp`` for each ``--orders`` entry
(``guidance.order`` overridden) if the guidance FMU exists, and
``open_loop.ssp`` if the open-loop FMU exists. Each run goes through exactly
what ``python -m orchestrator run`` does (read and check the SSP, instantiate,
initialize, step, record CSV + summary; no plot).

Printed per run: final time and weight, terminal errors, steps, wall time of
the whole run (instantiation and initialization included), the time inside
the controller's and the plant's doStep, the real-time factor (simulated
seconds per wall second: (t_f - t_0) / wall), and the wall time per
communication step (the stepping loop -- doSteps, getting/setting values,
CSV rows -- over the steps; setup = unpacking, instantiation, initialization).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from orchestrator import build, master, ssp  # noqa: E402


def run_once(scenario: Path, overrides: dict, jacobi: bool) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench_") as tmp:
        t0 = time.perf_counter()
        structure, mds = ssp.read_scenario(scenario, Path(tmp) / "work")
        typed = ssp.check_overrides(structure, mds, overrides)
        t_read = time.perf_counter() - t0
        if jacobi:
            r = master.run_jacobi(structure, mds, Path(tmp) / "out", overrides=typed, plot=False)
        else:
            r = master.run_gauss_seidel(structure, mds, Path(tmp) / "out", overrides=typed, plot=False)
        wall = time.perf_counter() - t0
    steps = sum(r.steps.values())
    sim = (r.final_time_s - (structure.start_time_s or 0.0)) if r.status == "ok" else float("nan")
    return {"status": r.status, "message": r.message, "t_f": r.final_time_s, "w_f": r.final_weight_lb,
            "err": r.terminal_error, "steps": steps, "wall": wall, "read": t_read, "run_wall": r.wall_time_s,
            "ctrl": r.guidance_time_s, "plant": r.plant_time_s, "rtf": sim / wall,
            "per_step_ms": 1e3 * r.loop_time_s / max(steps, 1), "setup": r.setup_time_s}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenarios", nargs="*", type=Path)
    ap.add_argument("--orders", default="zeroth,first,first_pulse")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--build", type=Path, default=REPO / "build")
    ap.add_argument("--jacobi", action="store_true", help="use the Jacobi master (0.5 s steps)")
    args = ap.parse_args(argv)
    jobs: list[tuple[str, Path, dict]] = []
    if args.scenarios:
        jobs = [(p.name, p, {}) for p in args.scenarios]
    else:
        built = build.build_all(args.build)
        packed, skipped = ssp.pack_all(args.build)
        for line in skipped:
            print("skipped", line)
        names = {p.name: p for p in packed}
        if "closed_loop.ssp" in names:
            for order in [o for o in args.orders.split(",") if o]:
                jobs.append((f"closed_loop {order}", names["closed_loop.ssp"], {"guidance": {"order": order}}))
        if "open_loop.ssp" in names:
            jobs.append(("open_loop", names["open_loop.ssp"], {}))
        print(f"FMUs: {', '.join(p.name for p in built)}")
    print(f"{'run':22s} {'status':6s} {'t_f s':>9s} {'w_f lb':>10s} {'dh ft':>9s} {'dgam deg':>9s} "
          f"{'steps':>5s} {'wall s':>7s} {'ctrl s':>7s} {'plant s':>7s} {'setup s':>7s} {'RTF':>6s} "
          f"{'ms/step':>7s}")
    for name, path, ov in jobs:
        rs = [run_once(path, ov, args.jacobi) for _ in range(args.repeat)]
        r = min(rs, key=lambda x: x["wall"])
        e = r["err"] or {}
        fmt = lambda v, f: "n/a" if v is None else format(v, f)  # noqa: E731
        print(f"{name:22s} {r['status']:6s} {r['t_f']:9.3f} {r['w_f']:10.0f} {fmt(e.get('h_ft'), '9.3f')} "
              f"{fmt(e.get('gamma_deg'), '9.5f')} {r['steps']:5d} {r['wall']:7.2f} {r['ctrl']:7.2f} "
              f"{r['plant']:7.3f} {r['setup']:7.2f} {r['rtf']:6.1f} {r['per_step_ms']:7.3f}")
        if args.repeat > 1:
            print(f"{'':22s} wall over {args.repeat} runs: median {statistics.median(x['wall'] for x in rs):.2f} s")
        if r["status"] != "ok":
            print(f"{'':22s} {r['message']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
