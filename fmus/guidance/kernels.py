"""Optional compiled kernel (numba) for the first-order correction, chapter 5 and section 6.1.2.

:func:`first_order_sums` computes, in one compiled loop over the Gauss-Legendre nodes, what
:func:`fmus.guidance.first_order.first_order_correction` computes with numpy: the zeroth-order path
and its partials d(u, w, h)/d(lambda_h, C_u, C_w) at the nodes (the closed-form arcs, Eqs.
(4.41)-(4.43), (6.10)), the integrand F = lambda0^T eps g (5.2, 6.12, 6.20) real and complex-step
in the five directions (h, u, w, lambda_u, lambda_w), and the sums eps P1 (2.26) and eps P1x
(2.39), (6.13).

One source of truth: nothing here re-types the vehicle or the arcs. The compiled code is the
*same Python source*, compiled by numba: :func:`fmus.vehicle.model.equations_of_motion` (the full
model and its vacuum, flat-Earth limit :meth:`~fmus.vehicle.model.VehicleData.vacuum_flat_earth`,
so eps g = f_full - f_zeroth - pulses is the model's difference as in
:mod:`fmus.guidance.perturbation`), :func:`fmus.guidance.perturbation._pulse_accelerations` (6.2,
6.21) and :func:`fmus.guidance.zeroth_order._arc_increment_scalar` (the closed-form arc with its
partials from a zero start state). Only the frame map (4.12)-(4.17) and the pitch laws (4.25),
(6.16) of :func:`fmus.guidance.first_order._integrand` are written again here (eight lines, in
the same order); tests/test_kernels.py checks the kernel against the numpy path to 1e-12 across
the switches (vacuum, flat Earth, local and body pulses, stage 1, near staging, stage 2).

Optional: numba is the ``[fast]`` extra. Without numba, or with the environment variable
``ALS_GUIDANCE_JIT=0``, :func:`available` is False and the numpy path runs unchanged. numba is
imported on the first use of the kernel only (about 0.4 s), never at import of this module.

Compilation is cached on disk, keyed by content: the cache directory is
``$ALS_GUIDANCE_JIT_CACHE`` (default ``<user cache dir>/als-guidance/numba``), in a subdirectory
named by the SHA-256 of the source files compiled into the kernel and of numba's version; so a
second process, and a Guidance FMU extracted to a new temporary directory (as fmpy does at every
load), finds the compiled kernel of identical sources instead of recompiling (numba's own cache
sits beside the source file, i.e. inside the temporary directory, and is lost with it). An
unwritable cache directory means compiling in every process, never an error.

The compiled functions live in one memo (:func:`_compiled`): a cache of code, not state; the
kernel keeps nothing between calls.
"""
from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import importlib.util
import os
import warnings
from pathlib import Path
from typing import Optional

import numpy as np

from fmus.guidance import perturbation, zeroth_order
from fmus.vehicle import model

#: Environment switch: ``0`` (or ``false``, ``no``, ``off``) runs the numpy path.
ENV_SWITCH = "ALS_GUIDANCE_JIT"
#: Environment variable naming the compiled-kernel cache directory.
ENV_CACHE = "ALS_GUIDANCE_JIT_CACHE"

_OFF = ("0", "false", "no", "off")
_CS = 1e-30  # complex step, as fmus.guidance.first_order._CS

#: Frames of the pulse forces carried by the zeroth-order problem (kernel argument ``frame``).
FRAME_NONE, FRAME_LOCAL, FRAME_BODY = 0, 1, 2


def available() -> bool:
    """True if the kernel is to be used: the switch is not off and numba is installed (not imported)."""
    if os.environ.get(ENV_SWITCH, "1").strip().lower() in _OFF:
        return False
    return _numba_installed()


@functools.lru_cache(maxsize=None)
def _numba_installed() -> bool:
    return importlib.util.find_spec("numba") is not None


def call(fn, *args):
    """``fn(*args)`` (a kernel entry point); None, with a RuntimeWarning naming the error, if compiling or
    running the kernel fails (e.g. an incompatible numba): the caller then runs the numpy path."""
    try:
        return fn(*args)
    except Exception as exc:  # noqa: BLE001 - any failure of the optional kernel falls back to numpy, said so
        warnings.warn(f"fmus.guidance.kernels.{fn.__name__}: the compiled kernel failed ({type(exc).__name__}: "
                      f"{exc}); the numpy path is used ({ENV_SWITCH}=0 selects it without trying the kernel)",
                      RuntimeWarning, stacklevel=3)
        return None


