"""Optional compiled kernels (numba) for the rest of a guidance update: the zeroth-order BVP's Newton
iteration (:func:`fmus.guidance.bvp._newton_lazy`) and the full-Hamiltonian minimisation
(:func:`fmus.guidance.hamiltonian_control.minimize_hamiltonian`).

After :mod:`fmus.guidance.kernels` had compiled the first-order correction and the pulse averages, a
first_pulse update still spent about half its time in these two loops in Python floats: two BVP
solves of one or two Newton iterations each (every evaluation a Python path of 1-4 arcs) and three
complex-step evaluations of the model per Hamiltonian Newton step.

One source of truth, as in :mod:`fmus.guidance.kernels`: the closed-form arc with its partials is
:func:`fmus.guidance.zeroth_order._arc_increment_scalar` and the vehicle is
:func:`fmus.vehicle.model.equations_of_motion`, both compiled from their own source. What is written
again here, line for line in the same order of operations, is the float glue of the Newton iteration:
the arcs of :func:`~fmus.guidance.zeroth_order.make_arcs`, the chain of
:meth:`~fmus.guidance.zeroth_order.ZerothOrderPath._chain_scalar`, the terminal terms, the residual
and Jacobian (5.29)-(5.35), the scale projection H_f = -1, the angle variables, the unrolled 4 x 4
elimination and the damped line search. tests/test_kernels_law.py checks both kernels against the
numpy path (several states, both stages, with and without pulses, warm and cold starts).

Only the happy path is compiled: the Newton kernel reports convergence or "not converged", and on
anything but convergence :mod:`fmus.guidance.bvp` runs the Python iteration again from the same start,
so the failure messages, the fallback to the cold start and the best-attempt bookkeeping are the
Python ones. The minimisation kernel returns the numbers; its messages are formatted in Python.

The switch (``ALS_GUIDANCE_JIT``), numba's lazy import and the content-keyed disk cache are those of
:mod:`fmus.guidance.kernels` (a subdirectory keyed by this file's content too). No module-level
mutable state: :func:`_compiled` is a memo of code.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from fmus.guidance import kernels, zeroth_order
from fmus.vehicle import model

_CS_STEP = 1e-30  # complex step, rad (hamiltonian_control._CS_STEP)
_FD_STEP = 1e-4   # central-difference step, rad (hamiltonian_control._FD_STEP)

#: Newton kernel outcome codes (``out[0]``).
NEWTON_CONVERGED, NEWTON_OTHER = 0.0, 1.0
#: Minimisation kernel status codes (``out[1]``).
H_MAX_ITERATIONS, H_CONVERGED, H_NOT_A_MINIMUM, H_NO_LOCAL_MINIMUM = 0, 1, 2, 3


# ----------------------------------------------------------------------
# The kernel source (plain Python; compiled by numba in _compiled())

def _evaluate(z0, z1, z2, z3, p, edges, a1, a2, J, A, tfb):
    """The residual (5.29) and Jacobian of unknowns (z0, z1, z2, z3) = (lambda_h, C_u, C_w, t_f), projected on
    H_f = -1: :func:`fmus.guidance.bvp._residual_and_jacobian_floats` then ``_project_scale_lazy``.

    Returns (ok, z0', z1', z2', z3, r0, r1, r2, r3, kappa, number of arcs) and fills ``J`` (4, 4); kappa is NaN
    when not rescaled; ok False where Python raises (make_arcs' checks) or the chain is not finite (Python's
    numpy fallback then gives a non-finite residual). The path of (z0, z1, z2, z3) before the projection is
    left in ``A`` (a row per arc: stage, t_start, t_end, m_start, thrust, flow, A_x, A_z, the arc-start u, w,
    h, X and the partials of u, w, h in (lambda_h, C_u, C_w)) and ``tfb`` (u, w, h, X at t_f and their
    partials), for :meth:`fmus.guidance.zeroth_order.ZerothOrderPath._from_chain`."""
    nan = math.nan
    t0, h0, u0, w0, m0 = p[0], p[1], p[2], p[3], p[4]
    ts_, drop = p[6], p[7]
    g = p[12]
    body = p[21] == 1.0  # 1: body-axes arcs (no projection); 2: local pulses, no projection; 0: the BVP's
    project = p[21] == 0.0
    tf = z3
    if not (math.isfinite(t0) and math.isfinite(m0) and math.isfinite(tf)):
        return False, z0, z1, z2, z3, nan, nan, nan, nan, nan, 0
    if not tf > t0 or not m0 > 0.0:
        return False, z0, z1, z2, z3, nan, nan, nan, nan, nan, 0
    # make_arcs
    st = int(p[5])
    m = m0
    if st == 1 and t0 >= ts_:
        st = 2
        m = m - drop
    nb = edges.shape[0]
    cuts = np.empty(3 + nb)
    cuts[0] = t0
    cuts[1] = tf
    nc = 2
    if st == 1 and t0 < ts_ and ts_ < tf:
        cuts[nc] = ts_
        nc += 1
    for k in range(1, nb - 1):  # the interior edges (PulseSchedule.boundaries_s)
        b = edges[k]
        if t0 < b and b < tf:
            cuts[nc] = b
            nc += 1
    times = np.unique(cuts[:nc])
    na = times.shape[0] - 1
    t_start = np.empty(na)
    m_start = np.empty(na)
    thrust = np.empty(na)
    flow = np.empty(na)
    ax = np.empty(na)
    az = np.empty(na)
    for i in range(na):
        a, b = times[i], times[i + 1]
        if st == 1 and a >= ts_:
            st = 2
            m = m - drop
        if not m > 0.0:
            return False, z0, z1, z2, z3, nan, nan, nan, nan, nan, 0
        if nb == 0:
            axi, azi = 0.0, 0.0
        else:  # PulseSchedule.interval_at
            k = np.searchsorted(edges, 0.5 * (a + b), side="right") - 1
            k = min(max(k, 0), nb - 2)
            axi, azi = a1[k], a2[k]
        q = p[10] if st == 1 else p[11]
        A[i, 0] = st
        A[i, 2] = b
        t_start[i] = a
        m_start[i] = m
        T_st = p[8] if st == 1 else p[9]
        flow[i] = q
        if body:  # pulses.body_arcs: the effective force T~ of body-axes pulses (A_A, A_N), Eq. (6.17)
            if not T_st + axi > 0.0:
                return False, z0, z1, z2, z3, nan, nan, nan, nan, nan, 0
            thrust[i] = math.hypot(T_st + axi, azi)
            ax[i] = 0.0
            az[i] = 0.0
        else:
            thrust[i] = T_st
            ax[i] = axi
            az[i] = azi
        m = m - q * (b - a)
    if not m > 0.0:
        return False, z0, z1, z2, z3, nan, nan, nan, nan, nan, 0
    # ZerothOrderPath: the per-arc data and _chain_scalar
    lh, cu, cw = z0, z1, z2
    su = sw = sh = sx = 0.0
    pu0 = pu1 = pu2 = pw0 = pw1 = pw2 = ph0 = ph1 = ph2 = 0.0
    x0 = 0.0
    ok = True
    last = na - 1
    u_f = w_f = h_f = x_f = 0.0
    tu0 = tu1 = tu2 = tw0 = tw1 = tw2 = th0 = th1 = th2 = 0.0
    for i in range(na):
        ta = times[i + 1] - t_start[i]
        m_end = m_start[i] - flow[i] * ta
        l0 = cw + lh * (t_start[i] - t0)  # Eqs. (4.45), (4.49)-(4.50)
        du, dw, dh, dx, d_u, d_w, d_h = zeroth_order._arc_increment_scalar(
            m_end, m_start[i], thrust[i], flow[i], lh, cu, l0, g, ax[i], az[i])
        ui, wi, hi, xi = u0 + su, w0 + sw, h0 + sh, x0 + sx
        ok = ok and math.isfinite(ui) and math.isfinite(wi) and math.isfinite(hi) and math.isfinite(xi)
        A[i, 1], A[i, 3], A[i, 4], A[i, 5], A[i, 6], A[i, 7] = t_start[i], m_start[i], thrust[i], flow[i], ax[i], az[i]
        A[i, 8], A[i, 9], A[i, 10], A[i, 11] = ui, wi, hi, xi
        A[i, 12], A[i, 13], A[i, 14] = pu0, pu1, pu2
        A[i, 15], A[i, 16], A[i, 17] = pw0, pw1, pw2
        A[i, 18], A[i, 19], A[i, 20] = ph0, ph1, ph2
        dt = t_start[i] - t0
        gu0, gw0, gh0 = d_u[0] + dt * d_u[2], d_w[0] + dt * d_w[2], d_h[0] + dt * d_h[2]
        if i == last:
            tu0, tu1, tu2 = pu0 + gu0, pu1 + d_u[1], pu2 + d_u[2]
            tw0, tw1, tw2 = pw0 + gw0, pw1 + d_w[1], pw2 + d_w[2]
            u_f, w_f, h_f, x_f = ui + du, wi + dw, hi + dh - wi * ta, xi + dx + ui * ta
            th0, th1, th2 = ph0 + gh0 - ta * pw0, ph1 + d_h[1] - ta * pw1, ph2 + d_h[2] - ta * pw2
            break
        su, sw = su + du, sw + dw
        sh, sx = sh + (dh - wi * ta), sx + (dx + ui * ta)
        ph0, ph1, ph2 = ph0 + (gh0 - pw0 * ta), ph1 + (d_h[1] - pw1 * ta), ph2 + (d_h[2] - pw2 * ta)
        pu0, pu1, pu2 = pu0 + gu0, pu1 + d_u[1], pu2 + d_u[2]
        pw0, pw1, pw2 = pw0 + gw0, pw1 + d_w[1], pw2 + d_w[2]
    if not (ok and math.isfinite(tu0) and math.isfinite(tu1) and math.isfinite(tu2) and math.isfinite(tw0)
            and math.isfinite(tw1) and math.isfinite(tw2) and math.isfinite(u_f) and math.isfinite(w_f)
            and math.isfinite(h_f) and math.isfinite(th0) and math.isfinite(th1) and math.isfinite(th2)):
        return False, z0, z1, z2, z3, nan, nan, nan, nan, nan, 0
    tfb[0], tfb[1], tfb[2], tfb[3] = u_f, w_f, h_f, x_f
    tfb[4], tfb[5], tfb[6], tfb[7], tfb[8], tfb[9] = tu0, tu1, tu2, tw0, tw1, tw2
    tfb[10], tfb[11], tfb[12] = th0, th1, th2
    # terminal_terms
    T, q, axl, azl = thrust[last], flow[last], ax[last], az[last]
    lw = cw + lh * (tf - t0)
    mf = m_start[last] - flow[last] * (tf - t_start[last])
    rho = math.hypot(cu, lw)
    H_f = -lh * w_f - T * rho / mf + (cu * axl + lw * azl) / mf + lw * g  # Eqs. (4.23), (6.7), (5.29)
    du_dt = (-T * cu / rho + axl) / mf
    dw_dt = (-T * lw / rho + azl) / mf + g
    dh_dt = -w_f
    H_dot = q * (-T * rho + cu * axl + lw * azl) / (mf * mf)
    r0, r1, r2, r3 = h_f - p[13], u_f - p[14], w_f - p[15], H_f + 1.0
    ttg = tf - t0
    dH_dlw = -T * lw / (rho * mf) + azl / mf + g
    dH_dcu = -T * cu / (rho * mf) + axl / mf
    J[0, 0], J[0, 1], J[0, 2], J[0, 3] = th0, th1, th2, dh_dt
    J[1, 0], J[1, 1], J[1, 2], J[1, 3] = tu0, tu1, tu2, du_dt
    J[2, 0], J[2, 1], J[2, 2], J[2, 3] = tw0, tw1, tw2, dw_dt
    J[3, 0] = -w_f - lh * tw0 + ttg * dH_dlw  # (5.32) plus -lambda_h dw_f/dlambda_h
    J[3, 1] = -lh * tw1 + dH_dcu  # (5.33)
    J[3, 2] = -lh * tw2 + dH_dlw  # (5.34)
    J[3, 3] = H_dot
    # _project_scale_lazy with w_f = r[2] + w_target (not in the body-axes Newton of pulses.solve_body_bvp)
    H = r3 - 1.0
    if not project or not (math.isfinite(H) and H < 0.0):
        return True, z0, z1, z2, z3, r0, r1, r2, r3, nan, na
    kappa = -1.0 / H
    w = r2 + p[15]
    klh, kcu, kcw = kappa * lh, kappa * cu, kappa * cw
    lwk = kcw + klh * (tf - t0)
    rhok = math.hypot(kcu, lwk)
    r3 = (-klh * w - T * rhok / mf + (kcu * axl + lwk * azl) / mf + lwk * g) + 1.0
    for i in range(3):
        J[i, 0] = J[i, 0] / kappa
        J[i, 1] = J[i, 1] / kappa
        J[i, 2] = J[i, 2] / kappa
    J[3, 3] = J[3, 3] * kappa
    return True, klh, kcu, kcw, z3, r0, r1, r2, r3, kappa, na


def _solve4(A, b0, b1, b2, b3, x):
    """:func:`fmus.guidance.bvp._solve4` (the same pivot swaps and operations) into ``x``; False on an exactly
    zero pivot (Python raises LinAlgError)."""
    R = np.empty((4, 5))
    for i in range(4):
        for j in range(4):
            R[i, j] = A[i, j]
    R[0, 4], R[1, 4], R[2, 4], R[3, 4] = b0, b1, b2, b3
    # column 0
    a0 = abs(R[0, 0])
    for k in range(1, 4):
        ak = abs(R[k, 0])
        if ak > a0:
            for j in range(5):
                R[0, j], R[k, j] = R[k, j], R[0, j]
            a0 = ak
    if a0 == 0.0:
        return False
    p = R[0, 0]
    for k in range(1, 4):
        f = R[k, 0] / p
        for j in range(1, 5):
            R[k, j] = R[k, j] - f * R[0, j]
    # column 1
    a1 = abs(R[1, 1])
    for k in range(2, 4):
        ak = abs(R[k, 1])
        if ak > a1:
            for j in range(1, 5):
                R[1, j], R[k, j] = R[k, j], R[1, j]
            a1 = ak
    if a1 == 0.0:
        return False
    p = R[1, 1]
    for k in range(2, 4):
        f = R[k, 1] / p
        for j in range(2, 5):
            R[k, j] = R[k, j] - f * R[1, j]
    # column 2
    if abs(R[3, 2]) > abs(R[2, 2]):
        for j in range(2, 5):
            R[2, j], R[3, j] = R[3, j], R[2, j]
    if R[2, 2] == 0.0:
        return False
    f = R[3, 2] / R[2, 2]
    u33 = R[3, 3] - f * R[2, 3]
    y3 = R[3, 4] - f * R[2, 4]
    if u33 == 0.0:
        return False
    x[3] = y3 / u33
    x[2] = (R[2, 4] - R[2, 3] * x[3]) / R[2, 2]
    x[1] = (R[1, 4] - R[1, 2] * x[2] - R[1, 3] * x[3]) / R[1, 1]
    x[0] = (R[0, 4] - R[0, 1] * x[1] - R[0, 2] * x[2] - R[0, 3] * x[3]) / R[0, 0]
    return True


def _from_angles_M(s, a, b, tf, t0, M):
    """dz/dzeta of :func:`fmus.guidance.bvp._from_angles` into ``M`` (4, 4)."""
    rho = math.exp(s)
    ttg = tf - t0
    ca, sa, tb = math.cos(a), math.sin(a), math.tan(b)
    cu, cw = -rho * ca, rho * sa
    lh = rho * (ca * tb - sa) / ttg
    M[0, 0], M[0, 1], M[0, 2], M[0, 3] = lh, rho * (-sa * tb - ca) / ttg, rho * ca * (1.0 + tb * tb) / ttg, -lh / ttg
    M[1, 0], M[1, 1], M[1, 2], M[1, 3] = cu, rho * sa, 0.0, 0.0
    M[2, 0], M[2, 1], M[2, 2], M[2, 3] = cw, rho * ca, 0.0, 0.0
    M[3, 0], M[3, 1], M[3, 2], M[3, 3] = 0.0, 0.0, 0.0, 1.0


def _newton_loop(z0, p, edges, a1, a2, max_iter, out, A, tf):
    """:func:`fmus.guidance.bvp._newton_lazy` (its happy path) into ``out`` (33 floats): code, iterations, nfev,
    z (4), the z the final path is built from before the scale projection (4), kappa (NaN: none), r (4), J (16),
    the number of arcs; the final path's arcs and terminal values in ``A`` and ``tf`` (:func:`_evaluate`).

    ``p``: (t0, h0, u0, w0, m0, stage, t_stage, drop mass, T1, T2, q1, q2, g, h_target, u_target, w_target,
    tol h, tol v, tol H, t_max, speed scale, 0.0), floats (:func:`fmus.guidance.bvp._kernel_params`)."""
    t0 = p[0]
    tl0, tl1, tl3 = p[16], p[17], p[18]
    t_max, v_s = p[19], p[20]
    J = np.empty((4, 4))
    Jt = np.empty((4, 4))
    M = np.empty((4, 4))
    Mt = np.empty((4, 4))
    x = np.empty(4)
    out[0] = NEWTON_OTHER
    nfev = 1
    ok, z_0, z_1, z_2, z_3, r0, r1, r2, r3, kappa, na = _evaluate(z0[0], z0[1], z0[2], z0[3], p, edges, a1, a2, J,
                                                                   A, tf)
    zp0, zp1, zp2, zp3 = z0[0], z0[1], z0[2], z0[3]
    if not ok:
        return
    # _to_angles
    zeta0 = math.log(math.hypot(z_1, z_2))
    zeta1 = math.atan2(z_2, -z_1)
    zeta2 = math.atan((z_2 + z_0 * (z_3 - t0)) / -z_1)
    zeta3 = z_3
    if not (math.isfinite(zeta0) and math.isfinite(zeta1) and math.isfinite(zeta2)):
        return
    _from_angles_M(zeta0, zeta1, zeta2, zeta3, t0, M)
    it = 0
    while True:
        fin = math.isfinite(r0) and math.isfinite(r1) and math.isfinite(r2) and math.isfinite(r3)
        for i in range(4):
            for j in range(4):
                fin = fin and math.isfinite(J[i, j])
        if not fin:
            return
        if abs(r0) < tl0 and abs(r1) < tl1 and abs(r2) < tl1 and abs(r3) < tl3:
            break
        if it >= max_iter:
            return
        ttg = zeta3 - t0
        h_s = 0.5 * v_s * max(ttg, 1e-6) + 1.0  # bvp._weights
        w0_, w1_, w2_, w3_ = 1.0 / h_s, 1.0 / v_s, 1.0 / v_s, 1.0
        Js = np.empty((4, 4))
        for i in range(4):
            wi = w0_ if i == 0 else (w1_ if i == 1 else (w2_ if i == 2 else w3_))
            a, b, c, e = J[i, 0], J[i, 1], J[i, 2], J[i, 3]
            Js[i, 0] = wi * (a * M[0, 0] + b * M[1, 0] + c * M[2, 0])
            Js[i, 1] = wi * (a * M[0, 1] + b * M[1, 1] + c * M[2, 1])
            Js[i, 2] = wi * (a * M[0, 2])
            Js[i, 3] = wi * (a * M[0, 3] + e) * ttg
        rs0, rs1, rs2, rs3 = w0_ * r0, w1_ * r1, w2_ * r2, w3_ * r3
        if not _solve4(Js, -rs0, -rs1, -rs2, -rs3, x):
            return
        s0, s1, s2, s3 = x[0], x[1], x[2], ttg * x[3]
        if not (math.isfinite(s0) and math.isfinite(s1) and math.isfinite(s2) and math.isfinite(s3)):
            return
        it += 1
        a1_, a2_ = abs(s1), abs(s2)
        lam = min(1.0, 0.5 / max(a1_ if a1_ >= a2_ else a2_, 1e-300))
        if s3 < 0.0:
            lam = min(lam, 0.5 * ttg / -s3)
        if s3 > 0.0 and zeta3 + lam * s3 > t_max:
            lam = min(lam, 0.5 * (t_max - zeta3) / s3)
        phi0 = 0.5 * (rs0 * rs0 + rs1 * rs1 + rs2 * rs2 + rs3 * rs3)
        accepted = False
        e0 = e1 = e2 = t_0 = t_1 = t_2 = t_3 = q0 = q1 = q2 = q3 = kt = y0 = y1 = y2 = y3 = math.nan
        nat = 0
        for _ in range(40):
            # _z_of_angles
            zs0, zs1, zs2, zs3 = zeta0 + lam * s0, zeta1 + lam * s1, zeta2 + lam * s2, zeta3 + lam * s3
            rho = math.exp(zs0)
            tt = zs3 - t0
            ca, sa, tb = math.cos(zs1), math.sin(zs1), math.tan(zs2)
            y0, y1, y2, y3 = rho * (ca * tb - sa) / tt, -rho * ca, rho * sa, zs3
            if not (math.isfinite(y0) and math.isfinite(y1) and math.isfinite(y2) and tt != 0.0):
                lam *= 0.5
                continue
            nfev += 1
            okt, t_0, t_1, t_2, t_3, q0, q1, q2, q3, kt, nat = _evaluate(y0, y1, y2, y3, p, edges, a1, a2, Jt, A, tf)
            if not okt:
                lam *= 0.5
                continue
            e0 = math.log(math.hypot(t_1, t_2))
            e1 = math.atan2(t_2, -t_1)
            e2 = math.atan((t_2 + t_0 * (t_3 - t0)) / -t_1)
            if not (math.isfinite(e0) and math.isfinite(e1) and math.isfinite(e2)):
                lam *= 0.5
                continue
            _from_angles_M(e0, e1, e2, t_3, t0, Mt)
            qs0, qs1, qs2, qs3 = w0_ * q0, w1_ * q1, w2_ * q2, w3_ * q3
            phit = 0.5 * (qs0 * qs0 + qs1 * qs1 + qs2 * qs2 + qs3 * qs3)
            fin = math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2) and math.isfinite(q3)
            for i in range(4):
                for j in range(4):
                    fin = fin and math.isfinite(Jt[i, j])
            if fin and (phit <= (1.0 - 1e-4 * lam) * phi0
                        or (abs(q0) < tl0 and abs(q1) < tl1 and abs(q2) < tl1 and abs(q3) < tl3)):
                accepted = True
                break
            lam *= 0.5
        if not accepted:
            return
        zeta0, zeta1, zeta2, zeta3 = e0, e1, e2, t_3
        z_0, z_1, z_2, z_3 = t_0, t_1, t_2, t_3
        zp0, zp1, zp2, zp3 = y0, y1, y2, y3
        r0, r1, r2, r3, kappa, na = q0, q1, q2, q3, kt, nat
        for i in range(4):
            for j in range(4):
                J[i, j] = Jt[i, j]
                M[i, j] = Mt[i, j]
    out[0] = NEWTON_CONVERGED
    out[1] = it
    out[2] = nfev
    out[3], out[4], out[5], out[6] = z_0, z_1, z_2, z_3
    out[7], out[8], out[9], out[10] = zp0, zp1, zp2, zp3
    out[11] = kappa
    out[12], out[13], out[14], out[15] = r0, r1, r2, r3
    for i in range(4):
        for j in range(4):
            out[16 + 4 * i + j] = J[i, j]
    out[32] = na


def _body_newton_loop(z0, p, edges, a1, a2, max_iter, out, A, tfb):
    """The damped Newton of :func:`fmus.guidance.pulses.solve_body_bvp` (its happy path) on the body-axes arcs
    (``p[21]`` = 1; ``a1``, ``a2``: A_A, A_N per interval of ``edges``), into ``out``, ``A``, ``tfb`` as
    :func:`_newton_loop` (z before projection = z, kappa NaN)."""
    t0 = p[0]
    tl0, tl1, tl3 = p[16], p[17], p[18]
    v_s = p[20]
    J = np.empty((4, 4))
    Jt = np.empty((4, 4))
    Js = np.empty((4, 4))
    x = np.empty(4)
    out[0] = NEWTON_OTHER
    nfev = 1
    ok, z_0, z_1, z_2, z_3, r0, r1, r2, r3, _, na = _evaluate(z0[0], z0[1], z0[2], z0[3], p, edges, a1, a2, J, A,
                                                              tfb)
    if not ok:
        return
    it = 0
    while True:
        if abs(r0) < tl0 and abs(r1) < tl1 and abs(r2) < tl1 and abs(r3) < tl3:
            break
        if it >= max_iter or not (math.isfinite(r0) and math.isfinite(r1) and math.isfinite(r2)
                                  and math.isfinite(r3)):
            return
        ttg = max(z_3 - t0, 1e-6)
        rho = math.hypot(z_1, z_2)
        d0, d1, d2, d3 = rho / ttg, rho, rho, ttg
        w0_, w1_, w2_, w3_ = 1.0 / (0.5 * v_s * ttg + 1.0), 1.0 / v_s, 1.0 / v_s, 1.0
        for i in range(4):
            wi = w0_ if i == 0 else (w1_ if i == 1 else (w2_ if i == 2 else w3_))
            Js[i, 0], Js[i, 1] = (wi * J[i, 0]) * d0, (wi * J[i, 1]) * d1
            Js[i, 2], Js[i, 3] = (wi * J[i, 2]) * d2, (wi * J[i, 3]) * d3
        if not _solve4(Js, -(w0_ * r0), -(w1_ * r1), -(w2_ * r2), -(w3_ * r3), x):
            return
        mx = max(max(abs(x[0]), abs(x[1])), max(abs(x[2]), abs(x[3])))
        if not math.isfinite(mx):
            return
        lam = min(1.0, 1.0 / max(mx, 1e-300))
        s0, s1, s2, s3 = d0 * x[0], d1 * x[1], d2 * x[2], d3 * x[3]
        if s3 < 0.0:
            lam = min(lam, 0.5 * ttg / -s3)
        phi0 = (w0_ * r0) ** 2 + (w1_ * r1) ** 2 + (w2_ * r2) ** 2 + (w3_ * r3) ** 2
        it += 1
        accepted = False
        y0 = y1 = y2 = y3 = q0 = q1 = q2 = q3 = math.nan
        nat = 0
        for _ in range(30):
            y0, y1, y2, y3 = z_0 + lam * s0, z_1 + lam * s1, z_2 + lam * s2, z_3 + lam * s3
            nfev += 1
            okt, _a, _b, _c, _d, q0, q1, q2, q3, _k, nat = _evaluate(y0, y1, y2, y3, p, edges, a1, a2, Jt, A, tfb)
            if okt and math.isfinite(q0) and math.isfinite(q1) and math.isfinite(q2) and math.isfinite(q3):
                phit = (w0_ * q0) ** 2 + (w1_ * q1) ** 2 + (w2_ * q2) ** 2 + (w3_ * q3) ** 2
                if phit <= (1 - 1e-4 * lam) * phi0 or (abs(q0) < tl0 and abs(q1) < tl1 and abs(q2) < tl1
                                                        and abs(q3) < tl3):
                    accepted = True
                    break
            lam *= 0.5
        if not accepted:
            return
        z_0, z_1, z_2, z_3 = y0, y1, y2, y3
        r0, r1, r2, r3, na = q0, q1, q2, q3, nat
        for i in range(4):
            for j in range(4):
                J[i, j] = Jt[i, j]
    out[0] = NEWTON_CONVERGED
    out[1] = it
    out[2] = nfev
    out[3], out[4], out[5], out[6] = z_0, z_1, z_2, z_3
    out[7], out[8], out[9], out[10] = z_0, z_1, z_2, z_3
    out[11] = math.nan
    out[12], out[13], out[14], out[15] = r0, r1, r2, r3
    for i in range(4):
        for j in range(4):
            out[16 + 4 * i + j] = J[i, j]
    out[32] = na


def _nodes_P1x_loop(z, t0s, nodes, p, edges, a1, a2, x, w, data, zdata, base, out):
    """:func:`fmus.guidance.experimental._nodes_P1x` (the nested first-order corrections eps P1x at points of a
    zeroth-order path, :func:`fmus.guidance.first_order.first_order_P1x_tails`): the shared rule of the tails
    (:func:`fmus.guidance.pulses.tail_nodes`: Gauss-Legendre ``x``, ``w`` on every segment between two of the
    node times and the arc boundaries) and the integrand's complex-step gradient at its nodes on the path
    ``base`` (t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax, az of its arcs, and t_f), once; then for each
    node k (``nodes[k]`` = t, h, V, gamma, m), the path from that point with the solution's unknowns moved there
    (``z`` = lambda_h, C_u, C_w, t_f at ``t0s``), its Jacobian (5.29)-(5.35) unprojected (``p[21]`` = 2), the
    sensitivities (5.31) by two 4 x 4 solves, (5.28), and the sums of Eq. (2.39) over the segments from t_k on
    with that path's partials. ``out`` (K, 2): eps P1x. Returns 0, or 1 where the numpy path must decide (a
    failed evaluation, a singular Jacobian, a non-finite sum, u <= 0 or C_u >= 0)."""
    dt_ = kernels.VehicleDataTuple(*data)
    dz_ = kernels.VehicleDataTuple(*zdata)
    bt_start, bm_start, bthrust, bflow, bl0, bu_s, bw_s, bh_s, bax, baz, t_f = base
    K = nodes.shape[0]
    nmax = 3 + edges.shape[0]
    J = np.empty((4, 4))
    A = np.empty((nmax, 21))
    tfb = np.empty(13)
    sa = np.empty(4)
    sb = np.empty(4)
    lh, cu, cw_, tf = z[0], z[1], z[2], z[3]
    g = p[12]
    ne = edges.shape[0]
    frame = 0 if ne == 0 else 1
    if cu >= 0.0:
        return 1
    # the shared rule: breakpoints = arc boundaries, t_f and the node times, from the first node time on
    nb = bt_start.shape[0]
    allb = np.empty(nb + 1 + K)
    allb[:nb] = bt_start
    allb[nb] = t_f
    allb[nb + 1:] = nodes[:, 0]
    bnd = np.unique(allb)
    bnd = bnd[bnd >= np.min(nodes[:, 0])]
    nx = x.shape[0]
    nseg = bnd.shape[0] - 1
    N = nseg * nx
    ts = np.empty(N)
    ws = np.empty(N)
    seg = np.empty(N)
    for i in range(nseg):
        half = 0.5 * (bnd[i + 1] - bnd[i])
        for j in range(nx):
            ts[i * nx + j] = bnd[i] + half * (x[j] + 1.0)
            ws[i * nx + j] = half * w[j]
            seg[i * nx + j] = bnd[i]
    # the integrand's gradient at the shared nodes (base's states and multipliers), and F at t_f
    G = np.empty((N, 5))
    for j in range(N + 1):
        tj = ts[j] if j < N else t_f
        _i, m, _tau, u, w_, h, _du, _dw, _dh = kernels.path_point(tj, bt_start, bm_start, bthrust, bflow, bl0, bu_s,
                                                                   bw_s, bh_s, bax, baz, lh, cu, g)
        lw = cw_ + lh * (tj - t0s)  # Eq. (4.28)
        n = dt_.engines_stage1 if tj < dt_.t_stage_s else dt_.engines_stage2
        b1 = b2 = 0.0
        if ne > 0:  # PulseSchedule.values
            e = np.searchsorted(edges, tj, side="right") - 1
            e = min(max(e, 0), ne - 2)
            b1, b2 = a1[e], a2[e]
        if j == N:
            F_f = kernels._integrand_point(h, u, w_, cu, lw, m, n, frame, b1, b2, dt_, dz_)
            break
        if not u > 0.0:
            return 1
        kernels._integrand_gradient_point(h, u, w_, cu, lw, m, n, frame, b1, b2, dt_, dz_, G[j])
    if not math.isfinite(F_f):
        return 1
    l0_b = np.empty(nmax)
    dp = np.empty((4, 2))
    dx0 = np.empty((2, 2))
    for k in range(K):
        tk, h, V, gam, m = nodes[k, 0], nodes[k, 1], nodes[k, 2], nodes[k, 3], nodes[k, 4]
        st = 1.0 if tk < p[6] else 2.0
        u0, w0 = V * math.cos(gam), -V * math.sin(gam)  # BVPState.u0_ft_s, w0_ft_s, Eq. (4.11)
        cw = cw_ + lh * (tk - t0s)  # Unknowns.at
        pk = (tk, h, u0, w0, m, st, p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13], p[14], p[15], p[16],
              p[17], p[18], p[19], p[20], 2.0)
        ok, _0, _1, _2, _3, _r0, _r1, _r2, _r3, _k, na = _evaluate(lh, cu, cw, tf, pk, edges, a1, a2, J, A, tfb)
        if not ok:
            return 1
        # -J^-1 dr/du0 and -J^-1 dr/dw0 (BVPResult.sensitivity's columns 1, 2), then (5.28)
        if not _solve4(J, 0.0, -1.0, 0.0, 0.0, sa) or not _solve4(J, tf - tk, 0.0, -1.0, lh, sb):
            return 1
        sg, cg = math.sin(gam), math.cos(gam)
        for i in range(4):
            dp[i, 0] = sa[i] * cg - sb[i] * sg
            dp[i, 1] = sa[i] * (-V * sg) + sb[i] * (-V * cg)
        dx0[0, 0], dx0[0, 1], dx0[1, 0], dx0[1, 1] = cg, -V * sg, -sg, -V * cg  # Eq. (5.28)
        # the node's path (ZerothOrderPath's arrays: views of _evaluate's rows): its own partials at the shared
        # nodes of its tail
        t_start, m_start, thrust, flow = A[:na, 1], A[:na, 3], A[:na, 4], A[:na, 5]
        ax, az, u_s, w_s, h_s = A[:na, 6], A[:na, 7], A[:na, 8], A[:na, 9], A[:na, 10]
        pu_s, pw_s, ph_s = A[:na, 12:15], A[:na, 15:18], A[:na, 18:21]
        l0 = l0_b[:na]
        for i in range(na):
            l0[i] = cw + lh * (t_start[i] - tk)
        I0 = 0.0
        I1 = 0.0
        for j in range(N):
            if seg[j] < tk:  # before this node's tail
                continue
            tj = ts[j]
            i, _m, tau, _u, _w, _h, d_u, d_w, d_h = kernels.path_point(tj, t_start, m_start, thrust, flow, l0, u_s,
                                                                       w_s, h_s, ax, az, lh, cu, g)
            dF0, dF1 = kernels._node_dF(G[j], i, tau, tj - tk, d_u, d_w, d_h, t_start[i] - tk, pu_s, pw_s, ph_s,
                                        dx0, dp)
            I0 += ws[j] * dF0  # Eq. (2.39)
            I1 += ws[j] * dF1
        if not (math.isfinite(I0) and math.isfinite(I1)):
            return 1
        out[k, 0] = I0 + F_f * dp[3, 0]  # Eqs. (2.39), (6.13)
        out[k, 1] = I1 + F_f * dp[3, 1]
    return 0


def _P2_loop(z, p, edges, a1, a2, xo, wo, xi, wi, data, zdata, out):
    """:func:`fmus.guidance.experimental.second_order_P2` (eps^2 P2 along a solution's zeroth-order path) in one
    compiled call: the path of ``z`` (lambda_h, C_u, C_w, t_f at ``p[0]``, re-evaluated unprojected), its outer
    Gauss-Legendre nodes (rule ``xo``, ``wo`` per arc), the state, multipliers and alpha there
    (ZerothOrderPath.evaluate), the nested eps P1x (:func:`_nodes_P1x_loop`, rule ``xi``, ``wi``), eps g0
    (perturbation_wind with the local pulses), d f0/d alpha, H0_aa, the complex-step P0 g_alpha and the sums.
    ``out``: (P2, coupling, control, min H0_aa, number of nodes). Returns 0, or 1 where the numpy path must
    decide."""
    dt = kernels.VehicleDataTuple(*data)
    nmax = 3 + edges.shape[0]
    J = np.empty((4, 4))
    A = np.empty((nmax, 21))
    tfb = np.empty(13)
    t0 = p[0]
    lh, cu, cw = z[0], z[1], z[2]
    pk = (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13], p[14], p[15],
          p[16], p[17], p[18], p[19], p[20], 2.0)
    ok, _0, _1, _2, _3, _r0, _r1, _r2, _r3, _k, na = _evaluate(lh, cu, cw, z[3], pk, edges, a1, a2, J, A, tfb)
    if not ok:
        return 1
    g = p[12]
    t_start = A[:na, 1].copy()
    m_start = A[:na, 3].copy()
    thrust = A[:na, 4].copy()
    flow = A[:na, 5].copy()
    ax = A[:na, 6].copy()
    az = A[:na, 7].copy()
    u_s = A[:na, 8].copy()
    w_s = A[:na, 9].copy()
    h_s = A[:na, 10].copy()
    l0 = np.empty(na)
    for i in range(na):
        l0[i] = cw + lh * (t_start[i] - t0)
    nx = xo.shape[0]
    N = na * nx
    nodes = np.empty((N, 5))
    wq = np.empty(N)
    lVs = np.empty(N)
    lgs = np.empty(N)
    als = np.empty(N)
    for i in range(na):  # pulses.arc_nodes
        half = 0.5 * (A[i, 2] - t_start[i])
        for j in range(nx):
            tj = t_start[i] + half * (xo[j] + 1.0)
            k = i * nx + j
            wq[k] = half * wo[j]
            _i, m, _tau, u, w, h, _du, _dw, _dh = kernels.path_point(tj, t_start, m_start, thrust, flow, l0, u_s, w_s,
                                                                      h_s, ax, az, lh, cu, g)
            V, gam = np.hypot(u, w), np.arctan2(-w, u)  # Eqs. (4.16), (4.17)
            lw = cw + lh * (tj - t0)  # Eq. (4.28)
            sg, cg = np.sin(gam), np.cos(gam)
            lVs[k] = cu * cg - lw * sg  # Eq. (4.12)
            lgs[k] = -V * (cu * sg + lw * cg)  # Eq. (4.13)
            a = np.arctan2(lw, -cu) - gam  # Eq. (4.25), alpha = theta_p - gamma wrapped to [-pi, pi)
            als[k] = (a + np.pi) % (2.0 * np.pi) - np.pi
            nodes[k, 0], nodes[k, 1], nodes[k, 2], nodes[k, 3], nodes[k, 4] = tj, h, V, gam, m
    P1x = np.empty((N, 2))
    base = (t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax, az, A[na - 1, 2])
    if _nodes_P1x_loop(z, t0, nodes, p, edges, a1, a2, xi, wi, data, zdata, base, P1x) != 0:
        return 1
    ne = edges.shape[0]
    coupling = 0.0
    control = 0.0
    hmin = np.inf
    allpos = True
    c = 1j * _CS_STEP
    for k in range(N):
        tj, h, V, gam, m = nodes[k, 0], nodes[k, 1], nodes[k, 2], nodes[k, 3], nodes[k, 4]
        lV, lg, a = lVs[k], lgs[k], als[k]
        n = dt.engines_stage1 if tj < dt.t_stage_s else dt.engines_stage2  # perturbation.engines_at
        Ax = Az = 0.0
        if ne > 0:  # PulseSchedule.kwargs
            e = np.searchsorted(edges, tj, side="right") - 1
            e = min(max(e, 0), ne - 2)
            Ax, Az = a1[e], a2[e]
        T = n * dt.thrust_vac_per_engine_lbf
        sg, cg = np.sin(gam), np.cos(gam)
        # perturbation_wind: the full model minus the vacuum, flat-Earth rates and the local pulses (6.12)
        full = model.equations_of_motion(h, V, gam, m, a, n, dt)
        sa, ca = np.sin(a), np.cos(a)
        z0 = (T * ca) / m - g * sg  # Eq. (3.25)
        z1 = (T * sa) / (m * V) - (g / V) * cg  # Eq. (3.26)
        pV = (Ax * cg - Az * sg) / m  # Eq. (6.2)
        pg = -(Ax * sg + Az * cg) / (m * V)
        gV = full[1] - z0 - pV
        gg = full[2] - z1 - pg
        fa0, fa1 = -T * np.sin(a) / m, T * np.cos(a) / (m * V)  # d f0/d alpha (vacuum)
        H0aa = -(lV * T * np.cos(a) / m + lg * T * np.sin(a) / (m * V))  # P0x f0_alpha_alpha
        # P0 g_alpha by complex step of first_order_integrand in alpha
        ac = a + c
        fc = model.equations_of_motion(h + 0j, V + 0j, gam + 0j, m + 0j, ac, n, dt)
        sac, cac = np.sin(ac), np.cos(ac)
        zc0 = (T * cac) / m - g * sg
        zc1 = (T * sac) / (m * V) - (g / V) * cg
        Fc = lV * (fc[1] - zc0 - pV) + lg * (fc[2] - zc1 - pg)
        P0g_a = Fc.imag / _CS_STEP
        u1 = -((P1x[k, 0] * fa0 + P1x[k, 1] * fa1) + P0g_a) / H0aa  # eps^1 part of Eq. (2.28)
        coupling += wq[k] * (P1x[k, 0] * gV + P1x[k, 1] * gg)  # Eq. (2.26)
        control += -(wq[k] * 0.5 * H0aa * u1 ** 2)
        hmin = min(hmin, H0aa)
        allpos = allpos and H0aa > 0.0
    P2 = coupling + control
    out[0], out[1], out[2], out[3], out[4] = P2, coupling, control, hmin, N
    if not (math.isfinite(P2) and allpos):
        return 1
    return 0


def _P2_many_loop(zs, ps, edges, a1, a2, xo, wo, xi, wi, data, zdata, out, codes):
    """:func:`_P2_loop` for each row of ``zs`` (M, 4: lambda_h, C_u, C_w, t_f) and ``ps`` (M, 22: each path's
    start state and the problem, as ``p`` of :func:`_P2_loop`): ``out[m]`` its five outputs, ``codes[m]``
    its return code (the evaluations of eps^2 P2 that one P2x makes, in one call)."""
    o = np.empty(5)
    for m in range(zs.shape[0]):
        codes[m] = _P2_loop(zs[m], ps[m], edges, a1, a2, xo, wo, xi, wi, data, zdata, o)
        for c in range(5):
            out[m, c] = o[c]
    return 0


def _h_alpha3(a, lV, lg, h, V, gam, m, n, data):
    """hamiltonian_control's h_alpha3: H_alpha at a (complex step) and H_alpha_alpha (central difference)."""
    d0 = d1 = d2 = 0.0
    for k in range(3):
        off = 0.0 if k == 0 else (_FD_STEP if k == 1 else -_FD_STEP)
        al = complex(a + off, _CS_STEP)
        f = model.equations_of_motion(h, V, gam, m, al, n, data)
        d = (lV * f[1] + lg * f[2]).imag / _CS_STEP
        if k == 0:
            d0 = d
        elif k == 1:
            d1 = d
        else:
            d2 = d
    return d0, (d1 - d2) / (2.0 * _FD_STEP)


def _minimize_loop(lV, lg, h, V, gam, m, n, alpha, max_step, max_exc, tol, max_iterations, data):
    """The iteration of :func:`fmus.guidance.hamiltonian_control.minimize_hamiltonian` from ``alpha``:
    (alpha, status code, iterations, |H_alpha| argument g, H_alpha_alpha, nfev); ``data`` a plain tuple."""
    data = kernels.VehicleDataTuple(*data)
    nfev = 3
    alpha_first = alpha
    thrust = model.thrust_lbf(h, n, data)
    scale = (abs(lV) + abs(lg) / V) * thrust / m
    status = H_MAX_ITERATIONS
    it = 0
    g, haa_here = _h_alpha3(alpha, lV, lg, h, V, gam, m, n, data)
    haa = math.nan
    for i in range(1, max_iterations + 1):
        it = i
        haa = haa_here
        if haa > 0.0:
            step = -g / haa
        else:
            step = -math.copysign(max_step, g)
        step = max(-max_step, min(max_step, step))
        alpha += step
        if abs(alpha - alpha_first) > max_exc:
            status = H_NO_LOCAL_MINIMUM
            break
        nfev += 3
        g, haa_here = _h_alpha3(alpha, lV, lg, h, V, gam, m, n, data)
        if abs(g) <= tol * scale and abs(step) < 1e-6:
            haa = haa_here
            status = H_CONVERGED if haa > 0.0 else H_NOT_A_MINIMUM
            break
    return alpha, status, it, g, haa, nfev


# ----------------------------------------------------------------------
# Compilation (lazy, memoised, cached on disk by content: kernels.py's helpers)

@functools.lru_cache(maxsize=None)
def _compiled():
    """The jitted loops by name (memoised; each compiled, or loaded from the cache, on its first call).
    Registers the model's and the arcs' functions through :func:`fmus.guidance.kernels._compiled` first."""
    kernels._compiled()
    # (_nodes_P1x_loop runs inside _P2_loop only: a compiled entry of its own would compile the heavy first-order
    # sums once more, about 7 s of the cold compile)
    entries = (("newton", _newton_loop), ("body_newton", _body_newton_loop), ("P2_many", _P2_many_loop),
               ("minimize", _minimize_loop))
    helpers = (_evaluate, _solve4, _from_angles_M, _h_alpha3, _nodes_P1x_loop, _P2_loop)
    return kernels.jit_loops(entries, functools.partial(kernels.module_cache_dir, __file__), helpers)


_NO_EDGES = np.zeros(0)


@functools.lru_cache(maxsize=64)
def _pulse_arrays(pulses):
    """(t_edges_s, A1, A2) of a local-frame PulseSchedule as arrays (memoised: the schedule is frozen)."""
    return (np.array(pulses.t_edges_s, dtype=float), np.array(pulses.A1_lbf, dtype=float),
            np.array(pulses.A2_lbf, dtype=float))


@functools.lru_cache(maxsize=64)
def _body_arrays(schedule):
    """(t_edges_s, A_A, A_N) of a body-frame PulseSchedule as arrays (memoised: the schedule is frozen)."""
    return (np.array(schedule.t_edges_s, dtype=float), np.array(schedule.A1_lbf, dtype=float),
            np.array(schedule.A2_lbf, dtype=float))


def body_newton(z0, p, schedule, max_iter: int):
    """Run the compiled body-axes Newton (``p`` with ``p[21]`` = 1, ``schedule`` a body-frame PulseSchedule);
    returns what :func:`newton` returns."""
    edges, a1, a2 = _body_arrays(schedule)
    out = np.empty(33)
    A = np.empty((3 + edges.shape[0], 21))
    tf = np.empty(13)
    _compiled()["body_newton"](z0, p, edges, a1, a2, int(max_iter), out, A, tf)
    out = out.tolist()
    return out, A[:int(out[32])].tolist(), tf.tolist()


def second_order_P2(z, p, pulses, outer_rule, inner_rule, data):
    """Run :func:`_P2_loop`: ``z`` the solution's unknowns at ``p[0]``, ``pulses`` a local PulseSchedule or None,
    the outer and inner Gauss-Legendre (nodes, weights) on [-1, 1] per arc and per segment
    (:func:`fmus.guidance.pulses.reference_rule`); returns (P2, coupling, control, min H0_aa, nodes) or None where the numpy
    path must decide."""
    return second_order_P2_many([z], [p], pulses, outer_rule, inner_rule, data)[0]


def second_order_P2_many(zs, ps, pulses, outer_rule, inner_rule, data):
    """:func:`second_order_P2` of each pair ``zs[m]``, ``ps[m]`` (the same pulses and rules) in one compiled call
    (:func:`_P2_many_loop`); a list with one answer (or None) per pair."""
    if pulses is None:
        edges = a1 = a2 = _NO_EDGES
    else:
        edges, a1, a2 = _pulse_arrays(pulses)
    xo, wo = outer_rule
    xi, wi = inner_rule
    full, zeroth = kernels._data_tuples(data)
    M = len(zs)
    out = np.empty((M, 5))
    codes = np.empty(M, dtype=np.int64)
    _compiled()["P2_many"](np.array(zs, dtype=float).reshape(M, 4), np.array(ps, dtype=float).reshape(M, -1), edges,
                           a1, a2, np.ascontiguousarray(xo), np.ascontiguousarray(wo), np.ascontiguousarray(xi),
                           np.ascontiguousarray(wi), full, zeroth, out, codes)
    rows = out.tolist()
    return [tuple(rows[m]) if codes[m] == 0 else None for m in range(M)]


def newton(z0, p, pulses, max_iter: int):
    """Run the compiled Newton: ``z0`` 4 floats, ``p`` the 21 floats of :func:`_newton_loop`, ``pulses`` a
    local-frame PulseSchedule or None. Returns the 33 floats of :func:`_newton_loop`, the final path's rows and
    terminal values (:func:`_evaluate`), as lists."""
    if pulses is None:
        edges = a1 = a2 = _NO_EDGES
    else:
        edges, a1, a2 = _pulse_arrays(pulses)
    out = np.empty(33)
    A = np.empty((3 + edges.shape[0], 21))
    tf = np.empty(13)
    _compiled()["newton"](z0, p, edges, a1, a2, int(max_iter), out, A, tf)
    out = out.tolist()
    return out, A[:int(out[32])].tolist(), tf.tolist()


def minimize(lV, lg, h, V, gam, m, n, alpha, max_step, max_exc, tol, max_iterations, data):
    """Run the compiled minimisation (floats in; ``data`` a VehicleData); returns :func:`_minimize_loop`'s tuple."""
    full, _ = kernels._data_tuples(data)
    return _compiled()["minimize"](lV, lg, h, V, gam, m, n, alpha, max_step, max_exc, tol, int(max_iterations), full)
