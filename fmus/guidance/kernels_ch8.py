"""Optional compiled kernel (numba) for chapter 8's collocation (the orders first_ch8, first_pulse_ch8).

:func:`collocation` runs, in one compiled loop, what
:func:`fmus.guidance.chapter8_collocation.first_order_multipliers_ch8_collocation` runs with numpy
(Eqs. 8.19-8.30): the zeroth-order path at the collocation nodes (the closed-form arcs, as
:mod:`fmus.guidance.kernels`), at each node the complex-step Jacobian A of the zeroth-order canonical
field and the forcing G = [g + f_theta theta_eps; -g_y^T lambda0] with g = f_full - f_zeroth - pulses
(8.30 with f_uy = 0; :func:`coefficients` gives them alone, for the tests), each step's Gauss-Legendre
stage system (the lambda stages explicit, the y stages by Gaussian elimination with partial pivoting,
3s x 3s, as the numpy path's block solve) and the chain of steps applied to Phi's lambda columns and
the particular solution. :func:`terminal_pieces` and :func:`path_u` are the terminal pieces of
8.27-8.28 and the u > 0 check of :mod:`fmus.guidance.chapter8_law`.

One source of truth, as :mod:`fmus.guidance.kernels`: the vehicle is
:func:`fmus.vehicle.model.equations_of_motion` compiled by numba from its own source (the full
model and its vacuum, flat-Earth limit), the pulses :func:`fmus.guidance.perturbation._pulse_accelerations`.
Only the frame map of :func:`fmus.guidance.chapter8.cartesian_rates` (Eqs. 4.11, 4.16-4.17) and the
pitch law of :func:`fmus.guidance.chapter8.optimal_pitch` (4.25, 6.16) are written again here (a few
lines, the same operations). The complex-step evaluations that the numpy path makes twice with the
same arguments (the vacuum rates at y + i h e_j, in A and in g_y; at theta + i h, in f_theta and g_theta)
are made once; the direction lambda_h, whose field column is exactly (0, 0, 0, 1, 0, 0) (f0 does not
depend on lambda_h; Eqs. 4.26-4.28), is not evaluated. tests/test_kernels_ch8.py checks the kernel
against the numpy path to 1e-12 (vacuum, local and body pulses, both stages).

The switch, the cache and numba's import are those of :mod:`fmus.guidance.kernels`
(``ALS_GUIDANCE_JIT=0`` runs the numpy path; :func:`fmus.guidance.kernels.available`); the compiled
loop is cached on disk in a subdirectory of :func:`fmus.guidance.kernels.cache_dir` keyed by this
file's content too. Measured: the first process on a machine compiles for about 8.5 s; later
processes load it in about 0.3 s on their first chapter 8 update (after numba's own start-up, see
:mod:`fmus.guidance.kernels`); a 400-step first_ch8 flight saves about 1.7 s of updates. No module-level
mutable state (the memo of compiled code is a cache of code).
"""
from __future__ import annotations

import functools

import numpy as np

from fmus.guidance import kernels, perturbation
from fmus.vehicle import model

_CS = 1e-30        # complex step, as fmus.guidance.chapter8._CS
_FD_THETA = 1e-4   # central difference for H_theta_theta, rad, as fmus.guidance.chapter8._FD_THETA


# ----------------------------------------------------------------------
# The kernel source (plain Python; compiled by numba in _compiled())

def _wind(w, u):
    """(V, gamma, sin gamma, cos gamma) of (w, u): the frame map of :func:`fmus.guidance.chapter8.cartesian_rates`."""
    V = np.sqrt(u * u + w * w)  # Eq. (4.16)
    g = np.arctan(-w / u)  # Eq. (4.17), u > 0
    return V, g, np.sin(g), np.cos(g)


