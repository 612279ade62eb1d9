"""Safe XML for the SSP files: no DOCTYPE, no entities, no network; SSP 1.0 schema validation (fmpy's XSDs).

Also the small helpers that name an element in a message (``<ssd:Connection ...> (line 12)``)
and check a relative reference.
"""
from __future__ import annotations

from pathlib import Path, PurePosixPath
from typing import Optional

from lxml import etree

from orchestrator.ssp.errors import SSPError

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}


def secure_parser() -> etree.XMLParser:
    """An lxml parser with entity resolution, DTD loading and network access off."""
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                           dtd_validation=False, huge_tree=False, remove_blank_text=False)


#: "<!DOCTYPE" in the encodings an XML parser auto-detects (UTF-8/ASCII, UTF-16, UTF-32).
_DOCTYPE_PATTERNS = tuple({"<!DOCTYPE".encode(e) for e in ("utf-8", "utf-16-le", "utf-16-be",
                                                          "utf-32-le", "utf-32-be")})


def refuse_doctype(data: bytes, display: str) -> None:
    """Refuse a document carrying a DOCTYPE *before* it is parsed.

    Entity declarations live only in a DOCTYPE; libxml2 expands internal entities in
    attribute values even with ``resolve_entities=False``, so an XML bomb must be
    stopped before parsing, not by inspecting the parsed tree (the parse is the attack).

    Raises
    ------
    SSPError
    """
    if any(pat in data for pat in _DOCTYPE_PATTERNS):
        raise SSPError(display, "<!DOCTYPE>", "DTDs and entity declarations are not supported "
                       "(no DOCTYPE allowed); refused before parsing")


def parse_xml(path: Path, display: Optional[str] = None) -> etree._ElementTree:
    """Parse an XML file safely; a DOCTYPE is refused.

    Raises
    ------
    SSPError
        If the file is missing, not well-formed, or carries a DOCTYPE.
    """
    display = display or str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SSPError(display, "", f"cannot read file ({exc.strerror or exc})") from None
    refuse_doctype(data, display)
    try:
        tree = etree.ElementTree(etree.fromstring(data, secure_parser()))
    except etree.XMLSyntaxError as exc:
        line = getattr(exc, "lineno", 0) or 0
        raise SSPError(display, f"line {line}", f"not well-formed XML: {exc.msg}") from None
    if tree.docinfo.doctype:
        raise SSPError(display, "<!DOCTYPE>", "DTDs are not supported (no DOCTYPE allowed)")
    return tree


def schema_dir() -> Path:
    """The SSP 1.0 XML schemas shipped with fmpy."""
    import fmpy.ssp

    return Path(fmpy.ssp.__file__).resolve().parent / "schema"


def load_schema(name: str) -> etree.XMLSchema:
    """The SSP schema ``name`` (e.g. ``SystemStructureDescription.xsd``) from fmpy."""
    path = schema_dir() / name
    return etree.XMLSchema(etree.parse(str(path), secure_parser()))


def validate_against_schema(root: etree._Element, schema_name: str, display: str) -> None:
    """Validate ``root`` against an SSP schema; raise :class:`SSPError` on the first error."""
    schema = load_schema(schema_name)
    if not schema.validate(root):
        err = schema.error_log[0]
        msg = err.message
        raise SSPError(display, f"line {err.line}", f"not valid against {schema_name}: {msg}")


def _tag(el: etree._Element) -> str:
    q = etree.QName(el)
    prefix = next((p for p, uri in NS.items() if uri == q.namespace), None)
    return f"{prefix}:{q.localname}" if prefix else q.localname


def _describe(el: etree._Element, *attrs: str) -> str:
    """``<ssd:Connection startElement="vehicle" ...> (line 12)`` for messages."""
    shown = " ".join(f'{a}="{el.get(a)}"' for a in attrs if el.get(a) is not None)
    return f"<{_tag(el)}{' ' + shown if shown else ''}> (line {el.sourceline})"


def _q(prefix: str, local: str) -> str:
    return f"{{{NS[prefix]}}}{local}"


def _copy(el: etree._Element) -> etree._Element:
    return etree.fromstring(etree.tostring(el), secure_parser())


def _safe_relative(uri: str, display: str, desc: str) -> PurePosixPath:
    """A relative, in-tree path from an SSP URI (no scheme, absolute path or '..')."""
    if "://" in uri or uri.startswith("file:") or ":" in uri.split("/")[0]:
        raise SSPError(display, desc, f"only relative references are supported, not {uri!r}")
    p = PurePosixPath(uri)
    if p.is_absolute() or ".." in p.parts or "\\" in uri:
        raise SSPError(display, desc, f"reference {uri!r} leaves the scenario folder")
    return p


def parse_fragment(data: bytes) -> etree._Element:
    """Parse a serialized element (e.g. :attr:`Annotation.xml`) with the secure parser."""
    refuse_doctype(data, "annotation")
    return etree.fromstring(data, secure_parser())
