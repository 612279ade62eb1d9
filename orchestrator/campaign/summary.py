"""A campaign's summary.json and plots, from its store."""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from orchestrator.campaign.config import OPTIONAL_TOLERANCES, TOLERANCES, CampaignConfig, CampaignResult
from orchestrator.campaign.store import RunStore


def _stats(values: Sequence[float]) -> dict:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "mean": float(a.mean()), "std": float(a.std(ddof=1)) if a.size > 1 else 0.0,
            "min": float(a.min()), "p05": float(np.percentile(a, 5)), "median": float(np.median(a)),
            "p95": float(np.percentile(a, 95)), "max": float(a.max()),
            "max_abs": float(np.abs(a).max())}


def _terminal(outputs: Mapping, key: str) -> Optional[float]:
    te = outputs.get("terminal_error") or {}
    v = te.get(key)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def _checked(outputs: Mapping) -> list[str]:
    """Tolerance keys of a run: the 2-D three, and the optional ones its scenario reports."""
    te = outputs.get("terminal_error") or {}
    return [k for k in TOLERANCES if k not in OPTIONAL_TOLERANCES or k in te]


def summarize(store: RunStore, config: CampaignConfig, result: CampaignResult) -> dict:
    """The campaign summary (JSON-ready) from every stored run (all invocations)."""
    per: dict[str, Any] = {}
    for c in config.controllers:
        rows = list(store.rows(c))
        ok = [r for r in rows if r.status == "ok"]
        keys = [k for k in TOLERANCES if k not in OPTIONAL_TOLERANCES or any(k in _checked(r.outputs) for r in ok)]
        errs = {k: [_terminal(r.outputs, k) for r in ok] for k in keys}
        verdicts = {"met": 0, "missed": 0, "not_judged": 0}
        for r in ok:
            met = (r.outputs.get("verdict") or {}).get("met")
            verdicts["met" if met is True else "missed" if met is False else "not_judged"] += 1
        within = [all(v is not None and abs(v) <= TOLERANCES[k] for k, v in
                      ((k, _terminal(r.outputs, k)) for k in _checked(r.outputs))) for r in ok]
        per[c] = {
            "runs": len(rows), "ok": len(ok), "failed": len(rows) - len(ok),
            "failures": [{"run_id": r.run_id, "error": r.error.splitlines()[0] if r.error else ""}
                         for r in rows if r.status != "ok"][:20],
            "final_weight_lb": _stats([r.outputs.get("final_weight_lb") for r in ok]),
            "final_time_s": _stats([r.outputs.get("final_time_s") for r in ok]),
            "terminal_error": {k: _stats(v) for k, v in errs.items()},
            "within_tolerances": int(sum(within)),
            "verdicts": verdicts,
            "wall_time_s": _stats([r.wall_time_s for r in rows]),
            "run_cost": run_cost(rows),
        }
    return {
        "scenario": str(config.scenario), "seed": config.seed, "runs": config.runs,
        "controllers": list(config.controllers), "steps_per_stage": config.steps_per_stage,
        "dispersions": {"source": config.dispersions.source, "digest": config.dispersions.digest,
                        "parameters": [d.__dict__ | {"apply_to": list(d.apply_to), "low": repr(d.low),
                                                     "high": repr(d.high)}
                                       for d in config.dispersions.dispersions]},
        "tolerances": TOLERANCES,
        "status": result.status, "message": result.message,
        "this_invocation": {"submitted": result.submitted, "stored": result.stored,
                            "duplicates_ignored": result.duplicates, "failed": result.failed,
                            "workers": result.workers, "wall_time_s": result.wall_time_s,
                            "run_time_s": result.run_time_s,
                            "runs_per_minute": result.runs_per_minute
                            if math.isfinite(result.runs_per_minute) else None},
        "store": {"path": str(store.path), "rows": store.count()},
        "per_controller": per,
        "workers_memory": workers_memory(store.rows()),
        **({"common_prefix": common_prefix(config, result)} if config.common_prefix_to_s is not None else {}),
    }


def common_prefix(config: CampaignConfig, result: CampaignResult) -> dict:
    """Per controller: the saved prefix (folder, T requested and reached, rows, wall time), flown now or found."""
    from orchestrator.campaign.prefix import PrefixError, prefix_folder, read_manifest

    out: dict[str, Any] = {"requested_at_s": config.common_prefix_to_s}
    for c in config.controllers:
        folder = prefix_folder(config.out_dir, c)
        try:
            m = read_manifest(folder) or {}
        except PrefixError as exc:
            m = {"error": str(exc)}
        out[c] = {"folder": str(folder), "at_s": m.get("at_s"), "rows": m.get("rows"),
                  "wall_time_s": m.get("wall_time_s"), "created_at": m.get("created_at"),
                  "flown_by_this_invocation": result.prefix_flown.get(c, False), **({"error": m["error"]}
                                                                                  if "error" in m else {})}
    return out