def _rates(h, V, g, sg, cg, theta, m, n, data, ax, az, aa, an):
    """(dw/dt, du/dt, dh/dt) from the wind-axes state: the rest of :func:`fmus.guidance.chapter8.cartesian_rates`."""
    alpha = theta - g
    r = model.equations_of_motion(h, V, g, m, alpha, n, data)
    pV, pg = perturbation._pulse_accelerations(V, g, m, alpha, ax, az, aa, an)  # Eqs. (6.2), (6.21)
    Vd = r[1] + pV
    gd = r[2] + pg
    return -Vd * sg - V * gd * cg, Vd * cg - V * gd * sg, r[0]  # Eq. (4.11) differentiated


def _cartesian_point(w, u, h, theta, m, n, data, ax, az, aa, an):
    """(dw/dt, du/dt, dh/dt) at one point: :func:`fmus.guidance.chapter8.cartesian_rates` (floats or complex)."""
    V, g, sg, cg = _wind(w, u)
    return _rates(h, V, g, sg, cg, theta, m, n, data, ax, az, aa, an)


def _pitch(lw, lu, T, frame, a1, a2):
    """:func:`fmus.guidance.chapter8.optimal_pitch`: Eq. (4.25); body-axes pulses Eq. (6.16)."""
    theta = np.arctan(-lw / lu)
    if frame == 2:
        theta = theta - np.arctan(a2 / (T + a1))
    return theta


def _node(w, u, h, lw, lu, lh, mk, nk, Tk, frame, b1, b2, data, zdata, A, G, k):
    """A(tau) into A[k] (6, 6) and G(tau) into G[k] (6,) at one node: the numpy path's
    :func:`fmus.guidance.chapter8_collocation._coefficients` for one point."""
    c = 1j * _CS
    ax, az, aa, an = kernels.pulse_forces(frame, b1, b2)
    theta = _pitch(lw, lu, Tk, frame, b1, b2)
    # The frame map is evaluated once per distinct (w, u): the vacuum and full rates at the same point share it.
    V, g, sg, cg = _wind(w, u)
    # A: columns w, u, h (complex y, real pitch; the same points give g_y with the full rates),
    # lambda_w, lambda_u (complex pitch); lambda_h exact.
    for j in range(3):
        wc = w + (c if j == 0 else 0j)
        uc = u + (c if j == 1 else 0j)
        hc = h + (c if j == 2 else 0j)
        Vc, gc, sgc, cgc = _wind(wc, uc)
        f = _rates(hc, Vc, gc, sgc, cgc, theta + 0j, mk, nk, zdata, ax, az, aa, an)
        A[k, 0, j] = f[0].imag / _CS
        A[k, 1, j] = f[1].imag / _CS
        A[k, 2, j] = f[2].imag / _CS
        ff = _rates(hc, Vc, gc, sgc, cgc, theta + 0j, mk, nk, data, 0.0, 0.0, 0.0, 0.0)
        gy0 = (ff[0].imag - f[0].imag) / _CS  # g = f_full - f_zeroth (- pulses), Eq. (8.30)
        gy1 = (ff[1].imag - f[1].imag) / _CS
        gy2 = (ff[2].imag - f[2].imag) / _CS
        G[k, 3 + j] = -(gy0 * lw + gy1 * lu + gy2 * lh)  # -g_y^T lambda0
    for j in range(2):
        th = _pitch(lw + (c if j == 0 else 0j), lu + (c if j == 1 else 0j), Tk, frame, b1, b2)
        f = _rates(h, V, g, sg, cg, th, mk, nk, zdata, ax, az, aa, an)
        A[k, 0, 3 + j] = f[0].imag / _CS
        A[k, 1, 3 + j] = f[1].imag / _CS
        A[k, 2, 3 + j] = f[2].imag / _CS
    for i in range(6):
        A[k, i, 5] = 0.0
        if i >= 3:
            for j in range(5):
                A[k, i, j] = 0.0
    A[k, 3, 5] = 1.0  # Eqs. (4.26)-(4.28): lambda_w' = lambda_h
    # G = [g + f_theta theta_eps; -g_y^T lambda0] (Eq. 8.30 with f_uy = 0).
    full0 = _rates(h, V, g, sg, cg, theta, mk, nk, data, 0.0, 0.0, 0.0, 0.0)
    vac0 = _rates(h, V, g, sg, cg, theta, mk, nk, zdata, ax, az, aa, an)
    vth = _rates(h, V, g, sg, cg, theta + c, mk, nk, zdata, ax, az, aa, an)
    fp = _rates(h, V, g, sg, cg, theta + _FD_THETA + c, mk, nk, zdata, ax, az, aa, an)
    fm = _rates(h, V, g, sg, cg, theta - _FD_THETA + c, mk, nk, zdata, ax, az, aa, an)
    h_p = lw * (fp[0].imag / _CS) + lu * (fp[1].imag / _CS) + lh * (fp[2].imag / _CS)
    h_m = lw * (fm[0].imag / _CS) + lu * (fm[1].imag / _CS) + lh * (fm[2].imag / _CS)
    h_thth = (h_p - h_m) / (2 * _FD_THETA)
    fth = _rates(h, V, g, sg, cg, theta + c, mk, nk, data, 0.0, 0.0, 0.0, 0.0)
    g_th0 = (fth[0].imag - vth[0].imag) / _CS
    g_th1 = (fth[1].imag - vth[1].imag) / _CS
    g_th2 = (fth[2].imag - vth[2].imag) / _CS
    theta_eps = -(lw * g_th0 + lu * g_th1 + lh * g_th2) / h_thth
    G[k, 0] = (full0[0] - vac0[0]) + (vth[0].imag / _CS) * theta_eps
    G[k, 1] = (full0[1] - vac0[1]) + (vth[1].imag / _CS) * theta_eps
    G[k, 2] = (full0[2] - vac0[2]) + (vth[2].imag / _CS) * theta_eps


