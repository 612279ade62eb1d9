"""First-order HJB correction in 3-D: rotation, sphericity and aerodynamics as perturbations (chapters 5, 9).

As chapter 5 (Eqs. 2.26, 2.39, 5.2, sign of ERRATA 17): along the 3-D
zeroth-order path (:mod:`fmus.guidance.bvp_3d`),

    eps P1 = int_t0^tf lambda0^T (f_full - f_zeroth) dt,
    eps P1x = int dF/dx dt + F(t_f) dt_f/dx,  x = (u0, v0, w0),

in the flat target-plane coordinates x = (X, Y, h, u, v, w). ``f_zeroth`` is
(A.4)-(A.9) (vacuum thrust, g_s, plus pulse forces if the zeroth-order problem
carries them). ``f_full`` is *computed*, never re-typed: the flat state is
mapped to the plant's Earth-relative state (h, lat, lon, V, gamma, chi), the
zeroth-order thrust direction to (alpha, bank), the rates come from
:func:`fmus.vehicle.model3d.equations_of_motion_3d` (rotating Earth, inverse-
square gravity, atmosphere, back pressure) and are mapped back: the inertial
acceleration by a complex-step directional derivative of
:func:`fmus.vehicle.model3d.to_inertial_cartesian` along the flow, then the
exact time derivative of the frame map (module :func:`flat_rates`). So every
neglected effect (Earth rotation through the relative wind and the rotating
atmosphere, curvature, gravity, lift, drag, back pressure) is in R1.

Partials: the path's by central differences of the closed form, the
integrand's by central differences (both ~1e-8 relative, far below the size of
the correction), the boundary-value constants' by the implicit function theorem
on the complex-step Jacobian of :func:`fmus.guidance.bvp_3d.residual_3d`.
The control then minimises the full Hamiltonian with the corrected velocity
multipliers over the thrust direction (chapter 7), returned as (alpha, bank).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from fmus.guidance.bvp_3d import BVP3DResult, _equations, _final_complex
from fmus.guidance.frames_3d import plane_basis
from fmus.guidance.perturbation import engines_at
from fmus.guidance.pulses import arc_nodes
from fmus.guidance.zeroth_order_3d import PulseSchedule3D, ZerothOrderPath3D, thrust_direction
from fmus.vehicle import model3d
from fmus.vehicle.model import VehicleData

__all__ = ["Frame3D", "flat_geometry", "earth_state", "flat_rates", "integrand_3d", "FirstOrder3DResult",
           "first_order_3d", "minimize_hamiltonian_3d", "aero_force_flat", "average_pulses_3d"]

_CS = 1e-20


@dataclass(frozen=True)
class Frame3D:
    """The target-plane frame of a solve: inclination, node (rad), theta' at X = 0 (rad), Earth rate (rad/s)."""

    inclination_rad: float
    node_rad: float
    theta0_rad: float
    omega_rad_s: float


def flat_geometry(x: np.ndarray, frame: Frame3D, data: VehicleData):
    """Inertial R (N, 3), v_I (N, 3) and the local basis E', N', U (each (N, 3)) of flat states x (N, 6)."""
    p1, p2, n = plane_basis(frame.inclination_rad, frame.node_rad)
    th = frame.theta0_rad + x[:, 0] / data.r_e_ft
    ph = x[:, 1] / data.r_e_ft
    r = data.r_e_ft + x[:, 2]
    ct, st, cp, sp = np.cos(th)[:, None], np.sin(th)[:, None], np.cos(ph)[:, None], np.sin(ph)[:, None]
    radial = ct * p1 + st * p2
    U = cp * radial + sp * n
    E = -st * p1 + ct * p2
    N = -sp * radial + cp * n
    R = r[:, None] * U
    v = x[:, 3:4] * E + x[:, 4:5] * N - x[:, 5:6] * U
    return R, v, E, N, U