def _timing(r) -> Mapping:
    t = r.outputs.get("campaign_timing") if isinstance(r.outputs, Mapping) else None
    return t if isinstance(t, Mapping) else {}


def run_cost(rows) -> dict:
    """Fixed cost against flight of a controller's runs (the master runner's ``campaign_timing``).

    ``fixed_s``: a run's wall time in its worker minus its flight loop (scenario load, FMU
    instantiation or reset, parameters, initialization with the controller's first solve, recorder
    set-up, summary); ``fixed_over_loop``: the median of the per-run ratio; ``first`` and ``reused``:
    the same split by whether the run got reset instances.
    """
    rows = [r for r in rows if r.status == "ok" and _timing(r)]
    if not rows:
        return {}
    fixed = [_timing(r).get("fixed_s") for r in rows]
    loop = [_timing(r).get("loop_s") for r in rows]
    ratio = [f / lp for f, lp in zip(fixed, loop) if isinstance(f, (int, float)) and isinstance(lp, (int, float))
             and lp > 0]
    reused = [r for r in rows if _timing(r).get("reused")]
    return {"fixed_s": _stats(fixed), "loop_s": _stats(loop),
            "fixed_over_loop": float(np.median(ratio)) if ratio else None,
            "runs_on_reused_instances": len(reused),
            "fixed_s_fresh_instances": _stats([_timing(r).get("fixed_s") for r in rows if not _timing(r).get("reused")]),
            "fixed_s_reused_instances": _stats([_timing(r).get("fixed_s") for r in reused])}


def workers_memory(rows) -> dict:
    """Peak resident set size of every worker process that ran a stored run, MiB (``worker`` pid: max)."""
    out: dict[str, float] = {}
    for r in rows:
        t = _timing(r)
        rss = t.get("peak_rss_mib")
        if isinstance(rss, (int, float)) and math.isfinite(rss):
            key = f"{r.worker or '?'} pid {t.get('pid', '?')}"
            out[key] = max(out.get(key, 0.0), float(rss))
    if not out:
        return {}
    return {"peak_rss_mib": out, "max_peak_rss_mib": max(out.values())}


def _write_json_atomic(path: Path, obj: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".part")
    tmp.write_text(json.dumps(obj, indent=2, allow_nan=False, default=str) + "\n")
    os.replace(tmp, path)


def import_pyplot():
    """matplotlib's pyplot on the Agg backend (no display); the campaign imports it on a helper thread
    while the runs fly, so that the plots at the end do not wait for the import."""
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def _plain_ticks(axis) -> None:
    """Tick labels as plain numbers (``0.001``, ``-10``): the symlog axis' default, mathtext powers of
    ten, costs most of the plot's drawing time."""
    from matplotlib.ticker import FuncFormatter

    axis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))


def plot_campaign(store: RunStore, controllers: Sequence[str], out_dir: Path) -> list[Path]:
    """Write ``final_weight.png`` and ``terminal_errors.png``; return their paths.

    Fixed margins instead of ``tight_layout`` and plain tick labels: the plots are made while the
    user waits at the end of a campaign, in a fraction of the time these cost.
    """
    plt = import_pyplot()

    data = {c: [r for r in store.rows(c) if r.status == "ok"] for c in controllers}
    paths = []
    fig, ax = plt.subplots(figsize=(7, 4))
    for c in controllers:
        w = [r.outputs.get("final_weight_lb") for r in data[c]]
        w = [v for v in w if isinstance(v, (int, float)) and math.isfinite(v)]
        if w:
            ax.hist(w, bins=min(20, max(5, len(w) // 3)), alpha=0.5, label=f"{c} (n={len(w)})")
    ax.set_xlabel("final weight, lb")
    ax.set_ylabel("runs")
    ax.set_title("Final weight at engine cut-off, dispersed runs")
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.13, top=0.91)
    p = Path(out_dir) / "final_weight.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)

    labels = {"h_ft": "h error, ft", "V_ft_s": "V error, ft/s", "gamma_deg": "gamma error, deg"}
    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    for ax, (k, label) in zip(axes, labels.items()):
        series = [[v for v in (_terminal(r.outputs, k) for r in data[c]) if v is not None]
                  for c in controllers]
        for i, s in enumerate(series):
            x = np.full(len(s), i) + np.linspace(-0.15, 0.15, len(s)) if s else []
            ax.plot(x, s, "o", ms=3, alpha=0.6)
        ax.axhspan(-TOLERANCES[k], TOLERANCES[k], color="g", alpha=0.15, label="tolerance")
        ax.set_xticks(range(len(controllers)))
        ax.set_xticklabels(controllers, rotation=20)
        ax.set_yscale("symlog", linthresh=TOLERANCES[k])
        _plain_ticks(ax.yaxis)
        ax.set_title(label)
    axes[0].legend()
    fig.suptitle("Terminal errors at cut-off, per controller (same draws)")
    fig.subplots_adjust(left=0.07, right=0.99, bottom=0.17, top=0.86, wspace=0.3)
    p = Path(out_dir) / "terminal_errors.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    return paths