def _coefficients_loop(z, m, n, T, frame, a1, a2, data, zdata, A, G):
    """The loop of :func:`coefficients` (see there); fills A (K, 6, 6) and G (K, 6). ``data``, ``zdata``: plain
    tuples (:func:`fmus.guidance.kernels._data_tuples`)."""
    data, zdata = kernels.VehicleDataTuple(*data), kernels.VehicleDataTuple(*zdata)
    for k in range(z.shape[1]):
        _node(z[0, k], z[1, k], z[2, k], z[3, k], z[4, k], z[5, k], m[k], n[k], T[k], frame, a1[k], a2[k],
              data, zdata, A, G, k)


def _solve_in_place(M, R, nrow, ncol):
    """Gaussian elimination with partial pivoting: M (nrow x nrow) X = R (nrow x ncol), X into R."""
    for p in range(nrow):
        q = p
        big = abs(M[p, p])
        for r in range(p + 1, nrow):
            if abs(M[r, p]) > big:
                big = abs(M[r, p])
                q = r
        if q != p:
            for c in range(nrow):
                M[p, c], M[q, c] = M[q, c], M[p, c]
            for c in range(ncol):
                R[p, c], R[q, c] = R[q, c], R[p, c]
        piv = M[p, p]
        for r in range(p + 1, nrow):
            f = M[r, p] / piv
            if f != 0.0:
                for c in range(p + 1, nrow):
                    M[r, c] -= f * M[p, c]
                for c in range(ncol):
                    R[r, c] -= f * R[p, c]
    for p in range(nrow - 1, -1, -1):
        for c in range(ncol):
            acc = R[p, c]
            for r in range(p + 1, nrow):
                acc -= M[p, r] * R[r, c]
            R[p, c] = acc / M[p, p]


