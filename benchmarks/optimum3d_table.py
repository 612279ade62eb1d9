"""The 3-D optimum table and figures (issue 14): rotating against non-rotating, due east and at 42.8 deg.

Interim, until ``python -m orchestrator compare`` gains the 3-D scenario (the orchestrator is being
reorganised; this script touches none of it). Usage::

    python benchmarks/optimum3d_table.py results/optimum3d [--direct] [--more]

Per case of :mod:`fmus.openloop.cases3d`: the rotating 3-D shooting optimum, the non-rotating one
(the 2-D optimum: a great-circle launch is the 2-D problem), the payload gain of Earth rotation,
the optimum re-flown through the 3-D RK4 plant (400 steps per stage) and, with ``--direct``, the
independent direct method (SLSQP on alpha and bank nodes); ``--more`` adds the cases near the equator
and into a polar orbit. Writes optimum3d.md, optimum3d.csv,
optimum3d.json, ground_track_3d.png, altitude_3d.png and controls_3d.png into the folder.
"""
from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from fmus.openloop import direct3d
from fmus.openloop.cases3d import CASES, MAIN_CASES, solve_cases
from fmus.openloop.shooting3d import solve_shooting_3d


def _direct(r):
    def a0(t):
        return direct3d.fold_controls(r.alpha(t), r.bank(t))[0] + 0.01

    def b0(t):
        return direct3d.fold_controls(r.alpha(t), r.bank(t))[1] + 0.05

    return direct3d.solve_direct_3d(r.problem, a0, b0, r.t_f_s + 1.0,
                                    direct3d.Direct3DOptions(intervals_per_stage=10, substeps=8, maxiter=80))


def main(out: Path, with_direct: bool = False, more: bool = False) -> None:
    out.mkdir(parents=True, exist_ok=True)
    print("solving the 2-D optimum and the 3-D cases ...", flush=True)
    cases = solve_cases(tuple(CASES) if more else MAIN_CASES)
    rows = []
    for name, c in cases.items():
        row = c.row()
        if with_direct:
            print(f"direct method, case {name} ...", flush=True)
            d = _direct(c.rotating)
            row.update(direct_t_f_s=d.t_f_s, direct_minus_shooting_s=d.t_f_s - c.rotating.t_f_s,
                       direct_status=d.status, direct_iterations=d.iterations)
        rows.append(row)
        print(f"  {name}: t_f {row['t_f_s']:.4f} s, {row['weight_f_lb']:,.1f} lb; non-rotating "
              f"{row['t_f_non_rotating_s']:.4f} s, {row['weight_f_non_rotating_lb']:,.1f} lb; gain "
              f"{row['payload_gain_lb']:,.1f} lb ({row['payload_gain_pct']:.2f} %)", flush=True)
    keys = list(rows[0])
    with open(out / "optimum3d.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=sorted({k for r in rows for k in r}, key=lambda k: (k not in keys, k)))
        w.writeheader()
        w.writerows(rows)
    (out / "optimum3d.json").write_text(json.dumps(rows, indent=2))
    lines = ["| case | launch lat [deg] | heading0 [deg] | i_f [deg] | t_f rotating [s] | weight_f rotating [lb] "
             "| t_f non-rotating [s] | weight_f non-rotating [lb] | payload gain [lb] | re-flown t_f [s] "
             "| re-flown dh [ft] | re-flown d i [deg] |" + (" direct - shooting [s] |" if with_direct else ""),
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if with_direct else "")]
    for r in rows:
        lines.append(f"| {r['case']} | {r['latitude0_deg']:.1f} | {r['heading0_deg']:.2f} | {r['inclination_f_deg']:.1f} "
                     f"| {r['t_f_s']:.2f} | {r['weight_f_lb']:,.0f} | {r['t_f_non_rotating_s']:.2f} "
                     f"| {r['weight_f_non_rotating_lb']:,.0f} | {r['payload_gain_lb']:+,.0f} ({r['payload_gain_pct']:+.2f} %) "
                     f"| {r['flown_t_f_s']:.2f} | {r['flown_dh_ft']:.2f} | {r['flown_dincl_deg']:.1e} |"
                     + (f" {r['direct_minus_shooting_s']:+.4f} |" if with_direct else ""))
    (out / "optimum3d.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    _figures(out, cases)


def _figures(out: Path, cases) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    two_d = next(iter(cases.values())).non_rotating
    fig1, ax1 = plt.subplots(figsize=(7, 4.5))
    fig2, ax2 = plt.subplots(figsize=(7, 4.5))
    fig3, (ax3, ax4) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for name, c in cases.items():
        r = c.rotating
        nr = solve_shooting_3d(r.problem.replace(omega_rad_s=0.0, incl_f_rad=r.problem.natural_inclination_rad()),
                               two_d=two_d)
        for res, style, what in ((r, "-", "rotating"), (nr, "--", "non-rotating")):
            lab = f"{name} ({what})"
            ax1.plot(np.degrees(res.states[:, 5]), np.degrees(res.states[:, 1]), style, label=lab)
            ax2.plot(res.t_s, res.states[:, 0] / 1e3, style, label=lab)
        ax3.plot(r.t_s, np.degrees(r.alpha_rad), label=name)
        ax4.plot(r.t_s, np.degrees(r.bank_rad), label=name)
    ax1.set_xlabel("longitude [deg]")
    ax1.set_ylabel("latitude [deg]")
    ax1.set_title("3-D optimum: ground track from t0 = 35 s to cut-off")
    ax1.legend()
    ax1.grid(True)
    ax2.set_xlabel("time from lift-off [s]")
    ax2.set_ylabel("altitude [1000 ft]")
    ax2.set_title("3-D optimum: altitude")
    ax2.legend()
    ax2.grid(True)
    ax3.set_ylabel("alpha [deg]")
    ax4.set_ylabel("bank [deg]")
    ax4.set_xlabel("time from lift-off [s]")
    ax3.set_title("3-D optimum (rotating Earth): controls")
    for a in (ax3, ax4):
        a.grid(True)
        a.legend()
    for fig, fname in ((fig1, "ground_track_3d.png"), (fig2, "altitude_3d.png"), (fig3, "controls_3d.png")):
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    main(Path(args[0]) if args else Path("results/optimum3d"), with_direct="--direct" in sys.argv,
         more="--more" in sys.argv)
