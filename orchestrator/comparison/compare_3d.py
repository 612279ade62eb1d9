"""The 3-D comparison (issue 14) through the FMUs and the master: ``python -m orchestrator compare3d``.

For each case (28.5 deg N due east to i = 28.5 deg; heading 42.8 deg to
i = 51.6 deg; both over the rotating Earth) it runs ``ssp/closed_loop_3d.ssd``
with the guidance orders zeroth, first and first_pulse and ``ssp/open_loop_3d.ssd``
(the 3-D shooting optimum played back) under the Gauss-Seidel master (the
case and order set as parameter overrides), in worker processes, and writes
``table_3d.md``, ``table_3d.csv``, ``summary_3d.json`` (rows with t_f, final
weight, gap to the optimum, terminal errors including ``inclination_deg``),
``ground_track_<case>.png``, ``altitude_<case>.png`` and each run's
``runs/<case>_<method>/`` (trajectory.csv, summary.json), every run written as
it finishes. The optimum's t_f and weight for the gaps are the OpenLoop FMU's
own (``t_f_opt_s``/``weight_f_opt_lb`` outputs when offered, else the
playback's cut-off).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Optional

REPO = Path(__file__).resolve().parents[2]
#: (case, latitude deg, Earth-relative heading at t0 deg, inclination deg)
CASES = (("due_east", 28.5, 90.0, 28.5), ("heading_42.8", 28.5, 42.8, 51.6))
ORDERS = ("zeroth", "first", "first_pulse")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=Path("results/compare_3d"), help="output folder")
    p.add_argument("--fmu-dir", type=Path, default=Path("build"), help="FMUs (built there if missing)")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--orders", default=",".join(ORDERS), help="guidance orders (default all three)")
    p.add_argument("--cases", default=",".join(c[0] for c in CASES), help="cases (default both)")


def _one(job: dict) -> dict:
    """One master run (in a worker process): returns the row."""
    from orchestrator import master, ssp

    out = Path(job["out"])
    structure, mds = ssp.read_scenario(Path(job["ssd"]), out / "work", [Path(job["fmu_dir"])])
    t = time.perf_counter()
    r = master.run_gauss_seidel(structure, mds, out, overrides=job["overrides"], plot=False)
    s = r.summary()
    return {"case": job["case"], "method": job["method"], "status": r.status, "message": r.message,
            "t_f_s": r.final_time_s, "weight_f_lb": r.final_weight_lb, "terminal_error": s["terminal_error"],
            "terminal_state": s["terminal_state"], "wall_time_s": time.perf_counter() - t, "dir": str(out)}


def main(args: argparse.Namespace) -> int:
    from orchestrator import build

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fmu_dir = Path(args.fmu_dir)
    for script in build.present_scripts():
        build.build_fmu_result(script, fmu_dir)
    orders = [o for o in args.orders.split(",") if o]
    cases = [c for c in CASES if c[0] in args.cases.split(",")]
    jobs = []
    for name, lat, chi, inc in cases:
        veh = {"launch_latitude_deg": lat, "heading0_deg": chi}
        for order in orders:
            jobs.append({"case": name, "method": order, "ssd": str(REPO / "ssp" / "closed_loop_3d.ssd"),
                         "fmu_dir": str(fmu_dir), "out": str(out / "runs" / f"{name}_{order}"),
                         "overrides": {"vehicle": veh, "guidance": {"order": order, "inclination_f_deg": inc}}})
        jobs.append({"case": name, "method": "shooting", "ssd": str(REPO / "ssp" / "open_loop_3d.ssd"),
                     "fmu_dir": str(fmu_dir), "out": str(out / "runs" / f"{name}_shooting"),
                     "overrides": {"vehicle": veh, "openloop": {"launch_latitude_deg": lat, "heading0_deg": chi,
                                                                "inclination_f_deg": inc}}})
    rows: list[dict] = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, int(args.workers))) as ex:
        futs = {ex.submit(_one, j): j for j in jobs}
        for k, f in enumerate(as_completed(futs), 1):
            j = futs[f]
            try:
                row = f.result()
            except Exception as exc:  # noqa: BLE001 (a failed run is a row, not the end of the comparison)
                row = {"case": j["case"], "method": j["method"], "status": "failed", "message": str(exc)}
            rows.append(row)
            print(f"[{k}/{len(jobs)}] {row['case']} {row['method']}: {row['status']} "
                  f"{row.get('t_f_s', math.nan):.4f} s {row.get('weight_f_lb', math.nan):,.1f} lb "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
            (out / "summary_3d.json").write_text(json.dumps({"rows": rows}, indent=2, default=str))
    summary = _finish(out, rows, cases)
    print((out / "table_3d.md").read_text())
    return 0 if all(r["status"] == "ok" for r in summary["rows"]) else 1


def _finish(out: Path, rows: list[dict], cases) -> dict:
    order = {m: i for i, m in enumerate(ORDERS + ("shooting",))}
    rows.sort(key=lambda r: ([c[0] for c in cases].index(r["case"]), order.get(r["method"], 99)))
    for name, *_ in cases:
        opt = next((r for r in rows if r["case"] == name and r["method"] == "shooting" and r["status"] == "ok"), None)
        for r in rows:
            if r["case"] == name and opt is not None and r["status"] == "ok":
                r["gap_lb"] = r["weight_f_lb"] - opt["weight_f_lb"]
                r["gap_percent"] = 100.0 * r["gap_lb"] / opt["weight_f_lb"]
        _figures(out, name, [r for r in rows if r["case"] == name and r["status"] == "ok" and r["method"] != "shooting"])
    summary = {"cases": [dict(zip(("case", "latitude_deg", "heading0_deg", "inclination_f_deg"), c)) for c in cases],
               "rows": rows}
    (out / "summary_3d.json").write_text(json.dumps(summary, indent=2, default=str))
    keys = ("h_ft", "V_ft_s", "gamma_deg", "inclination_deg")  # 3-D plant: V, gamma inertial (master roles)
    lines = ["| case | method | t_f [s] | weight_f [lb] | gap [lb] | gap [%] | h err [ft] | V err [ft/s] | "
             "gamma err [deg] | inclination [deg] | incl. err [deg] |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    with (out / "table_3d.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["case", "method", "status", "t_f_s", "weight_f_lb", "gap_lb", "gap_percent"]
                   + [f"err_{k}" for k in keys] + ["inclination_deg"])
        for r in rows:
            te = r.get("terminal_error") or {}
            ts = r.get("terminal_state") or {}
            w.writerow([r["case"], r["method"], r["status"], r.get("t_f_s"), r.get("weight_f_lb"), r.get("gap_lb"),
                        r.get("gap_percent")] + [te.get(k) for k in keys] + [ts.get("inclination_deg")])
            if r["status"] != "ok":
                lines.append(f"| {r['case']} | {r['method']} | failed: {r['message'][:80]} |" + " |" * 8)
                continue
            g = lambda k, f: "-" if te.get(k) is None else format(te[k], f)  # noqa: E731
            lines.append(f"| {r['case']} | {r['method']} | {r['t_f_s']:.2f} | {r['weight_f_lb']:,.0f} | "
                         f"{r.get('gap_lb', math.nan):,.0f} | {r.get('gap_percent', math.nan):.3f} | {g('h_ft', '.3f')} | "
                         f"{g('V_ft_s', '.2g')} | {g('gamma_deg', '.2g')} | "
                         f"{ts.get('inclination_deg', math.nan):.6f} | {g('inclination_deg', '.2g')} |")
    (out / "table_3d.md").write_text("\n".join(lines) + "\n")
    return summary


def _figures(out: Path, name: str, rows: list[dict]) -> None:
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from orchestrator.master import recorder

    series = {}
    for r in rows:
        header, data = recorder.read_csv(Path(r["dir"]) / "trajectory.csv")
        col = {h.split(" [")[0]: i for i, h in enumerate(header)}
        need = ("vehicle.latitude_deg", "vehicle.longitude_deg", "vehicle.h_ft")
        if all(c in col for c in need):
            series[r["method"]] = (data[:, 0], data[:, col[need[1]]], data[:, col[need[0]]], data[:, col[need[2]]])
    if not series:
        return
    for kind in ("ground_track", "altitude"):
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for method, (t, lon, lat, h) in series.items():
            if kind == "ground_track":
                ax.plot(lon, lat, label=method)
            else:
                ax.plot(t, h / 1000.0, label=method)
        ax.set_xlabel("longitude [deg]" if kind == "ground_track" else "time from lift-off [s]")
        ax.set_ylabel("latitude [deg]" if kind == "ground_track" else "altitude [1000 ft]")
        ax.set_title(f"{kind.replace('_', ' ')}, {name} (through the FMUs)")
        ax.grid(True)
        ax.legend()
        fig.tight_layout()
        fig.savefig(out / f"{kind}_{name}.png", dpi=120)
        plt.close(fig)


def _cli(argv: Optional[list] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m orchestrator compare3d", description=__doc__.splitlines()[0])
    add_arguments(p)
    return main(p.parse_args(argv))


if __name__ == "__main__":
    raise SystemExit(_cli())