def _collocation_loop(tau, h_k, a, b, a1n, a2n, frame, t_start, m_start, thrust, flow, l0, u_s, w_s, h_s,
                      ax_s, az_s, t0, lh, cu, cw, g, data, zdata, Y):
    """The loop of :func:`collocation` (see there): Y (6, 4) = [Phi | z_p] at the end of the last step. ``data``,
    ``zdata``: plain tuples (:func:`fmus.guidance.kernels._data_tuples`)."""
    data, zdata = kernels.VehicleDataTuple(*data), kernels.VehicleDataTuple(*zdata)
    s = a.shape[0]
    N = h_k.shape[0]
    A = np.empty((s, 6, 6))
    G = np.empty((s, 6))
    Lam = np.empty((s, 3, 4))  # lambda stage values (w, u, h) per column
    M = np.empty((3 * s, 3 * s))
    R = np.empty((3 * s, 4))
    for r in range(6):
        for c in range(4):
            Y[r, c] = 0.0
    Y[3, 0] = Y[4, 1] = Y[5, 2] = 1.0  # Phi(t, t) lambda columns: [0; I]; z_p(t) = 0
    for kk in range(N):
        h = h_k[kk]
        for i in range(s):
            k = kk * s + i
            tj = tau[k]
            _, m, _, u, w, hh, _, _, _ = kernels.path_point(tj, t_start, m_start, thrust, flow, l0, u_s, w_s, h_s,
                                                            ax_s, az_s, lh, cu, g)
            lw = cw + lh * (tj - t0)  # Eq. (4.28)
            n = data.engines_stage1 if tj < data.t_stage_s else data.engines_stage2
            _node(w, u, hh, lw, cu, lh, m, n, n * data.thrust_vac_per_engine_lbf, frame, a1n[k], a2n[k],
                  data, zdata, A, G, i)
        # Stage values Y_i = x_k + h sum_j a_ij (A_j Y_j + G_j) (G in column 3 only). The lambda rows of A
        # are exactly (0 0 0 0 0 1; 0; 0) (Eqs. 4.26-4.28), so the lambda stages are explicit (lambda_h and
        # lambda_u first, then lambda_w) and only the y stages need a solve: (I - h a x A_yy) Y = rhs.
        for c in range(4):
            wg = 1.0 if c == 3 else 0.0
            for i in range(s):
                su = 0.0
                sh = 0.0
                for j in range(s):
                    su += a[i, j] * (wg * G[j, 4])
                    sh += a[i, j] * (wg * G[j, 5])
                Lam[i, 1, c] = Y[4, c] + h * su
                Lam[i, 2, c] = Y[5, c] + h * sh
            for i in range(s):
                sw = 0.0
                for j in range(s):
                    sw += a[i, j] * (Lam[j, 2, c] + wg * G[j, 3])
                Lam[i, 0, c] = Y[3, c] + h * sw
            for i in range(s):
                for r in range(3):
                    acc = 0.0
                    for j in range(s):
                        t = wg * G[j, r]
                        for q in range(3):
                            t += A[j, r, 3 + q] * Lam[j, q, c]
                        acc += a[i, j] * t
                    R[3 * i + r, c] = Y[r, c] + h * acc
        for i in range(s):
            for r in range(3):
                for j in range(s):
                    for q in range(3):
                        M[3 * i + r, 3 * j + q] = (1.0 if (i == j and r == q) else 0.0) - h * a[i, j] * A[j, r, q]
        _solve_in_place(M, R, 3 * s, 4)
        # x_{k+1} = x_k + h sum_i b_i (A_i Y_i + G_i).
        for c in range(4):
            wg = 1.0 if c == 3 else 0.0
            for r in range(3):
                acc = 0.0
                for i in range(s):
                    t = wg * G[i, r]
                    for q in range(3):
                        t += A[i, r, q] * R[3 * i + q, c] + A[i, r, 3 + q] * Lam[i, q, c]
                    acc += b[i] * t
                Y[r, c] += h * acc
            aw = 0.0
            au = 0.0
            ah = 0.0
            for i in range(s):
                aw += b[i] * (Lam[i, 2, c] + wg * G[i, 3])
                au += b[i] * (wg * G[i, 4])
                ah += b[i] * (wg * G[i, 5])
            Y[3, c] += h * aw
            Y[4, c] += h * au
            Y[5, c] += h * ah


