"""Convergence study of the shooting solver from the zeroth-order start (project issue #4).

The default case and 20 perturbed cases: the 8 one-at-a-time extremes
(V0 +-3 %, gamma0 +-2 deg, h0 +-1500 ft, S +-20 %) and 12 combinations drawn
uniformly inside that box (seeded). Every case is solved cold (no guess:
zeroth-order start, continuation in s if the direct start fails). Writes one
row per case to ``<out>.csv`` and a summary to ``<out>.json``.

    /work/venv/bin/python benchmarks/shooting_convergence.py [--out results/shooting_convergence] [--seed 4]
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import time
from pathlib import Path

import numpy as np

from fmus.openloop.shooting import ShootingProblem, solve_shooting

BOX = dict(V0=0.03, gamma0_deg=2.0, h0_ft=1500.0, S=0.20)


def perturbed_cases(seed: int = 4, n_random: int = 12) -> list[tuple[str, ShootingProblem]]:
    """The default case and the 20 perturbed cases (name, problem)."""
    base = ShootingProblem()
    cases = [("default", base)]

    def make(dV, dg, dh, dS):
        return base.replace(V0_ft_s=base.V0_ft_s * (1 + dV), gamma0_rad=base.gamma0_rad + math.radians(dg),
                            h0_ft=base.h0_ft + dh, data=base.data.replace(s_ref_ft2=base.data.s_ref_ft2 * (1 + dS)))

    for sgn in (1, -1):
        cases.append((f"V0{sgn * 3:+d}%", make(sgn * BOX["V0"], 0, 0, 0)))
        cases.append((f"gamma0{sgn * 2:+d}deg", make(0, sgn * BOX["gamma0_deg"], 0, 0)))
        cases.append((f"h0{sgn * 1500:+d}ft", make(0, 0, sgn * BOX["h0_ft"], 0)))
        cases.append((f"S{sgn * 20:+d}%", make(0, 0, 0, sgn * BOX["S"])))
    rng = np.random.default_rng(seed)
    for i in range(n_random):
        u = rng.uniform(-1, 1, 4)
        dV, dg, dh, dS = u * np.array([BOX["V0"], BOX["gamma0_deg"], BOX["h0_ft"], BOX["S"]])
        cases.append((f"random{i:02d}(dV={dV:+.4f},dg={dg:+.3f}deg,dh={dh:+.0f}ft,dS={dS:+.3f})",
                      make(dV, dg, dh, dS)))
    return cases


def run(out: Path, seed: int) -> dict:
    rows = []
    for name, p in perturbed_cases(seed):
        t = time.perf_counter()
        try:
            r = solve_shooting(p, sample=False)
            row = dict(case=name, status=r.status, message=r.message, iterations=r.iterations, nfev=r.nfev,
                       wall_time_s=r.wall_time_s, t_f_s=r.t_f_s, weight_f_lb=r.weight_f_lb,
                       lambda_h=r.lam0[0], lambda_V=r.lam0[1], lambda_gamma=r.lam0[2],
                       continuation=any(q.get("start") == "continuation" for q in r.path),
                       path=";".join(f"s={q['s']:.4g}:{q['iterations']}{'' if q['converged'] else '(failed)'}"
                                     for q in r.path),
                       **r.residuals)
        except Exception as exc:  # noqa: BLE001 (the study records exceptions as failures: there must be none)
            row = dict(case=name, status=-1, message=f"EXCEPTION {type(exc).__name__}: {exc}",
                       wall_time_s=time.perf_counter() - t)
        rows.append(row)
        print(f"{name:60s} status {row['status']} it {row.get('iterations')} "
              f"{row['wall_time_s']:.2f} s t_f {row.get('t_f_s', math.nan):.4f} {row['message']}", flush=True)
    ok = [r for r in rows if r["status"] == 0]
    perturbed = rows[1:]
    summary = dict(
        n_cases=len(rows), n_perturbed=len(perturbed),
        perturbed_success=sum(r["status"] == 0 for r in perturbed),
        default_success=rows[0]["status"] == 0,
        exceptions=sum(r["status"] == -1 for r in rows),
        iterations_min=min((r["iterations"] for r in ok), default=None),
        iterations_median=float(np.median([r["iterations"] for r in ok])) if ok else None,
        iterations_max=max((r["iterations"] for r in ok), default=None),
        wall_time_median_s=float(np.median([r["wall_time_s"] for r in ok])) if ok else None,
        wall_time_max_s=max((r["wall_time_s"] for r in ok), default=None),
        used_continuation=sum(bool(r.get("continuation")) for r in rows),
        seed=seed, box=BOX,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    keys = sorted({k for r in rows for k in r}, key=lambda k: (k != "case", k))
    with open(out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    out.with_suffix(".json").write_text(json.dumps(dict(summary=summary, cases=rows), indent=1, default=float))
    print(json.dumps(summary, indent=1))
    return summary


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("results/shooting_convergence"))
    ap.add_argument("--seed", type=int, default=4)
    a = ap.parse_args()
    run(a.out, a.seed)


if __name__ == "__main__":
    main()
