"""The closed loops zeroth and first_pulse in our master, fmpy's simulate_ssp, Ecos and libcosim (issue 11).

    python benchmarks/engine_comparison.py [--build build] [--step 0.25] [--out results/engines]

Builds the FMUs (``python -m orchestrator build`` rules) if needed, runs each
engine on ``<build>/closed_loop.ssp`` and writes ``engines.md`` and
``engines.json``: cut-off time, final weight and terminal errors, or why an
engine could not run. Our master runs the report's schedule (400 steps per
stage, Gauss-Seidel); the foreign engines a fixed step (Jacobi-type: every
component steps, then the connections are passed).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from tests import engines  # noqa: E402


def master(ssp: Path, order: str, out: Path) -> dict:
    run = out / f"master_{order}"
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "run", str(ssp), "--set", f"guidance.order={order}",
                           "--out", str(run)], capture_output=True, text=True, cwd=str(REPO))
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"}
    s = json.loads((run / "summary.json").read_text())
    return s


def fmpy_ssp(ssp: Path, step: float) -> dict:
    from orchestrator.master.fmpy_reference import run_fmpy_ssp

    r = run_fmpy_ssp(ssp, 35.0, 372.0, step)
    if r["status"] != "ok":
        return {"error": f"fmpy.ssp.simulate_ssp: {r['message']}"}
    return {"last": r["last"]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", type=Path, default=REPO / "build")
    ap.add_argument("--step", type=float, default=0.25)
    ap.add_argument("--out", type=Path, default=REPO / "results" / "engines")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    subprocess.run([sys.executable, "-m", "orchestrator", "build", "-o", str(args.build), "--no-fmi3"], check=True,
                   cwd=str(REPO), capture_output=True)
    ssp = args.build / "closed_loop.ssp"
    rows = {}
    for order in ("zeroth", "first_pulse"):
        print(f"{order}: master ...", flush=True)
        rows[(order, "master")] = master(ssp, order, args.out)
        print(f"{order}: fmpy simulate_ssp ...", flush=True)
        rows[(order, "fmpy")] = fmpy_ssp(ssp, args.step)
        for name, fn in (("ecos", engines.run_ecos), ("libcosim", engines.run_libcosim)):
            print(f"{order}: {name} ...", flush=True)
            t0 = time.perf_counter()
            try:
                rows[(order, name)] = fn(ssp, args.step, order=order)
            except Exception as exc:  # noqa: BLE001 (recorded in the table)
                rows[(order, name)] = {"error": f"{type(exc).__name__}: {exc}"}
            print(f"   {time.perf_counter() - t0:.1f} s: {rows[(order, name)]}", flush=True)
    (args.out / "engines.json").write_text(json.dumps({f"{o}/{e}": r for (o, e), r in rows.items()}, indent=1,
                                                      default=str))
    lines = ["| order | engine | step | t_f [s] | weight_f [lb] | h err [ft] | V err [ft/s] | gamma err [deg] |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for (order, name), r in rows.items():
        step = "400/stage" if name == "master" else f"{args.step} s"
        if "error" in r:
            lines.append(f"| {order} | {name} | {step} | {r['error']} | | | | |")
            continue
        if name == "master":
            vals = (r.get("final_time_s"), r.get("final_weight_lb"), r.get("terminal_error", {}).get("h_ft"),
                    r.get("terminal_error", {}).get("V_ft_s"), r.get("terminal_error", {}).get("gamma_deg"))
        elif name == "fmpy":
            lines.append(f"| {order} | {name} | {step} | ran (last row {r['last']}) | | | | |")
            continue
        else:
            vals = (r["t_f_s"], r["weight_f_lb"], r["dh_ft"], r["dV_ft_s"], r["dgamma_deg"])
        fmt = ["{:.4f}", "{:,.1f}", "{:.3f}", "{:.2g}", "{:.5f}"]
        cells = [f.format(v) if isinstance(v, (int, float)) else str(v) for f, v in zip(fmt, vals)]
        lines.append(f"| {order} | {name} | {step} | " + " | ".join(cells) + " |")
    (args.out / "engines.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
