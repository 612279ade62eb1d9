"""The pulse schedule: constant aerodynamic forces per time interval (chapter 6). :class:`PulseSchedule`.

One type for one concept, used by the closed-form arcs (:mod:`fmus.guidance.zeroth_order`),
the boundary-value problem (:mod:`fmus.guidance.bvp`), the averaging (:mod:`fmus.guidance.pulses`),
the first-order quadratures and the chapter 8 cross-check. It depends on nothing but numpy,
so every one of those modules can import it without an import cycle.

Local-horizon forces (A_x along X downrange, A_z along Z down, Eq. 6.5) enter the
closed-form arcs (6.10)-(6.11); body-axes forces (A_A axial, A_N normal, Eq. 6.14)
enter through the effective thrust of :func:`fmus.guidance.pulses.body_arcs`.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["FRAMES", "PulseSchedule"]

#: Pulse frames: local horizon (A_x east, A_z down) or body axes (A_A axial, A_N normal).
FRAMES = ("local", "body")


@dataclass(frozen=True, init=False)
class PulseSchedule:
    """Constant aerodynamic forces per time interval.

    ``PulseSchedule(frame, t_edges_s, A1_lbf, A2_lbf)``; the zeroth-order form
    ``PulseSchedule(boundaries_s, ax_lbf, az_lbf)`` (local horizon, the first and
    last interval unbounded; the signature of the former
    ``fmus.guidance.zeroth_order.PulseSchedule``) is accepted too and is the same as
    :meth:`local`.

    Attributes
    ----------
    frame : str
        ``"local"`` (A_x, A_z of Eq. 6.5) or ``"body"`` (A_A, A_N of Eq. 6.14).
    t_edges_s : tuple of float
        Interval edges, s from lift-off, increasing; interval i is
        [t_edges_s[i], t_edges_s[i+1]). Times before the first edge use the first
        interval, times after the last the last interval. The outer edges may be
        -inf and +inf.
    A1_lbf : tuple of float
        A_x (local) or A_A (body) per interval, lbf.
    A2_lbf : tuple of float
        A_z (local) or A_N (body) per interval, lbf.
    """

    frame: str
    t_edges_s: tuple[float, ...]
    A1_lbf: tuple[float, ...]
    A2_lbf: tuple[float, ...]

    def __init__(self, frame: Any = (), t_edges_s: Any = (0.0,), A1_lbf: Any = (0.0,),
                 A2_lbf: Any = None) -> None:
        if not isinstance(frame, str):  # the zeroth-order form (boundaries_s, ax_lbf, az_lbf)
            if A2_lbf is not None:
                raise ValueError("PulseSchedule(boundaries_s, ax_lbf, az_lbf): got a fourth argument")
            b = tuple(float(x) for x in frame)
            n = len(b) + 1
            if len(t_edges_s) != n or len(A1_lbf) != n:
                raise ValueError(f"PulseSchedule: {len(b)} boundaries need {n} values of ax_lbf and az_lbf, "
                                 f"got {len(t_edges_s)} and {len(A1_lbf)}")
            if not all(math.isfinite(x) for x in b):
                raise ValueError(f"PulseSchedule: boundaries_s = {b!r} must be finite and increasing")
            frame, t_edges_s, A1_lbf, A2_lbf = "local", (-math.inf, *b, math.inf), t_edges_s, A1_lbf
        elif A2_lbf is None:
            raise ValueError("PulseSchedule(frame, t_edges_s, A1_lbf, A2_lbf): A2_lbf missing")
        object.__setattr__(self, "frame", frame)
        object.__setattr__(self, "t_edges_s", tuple(float(x) for x in t_edges_s))
        object.__setattr__(self, "A1_lbf", tuple(float(x) for x in A1_lbf))
        object.__setattr__(self, "A2_lbf", tuple(float(x) for x in A2_lbf))
        self._validate()

    def _validate(self) -> None:
        if self.frame not in FRAMES:
            raise ValueError(f"frame = {self.frame!r}: expected one of {FRAMES}")
        e = self.t_edges_s
        n = len(e) - 1
        if n < 1 or len(self.A1_lbf) != n or len(self.A2_lbf) != n:
            raise ValueError(f"PulseSchedule: {len(e)} edges need {n} values of A1 and A2 (boundaries), "
                             f"got {len(self.A1_lbf)} and {len(self.A2_lbf)}")
        inner_ok = all(math.isfinite(x) for x in e[1:-1]) and not math.isnan(e[0]) and not math.isnan(e[-1])
        if not inner_ok or e[0] == math.inf or e[-1] == -math.inf or any(b <= a for a, b in zip(e[:-1], e[1:])):
            raise ValueError(f"t_edges_s = {e!r} [s]: expected finite, increasing (outer edges may be -inf/+inf)")
        if not (all(math.isfinite(x) for x in self.A1_lbf) and all(math.isfinite(x) for x in self.A2_lbf)):
            raise ValueError(f"pulse forces A1 = {self.A1_lbf!r}, A2 = {self.A2_lbf!r} [lbf]: not finite")

    # -- constructors
    @classmethod
    def local(cls, boundaries_s=(), ax_lbf=(0.0,), az_lbf=(0.0,)) -> "PulseSchedule":
        """Local-horizon forces on (-inf, b0), [b0, b1), ..., [b_last, inf): ``ax_lbf[i]``, ``az_lbf[i]``."""
        return cls(tuple(boundaries_s), tuple(ax_lbf), tuple(az_lbf))

    @classmethod
    def zero(cls, t0_s: float, t_f_s: float, frame: str = "local") -> "PulseSchedule":
        """No pulses (the vacuum zeroth-order problem) on [t0, t_f]."""
        return cls(frame, (float(t0_s), float(t_f_s)), (0.0,), (0.0,))

    @classmethod
    def one_per_stage(cls, ax1_lbf: float, az1_lbf: float, ax2_lbf: float, az2_lbf: float,
                      data) -> "PulseSchedule":
        """One local-horizon pulse per stage (the report's best choice, section 6.2), switching at staging."""
        return cls.local((float(data.t_stage_s),), (float(ax1_lbf), float(ax2_lbf)),
                         (float(az1_lbf), float(az2_lbf)))

    # -- lookups
    @property
    def n_intervals(self) -> int:
        """Number of pulse intervals."""
        return len(self.t_edges_s) - 1

    @property
    def boundaries_s(self) -> tuple[float, ...]:
        """Interior edges (where the forces switch), s."""
        return self.t_edges_s[1:-1]

    @property
    def ax_lbf(self) -> tuple[float, ...]:
        """A_x per interval, lbf (local frame)."""
        self._need_local("ax_lbf")
        return self.A1_lbf

    @property
    def az_lbf(self) -> tuple[float, ...]:
        """A_z per interval, lbf (local frame)."""
        self._need_local("az_lbf")
        return self.A2_lbf

    def _need_local(self, what: str) -> None:
        if self.frame != "local":
            raise ValueError(f"PulseSchedule.{what}: frame {self.frame!r}; the closed-form arcs take "
                             "local-horizon A_x, A_z only")

    def index(self, t_s) -> np.ndarray:
        """Interval index of each time (clipped to the first and last interval)."""
        t = np.real(np.asarray(t_s))
        i = np.searchsorted(np.asarray(self.t_edges_s), t, side="right") - 1
        return np.clip(i, 0, self.n_intervals - 1)

    def interval_at(self, t_s: float) -> int:
        """:meth:`index` of one time (a float), without numpy."""
        i = bisect.bisect_right(self.t_edges_s, float(t_s)) - 1
        return min(max(i, 0), self.n_intervals - 1)

    def values(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """(A1, A2) in lbf at each time."""
        i = self.index(t_s)
        return np.asarray(self.A1_lbf)[i], np.asarray(self.A2_lbf)[i]

    def forces_lbf(self, t_s) -> tuple[np.ndarray, np.ndarray]:
        """(A_x, A_z) at times ``t_s``, lbf (local frame)."""
        self._need_local("forces_lbf")
        return self.values(t_s)

    def kwargs(self, t_s) -> dict[str, np.ndarray]:
        """Keyword arguments for :mod:`fmus.guidance.perturbation` at each time."""
        a1, a2 = self.values(t_s)
        if self.frame == "local":
            return {"A_x_lbf": a1, "A_z_lbf": a2}
        return {"A_A_lbf": a1, "A_N_lbf": a2}

    def breakpoints(self, t_start_s: float, t_end_s: float) -> list[float]:
        """Interior edges strictly inside (t_start, t_end), s."""
        return [t for t in self.t_edges_s if t_start_s < t < t_end_s]
