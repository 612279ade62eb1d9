"""The report's figures 7.4-7.11 and 8.2-8.6 as PNG files, every method overlaid.

Plotting uses matplotlib's object API with the Agg canvas directly
(:class:`matplotlib.figure.Figure` + ``FigureCanvasAgg``), so no pyplot state
and no display are involved.

Inputs are plain arrays: a *trace* maps a quantity key of :data:`QUANTITIES`
to ``(t_s, values)`` (time from lift-off in s, values in the quantity's unit).
The caller (``orchestrator.comparison``) extracts traces from the recorded runs.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Mapping, Optional, Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: Quantity key -> axis label with unit.
QUANTITIES: Mapping[str, str] = MappingProxyType({
    "alpha_deg": "angle of attack alpha [deg]",
    "theta_p_deg": "thrust pitch angle theta_p [deg]",
    "h_ft": "altitude h [ft]",
    "V_ft_s": "velocity V [ft/s]",
    "gamma_deg": "flight-path angle gamma [deg]",
    "q_lbf_ft2": "dynamic pressure q [lbf/ft^2]",
    "lambda_V": "lambda_V [s^2/ft] (H(t_f) = -1)",
    "lambda_gamma": "lambda_gamma [s/rad] (H(t_f) = -1)",
    "P_V": "P_V [slug s/ft]",
    "P_gamma": "P_gamma [slug/rad]",
})

#: Closed-loop figures of chapter 7: (number, quantity, title).
CHAPTER_7_FIGURES: tuple[tuple[str, str, str], ...] = (
    ("7.4", "alpha_deg", "Angle of attack vs. time"),
    ("7.5", "theta_p_deg", "Thrust pitch angle vs. time"),
    ("7.6", "h_ft", "Altitude vs. time"),
    ("7.7", "V_ft_s", "Velocity vs. time"),
    ("7.8", "gamma_deg", "Flight-path angle vs. time"),
    ("7.9", "q_lbf_ft2", "Dynamic pressure vs. time"),
    ("7.10", "lambda_V", "Velocity Lagrange multiplier vs. time"),
    ("7.11", "lambda_gamma", "Flight-path-angle Lagrange multiplier vs. time"),
)

#: Closed-loop figures of chapter 8: (number, quantity, title).
CHAPTER_8_CLOSED_LOOP_FIGURES: tuple[tuple[str, str, str], ...] = (
    ("8.4", "lambda_gamma", "Closed-loop flight-path-angle multiplier"),
    ("8.5", "lambda_V", "Closed-loop velocity multiplier"),
    ("8.6", "alpha_deg", "Closed-loop angle of attack"),
)

_STYLES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))

Trace = Mapping[str, tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class FigureFile:
    """A written figure: report number, file, title, and the curves it holds."""

    number: str
    path: Path
    title: str
    curves: tuple[str, ...]


def plot_panels(path: Path, title: str, panels: Sequence[tuple[str, Sequence[tuple[str, np.ndarray, np.ndarray]]]],
                xlabel: str = "time from lift-off t [s]", dpi: int = 90) -> Path:
    """Plot one or more stacked panels of overlaid curves into a PNG.

    Parameters
    ----------
    path : Path
        PNG file to write (folders created).
    title : str
        Figure title.
    panels : sequence of (ylabel, curves)
        ``curves`` is a sequence of ``(label, x, y)`` (a single point is drawn
        as a marker); empty panels get a "no data" note instead of curves.
    xlabel : str
        Label of the shared x axis (with unit).
    dpi : int
        Resolution.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(7.0, 2.0 + 2.6 * len(panels)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (ylabel, curves) in zip(axes, panels):
        for k, (label, x, y) in enumerate(curves):
            x, y = np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(y, float))
            if x.size == 1:  # a value known at one time only: a marker
                ax.plot(x, y, marker="os^v"[k % 4], linestyle="none", markersize=7, label=label)
            else:
                ax.plot(x, y, linestyle=_STYLES[k % len(_STYLES)], linewidth=1.3, label=label)
        if curves:
            _robust_limits(ax, [np.atleast_1d(np.asarray(c[2], float)) for c in curves])
            ax.legend(fontsize=8, loc="best")
        else:
            ax.text(0.5, 0.5, "no data", transform=ax.transAxes, ha="center", va="center")
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel(xlabel)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return path


