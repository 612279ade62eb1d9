"""FMU state as bytes: capture, versioning and checked restore (plain Python, no FMI).

An FMU state of our slaves is one self-describing byte string::

    MAGIC  header-length (8 ASCII hex digits)  header (JSON)  payload (pickle)

The JSON header names the model (``Vehicle``, ``Guidance``, ``OpenLoop``), the
model's state layout version, the format version, a fingerprint of the code
(:func:`code_fingerprint`: a built FMU's content tag, or the SHA-256 of the
sources) and the SHA-256 and length of the payload. :func:`unpack`
refuses, with :class:`FmuStateError` naming what differs, anything that is not
such a string, is truncated or altered (payload hash), comes from another
model, another layout version or other code.

The payload is a pickle of a dict of plain values and of our own numerics
objects (the plant state, the guidance law with its warm start and pulse data,
the shooting solution). It is read with a restricted unpickler that resolves
only classes of this package (under whatever name the package is imported),
of numpy and of scipy's interpolation and integration modules, and a few
harmless builtins: a state cannot name any other callable.

The same bytes serve ``fmi2GetFMUstate`` (an immutable snapshot: setting it
twice restores the same state twice) and ``fmi2SerializeFMUstate`` (the bytes
themselves), so an in-process rollback and a restore in another process run
the same code. No module-level mutable state.
"""
from __future__ import annotations

import hashlib
import io
import json
import pickle
import re
from pathlib import Path
from typing import Any, Mapping

#: First bytes of every state.
MAGIC = b"ALS-HJB-FMUSTATE\n"
#: Version of the byte layout described in the module docstring.
FORMAT_VERSION = 1

#: This package's importable root name (``fmus`` or an isolated copy's name).
_ROOT = __name__.split(".")[0]

#: Modules (prefixes) whose classes a state may name, besides this package.
_ALLOWED_MODULE_PREFIXES = ("numpy", "scipy.interpolate", "scipy.integrate", "scipy.optimize",
                            "scipy._lib.array_api_compat",  # the array namespace held by scipy splines
                            "scipy.sparse")
#: Builtins and standard-library names a state may name.
_ALLOWED_GLOBALS = frozenset({
    ("builtins", "complex"), ("builtins", "frozenset"), ("builtins", "set"), ("builtins", "slice"),
    ("builtins", "range"), ("builtins", "float"), ("builtins", "int"), ("builtins", "bool"),
    ("builtins", "tuple"), ("builtins", "list"), ("builtins", "dict"), ("builtins", "str"),
    ("builtins", "bytes"), ("builtins", "bytearray"), ("builtins", "object"),
    ("collections", "OrderedDict"), ("copyreg", "_reconstructor"), ("_codecs", "encode"),
})


class FmuStateError(ValueError):
    """A byte string that is not a state of this model and code (the message says why)."""


def code_fingerprint() -> str:
    """A fingerprint of the code that holds this module.

    In a built FMU the package is named ``<name>_<tag>`` (orchestrator/build.py),
    the tag being derived from the content of everything the FMU ships: the
    tag is the fingerprint (no file is read; the unpack folder this module was
    first loaded from may be gone). For the sources (a checkout or an install),
    the SHA-256 of the ``.py`` files of the package (names relative to it). A
    slave computes it once and passes it to :func:`pack` and :func:`unpack`.
    """
    tagged = re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*_([0-9a-f]{12})", _ROOT)
    if tagged:
        return f"tag:{tagged.group(1)}"
    h = hashlib.sha256()
    root = Path(__file__).resolve().parent.parent
    files = sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)
    if not files:
        raise FmuStateError(f"cannot fingerprint the code: no sources under {root}")
    for path in files:
        h.update(path.relative_to(root).as_posix().encode())
        h.update(b"\0")
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


