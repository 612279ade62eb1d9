"""Per-arc cubic-spline interpolants of a sampled optimal solution (2-D and 3-D shooting results).

A solution of the shooting methods is sampled on each burn arc separately
(the staging instant appears on both arcs, where alpha, the mass and the
thrust jump). :class:`ArcSplines` fits one ``scipy.interpolate.CubicSpline``
per arc to the sampled columns (states, costates, controls) and evaluates or
integrates any column, holding the end values outside [t0, t_f].
No module-level mutable state.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline


class ArcSplines:
    """Cubic splines of sampled columns, one per arc (stage).

    Parameters
    ----------
    t_s : ndarray, shape (n,)
        Sample times, s (ascending within each arc).
    stage : ndarray of int, shape (n,)
        The arc (stage) of every sample.
    columns : ndarray, shape (n, m)
        The sampled quantities, one column each (units of the caller).
    """

    def __init__(self, t_s: np.ndarray, stage: np.ndarray, columns: np.ndarray) -> None:
        self.arcs: dict[int, tuple[float, float, CubicSpline]] = {}
        for st in np.unique(stage):
            k = stage == st
            t = t_s[k]
            self.arcs[int(st)] = (float(t[0]), float(t[-1]), CubicSpline(t, columns[k], axis=0))
        self.keys = sorted(self.arcs)
        self.t0_s = self.arcs[self.keys[0]][0]
        self.t_f_s = self.arcs[self.keys[-1]][1]

    def eval(self, t_s, col):
        """Column(s) ``col`` (an index or a slice) at ``t_s``: the arc whose end is after t, clamped to [t0, t_f]."""
        arcs, keys = self.arcs, self.keys
        t = np.atleast_1d(np.asarray(t_s, float))
        out = []
        for ti in t:
            ti = min(max(float(ti), self.t0_s), self.t_f_s)
            arc = next((arcs[k] for k in keys if ti < arcs[k][1]), arcs[keys[-1]])
            out.append(arc[2](ti)[col])
        out = np.array(out)
        return out if np.ndim(t_s) else out[0]

    def integral(self, t_a: float, t_b: float, col: int) -> float:
        """Exact integral of column ``col`` over [t_a, t_b] (t_a <= t_b), arcs separately, end values held outside."""
        arcs, keys = self.arcs, self.keys
        t0, tf = self.t0_s, self.t_f_s
        total = 0.0
        if t_a < t0:
            total += (min(t_b, t0) - t_a) * float(arcs[keys[0]][2](t0)[col])
        if t_b > tf:
            total += (t_b - max(t_a, tf)) * float(arcs[keys[-1]][2](tf)[col])
        for k in keys:
            lo, hi, sp = arcs[k]
            a, b = max(t_a, lo), min(t_b, hi)
            if b > a:
                total += float(sp.integrate(a, b)[col])
        return total