def earth_state(t_s: np.ndarray, R: np.ndarray, v: np.ndarray, data: VehicleData, omega: float):
    """Earth-relative (h, lat, lon, V, gamma, chi) and v_rel (N, 3) of inertial states (conventions of
    :func:`fmus.vehicle.model3d.from_inertial_cartesian`, vectorised)."""
    r = np.sqrt(np.sum(R * R, axis=1))
    lat = np.arcsin(R[:, 2] / r)
    L = np.arctan2(R[:, 1], R[:, 0])
    lon = L - omega * t_s
    cl, sl, cL, sL = np.cos(lat), np.sin(lat), np.cos(L), np.sin(L)
    up = np.stack([cl * cL, cl * sL, sl], axis=1)
    east = np.stack([-sL, cL, 0.0 * sL], axis=1)
    north = np.stack([-sl * cL, -sl * sL, cl], axis=1)
    v_rel = v - omega * np.stack([-R[:, 1], R[:, 0], 0.0 * R[:, 0]], axis=1)
    V = np.sqrt(np.sum(v_rel * v_rel, axis=1))
    gam = np.arcsin(np.sum(v_rel * up, axis=1) / V)
    chi = np.arctan2(np.sum(v_rel * east, axis=1), np.sum(v_rel * north, axis=1))
    return (r - data.r_e_ft, lat, lon, V, gam, chi), v_rel, up


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross(a, b)`` of (..., 3) arrays (real or complex, broadcast), written out: the same products
    and differences in the same order, so bit for bit np.cross's values (tests/test_first_order_3d.py),
    without its generic axis handling (a fifth of a 3-D first_pulse update went there)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _alpha_bank(d_inertial: np.ndarray, v_rel: np.ndarray, up: np.ndarray):
    eV = v_rel / np.linalg.norm(v_rel, axis=1, keepdims=True)
    lv = up - np.sum(up * eV, axis=1, keepdims=True) * eV
    eL = lv / np.linalg.norm(lv, axis=1, keepdims=True)
    eR = _cross(eV, eL)
    tV, tL, tR = (np.sum(d_inertial * e, axis=1) for e in (eV, eL, eR))
    a = np.arctan2(np.hypot(tL, tR), tV)
    neg = tL < 0.0
    mu = np.where(neg, np.arctan2(-tR, -tL), np.arctan2(tR, np.where((tL == 0) & (tR == 0), 1.0, tL)))
    return np.where(neg, -a, a), mu


def flat_rates(t_s: np.ndarray, x: np.ndarray, d_flat: np.ndarray, m: np.ndarray, frame: Frame3D,
               data: VehicleData):
    """Rates of the flat state x (N, 6) under the FULL model with thrust direction d_flat (N, 3), and (alpha, bank)."""
    R, v, E, N, U = flat_geometry(x, frame, data)
    y, v_rel, up = earth_state(t_s, R, v, data, frame.omega_rad_s)
    d_in = d_flat[:, 0:1] * E + d_flat[:, 1:2] * N - d_flat[:, 2:3] * U
    alpha, bank = _alpha_bank(d_in, v_rel, up)
    n_eng = engines_at(t_s, data)
    f = model3d.equations_of_motion_3d(*y, m, alpha, bank, n_eng, data, frame.omega_rad_s)
    yc = np.array([y[k] + 1j * _CS * f[k] for k in range(6)])
    _, vc = model3d.to_inertial_cartesian(t_s + 1j * _CS, yc, data, frame.omega_rad_s)
    a = (np.imag(np.asarray(vc)) / _CS).T  # inertial acceleration (N, 3)
    r = np.sqrt(np.sum(R * R, axis=1))
    Uv = np.sum(U * v, axis=1)
    Ud = (v - Uv[:, None] * U) / r[:, None]
    p1, p2, n = plane_basis(frame.inclination_rad, frame.node_rad)
    Un = U @ n
    cphi = np.sqrt(1.0 - Un * Un)
    phid = (v @ n - Uv * Un) / (r * cphi)
    thd = (_cross(R, v) @ n) / (r * r * cphi * cphi)
    c = _cross(n, U)
    cd = _cross(n, Ud)
    cn = np.sqrt(np.sum(c * c, axis=1))
    Ed = cd / cn[:, None] - c * (np.sum(c * cd, axis=1) / cn ** 3)[:, None]
    Nd = _cross(Ud, E) + _cross(U, Ed)
    rates = np.stack([data.r_e_ft * thd, data.r_e_ft * phid, Uv,
                      np.sum(a * E, axis=1) + np.sum(v * Ed, axis=1),
                      np.sum(a * N, axis=1) + np.sum(v * Nd, axis=1),
                      -(np.sum(a * U, axis=1) + np.sum(v * Ud, axis=1))], axis=1)
    return rates, alpha, bank


