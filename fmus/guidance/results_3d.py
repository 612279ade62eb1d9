"""3-D results (issue 14): closed loops of the 3-D guidance and the 3-D shooting optimum, table and figures.

``python -m fmus.guidance.results_3d --out results/3d`` flies, for a launch from
28.5 deg N due east (to i = 28.5 deg) and at heading 42.8 deg (to i = 51.6 deg)
over the rotating Earth, the orders zeroth, first and first_pulse of
:class:`fmus.guidance.law_3d.GuidanceLaw3D` in closed loop with the 3-D RK4
plant (:func:`fmus.guidance.simulate_3d.fly_3d`, the master's schedule) and
solves the shooting optimum (:mod:`fmus.openloop.shooting3d`), and the
non-rotating optimum of the same launch (the payload Earth rotation buys).
Writes ``table_3d.md``, ``table_3d.csv``, ``summary_3d.json``, per-case
``ground_track_<case>.png`` and ``altitude_<case>.png``, and each run's trace
(``runs/<case>_<order>.csv``) as it finishes. Pure Python, no FMI: the FMU runs
go through the orchestrator's ``ssp/closed_loop_3d.ssd``.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from pathlib import Path

from fmus.guidance.bvp_3d import Targets3D
from fmus.guidance.law_3d import GuidanceLaw3D
from fmus.guidance.simulate_3d import fly_3d
from fmus.vehicle import integrate3d, model3d
from fmus.vehicle.model import VehicleData

#: (case name, latitude deg, heading deg at t0 (Earth-relative), inclination deg)
CASES = (("due_east", 28.5, 90.0, 28.5), ("heading_42.8", 28.5, 42.8, 51.6))
ORDERS = ("zeroth", "first", "first_pulse")
LON0_DEG = -80.6


def _write_trace(path: Path, trace: dict) -> None:
    keys = list(trace)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for row in zip(*(trace[k] for k in keys)):
            w.writerow([f"{v:.10g}" if isinstance(v, float) else v for v in row])


def run(out: Path, orders=ORDERS, cases=CASES, log=print) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    (out / "runs").mkdir(exist_ok=True)
    data = VehicleData()
    w = model3d.EARTH_RATE_RAD_S
    m0 = 3021107.44 / data.g_s_ft_s2
    summary: dict = {"cases": {}}
    from fmus.openloop.shooting3d import Problem3D, fly_open_loop, solve_shooting_3d

    for name, lat, chi, inc in cases:
        rows = []
        traces = {}
        prob = Problem3D(lat0_rad=math.radians(lat), lon0_rad=math.radians(LON0_DEG), chi0_rad=math.radians(chi),
                         incl_f_rad=math.radians(inc), omega_rad_s=w, data=data)
        t = time.perf_counter()
        opt = solve_shooting_3d(prob)
        log(f"{name}: shooting {opt.status} {opt.t_f_s:.4f} s {opt.weight_f_lb:,.1f} lb ({time.perf_counter() - t:.0f} s)")
        still = solve_shooting_3d(prob.replace(omega_rad_s=0.0))
        log(f"{name}: non-rotating optimum {still.t_f_s:.4f} s {still.weight_f_lb:,.1f} lb")
        for order in orders:
            law = GuidanceLaw3D(order, Targets3D(inclination_rad=math.radians(inc)), data, w)
            st = integrate3d.initial_state(35.0, 9406.0, math.radians(lat), math.radians(LON0_DEG), 660.0,
                                           math.radians(58.0), math.radians(chi), m0, data)
            t = time.perf_counter()
            r = fly_3d(law, st, data, w)
            _write_trace(out / "runs" / f"{name}_{order}.csv", r.trace)
            traces[order] = r.trace
            rows.append({"method": order, "t_f_s": r.t_f_s, "weight_f_lb": r.weight_f_lb,
                         "gap_lb": r.weight_f_lb - opt.weight_f_lb,
                         "gap_percent": 100.0 * (r.weight_f_lb - opt.weight_f_lb) / opt.weight_f_lb,
                         **r.errors, "guidance_status": r.guidance_status_counts, "wall_time_s": r.wall_time_s})
            log(f"{name}: {order} {r.message}: {r.weight_f_lb:,.1f} lb, {r.errors} ({time.perf_counter() - t:.0f} s)")
        play = fly_open_loop(opt)
        rows.append({"method": "shooting", "t_f_s": opt.t_f_s, "weight_f_lb": opt.weight_f_lb, "gap_lb": 0.0,
                     "gap_percent": 0.0, "h_err_ft": play.get("dh_ft", math.nan),
                     "V_err_ft_s": play.get("dV_inertial_ft_s", math.nan),
                     "gamma_err_deg": play.get("dgamma_inertial_deg", math.nan),
                     "inclination_deg": play.get("inclination_deg", math.nan),
                     "inclination_err_deg": play.get("dincl_deg", math.nan),
                     "note": "optimum (t_f, weight); errors of its RK4 playback"})
        summary["cases"][name] = {"latitude_deg": lat, "heading0_deg": chi, "inclination_f_deg": inc,
                                  "rows": rows,
                                  "non_rotating_optimum": {"t_f_s": still.t_f_s, "weight_f_lb": still.weight_f_lb},
                                  "rotation_payload_gain_lb": opt.weight_f_lb - still.weight_f_lb}
        _figures(out, name, traces)
        (out / "summary_3d.json").write_text(json.dumps(summary, indent=2, default=str))
    _tables(out, summary)
    return summary


def _figures(out: Path, name: str, traces: dict) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for order, tr in traces.items():
        ax.plot(tr["lon_deg"], tr["lat_deg"], label=order)
    ax.set_xlabel("longitude [deg]")
    ax.set_ylabel("latitude [deg]")
    ax.set_title(f"ground track, {name}")
    ax.grid(True)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"ground_track_{name}.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for order, tr in traces.items():
        ax.plot(tr["t_s"], [h / 1000.0 for h in tr["h_ft"]], label=order)
    ax.set_xlabel("time from lift-off [s]")
    ax.set_ylabel("altitude [1000 ft]")
    ax.set_title(f"altitude, {name}")
    ax.grid(True)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / f"altitude_{name}.png", dpi=120)
    plt.close(fig)


def _tables(out: Path, summary: dict) -> None:
    cols = ("method", "t_f_s", "weight_f_lb", "gap_lb", "gap_percent", "h_err_ft", "V_err_ft_s", "gamma_err_deg",
            "inclination_deg", "inclination_err_deg")
    lines = []
    with (out / "table_3d.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(("case",) + cols)
        for case, c in summary["cases"].items():
            lines += [f"\n### {case}: {c['latitude_deg']} deg N, heading {c['heading0_deg']} deg, "
                      f"i = {c['inclination_f_deg']} deg (rotating Earth)\n",
                      "| method | t_f [s] | weight_f [lb] | gap [lb] | gap [%] | h err [ft] | V err [ft/s] | "
                      "gamma err [deg] | inclination [deg] | incl. err [deg] |",
                      "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
            for r in c["rows"]:
                w.writerow([case] + [r.get(k) for k in cols])
                lines.append(f"| {r['method']} | {r['t_f_s']:.2f} | {r['weight_f_lb']:,.0f} | {r['gap_lb']:,.0f} | "
                             f"{r['gap_percent']:.3f} | {r['h_err_ft']:.3f} | {r['V_err_ft_s']:.2g} | "
                             f"{r['gamma_err_deg']:.2g} | {r['inclination_deg']:.6f} | {r['inclination_err_deg']:.2g} |")
            nr = c["non_rotating_optimum"]
            lines.append(f"\nNon-rotating optimum of the same launch: {nr['t_f_s']:.2f} s, {nr['weight_f_lb']:,.0f} lb: "
                         f"Earth rotation buys {c['rotation_payload_gain_lb']:,.0f} lb.")
    (out / "table_3d.md").write_text("\n".join(lines) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/3d"))
    ap.add_argument("--orders", default=",".join(ORDERS))
    a = ap.parse_args(argv)
    orders = tuple(o for o in a.orders.split(",") if o)
    bad = [o for o in orders if o not in ORDERS]
    if bad:
        print(f"--orders: unknown {bad}; allowed {ORDERS}", file=sys.stderr)
        return 2
    run(a.out, orders)
    print((a.out / "table_3d.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