# ----------------------------------------------------------------------
# The kernel source (plain Python; compiled by numba in _compiled())

def pulse_forces(frame, a1, a2):
    """(A_x, A_z, A_A, A_N), lbf, of pulses ``a1``, ``a2`` given in ``frame``: FRAME_LOCAL (A_x, A_z),
    FRAME_BODY (A_A, A_N) or FRAME_NONE (all zero); the other frame's components are 0."""
    ax = az = aa = an = 0.0
    if frame == 1:
        ax, az = a1, a2
    elif frame == 2:
        aa, an = a1, a2
    return ax, az, aa, an


def path_point(tj, t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax, az, lh, cu, g):
    """The zeroth-order path at time ``tj`` from its per-arc data (:class:`fmus.guidance.zeroth_order.ZerothOrderPath`'s
    ``_t_start``, ``_m_start``, ...): (arc index, mass slug, time into the arc s, u ft/s, w ft/s, h ft, and the arc's
    partials d_u, d_w, d_h in (lambda_h, C_u, lambda_w0) from :func:`~fmus.guidance.zeroth_order._arc_increment_scalar`)."""
    i = np.searchsorted(t_start, tj, side="right") - 1  # ZerothOrderPath._index
    i = min(max(i, 0), t_start.shape[0] - 1)
    m = m_start[i] - flow[i] * (tj - t_start[i])
    du, dw, dh, dx, d_u, d_w, d_h = zeroth_order._arc_increment_scalar(m, m_start[i], thrust[i], flow[i], lh, cu, l0[i],
                                                                        g, ax[i], az[i])
    tau = tj - t_start[i]
    # Eqs. (4.41)-(4.43) from the arc-start state
    return i, m, tau, u_s[i] + du, w_s[i] + dw, h_s[i] - w_s[i] * tau + dh, d_u, d_w, d_h


def _integrand_point(h, u, w, lu, lw, m, n, frame, a1, a2, data, zdata):
    """F = lambda0^T eps g at one node: :func:`fmus.guidance.first_order._integrand` for one point.

    Floats or complex (complex step). ``frame``: FRAME_NONE/LOCAL/BODY; ``a1``, ``a2``: the pulse
    forces (A_x, A_z) or (A_A, A_N), lbf; ``data``/``zdata``: the full data and its vacuum,
    flat-Earth limit as :func:`data_tuple`.
    """
    V = np.sqrt(u * u + w * w)  # Eq. (4.16)
    gamma = np.arctan(-w / u)  # Eq. (4.17), u > 0
    sg, cg = np.sin(gamma), np.cos(gamma)
    lam_V = lu * cg - lw * sg  # Eq. (4.12)
    lam_g = -V * (lu * sg + lw * cg)  # Eq. (4.13)
    theta = np.arctan(-lw / lu)  # Eq. (4.25)
    ax, az, aa, an = pulse_forces(frame, a1, a2)
    if frame == 2:
        T = n * data.thrust_vac_per_engine_lbf
        theta = theta - np.arctan(an / (T + aa))  # Eq. (6.16)
    alpha = theta - gamma
    full = model.equations_of_motion(h, V, gamma, m, alpha, n, data)  # f_full
    zero = model.equations_of_motion(h, V, gamma, m, alpha, n, zdata)  # f_zeroth: the vacuum, flat-Earth limit
    pV, pg = perturbation._pulse_accelerations(V, gamma, m, alpha, ax, az, aa, an)  # Eqs. (6.2), (6.21)
    return lam_V * (full[1] - zero[1] - pV) + lam_g * (full[2] - zero[2] - pg)  # Eqs. (5.2), (6.12), (6.20)


def _integrand_gradient_point(h, u, w, lu, lw, m, n, frame, a1, a2, data, zdata, gr):
    """dF/d(h, u, w, lambda_u, lambda_w) of :func:`_integrand_point` at one node by complex step, into ``gr`` (5,).
    (One call site in a loop over the five directions: a fifth of the code to compile.)"""
    c = 1j * _CS
    for d in range(5):  # argument d + i 1e-30 (no array: this runs at every node of every correction)
        gr[d] = _integrand_point(h + (c if d == 0 else 0j), u + (c if d == 1 else 0j), w + (c if d == 2 else 0j),
                                 lu + (c if d == 3 else 0j), lw + (c if d == 4 else 0j), m, n, frame, a1, a2,
                                 data, zdata).imag / _CS