def zeroth_rates(x: np.ndarray, d_flat: np.ndarray, m: np.ndarray, thrust: np.ndarray, force: np.ndarray,
                 data: VehicleData) -> np.ndarray:
    """(A.4)-(A.9) with pulse forces: rates of x (N, 6)."""
    acc = (thrust[:, None] * d_flat + force) / m[:, None]
    acc[:, 2] += data.g_s_ft_s2
    return np.column_stack([x[:, 3], x[:, 4], -x[:, 5], acc])


def integrand_3d(t_s, x, lam, m, thrust, force, frame: Frame3D, data: VehicleData) -> np.ndarray:
    """F = lambda0^T (f_full - f_zeroth) at nodes; lam = (lambda_X, lambda_Y, lambda_h, l_u, l_v, l_w) (N, 6)."""
    d = thrust_direction(lam[:, 3:6])
    full, _, _ = flat_rates(t_s, x, d, m, frame, data)
    zero = zeroth_rates(x, d, m, thrust, force, data)
    return np.sum(lam * (full - zero), axis=1)


def aero_force_flat(t_s, x, d_flat, m, frame: Frame3D, data: VehicleData) -> np.ndarray:
    """Aerodynamic force (lbf) in the flat frame (A_x, A_y, A_z down): m times the change of the full model's
    velocity rates when the atmosphere is switched off (one source: model3d)."""
    on, _, _ = flat_rates(t_s, x, d_flat, m, frame, data)
    off, _, _ = flat_rates(t_s, x, d_flat, m, frame, data.replace(atmosphere=False))
    return (on[:, 3:6] - off[:, 3:6]) * m[:, None]


@dataclass(frozen=True)
class FirstOrder3DResult:
    """eps P1 (s), eps dP1/d(u0, v0, w0) (s^2/ft), zeroth-order and corrected (lambda_u, lambda_v, lambda_w) at t0."""

    P1_s: float
    P1_vel: np.ndarray
    lam0_vel: np.ndarray
    lam_corrected_vel: np.ndarray
    dp_dx: np.ndarray
    status: str
    message: str


def _path_arrays(path: ZerothOrderPath3D, t: np.ndarray):
    i = path._index(t)
    return path._thrust[i], path.forces[i]


