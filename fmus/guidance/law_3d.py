"""The 3-D guidance law (Appendix A): Earth-relative state in, (alpha, bank) out. :class:`GuidanceLaw3D`.

Each :meth:`GuidanceLaw3D.update`

1. maps the plant's Earth-relative state (h, lat, lon, V, gamma, chi) to the
   inertial frame (:func:`fmus.guidance.frames_3d.inertial_state`; Earth rate
   ``omega_rad_s``) and into the target-plane frame of the current node
   (:func:`fmus.guidance.frames_3d.plane_state`);
2. solves the 3-D zeroth-order BVP (:func:`fmus.guidance.bvp_3d.solve_3d`),
   warm-started from the last solution, and moves the frame's node by the
   solution's -s / sin(i) (free node, so the frame follows the best plane);
3. commands the zeroth-order thrust direction -lambda/|lambda| (A.13)-(A.14)
   as (alpha, bank) about the Earth-relative velocity (the plant's controls).

Status codes as :data:`fmus.guidance.law.STATUS_CODES` (converged, fallback,
failed, frozen); end game as the 2-D law (hold the last solution when the
predicted time-to-go is below ``freeze_time_to_go_s``).

The first node: the plane of inclination i through the current position, on
the branch (ascending or descending) of the current inertial velocity. With
i = 0 the plane is the equator and the node is not a variable; with i = 0,
omega = 0 and a state on the equator heading east this is the 2-D law of
chapter 4 (tests/test_law_3d.py).

No module-level mutable state.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Optional

import numpy as np

from fmus.guidance.bvp_3d import BVP3DResult, BVP3DState, Targets3D, Tolerances3D, solve_3d
from fmus.guidance.first_order_3d import Frame3D, average_pulses_3d, first_order_3d, minimize_hamiltonian_3d
from fmus.guidance.zeroth_order_3d import PulseSchedule3D
from fmus.guidance.frames_3d import alpha_bank_from_thrust, flat_to_inertial, inertial_state, plane_state
from fmus.guidance.law import DEFAULT_FREEZE_TIME_TO_GO_S, STATUS_CODES
from fmus.guidance.zeroth_order_3d import thrust_direction
from fmus.vehicle import model3d
from fmus.vehicle.model import VehicleData

__all__ = ["GuidanceLaw3D", "GuidanceOutput3D", "ORDERS_3D", "initial_node_rad"]

#: Orders of the 3-D law: zeroth (Appendix A), first (chapter 5 quadratures with rotation, sphericity and
#: aerodynamics as perturbations, full-Hamiltonian control), first_pulse (plus one aerodynamic pulse per
#: remaining stage, chapter 6).
ORDERS_3D = ("zeroth", "first", "first_pulse")

#: Gauss-Legendre nodes per interval for the pulse averages and per arc for the first-order quadrature
#: (the 2-D defaults, fmus.guidance.pulses / first_order).
PULSE_NODES = 48
FIRST_ORDER_NODES = 24

#: Below this sin(i) the plane is taken as the equator (node not a variable).
_EQUATORIAL = 1e-12
#: A current state farther than this (in Earth radii) from the frame's plane resets the law (new node,
#: cold start): 0.02 r_e = 1.15 deg, far beyond any plane offset of a flight (< 0.01 deg measured).
_FAR_FROM_PLANE = 0.02


def initial_node_rad(R_ft: np.ndarray, v_ft_s: np.ndarray, inclination_rad: float) -> float:
    """Node of the plane of inclination i through the position R, on the branch of v (inertial), rad.

    sin(lat) = sin(i) sin(u) (u: argument of latitude; u and pi - u are the
    ascending and descending passes), L - Omega = atan2(cos(i) sin(u), cos(u)).
    If |lat| > i (the plane cannot contain R) the plane through the nearest
    point (u = +-90 deg) is used.
    """
    R = np.asarray(R_ft, dtype=float)
    r = float(np.linalg.norm(R))
    lat = math.asin(R[2] / r)
    L = math.atan2(R[1], R[0])
    si = math.sin(inclination_rad)
    if si < _EQUATORIAL:
        return 0.0
    su = max(-1.0, min(1.0, math.sin(lat) / si))
    u = math.asin(su)
    if float(v_ft_s[2]) < 0.0:  # descending: northward speed < 0
        u = math.pi - u
    return L - math.atan2(math.cos(inclination_rad) * math.sin(u), math.cos(u))


@dataclass(frozen=True)
class GuidanceOutput3D:
    """One 3-D guidance update.

    Attributes
    ----------
    alpha_rad, bank_rad : float
        Commanded angle of attack and bank about the Earth-relative velocity, rad (never NaN).
    theta_p_rad, psi_rad : float
        Thrust pitch and yaw in the target-plane local frame (A.13)-(A.14), rad.
    t_f_pred_s, weight_f_pred_lb : float
        Predicted cut-off time (s) and weight (lb).
    node_rad : float
        Node of the target-plane frame after the update, rad (inertial).
    lambda_h, lambda_V, lambda_gamma : float
        Multipliers at the current state (s/ft, s^2/ft, s/rad; first orders: corrected), (A.41)-(A.42)
        with the inertial speed and flight-path angle of the target-plane frame.
    status : int
    status_name : str
    iterations : int
    message : str
    wall_time_s : float
    solution : BVP3DResult or None
    """

    alpha_rad: float
    bank_rad: float
    theta_p_rad: float
    psi_rad: float
    t_f_pred_s: float
    weight_f_pred_lb: float
    node_rad: float
    lambda_h: float
    lambda_V: float
    lambda_gamma: float
    status: int
    status_name: str
    iterations: int
    message: str
    wall_time_s: float
    solution: Optional[BVP3DResult] = field(default=None, repr=False)


class GuidanceLaw3D:
    """Closed-loop 3-D guidance to an orbit plane of given inclination (node free).

    Parameters
    ----------
    order : str
        ``"zeroth"`` (:data:`ORDERS_3D`).
    targets : Targets3D
        h_f, inertial V_f and gamma_f, inclination.
    data : VehicleData
    omega_rad_s : float
        Earth rate used to map the plant's Earth-relative state to inertial, rad/s.
    freeze_time_to_go_s : float
        End game, as :class:`fmus.guidance.law.GuidanceLaw`.
    """

    def __init__(self, order: str = "zeroth", targets: Targets3D = Targets3D(), data: VehicleData = VehicleData(),
                 omega_rad_s: float = model3d.EARTH_RATE_RAD_S,
                 freeze_time_to_go_s: float = DEFAULT_FREEZE_TIME_TO_GO_S, tol: Tolerances3D = Tolerances3D(),
                 max_iter: int = 30) -> None:
        if order not in ORDERS_3D:
            raise ValueError(f"order = {order!r} is not a 3-D guidance order; allowed: {ORDERS_3D}")
        f = float(freeze_time_to_go_s)
        if not (math.isfinite(f) and f >= 0.0):
            raise ValueError(f"freeze_time_to_go_s = {freeze_time_to_go_s!r} [s]: expected a finite number >= 0")
        i = float(targets.inclination_rad)
        if not (math.isfinite(i) and 0.0 <= i <= math.pi):
            raise ValueError(f"inclination = {targets.inclination_rad!r} rad: expected 0 <= i <= pi")
        w = float(omega_rad_s)
        if not math.isfinite(w):
            raise ValueError(f"omega_rad_s = {omega_rad_s!r} [rad/s]: expected a finite number")
        self.order = order
        self.targets = targets
        self.data = data
        self.omega_rad_s = w
        self.freeze_time_to_go_s = f
        self.tol = tol
        self.max_iter = int(max_iter)
        self._last: Optional[BVP3DResult] = None
        self._node: Optional[float] = None
        self._vacuum: Optional[BVP3DResult] = None
        self._first = None  # (solution id, FirstOrder3DResult, Frame3D)
        self._d_prev: Optional[np.ndarray] = None
        self.last_pulses: Optional[PulseSchedule3D] = None
        self.last_control_message = ""

    @property
    def last_solution(self) -> Optional[BVP3DResult]:
        return self._last

    @property
    def node_rad(self) -> Optional[float]:
        """Node of the current target-plane frame, rad (None before the first update)."""
        return self._node

    def retarget(self, targets: Targets3D) -> None:
        """New targets in flight (chapter 9): the next update re-solves warm from the last solution."""
        if targets.inclination_rad != self.targets.inclination_rad:
            self._node = None
        self.targets = targets

    def reset(self) -> None:
        self._last = None
        self._node = None
        self._vacuum = None
        self._first = None
        self._d_prev = None

    def update(self, t_s: float, h_ft: float, lat_rad: float, lon_rad: float, V_ft_s: float, gamma_rad: float,
               chi_rad: float, m_slug: float, stage: Optional[int] = None) -> GuidanceOutput3D:
        """The command at ``t_s`` for the Earth-relative state (ft, rad, ft/s, slug)."""
        wall0 = time.perf_counter()
        for name, v, unit in (("t_s", t_s, "s"), ("h_ft", h_ft, "ft"), ("lat_rad", lat_rad, "rad"),
                              ("lon_rad", lon_rad, "rad"), ("V_ft_s", V_ft_s, "ft/s"), ("gamma_rad", gamma_rad, "rad"),
                              ("chi_rad", chi_rad, "rad"), ("m_slug", m_slug, "slug")):
            if not math.isfinite(v):
                raise ValueError(f"{name} = {v!r} [{unit}]: expected a finite number")
        if not m_slug > 0.0:
            raise ValueError(f"m_slug = {m_slug!r} [slug]: expected > 0")
        if not V_ft_s > 0.0:
            raise ValueError(f"V_ft_s = {V_ft_s!r} [ft/s]: expected > 0")
        self._m_now = float(m_slug)
        R, vI, v_rel = inertial_state(t_s, h_ft, lat_rad, lon_rad, V_ft_s, gamma_rad, chi_rad, self.data,
                                      self.omega_rad_s)
        inc = self.targets.inclination_rad
        equatorial = math.sin(inc) < _EQUATORIAL
        if self._node is None:
            self._node = initial_node_rad(R, vI, inc)
        ps = plane_state(R, vI, inc, self._node, self.data)
        if not equatorial and abs(ps.y_ft) > _FAR_FROM_PLANE * self.data.r_e_ft:
            # the state is nowhere near the frame's plane (e.g. an FMU initialised with default inputs before
            # the plant's): start afresh from the plane through the current position
            self.reset()
            self._node = initial_node_rad(R, vI, inc)
            ps = plane_state(R, vI, inc, self._node, self.data)
        last = self._last
        if last is not None and self.freeze_time_to_go_s > 0.0 and last.t_f_s - t_s < self.freeze_time_to_go_s:
            return self._output(last, t_s, ps, R, v_rel, "frozen", 0,
                                f"frozen: predicted time-to-go {last.t_f_s - t_s:.6g} s < freeze_time_to_go_s "
                                f"= {self.freeze_time_to_go_s:.6g} s", wall0)
        st = BVP3DState(float(t_s), float(m_slug), ps.theta_rad, ps.y_ft, ps.h_ft, tuple(ps.vel_ft_s), stage,
                        node_free=not equatorial)
        frame = Frame3D(inc, self._node, ps.theta_rad, self.omega_rad_s)
        sol = self._solve(st, frame, last)
        if sol.converged:
            self._last = sol
            out = self._output(sol, t_s, ps, R, v_rel, "converged", sol.iterations, sol.message, wall0)
            if not equatorial:
                self._node = self._node - float(sol.z[6]) / math.sin(inc)  # Y_old = -r_e sin(i) dOmega cos(theta')
            return out
        if last is not None:
            return self._output(last, t_s, ps, R, v_rel, "fallback", sol.iterations,
                                f"fallback to the solution of t = {last.t0_s:.6g} s: {sol.message}", wall0)
        return GuidanceOutput3D(0.0, 0.0, math.nan, math.nan, math.nan, math.nan, self._node, math.nan, math.nan,
                                math.nan, STATUS_CODES["failed"],
                                "failed", sol.iterations, f"failed, no solution to fall back on (alpha = 0): "
                                f"{sol.message}", time.perf_counter() - wall0, None)

    def _solve(self, st: BVP3DState, frame: Frame3D, last: Optional[BVP3DResult]) -> BVP3DResult:
        if self.order == "zeroth":
            return solve_3d(st, self.targets, self.data, guess=last, tol=self.tol, max_iter=self.max_iter)
        vac = solve_3d(st, self.targets, self.data, guess=self._vacuum if self._vacuum is not None else last,
                       tol=self.tol, max_iter=self.max_iter)
        if not vac.converged:
            return vac
        self._vacuum = vac
        pulses = None
        sol = vac
        if self.order == "first_pulse":
            pulses = average_pulses_3d(vac, frame, self.data, PULSE_NODES)
            sol = solve_3d(st, self.targets, self.data, guess=[g for g in (last, vac) if g is not None],
                           pulses=pulses, tol=self.tol, max_iter=self.max_iter)
            if not sol.converged:
                return sol
        try:
            fo = first_order_3d(sol, frame, self.data, pulses, FIRST_ORDER_NODES)
        except (ValueError, np.linalg.LinAlgError) as exc:
            return replace(sol, status="failed", message=f"first-order correction: {exc}")
        if fo.status != "ok":
            return replace(sol, status="failed", message=f"first-order correction: {fo.message}")
        self._first = (id(sol), fo, frame)
        self.last_pulses = pulses
        return sol

    def _output(self, sol: BVP3DResult, t_s, ps, R, v_rel, status, iterations, message, wall0) -> GuidanceOutput3D:
        lam = sol.lam_vel(t_s)
        lam_out = lam
        if self.order == "zeroth" or self._first is None:
            d_flat = thrust_direction(lam)
            d_inertial = flat_to_inertial(d_flat, ps.basis)
            alpha, bank = alpha_bank_from_thrust(d_inertial, R, v_rel)
        else:
            sid, fo, frame = self._first
            lam_c = fo.lam_corrected_vel if (sid == id(sol) and sol.t0_s == t_s) else lam + fo.P1_vel
            frame_now = Frame3D(self.targets.inclination_rad, frame.node_rad, ps.theta_rad, self.omega_rad_s)
            x0 = np.array([0.0, ps.y_ft, ps.h_ft, *ps.vel_ft_s])
            d, alpha, bank, ok, msg = minimize_hamiltonian_3d(t_s, x0, lam_c, sol.state.m0_slug if sol.t0_s == t_s
                                                              else self._m_now, frame_now, self.data, self._d_prev)
            if not ok:
                d = thrust_direction(lam_c)
                d_inertial = flat_to_inertial(d, ps.basis)
                alpha, bank = alpha_bank_from_thrust(d_inertial, R, v_rel)
                msg = f"Hamiltonian minimisation: {msg}; vacuum law of the corrected multipliers used"
            self._d_prev = d
            self.last_control_message = msg
            lam_out = lam_c
        theta_p = math.atan2(float(lam[2]), math.hypot(float(lam[0]), float(lam[1])))  # Eq. (A.14)
        psi = math.atan2(-float(lam[1]), -float(lam[0]))  # Eq. (A.13)
        u, v, w = (float(c) for c in ps.vel_ft_s)
        V = math.sqrt(u * u + v * v + w * w)
        sg, cg = -w / V, math.hypot(u, v) / V
        cx, sx = (u / math.hypot(u, v), v / math.hypot(u, v)) if math.hypot(u, v) > 0 else (1.0, 0.0)
        lV = float(lam_out[0] * cg * cx + lam_out[1] * cg * sx - lam_out[2] * sg)  # Eq. (A.41)
        lg = float(-V * (lam_out[0] * sg * cx + lam_out[1] * sg * sx + lam_out[2] * cg))  # Eq. (A.42)
        return GuidanceOutput3D(alpha, bank, theta_p, psi, sol.t_f_s, sol.weight_f_lb, float(self._node),
                                float(sol.z[1]), lV, lg, STATUS_CODES[status], status, iterations, message, time.perf_counter() - wall0, sol)