def _node_dF(gr, i, tau, s, d_u, d_w, d_h, dt, pu_s, pw_s, ph_s, dx0, dp):
    """dF/d(V0, gamma0) at one node (the integrand of Eq. 2.39), both components: the gradient ``gr`` through
    d(h, u, w, lambda_u, lambda_w)/d(V0, gamma0) -- the arc ``i``'s start partials ``pu_s``, ``pw_s``, ``ph_s``
    and its own ``d_u``, ``d_w``, ``d_h`` (:func:`path_point`) at ``tau`` into the arc, ``s`` after t0, the arc
    starting ``dt`` after t0, with the initial-state partials ``dx0`` (5.28) and the sensitivities ``dp`` (5.31)."""
    gu = (d_u[0] + dt * d_u[2], d_u[1], d_u[2])  # global partials: d/dlambda_h = d/dlambda_h|arc + (t_a - t0) d/dlambda_w0
    gw = (d_w[0] + dt * d_w[2], d_w[1], d_w[2])
    gh = (d_h[0] + dt * d_h[2], d_h[1], d_h[2])
    gr0, gr1, gr2, gr3, gr4 = gr[0], gr[1], gr[2], gr[3], gr[4]
    dF0 = dF1 = 0.0
    for k in range(2):
        pu = pu_s[i, 0] * dp[0, k] + pu_s[i, 1] * dp[1, k] + pu_s[i, 2] * dp[2, k]
        pw = pw_s[i, 0] * dp[0, k] + pw_s[i, 1] * dp[1, k] + pw_s[i, 2] * dp[2, k]
        ph = ph_s[i, 0] * dp[0, k] + ph_s[i, 1] * dp[1, k] + ph_s[i, 2] * dp[2, k]
        qu = gu[0] * dp[0, k] + gu[1] * dp[1, k] + gu[2] * dp[2, k]
        qw = gw[0] * dp[0, k] + gw[1] * dp[1, k] + gw[2] * dp[2, k]
        qh = gh[0] * dp[0, k] + gh[1] * dp[1, k] + gh[2] * dp[2, k]
        dux = dx0[0, k] + (pu + qu)
        dwx = dx0[1, k] + (pw + qw)
        dhx = -s * dx0[1, k] + (ph - tau * pw + qh)
        dlu = dp[1, k]
        dlw = dp[2, k] + s * dp[0, k]
        dF = gr0 * dhx + gr1 * dux + gr2 * dwx + gr3 * dlu + gr4 * dlw
        if k == 0:
            dF0 = dF
        else:
            dF1 = dF
    return dF0, dF1


def _first_order_sums(t, wq, nq, t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax, az,
                      pu_s, pw_s, ph_s, t0, lh, cu, cw, g, dx0, dp, frame, a1, a2, data, zdata):
    """The loop of :func:`first_order_sums` (see there); ``data``, ``zdata`` plain tuples (:func:`_data_tuples`)."""
    data, zdata = VehicleDataTuple(*data), VehicleDataTuple(*zdata)
    P1 = 0.0
    I0 = 0.0
    I1 = 0.0
    F_f = 0.0
    u_min = np.inf
    gr = np.empty(5)  # the gradient at one node, reused
    for j in range(nq + 1):
        tj = t[j]
        i, m, tau, u, w, h, d_u, d_w, d_h = path_point(tj, t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax, az,
                                                       lh, cu, g)
        lw = cw + lh * (tj - t0)  # Eq. (4.28)
        n = data.engines_stage1 if tj < data.t_stage_s else data.engines_stage2
        F = _integrand_point(h, u, w, cu, lw, m, n, frame, a1[j], a2[j], data, zdata)
        if j == nq:
            F_f = F
            break
        u_min = min(u_min, u)
        s = tj - t0
        _integrand_gradient_point(h, u, w, cu, lw, m, n, frame, a1[j], a2[j], data, zdata, gr)
        dF0, dF1 = _node_dF(gr, i, tau, s, d_u, d_w, d_h, t_start[i] - t0, pu_s, pw_s, ph_s, dx0, dp)
        I0 += wq[j] * dF0  # Eq. (2.39)
        I1 += wq[j] * dF1
        P1 += wq[j] * F  # Eq. (2.26), ERRATA 17
    return P1, I0, I1, F_f, u_min


