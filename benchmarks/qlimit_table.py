"""The q-limit table and the q(t)-against-limit figure (issue 13), from closed-loop run folders.

Interim, until ``python -m orchestrator compare`` gains the q-limit variant (the orchestrator is
being reorganised; this script touches none of it). Usage::

    python -m orchestrator build
    for o in zeroth first first_pulse; do
        python -m orchestrator run build/closed_loop_qmax.ssp --set guidance.order=$o --out results/qmax/$o
    done
    python benchmarks/qlimit_table.py results/qmax

Rows: zeroth, first, first_pulse (the plant's q and cut-off state from each run's trajectory.csv
and summary.json), the constrained shooting optimum (fmus.openloop.constrained) and the
unconstrained one. Writes qlimit_table.md, qlimit_table.csv and q_vs_limit.png into the folder.
"""
from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from fmus.openloop.constrained import solve_q_limited
from fmus.openloop.shooting import ShootingProblem, solve_shooting


def _run(folder: Path):
    rows = list(csv.DictReader(open(folder / "trajectory.csv")))
    t = np.array([float(r["time [s]"]) for r in rows])
    q = np.array([float(r["vehicle.q_lbf_ft2 [lbf/ft2]"]) for r in rows])
    s = json.load(open(folder / "summary.json"))
    return t, q, s


def main(out: Path, q_max: float = 750.0) -> None:
    P = ShootingProblem()
    unc = solve_shooting(P)
    con = solve_q_limited(P, q_max, unconstrained=unc)
    ref = con.weight_f_lb
    table, curves = [], {}
    for order in ("zeroth", "first", "first_pulse"):
        f = out / order
        if not (f / "summary.json").exists():
            continue
        t, q, s = _run(f)
        k = int(np.argmax(q))
        te = s.get("terminal_error", {})
        table.append((order, s["final_time_s"], s["final_weight_lb"], q[k], t[k],
                      te.get("h_ft", math.nan), te.get("V_ft_s", math.nan), te.get("gamma_deg", math.nan)))
        curves[order] = (t, q)
    for name, r in (("constrained shooting", con), ("unconstrained shooting", unc)):
        qq = (r.q_lbf_ft2 if hasattr(r, "q_lbf_ft2") else
              np.asarray(__import__("fmus.vehicle.model", fromlist=["x"]).dynamic_pressure_lbf_ft2(
                  r.states[:, 0], r.states[:, 1], P.data)))
        k = int(np.argmax(qq))
        res = r.residuals
        table.append((name, r.t_f_s, r.weight_f_lb, float(qq[k]), float(r.t_s[k]), res["dh_ft"], res["dV_ft_s"],
                      res["dgamma_deg"]))
        curves[name] = (r.t_s, qq)
    head = ["method", "t_f [s]", "weight_f [lb]", "gap to constrained optimum [lb]", "gap [%]", "peak q [lbf/ft2]",
            "t of peak q [s]", "h err [ft]", "V err [ft/s]", "gamma err [deg]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    with open(out / "qlimit_table.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(head)
        for m, tf, wf, qp, tq, dh, dV, dg in table:
            gap = wf - ref
            vals = [m, f"{tf:.3f}", f"{wf:,.1f}", f"{gap:+,.1f}", f"{100 * gap / ref:+.3f}", f"{qp:.1f}", f"{tq:.2f}",
                    f"{dh:.3f}", f"{dV:.4f}", f"{dg:.5f}"]
            lines.append("| " + " | ".join(vals) + " |")
            w.writerow([m, tf, wf, gap, 100 * gap / ref, qp, tq, dh, dV, dg])
    (out / "qlimit_table.md").write_text(f"q_max = {q_max:g} lbf/ft^2\n\n" + "\n".join(lines) + "\n")
    print("\n".join(lines))
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, (t, q) in curves.items():
        ax.plot(t, q, label=name, lw=1.2, ls="--" if "shooting" in name else "-")
    ax.axhline(q_max, color="k", lw=0.8, ls=":", label=f"limit {q_max:g} lbf/ft$^2$")
    ax.set_xlim(35, 160)
    ax.set_xlabel("time from lift-off [s]")
    ax.set_ylabel("dynamic pressure q [lbf/ft$^2$]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "q_vs_limit.png", dpi=120)


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("results/qmax"))