class _RestrictedUnpickler(pickle.Unpickler):
    """Resolves only this package's classes (renamed to the current root), numpy, scipy and safe builtins."""

    def __init__(self, file: Any, saved_root: str) -> None:
        super().__init__(file)
        self._roots = {_ROOT, saved_root}

    def find_class(self, module: str, name: str) -> Any:
        head, _, rest = module.partition(".")
        if rest and head in self._roots:
            return super().find_class(f"{_ROOT}.{rest}", name)
        if any(module == p or module.startswith(p + ".") for p in _ALLOWED_MODULE_PREFIXES):
            return super().find_class(module, name)
        if (module, name) in _ALLOWED_GLOBALS:
            return super().find_class(module, name)
        raise FmuStateError(f"the state names {module}.{name}, which is not a class of this FMU's code")


def pack(model: str, version: int, payload: Mapping[str, Any], code: str) -> bytes:
    """The state ``payload`` of ``model`` (layout ``version``, code fingerprint ``code``) as bytes."""
    body = pickle.dumps(dict(payload), protocol=pickle.HIGHEST_PROTOCOL)
    header = json.dumps({"format": FORMAT_VERSION, "model": str(model), "version": int(version),
                         "code": str(code), "package": _ROOT, "payload_sha256": hashlib.sha256(body).hexdigest(),
                         "payload_bytes": len(body)}, sort_keys=True).encode("ascii")
    return MAGIC + f"{len(header):08x}".encode("ascii") + header + body


def read_header(blob: bytes) -> dict:
    """The JSON header of a state; :class:`FmuStateError` if ``blob`` is not one."""
    if not isinstance(blob, (bytes, bytearray, memoryview)):
        raise FmuStateError(f"an FMU state must be bytes, got {type(blob).__name__}")
    blob = bytes(blob)
    if not blob.startswith(MAGIC):
        raise FmuStateError(f"not an FMU state of these FMUs (it does not start with {MAGIC!r}; "
                            f"{len(blob)} bytes)")
    at = len(MAGIC)
    try:
        n = int(blob[at:at + 8].decode("ascii"), 16)
        header = json.loads(blob[at + 8:at + 8 + n].decode("ascii"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise FmuStateError(f"corrupt FMU state: unreadable header ({exc})") from None
    if not isinstance(header, dict):
        raise FmuStateError("corrupt FMU state: the header is not a JSON object")
    header["_payload_offset"] = at + 8 + n
    return header


def unpack(blob: bytes, model: str, version: int, code: str) -> dict:
    """The payload of a state made by :func:`pack` for ``model``, ``version`` and code ``code``.

    Raises
    ------
    FmuStateError
        If ``blob`` is not a state, is truncated or altered, belongs to another
        model, another layout version or other code (the message says which,
        with both values).
    """
    header = read_header(blob)
    blob = bytes(blob)
    if header.get("format") != FORMAT_VERSION:
        raise FmuStateError(f"FMU state format {header.get('format')!r}, expected {FORMAT_VERSION}")
    if header.get("model") != model:
        raise FmuStateError(f"the FMU state belongs to model {header.get('model')!r}, not to {model!r}")
    if header.get("version") != version:
        raise FmuStateError(f"{model} FMU state layout version {header.get('version')!r}, "
                            f"this FMU reads version {version}")
    if header.get("code") != code:
        raise FmuStateError(f"the {model} FMU state was saved by other code (fingerprint "
                            f"{str(header.get('code'))[:12]}..., this FMU's {str(code)[:12]}...)")
    body = blob[header["_payload_offset"]:]
    if len(body) != header.get("payload_bytes") or hashlib.sha256(body).hexdigest() != header.get("payload_sha256"):
        raise FmuStateError(f"corrupt {model} FMU state: payload of {len(body)} bytes does not match its "
                            f"header ({header.get('payload_bytes')!r} bytes, SHA-256 "
                            f"{str(header.get('payload_sha256'))[:12]}...)")
    try:
        payload = _RestrictedUnpickler(io.BytesIO(body), str(header.get("package", _ROOT))).load()
    except FmuStateError:
        raise
    except Exception as exc:  # noqa: BLE001 (any unpickling failure is a corrupt state)
        raise FmuStateError(f"corrupt {model} FMU state: {type(exc).__name__}: {exc}") from None
    if not isinstance(payload, dict):
        raise FmuStateError(f"corrupt {model} FMU state: payload is a {type(payload).__name__}, not a dict")
    return payload