def _average_sums(t, wq, n_per, edges, t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax, az,
                  t0, lh, cu, cw, g, frame, data):
    """The loop of :func:`average_pulses_along` (see there): the time averages (6.6) per interval; ``data`` a
    plain tuple (:func:`_data_tuples`)."""
    data = VehicleDataTuple(*data)
    n_int = edges.shape[0] - 1
    a1 = np.zeros(n_int)
    a2 = np.zeros(n_int)
    for j in range(t.shape[0]):
        tj = t[j]
        i, m, tau, u, w, h, d_u, d_w, d_h = path_point(tj, t_start, m_start, thrust, flow, l0, u_s, w_s, h_s, ax, az,
                                                       lh, cu, g)
        V = np.hypot(u, w)  # Eq. (4.16)
        gamma = np.arctan2(-w, u)  # Eq. (4.17)
        lw = cw + lh * (tj - t0)  # Eq. (4.28)
        theta = np.arctan2(lw, -cu)  # Eq. (4.25), ERRATA 15 (zeroth_order.pitch_angle_rad)
        alpha = (theta - gamma + np.pi) % (2.0 * np.pi) - np.pi  # zeroth_order.angle_of_attack_rad
        L, D = model.aero_forces_lbf(h, V, alpha, data)
        if frame == 1:
            sg, cg = np.sin(gamma), np.cos(gamma)
            f1, f2 = -D * cg - L * sg, D * sg - L * cg  # Eq. (6.6): A_x, A_z
        else:
            sa, ca = np.sin(alpha), np.cos(alpha)
            f1, f2 = -D * ca + L * sa, D * sa + L * ca  # Eq. (6.14)'s convention: A_A, A_N
        k = j // n_per
        a1[k] += wq[j] * f1
        a2[k] += wq[j] * f2
    for k in range(n_int):
        span = edges[k + 1] - edges[k]
        a1[k] = a1[k] / span  # Eq. (6.6), ERRATA 9
        a2[k] = a2[k] / span
    return a1, a2


# ----------------------------------------------------------------------
# Compilation (lazy, memoised, cached on disk by content)

def _sources() -> list[Path]:
    """The source files whose functions are compiled into the kernel."""
    return [Path(__file__), Path(model.__file__), Path(perturbation.__file__), Path(zeroth_order.__file__)]


def cache_dir() -> Optional[Path]:
    """The content-keyed cache directory of the compiled kernel (None: caching off, ``ALS_GUIDANCE_JIT_CACHE=``).

    ``$ALS_GUIDANCE_JIT_CACHE`` or ``$XDG_CACHE_HOME/als-guidance/numba`` (``~/.cache`` by
    default), then a subdirectory named by the SHA-256 of the compiled sources and numba's version.
    """
    import numba

    base = os.environ.get(ENV_CACHE)
    if base is not None and not base.strip():
        return None
    if base is None:
        xdg = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        base = os.path.join(xdg, "als-guidance", "numba")
    hsh = hashlib.sha256(numba.__version__.encode())
    for p in _sources():
        hsh.update(p.read_bytes())
    return Path(base) / hsh.hexdigest()[:24]


def _content_cache(py_func, directory: Path):
    """A numba function cache in ``directory`` whose freshness stamp is the directory's content key
    (so the location of the source file, e.g. a new temporary FMU directory, does not matter)."""
    from numba.core import caching

    stamp = directory.name

    class _Locator(caching._CacheLocator):
        def __init__(self, func):
            self._lineno = func.__code__.co_firstlineno

        def get_cache_path(self):
            return str(directory)

        def get_source_stamp(self):
            return stamp

        def get_disambiguator(self):
            return str(self._lineno)

        @classmethod
        def from_function(cls, func, py_file):
            self = cls(func)
            try:
                self.ensure_cache_path()
            except OSError:
                return None
            return self

    class _Impl(caching.CompileResultCacheImpl):
        _locator_classes = [_Locator]

    class _Cache(caching.FunctionCache):
        _impl_class = _Impl

    try:
        return _Cache(py_func)
    except RuntimeError:  # no writable directory: no cache
        return None


