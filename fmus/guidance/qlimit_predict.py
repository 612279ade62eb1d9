"""The real dynamic pressure ahead, predicted on the full equations of motion (q-limit guidance, Appendix C).

The split zeroth-order path (:mod:`fmus.guidance.qlimit`) predicts q with the real
atmosphere at the *zeroth-order* (h, V); that path flies lower and faster than the
vehicle (no drag, flat Earth; with pulses, mean forces only), so its q runs high and the
guidance keeps the real q below the limit (738 instead of 750 lbf/ft^2 for first_pulse).
:func:`full_dynamics_peak_q` flies the path's thrust-pitch program theta_p(t) (Eq. 4.25
from the path's multipliers) on the full model of :mod:`fmus.vehicle.model` (RK4 in plain
floats) from the current state, and returns the largest q on it: a prediction of what the
vehicle will really see if it follows this solution. The guidance uses the difference to the
limit to correct the limit it imposes on the zeroth-order path (a fixed point across updates,
:class:`fmus.guidance.qlimit_law.QLimitStrategy`).

Units: ft, s, slug, rad, lbf/ft^2.
"""
from __future__ import annotations

import math

from fmus.guidance.zeroth_order import pitch_angle_rad
from fmus.vehicle import model
from fmus.vehicle.model import VehicleData

__all__ = ["full_dynamics_peak_q", "LinearMultipliers"]


class LinearMultipliers:
    """The zeroth-order multipliers of an unconstrained solution: lambda_h, lambda_u constant,
    lambda_w = C_w + lambda_h (t - t0) (Eqs. 4.18-4.20), with ``multipliers_at`` like a split solution."""

    def __init__(self, lambda_h: float, c_u: float, c_w: float, t0_s: float) -> None:
        self.lambda_h, self.c_u, self.c_w, self.t0_s = float(lambda_h), float(c_u), float(c_w), float(t0_s)

    def multipliers_at(self, t_s: float) -> tuple[float, float, float]:
        return self.lambda_h, self.c_u, self.c_w + self.lambda_h * (t_s - self.t0_s)


def full_dynamics_peak_q(solution, t0_s: float, h_ft: float, V_ft_s: float, gamma_rad: float, m_slug: float,
                         t_end_s: float, data: VehicleData, dt_s: float = 0.25,
                         alpha_offset_rad: float = 0.0) -> tuple[float, float]:
    """(largest q lbf/ft^2, its time s) flying ``solution``'s pitch program on the full model.

    Parameters
    ----------
    solution
        Anything with ``multipliers_at(t) -> (lambda_h, lambda_u, lambda_w)`` (a split or
        unconstrained zeroth-order solution).
    t0_s, h_ft, V_ft_s, gamma_rad, m_slug : float
        The current state (s, ft, ft/s, rad, slug).
    t_end_s : float
        Fly to this time, s (clipped to staging: the engines and the mass flow are stage 1's
        before it, stage 2's after, as in :func:`fmus.vehicle.model.equations_of_motion`).
    data : VehicleData
    dt_s : float
        RK4 step, s (the peak is refined by a parabola through the three best points).
    alpha_offset_rad : float
        Added to alpha = theta_p(t) - gamma (e.g. the first-order correction seen now).
    """
    n_eng = data.engines_stage1 if t0_s < data.t_stage_s else data.engines_stage2
    if t0_s < data.t_stage_s:
        t_end_s = min(t_end_s, data.t_stage_s)
    if not t_end_s > t0_s:
        return float(model.dynamic_pressure_lbf_ft2(h_ft, V_ft_s, data)), t0_s
    n = max(1, int(math.ceil((t_end_s - t0_s) / dt_s)))
    dt = (t_end_s - t0_s) / n

    def rates(t, h, V, g, m):
        _, lu, lw = solution.multipliers_at(t)
        a = float(pitch_angle_rad(lu, lw)) - g + alpha_offset_rad
        hd, Vd, gd, _, md = model.equations_of_motion(h, V, g, m, a, n_eng, data)
        return hd, Vd, gd, md

    t, h, V, g, m = t0_s, h_ft, V_ft_s, gamma_rad, m_slug
    qs = [float(model.dynamic_pressure_lbf_ft2(h, V, data))]
    for _ in range(n):
        k1 = rates(t, h, V, g, m)
        k2 = rates(t + dt / 2, h + dt / 2 * k1[0], V + dt / 2 * k1[1], g + dt / 2 * k1[2], m + dt / 2 * k1[3])
        k3 = rates(t + dt / 2, h + dt / 2 * k2[0], V + dt / 2 * k2[1], g + dt / 2 * k2[2], m + dt / 2 * k2[3])
        k4 = rates(t + dt, h + dt * k3[0], V + dt * k3[1], g + dt * k3[2], m + dt * k3[3])
        h += dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        V += dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        g += dt / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
        m += dt / 6 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        t += dt
        qs.append(float(model.dynamic_pressure_lbf_ft2(h, V, data)))
    k = max(range(len(qs)), key=qs.__getitem__)
    if 0 < k < len(qs) - 1:  # parabola through the three best points
        a, b, c = qs[k - 1], qs[k], qs[k + 1]
        den = a - 2 * b + c
        if den < 0.0:
            s = 0.5 * (a - c) / den
            return b - 0.25 * (a - c) * s, t0_s + (k + s) * dt
    return qs[k], t0_s + k * dt
