"""Host requirements of our FMUs: a Python with numpy and scipy (pythonfmu's model).

pythonfmu and pythonfmu3 FMUs run their slave in the Python interpreter that the
FMU binary loads on the host; the ``fmus`` package travels inside the FMU, its
third-party imports do not. Each FMU script calls :func:`require_host_packages`
before anything else, so that a host without them fails at instantiation with
one error naming what is missing (pythonfmu logs the exception raised while
importing the script), not with a traceback from deep inside the numerics.
"""
from __future__ import annotations

import importlib.util
import sys
from typing import Sequence

#: Third-party packages the numerics import (import name, what for).
HOST_PACKAGES: tuple[tuple[str, str], ...] = (("numpy", "arrays"), ("scipy", "root finding, quadrature, ODEs"))


def missing_packages(names: Sequence[str] = tuple(n for n, _ in HOST_PACKAGES)) -> list[str]:
    """The names in ``names`` that this Python cannot import."""
    missing = []
    for name in names:
        if name in sys.modules and sys.modules[name] is None:  # import blocked
            missing.append(name)
            continue
        try:
            found = importlib.util.find_spec(name) is not None
        except (ImportError, ValueError):
            found = False
        if not found:
            missing.append(name)
    return missing


def require_host_packages(fmu: str, names: Sequence[str] = tuple(n for n, _ in HOST_PACKAGES)) -> None:
    """Raise ImportError naming the missing packages if this Python lacks any of ``names``.

    Parameters
    ----------
    fmu : str
        The FMU's model name, for the message.
    names : sequence of str
        Import names to check (default: numpy and scipy).
    """
    missing = missing_packages(names)
    if missing:
        raise ImportError(
            f"{fmu}.fmu needs a Python with {' and '.join(names)} on the host; missing in "
            f"{sys.executable or 'the embedded Python'} (Python {sys.version.split()[0]}): "
            f"{', '.join(missing)} (install with: python -m pip install {' '.join(missing)})")