@functools.lru_cache(maxsize=None)
def _compiled():
    """Import numba, register the model's and the arcs' functions, return the jitted loops by name (memoised;
    each compiled on its first call)."""
    import numba
    from numba.extending import overload, register_jitable

    opts = dict(error_model="numpy")  # a division by zero gives inf/nan (then the numpy path), not an exception
    # The model's elementary dispatchers (math/cmath/numpy by type) are numpy's functions in numba.
    for f, impl in ((model._exp, np.exp), (model._sin, np.sin), (model._cos, np.cos), (model._sqrt, np.sqrt)):
        overload(f)(_elementary_overload(impl))
    for fn in (model.density_slug_ft3, model.pressure_lbf_ft2, model.speed_of_sound_ft_s, model.gravity_ft_s2,
               model.thrust_lbf, model.aero_coefficients, model.dynamic_pressure_lbf_ft2, model.aero_forces_lbf,
               model.equations_of_motion, perturbation._pulse_accelerations, zeroth_order._log_n_scalar,
               zeroth_order._arc_increment_scalar, pulse_forces, path_point, _integrand_point,
               _integrand_gradient_point, _node_dF):
        register_jitable(**opts)(fn)
    return jit_loops((("first_order", _first_order_sums), ("average", _average_sums)), cache_dir)


def jit_loops(entries, directory_of, helpers=()) -> dict:
    """The compiled loops by name: ``numba.njit`` (numpy's error model: a division by zero gives inf/nan, then the
    numpy path, not an exception) of each ``(name, function)`` of ``entries``, after ``helpers`` are registered
    as jitable (what the loops call), each with the content-keyed disk cache (:func:`_content_cache`) in the
    directory ``directory_of()`` returns where there is one (None, or an OSError: no cache). Each loop is
    compiled, or loaded from the cache, on its first call."""
    import numba
    from numba.extending import register_jitable

    opts = dict(error_model="numpy")
    for fn in helpers:
        register_jitable(**opts)(fn)
    directory = None
    try:
        directory = directory_of()
    except OSError:
        pass
    loops = {}
    for name, fn in entries:
        loop = numba.njit(**opts)(fn)
        if directory is not None:
            cache = _content_cache(loop.py_func, directory)
            if cache is not None:
                loop._cache = cache
        loops[name] = loop
    return loops


def module_cache_dir(source_file: str | Path) -> Optional[Path]:
    """:func:`cache_dir` / a key of the content of ``source_file`` (a kernel module of its own: its loops' cache
    changes with its source), or None (caching off)."""
    base = cache_dir()
    if base is None:
        return None
    key = hashlib.sha256(base.name.encode() + Path(source_file).read_bytes()).hexdigest()[:24]
    return base / key


def _elementary_overload(impl):
    """The numba overload of one of the model's elementary dispatchers: ``impl`` (a numpy ufunc)."""
    def typer(x):
        return lambda x: impl(x)
    return typer


def data_tuple(data):
    """The fields of a :class:`~fmus.vehicle.model.VehicleData` (and ``sigma_s_per_ft``) as a namedtuple
    (what compiled code can read by attribute, as the model does)."""
    # Each field as its declared type (float, int, bool), so that the compiled code sees one signature
    # whatever a caller stored (e.g. an int 0 for a float, a numpy bool): no second compilation.
    return VehicleDataTuple(*[t(getattr(data, k)) for k, t in zip(VehicleDataTuple._fields, _FIELD_TYPES)])


@functools.lru_cache(maxsize=16)
def _data_tuples(data):
    """:func:`data_tuple` of ``data`` and of its vacuum, flat-Earth limit as plain tuples (memoised: VehicleData is
    frozen); the compiled loops make the namedtuples again inside.

    Plain tuples, because numba's fast argument typing (in C, by a fingerprint of the value) does not tell two
    namedtuple classes of the same name and fields apart: a second copy of this module in the process (the
    source tree's and a Guidance FMU's ``fmus_<hash>`` package) then resolved every call's types in Python,
    about 50 us per call (a first-order update 60 % slower); a plain tuple of floats, ints and bools is typed
    in C in under a microsecond, the same for every copy."""
    return tuple(data_tuple(data)), tuple(data_tuple(data.vacuum_flat_earth()))