def _robust_limits(ax, ys: Sequence[np.ndarray], clip_ratio: float = 3.0) -> None:
    """Clip the y axis to the 0.5-99.5th percentile band (+15 %) when a few points (e.g. the end-game
    command of the last step) stretch the full range more than ``clip_ratio`` times; say so on the axes."""
    vals = np.concatenate([y[np.isfinite(y)] for y in ys]) if ys else np.zeros(0)
    if vals.size < 20:
        return
    lo, hi = np.percentile(vals, [0.5, 99.5])
    full_lo, full_hi = float(vals.min()), float(vals.max())
    band = hi - lo
    if band <= 0 or (full_hi - full_lo) <= clip_ratio * band:
        return
    ax.set_ylim(lo - 0.15 * band, hi + 0.15 * band)
    ax.text(0.99, 0.01, f"axis clipped; full range [{full_lo:.4g}, {full_hi:.4g}]", transform=ax.transAxes,
            ha="right", va="bottom", fontsize=7, color="0.35")


def _curves(traces: Mapping[str, Trace], quantity: str, labels: Mapping[str, str]):
    out = []
    for method, trace in traces.items():
        if quantity in trace:
            t, y = trace[quantity]
            if np.size(t) and np.any(np.isfinite(y)):
                out.append((labels.get(method, method), t, y))
    return out


def closed_loop_figures(traces: Mapping[str, Trace], out_dir: Path, labels: Mapping[str, str],
                        specs: Sequence[tuple[str, str, str]] = CHAPTER_7_FIGURES,
                        prefix: str = "fig_") -> list[FigureFile]:
    """One PNG per spec ``(number, quantity, title)``: that quantity of every method against time.

    Parameters
    ----------
    traces : mapping method -> trace
        The recorded quantities of each run.
    out_dir : Path
        Destination folder.
    labels : mapping method -> str
        Legend labels.
    specs : sequence of (number, quantity, title)
        Defaults to Figs. 7.4-7.11.

    Returns
    -------
    list of FigureFile
    """
    files = []
    for number, quantity, title in specs:
        curves = _curves(traces, quantity, labels)
        p = plot_panels(Path(out_dir) / f"{prefix}{number.replace('.', '_')}_{quantity}.png",
                        f"Fig. {number}: {title}", [(QUANTITIES[quantity], curves)])
        files.append(FigureFile(number, p, title, tuple(c[0] for c in curves)))
    return files


def multiplier_profile_figure(number: str, title: str, profiles: Mapping[str, Trace], out_dir: Path,
                              labels: Mapping[str, str], point_values: Optional[Mapping[str, Mapping[str, float]]] = None,
                              t0_s: Optional[float] = None) -> FigureFile:
    """Open-loop multiplier figure (Figs. 8.2, 8.3): P_V and P_gamma panels against time.

    Parameters
    ----------
    profiles : mapping method -> trace with keys ``P_V`` and ``P_gamma``
        Open-loop profiles along each method's path.
    point_values : mapping method -> {"P_V": x, "P_gamma": y}, optional
        Methods known only at the initial time ``t0_s`` (the chapter 5 HJB
        multipliers): drawn as markers.
    """
    panels = []
    names = []
    for q in ("P_V", "P_gamma"):
        curves = _curves(profiles, q, labels)
        for method, vals in (point_values or {}).items():
            if t0_s is not None and q in vals and np.isfinite(vals[q]):
                curves.append((f"{labels.get(method, method)} at t0", np.array([t0_s]), np.array([vals[q]])))
        names += [c[0] for c in curves]
        panels.append((QUANTITIES[q], curves))
    path = Path(out_dir) / f"fig_{number.replace('.', '_')}_open_loop_multipliers.png"
    plot_panels(path, f"Fig. {number}: {title}", panels)
    return FigureFile(number, path, title, tuple(dict.fromkeys(names)))