def _path_u_loop(t, t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax_s, az_s, lh, cu, g, out):
    """u (ft/s) of the zeroth-order path at the times t (the closed-form arcs, :func:`fmus.guidance.kernels.path_point`)."""
    for k in range(t.shape[0]):
        out[k] = kernels.path_point(t[k], t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax_s, az_s, lh, cu, g)[3]


def _terminal_loop(zf, m, n, T, frame, b1, b2, data, zdata, out):
    """:func:`fmus.guidance.chapter8_collocation._terminal_pieces` at one point: out (11,) = f0 (3), g0 (3),
    lambda0^T f0_y (3), lambda0^T df0/dm m (1, times 1/m: dH0/dm), H0 (1). ``data``, ``zdata``: plain tuples."""
    data, zdata = kernels.VehicleDataTuple(*data), kernels.VehicleDataTuple(*zdata)
    w, u, h, lw, lu, lh = zf[0], zf[1], zf[2], zf[3], zf[4], zf[5]
    ax, az, aa, an = kernels.pulse_forces(frame, b1, b2)
    theta = _pitch(lw, lu, T, frame, b1, b2)
    f0 = _cartesian_point(w, u, h, theta, m, n, zdata, ax, az, aa, an)
    full = _cartesian_point(w, u, h, theta, m, n, data, 0.0, 0.0, 0.0, 0.0)
    c = 1j * _CS
    out[0], out[1], out[2] = f0[0], f0[1], f0[2]
    out[3], out[4], out[5] = full[0] - f0[0], full[1] - f0[1], full[2] - f0[2]
    for j in range(3):
        f = _cartesian_point(w + (c if j == 0 else 0j), u + (c if j == 1 else 0j), h + (c if j == 2 else 0j),
                             theta + 0j, m + 0j, n, zdata, ax, az, aa, an)
        out[6 + j] = lw * (f[0].imag / _CS) + lu * (f[1].imag / _CS) + lh * (f[2].imag / _CS)
    f = _cartesian_point(w + 0j, u + 0j, h + 0j, theta + 0j, m + c * m, n, zdata, ax, az, aa, an)
    out[9] = lw * (f[0].imag / (_CS * m)) + lu * (f[1].imag / (_CS * m)) + lh * (f[2].imag / (_CS * m))
    out[10] = lw * f0[0] + lu * f0[1] + lh * f0[2]


# ----------------------------------------------------------------------
# Compilation (lazy, memoised, cached on disk by content: kernels.py's helpers)

@functools.lru_cache(maxsize=None)
def _compiled():
    """The jitted loops by name (memoised; each compiled, or loaded from the cache, on its first call). Registers the model's functions through
    :func:`fmus.guidance.kernels._compiled` first."""
    kernels._compiled()  # registers model.*, perturbation._pulse_accelerations and the elementary overloads
    entries = (("coefficients", _coefficients_loop), ("collocation", _collocation_loop),
               ("terminal", _terminal_loop), ("path_u", _path_u_loop))
    helpers = (_wind, _rates, _cartesian_point, _pitch, _node, _solve_in_place)
    return kernels.jit_loops(entries, functools.partial(kernels.module_cache_dir, __file__), helpers)


def coefficients(z, m, n, T, frame: str, a1, a2, data):
    """A(tau) (K, 6, 6) and G(tau) (K, 6) at K nodes, compiled.

    Parameters
    ----------
    z : ndarray (6, K)
        The zeroth-order path (w ft/s, u ft/s, h ft, lambda_w, lambda_u s/(ft/s), lambda_h s/ft) at the nodes.
    m, n, T : ndarray (K,)
        Mass slug, burning engines, vacuum thrust lbf at the nodes.
    frame : str
        ``"local"`` or ``"body"`` (the pulses' frame; ``a1 = a2 = 0`` means no pulses).
    a1, a2 : ndarray (K,) or None
        Pulse forces (A_x, A_z) or (A_A, A_N), lbf (None: no pulses).
    data : VehicleData
        The full problem (its vacuum, flat-Earth limit is the zeroth order).
    """
    K = z.shape[1]
    if a1 is None:
        fr, a1, a2 = kernels.FRAME_NONE, np.zeros(K), np.zeros(K)
    else:
        fr = kernels.FRAME_BODY if frame == "body" else kernels.FRAME_LOCAL
    full, zeroth = kernels._data_tuples(data)
    A = np.empty((K, 6, 6))
    G = np.empty((K, 6))
    _compiled()["coefficients"](np.ascontiguousarray(z, dtype=float), np.asarray(m, dtype=float), np.asarray(n, dtype=float),
                np.asarray(T, dtype=float), fr, np.asarray(a1, dtype=float), np.asarray(a2, dtype=float), full, zeroth,
                A, G)
    return A, G


