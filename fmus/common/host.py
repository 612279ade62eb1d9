"""How a built FMU's Python code settles into its host process (pythonfmu 0.7.0).

Every slave calls :func:`settle` from its ``__init__`` with pythonfmu's
``resources`` folder. It does nothing for the sources themselves (the ``fmus``
package of a checkout or an install, or a build in progress); it acts only in
a *built* FMU, whose packages ``orchestrator/build.py`` renamed to unique,
content-derived names (``fmus_<tag>``, ``pythonfmu_<tag>``, the slave module
``vehicle_fmu_<tag>``), so that two FMUs built from different code never share
a module and no FMU ever imports the host's ``fmus`` or ``pythonfmu``.

What it does, each for a defect found in pythonfmu 0.7.0 (docs/design-notes.md
item 7):

1. The package's ``__path__`` (and its subpackages') gains this instance's
   unpack folder first and loses folders that no longer exist: an FMU of the
   same code unpacked again after the first unpack folder was deleted then
   still finds the submodules it imports lazily.
2. The ``resources`` folder that pythonfmu's loader inserted at
   ``sys.path[0]`` (on every instantiation, never removed) is removed again:
   the host's ``sys.path`` stays as it was, and nothing of ours shadows the
   host's modules.
3. pythonfmu's ``findClass`` drops a reference it does not own (it
   ``Py_DECREF``s the borrowed dict of the slave module) once per
   instantiation, right after executing the script again in that dict and
   *before* the slave exists: the reference is given back by the script
   itself while it executes (:func:`hold_slave_module_namespace`, called at
   the top level of every FMI 2.0 script), not from :func:`settle`, which
   would come too late for a thin script whose namespace holds no other
   reference (its dict would already be freed: the second instantiation
   crashed).
4. The native wrapper's ``finalizePythonInterpreter`` runs as an ELF
   destructor at process exit *after* the C++ destructor of the static
   ``std::shared_ptr<PyState>`` it assigns: a use-after-free that decrements
   a word of a freed heap chunk and aborts the host at exit ("corrupted
   double-linked list", exit code 134) depending on the memory layout. The
   first pythonfmu library loaded stays loaded until exit (its
   ``STB_GNU_UNIQUE`` symbols make it undeletable), so every Python process
   that ever instantiated a pythonfmu 0.7.0 FMU was exposed. Calling the
   exported ``finalizePythonInterpreter`` now, while everything is alive,
   empties the shared pointer, so that both exit-time destructors find nothing
   to free. Done only when the host started Python itself (then pythonfmu's
   interpreter thread has already ended; were pythonfmu's thread the owner of
   the interpreter, the call would finalize it).

No state is kept: every step is idempotent and reads the process state.
"""
from __future__ import annotations

import ctypes
import os
import re
import sys
from pathlib import Path
from typing import Optional

#: Names given by the build: ``<name>_<12 hex digits>``.
_TAGGED = re.compile(r"^(?P<base>[A-Za-z_][A-Za-z0-9_]*)_(?P<tag>[0-9a-f]{12})$")

#: (runtime package, version) whose native wrapper has the defects of items 3 and 4 (verified:
#: pythonfmu 0.7.0's PySlaveInstance.cpp and fmi2.cpp; add another only after checking its sources).
_NATIVE_DEFECTS = frozenset({("pythonfmu", "0.7.0")})


def is_built_name(name: str) -> bool:
    """True if ``name`` is a package or module name given by the build (``base_<tag>``)."""
    return _TAGGED.match(name) is not None


def settle(slave: object, resources: Optional[str]) -> None:
    """Settle the instance ``slave`` (just created by pythonfmu) into the host process.

    Parameters
    ----------
    slave : object
        The slave instance; its class's module and package tell which built
        copy of the code it is.
    resources : str or None
        The ``resources`` folder pythonfmu passed to the instance.
    """
    cls = type(slave)
    module_names = [m.__module__ for m in cls.__mro__ if m.__module__ != "builtins"]
    slave_module = next((m for m in module_names if "." not in m and is_built_name(m)), None)
    if not resources or slave_module is None:
        return  # not a built FMU: sources, tests, or pythonfmu's build step
    packages = sorted({m.split(".")[0] for m in module_names if is_built_name(m.split(".")[0])})
    _extend_package_paths(resources, packages)
    _restore_sys_path(resources)
    runtime = next((p for p in packages if _TAGGED.match(p).group("base").startswith("pythonfmu")), None)
    version = getattr(sys.modules.get(f"{runtime}._version"), "__version__", None) if runtime else None
    if runtime is not None and (_TAGGED.match(runtime).group("base"), version) in _NATIVE_DEFECTS:
        _empty_native_interpreter_state(resources)


def _extend_package_paths(resources: str, packages: list[str]) -> None:
    """Item 1: put this unpack folder first on each loaded built package's ``__path__``.

    The modules of ``packages`` are picked out of ``sys.modules`` by one ``str.startswith`` each (a
    host with numba and dask loaded has several thousand modules, and an instance's reset settles
    again: splitting every name took about 5 ms per instantiation).
    """
    tops = set(packages)
    prefixes = tuple(p + "." for p in packages)
    for name, mod in [(n, m) for n, m in list(sys.modules.items()) if n in tops or n.startswith(prefixes)]:
        path = getattr(mod, "__path__", None)
        if path is None or not isinstance(path, list):
            continue
        here = os.path.join(resources, *name.split("."))
        if not os.path.isdir(here):
            continue
        path[:] = [here] + [p for p in path if p != here and os.path.isdir(p)]


def _restore_sys_path(resources: str) -> None:
    """Item 2: remove the ``resources`` entry pythonfmu's loader inserted into ``sys.path``."""
    try:
        sys.path.remove(resources)
    except ValueError:
        pass


def hold_slave_module_namespace(namespace: dict) -> None:
    """Item 3: one ``Py_IncRef`` of the FMU script's module namespace each time the script executes.

    pythonfmu 0.7.0 executes the script at its import and again at every
    instantiation, and releases the namespace once per instantiation; the
    scripts call this at their top level (``hold_slave_module_namespace(globals())``),
    so every release is balanced before it happens.
    """
    ctypes.pythonapi.Py_IncRef(ctypes.py_object(namespace))


def _empty_native_interpreter_state(resources: str) -> None:
    """Item 4: call ``finalizePythonInterpreter`` of this FMU's loaded native library."""
    if not sys.platform.startswith("linux") or not getattr(sys, "orig_argv", None):
        return  # the ELF-destructor defect is Linux's; an empty orig_argv: Python may be pythonfmu's own
    import _ctypes

    binaries = Path(resources).parent / "binaries"
    for lib_path in sorted(binaries.glob("*/*.so")):
        try:
            lib = ctypes.CDLL(str(lib_path), mode=os.RTLD_NOLOAD | os.RTLD_NOW)
        except OSError:
            continue  # not loaded in this process (e.g. another platform's folder)
        try:
            fn = getattr(lib, "finalizePythonInterpreter", None)
            if fn is not None:
                fn.restype = None
                fn.argtypes = []
                fn()
        finally:
            _ctypes.dlclose(lib._handle)