def first_order_3d(sol: BVP3DResult, frame: Frame3D, data: VehicleData, pulses: Optional[PulseSchedule3D] = None,
                   n_nodes: int = 16) -> FirstOrder3DResult:
    """eps P1 and the corrected velocity multipliers at t0 from a converged 3-D solution."""
    st = sol.state
    path = sol.path
    z = sol.z
    t0 = st.t0_s
    t, wq = arc_nodes(path.arcs, n_nodes)
    s = path.states(t)
    x = np.column_stack([s.r_ft, s.vel_ft_s])
    m = path.mass_slug(t)
    T, A = _path_arrays(path, t)
    lam = np.column_stack([np.zeros_like(t), np.full_like(t, z[0]), np.full_like(t, z[1]), path.lam_vel(t)])
    F = integrand_3d(t, x, lam, m, T, A, frame, data)
    # dF/d(x, lambda) by central differences (11 inputs: lambda_X never varies)
    steps = np.array([1.0, 1.0, 1.0, 1e-3, 1e-3, 1e-3, 0.0, 1e-6 * abs(z[0]) + 1e-12, 1e-6 * abs(z[1]),
                      1e-6 * np.linalg.norm(z[2:5]), 1e-6 * np.linalg.norm(z[2:5]), 1e-6 * np.linalg.norm(z[2:5])])
    base = np.column_stack([x, lam])
    grad = np.zeros((len(t), 12))
    for j in range(12):
        if steps[j] == 0.0:
            continue
        bp, bm = base.copy(), base.copy()
        bp[:, j] += steps[j]
        bm[:, j] -= steps[j]
        fp = integrand_3d(t, bp[:, :6], bp[:, 6:], m, T, A, frame, data)
        fm = integrand_3d(t, bm[:, :6], bm[:, 6:], m, T, A, frame, data)
        grad[:, j] = (fp - fm) / (2.0 * steps[j])
    # BVP sensitivities dp/dx0, p = z (7 or 6), x0 = (u0, v0, w0): J dp = -dr/dx0 (complex step)
    n = len(sol.residual)
    zz = np.append(z[:6], z[6] if n == 7 else 0.0)
    drdx = np.empty((n, 3))
    for k in range(3):
        vel = np.array(st.vel_ft_s, dtype=complex)
        vel[k] += 1j * _CS
        stc = type(st)(st.t0_s, st.m0_slug, st.theta_rad, st.y_ft, st.h_ft, tuple(vel), st.stage, st.node_free,
                       st.s_fixed)
        fin, mf, last, f = _final_complex(zz.astype(complex), stc, data, pulses)
        drdx[:, k] = np.imag(np.array(_equations(fin, mf, last, f, zz.astype(complex), stc, _targets_of(sol), data))) / _CS
    dp = -np.linalg.solve(sol.jacobian, drdx)  # (n, 3)
    # path partials at the nodes by central differences of the closed form
    def states_of(y0, vel0, ly, lh, c):
        p = ZerothOrderPath3D(path.arcs, path.forces, (0.0, y0, st.h_ft), vel0, (0.0, ly, lh), c, data.g_s_ft_s2)
        q = p.states(t)
        return np.column_stack([q.r_ft, q.vel_ft_s])

    dxdx0 = np.zeros((len(t), 6, 3))
    for k in range(3):
        h = 1e-3
        vp, vm = np.array(st.vel_ft_s, float), np.array(st.vel_ft_s, float)
        vp[k] += h
        vm[k] -= h
        dxdx0[:, :, k] = (states_of(st.y_ft, vp, z[0], z[1], z[2:5]) - states_of(st.y_ft, vm, z[0], z[1], z[2:5])) / (2 * h)
    dxdp = np.zeros((len(t), 6, 5))
    for j in range(5):
        h = 1e-6 * (abs(z[j]) if abs(z[j]) > 0 else np.linalg.norm(z[2:5]) * 1e-3)
        if j == 0:
            h = 1e-6 * max(abs(z[0]), 1e-3 * abs(z[1]))
        zp, zm = z[:5].copy(), z[:5].copy()
        zp[j] += h
        zm[j] -= h
        dxdp[:, :, j] = (states_of(st.y_ft, st.vel_ft_s, zp[0], zp[1], zp[2:5])
                         - states_of(st.y_ft, st.vel_ft_s, zm[0], zm[1], zm[2:5])) / (2 * h)
    dx_total = dxdx0 + np.einsum("nij,jk->nik", dxdp, dp[:5])
    s_rel = (t - t0)
    # lambda(t) = (0, lY, lh, Cu, Cv - lY s, Cw + lh s) as functions of p
    dlam = np.zeros((len(t), 6, 3))
    dlam[:, 1, :] = dp[0]
    dlam[:, 2, :] = dp[1]
    dlam[:, 3, :] = dp[2]
    dlam[:, 4, :] = dp[3] - s_rel[:, None] * dp[0]
    dlam[:, 5, :] = dp[4] + s_rel[:, None] * dp[1]
    dF = np.einsum("ni,nik->nk", grad[:, :6], dx_total) + np.einsum("ni,nik->nk", grad[:, 6:], dlam)
    P1 = float(np.sum(wq * F))  # Eq. (2.26), ERRATA 17
    integral = np.sum(wq[:, None] * dF, axis=0)  # Eq. (2.39)
    tf = np.array([path.t_f_s])
    fs = path.final_state()
    xf = np.concatenate([fs.r_ft, fs.vel_ft_s])[None, :]
    lamf = np.concatenate([[0.0, z[0], z[1]], path.lam_vel(path.t_f_s)])[None, :]
    Tf, Af = _path_arrays(path, tf)
    Ff = float(integrand_3d(tf, xf, lamf, path.mass_slug(tf), Tf, Af, frame, data)[0])
    P1v = integral + Ff * dp[5]
    lam0 = np.asarray(z[2:5], dtype=float)
    ok = bool(np.all(np.isfinite(P1v)) and math.isfinite(P1))
    return FirstOrder3DResult(P1, P1v, lam0, lam0 + P1v, dp, "ok" if ok else "failed",
                              f"{len(path.arcs)} arcs x {n_nodes} nodes")