def collocation(path, data, tau, h_k, a, b, pulses=None):
    """[Phi | z_p] (6, 4) at t_f: chapter 8's linear problem (8.19)-(8.30) by Gauss-Legendre collocation, compiled.

    The steps of :func:`fmus.guidance.chapter8_collocation.first_order_multipliers_ch8_collocation` (its
    nodes ``tau`` (N s,), step-major, its step lengths ``h_k`` (N,) s and the tableau ``a`` (s, s), ``b``
    (s,)): the zeroth-order path at the nodes from the closed-form arcs of ``path`` (as
    :mod:`fmus.guidance.kernels`), A and G there (:func:`coefficients`), each step's stage system and the
    chain of steps applied to the four columns (Phi's lambda columns and the particular solution).
    """
    tau = np.asarray(tau, dtype=float)
    if pulses is None:
        fr, a1, a2 = kernels.FRAME_NONE, np.zeros(tau.size), np.zeros(tau.size)
    else:
        fr = kernels.FRAME_BODY if pulses.frame == "body" else kernels.FRAME_LOCAL
        a1, a2 = (np.asarray(x, dtype=float) for x in pulses.values(tau))
    full, zeroth = kernels._data_tuples(data)
    Y = np.empty((6, 4))
    _compiled()["collocation"](tau, np.asarray(h_k, dtype=float), np.asarray(a, dtype=float),
                               np.asarray(b, dtype=float), a1, a2, fr, path._t_start, path._m_start, path._thrust,
                               path._flow, path._l0, path._u_s, path._w_s, path._h_s, path._ax, path._az,
                               path.t0_s, path.lambda_h, path.c_u, path.c_w, path.g_s_ft_s2, full, zeroth, Y)
    return Y


def terminal_pieces(zf, m, n, T, frame: str, a1, a2, data):
    """:func:`fmus.guidance.chapter8_collocation._terminal_pieces` compiled: one array (11,) of f0 (3), g0 (3),
    lambda0^T f0_y (3), dH0/dm (1, per slug: the caller multiplies by dm/dt) and H0 (1).

    ``zf`` (6,) the zeroth-order path at t_f, ``m`` slug, ``n`` engines, ``T`` lbf there; ``a1``, ``a2`` the
    pulse forces (None: no pulses) in ``frame``.
    """
    if a1 is None:
        fr, a1, a2 = kernels.FRAME_NONE, 0.0, 0.0
    else:
        fr = kernels.FRAME_BODY if frame == "body" else kernels.FRAME_LOCAL
    full, zeroth = kernels._data_tuples(data)
    out = np.empty(11)
    _compiled()["terminal"](np.asarray(zf, dtype=float), float(m), float(n), float(T), fr, float(a1), float(a2),
                            full, zeroth, out)
    return out


def path_u(path, t):
    """u (ft/s) of the zeroth-order path ``path`` at the times ``t`` (s): ``path.states(t).u_ft_s`` compiled."""
    t = np.asarray(t, dtype=float)
    out = np.empty(t.size)
    _compiled()["path_u"](t, path._t_start, path._m_start, path._thrust, path._flow, path._l0, path._u_s, path._w_s,
                          path._h_s, path._ax, path._az, path.lambda_h, path.c_u, path.g_s_ft_s2, out)
    return out