#: The declared type of each field of VehicleDataTuple.
_FIELD_TYPES = tuple(type(f.default) for f in dataclasses.fields(model.VehicleData)) + (float,)

#: The fields of VehicleData and its sigma_s_per_ft, as a namedtuple class defined here (a class numba's
#: on-disk cache pickles by reference: its cache keys hold the argument types).
VehicleDataTuple = collections.namedtuple(
    "VehicleDataTuple", [f.name for f in dataclasses.fields(model.VehicleData)] + ["sigma_s_per_ft"])


def first_order_sums(path, data, t_nodes, w_nodes, dx0, dp_dx, pulses=None):
    """eps P1, the integral of dF/d(V0, gamma0), F(t_f) and min u over the nodes, compiled.

    Parameters
    ----------
    path : ZerothOrderPath
        The zeroth-order path (its per-arc data: start times s, masses slug, thrust lbf, flow
        slug/s, lambda_w at arc starts s^2/ft, start states ft/s and ft, pulse forces lbf, start
        partials).
    data : VehicleData
        The full problem.
    t_nodes, w_nodes : ndarray (N,)
        Gauss-Legendre nodes (s) and weights (s) of every arc (:func:`fmus.guidance.pulses.arc_nodes`).
    dx0 : ndarray (2, 2)
        d(u0, w0)/d(V0, gamma0), Eq. (5.28).
    dp_dx : ndarray (4, 2)
        d(lambda_h, C_u, C_w, t_f)/d(V0, gamma0), the linear system (5.31).
    pulses : PulseSchedule, optional
        The pulses carried by the zeroth-order problem (held fixed).

    Returns
    -------
    tuple
        (P1 s, integral of dF/dV0 s/(ft/s), integral of dF/dgamma0 s/rad, F(t_f) 1, min u ft/s).
    """
    loop = _compiled()["first_order"]
    nq = len(t_nodes)
    t = np.empty(nq + 1)
    t[:nq] = t_nodes
    t[nq] = path.t_f_s
    if pulses is None:
        frame, a1, a2 = FRAME_NONE, np.zeros(nq + 1), np.zeros(nq + 1)
    else:
        frame = FRAME_BODY if pulses.frame == "body" else FRAME_LOCAL
        a1, a2 = (np.asarray(a, dtype=float) for a in pulses.values(t))
    full, zeroth = _data_tuples(data)
    return loop(t, np.asarray(w_nodes, dtype=float), nq, path._t_start, path._m_start, path._thrust, path._flow,
                path._l0, path._u_s, path._w_s, path._h_s, path._ax, path._az, path._pu_s, path._pw_s, path._ph_s,
                path.t0_s, path.lambda_h, path.c_u, path.c_w, path.g_s_ft_s2, np.asarray(dx0, dtype=float),
                np.asarray(dp_dx, dtype=float), frame, a1, a2, full, zeroth)


def average_pulses_along(path, t_edges_s, t_nodes, w_nodes, n_per: int, data, frame: str):
    """:func:`fmus.guidance.pulses.average_pulses` with the report's time weighting (6.6) along the
    zeroth-order path ``path`` and its control (:func:`fmus.guidance.pulses.vacuum_path_sampler`), compiled.

    Parameters
    ----------
    path : ZerothOrderPath
        The path along which the aerodynamic force of the full model is averaged.
    t_edges_s : sequence of float
        Interval edges, s.
    t_nodes, w_nodes : ndarray
        Gauss-Legendre nodes (s) and weights (s) of every interval, ``n_per`` per interval, concatenated.
    n_per : int
        Nodes per interval.
    data : VehicleData
        The full vehicle.
    frame : str
        ``"local"`` (A_x, A_z) or ``"body"`` (A_A, A_N).

    Returns
    -------
    tuple of ndarray
        (A1, A2) per interval, lbf.
    """
    full, _ = _data_tuples(data)
    return _compiled()["average"](np.asarray(t_nodes, dtype=float), np.asarray(w_nodes, dtype=float), int(n_per),
                                  np.asarray(t_edges_s, dtype=float), path._t_start, path._m_start, path._thrust,
                                  path._flow, path._l0, path._u_s, path._w_s, path._h_s, path._ax, path._az,
                                  path.t0_s, path.lambda_h, path.c_u, path.c_w, path.g_s_ft_s2,
                                  FRAME_LOCAL if frame == "local" else FRAME_BODY, full)