def average_pulses_3d(vacuum: BVP3DResult, frame: Frame3D, data: VehicleData, n_nodes: int = 48) -> PulseSchedule3D:
    """One pulse per remaining stage: the aerodynamic force averaged in time along the vacuum path (6.6,
    ERRATA 9) with the vacuum thrust direction, in the flat frame (A_x, A_y, A_z down), lbf."""
    from fmus.guidance.pulses import gauss_legendre

    path = vacuum.path
    t0, tf, ts = path.t0_s, path.t_f_s, data.t_stage_s
    spans = [(t0, ts), (ts, tf)] if t0 < ts < tf else [(t0, tf)]
    forces = []
    for a, b in spans:
        t, w = gauss_legendre(a, b, n_nodes)
        s = path.states(t)
        x = np.column_stack([s.r_ft, s.vel_ft_s])
        A = aero_force_flat(t, x, thrust_direction(path.lam_vel(t)), path.mass_slug(t), frame, data)
        forces.append(tuple(float(v) for v in (w @ A) / (b - a)))  # Eq. (6.6), ERRATA 9
    return PulseSchedule3D(tuple(b for _, b in spans[:-1]), tuple(forces))


def _targets_of(sol: BVP3DResult):
    tg = getattr(sol, "targets", None)
    if tg is None:
        raise ValueError("first_order_3d: the BVP3DResult carries no targets")
    return tg


def minimize_hamiltonian_3d(t_s: float, x0: np.ndarray, lam_vel: np.ndarray, m_slug: float, frame: Frame3D,
                            data: VehicleData, d_start: Optional[np.ndarray] = None, max_iter: int = 30):
    """Thrust direction minimising lambda_vel . (du, dv, dw)/dt of the full model (chapter 7), and (alpha, bank).

    Newton in two tangent angles about the start direction (default the vacuum law -lambda/|lambda|),
    central-difference gradient and Hessian on a 3 x 3 stencil, steps capped at 2 deg. Returns
    (d_flat, alpha_rad, bank_rad, converged, message).
    """
    lam = np.asarray(lam_vel, dtype=float)
    d0 = thrust_direction(lam) if d_start is None else np.asarray(d_start, float) / np.linalg.norm(d_start)
    e1 = np.cross(d0, [0.0, 0.0, 1.0])
    if np.linalg.norm(e1) < 1e-8:
        e1 = np.cross(d0, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d0, e1)
    h = 1e-4
    grid = np.array([(i, j) for i in (-1, 0, 1) for j in (-1, 0, 1)], dtype=float) * h
    a = np.zeros(2)
    x = np.repeat(np.asarray(x0, float)[None, :], 9, axis=0)
    tt = np.full(9, float(t_s))
    mm = np.full(9, float(m_slug))
    msg = "no convergence"
    ok = False
    for it in range(max_iter):
        pts = a[None, :] + grid
        d = d0[None, :] + pts[:, :1] * e1 + pts[:, 1:2] * e2
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rates, _, _ = flat_rates(tt, x, d, mm, frame, data)
        H = (rates[:, 3:6] @ lam).reshape(3, 3)
        g = np.array([(H[2, 1] - H[0, 1]) / (2 * h), (H[1, 2] - H[1, 0]) / (2 * h)])
        Hs = np.array([[(H[2, 1] - 2 * H[1, 1] + H[0, 1]) / h ** 2, (H[2, 2] - H[2, 0] - H[0, 2] + H[0, 0]) / (4 * h * h)],
                       [0.0, (H[1, 2] - 2 * H[1, 1] + H[1, 0]) / h ** 2]])
        Hs[1, 0] = Hs[0, 1]
        try:
            w_eig = np.linalg.eigvalsh(Hs)
            step = -np.linalg.solve(Hs, g) if np.all(w_eig > 0) else -g / max(np.linalg.norm(g), 1e-300) * math.radians(2)
        except np.linalg.LinAlgError:
            step = -g / max(np.linalg.norm(g), 1e-300) * math.radians(2)
        nrm = np.linalg.norm(step)
        if nrm > math.radians(2.0):
            step *= math.radians(2.0) / nrm
        a = a + step
        if np.linalg.norm(step) < 1e-9:
            ok = bool(np.all(np.linalg.eigvalsh(Hs) > 0))
            msg = f"converged in {it + 1} iterations" if ok else "stationary point is not a minimum"
            break
        if np.linalg.norm(a) > math.radians(30.0):
            msg = "left the 30 deg window: no local minimum nearby"
            break
    d = d0 + a[0] * e1 + a[1] * e2
    d /= np.linalg.norm(d)
    _, al, bk = flat_rates(np.array([float(t_s)]), np.asarray(x0, float)[None, :], d[None, :],
                           np.array([float(m_slug)]), frame, data)
    return d, float(al[0]), float(bk[0]), ok, msg
