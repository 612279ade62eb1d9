"""Archives: unpacking ``.ssp``/``.fmu`` safely, reading a scenario (``.ssp`` or ``.ssd``), packing ``.ssp``."""
from __future__ import annotations

import os
import stat
import zipfile
import zlib
from dataclasses import replace
from pathlib import Path, PurePosixPath
from typing import Optional, Sequence

from orchestrator.ssp.errors import SSPError
from orchestrator.ssp.model import SystemStructure
from orchestrator.ssp.resolve import (SSP_DIR, builtin_scenario, check_against_fmus, default_fmu_dirs, locate_fmus,
                                      read_model_descriptions)
from orchestrator.ssp.ssd import read_ssd


#: Name of the system structure inside an ``.ssp`` archive.
SSD_IN_ARCHIVE = "SystemStructure.ssd"


#: Default limits of :func:`safe_extract`.
MAX_UNPACKED_BYTES = 512 * 1024 * 1024


MAX_ENTRIES = 20000


def safe_extract(archive: Path, dest: Path, *, max_bytes: int = MAX_UNPACKED_BYTES,
                 max_entries: int = MAX_ENTRIES) -> Path:
    """Unpack a zip archive (``.ssp``, ``.fmu``) into ``dest`` refusing unsafe entries.

    Refused: absolute paths, drive letters, backslashes, ``..`` components,
    symbolic links and other non-regular files, more than ``max_entries``
    entries, more than ``max_bytes`` unpacked (counted while writing, so a
    lying header does not help).

    Raises
    ------
    SSPError
        Naming the archive and the entry.
    """
    archive = Path(archive)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    root = dest.resolve()
    try:
        zf = zipfile.ZipFile(archive)
    except (zipfile.BadZipFile, OSError) as exc:
        raise SSPError(archive, "", f"not a valid zip archive: {exc}") from None
    with zf:
        infos = zf.infolist()
        if len(infos) > max_entries:
            raise SSPError(archive, "", f"{len(infos)} entries, more than the limit {max_entries}")
        declared = sum(i.file_size for i in infos)
        if declared > max_bytes:
            raise SSPError(archive, "", f"unpacked size {declared} bytes exceeds the limit {max_bytes}")
        total = 0
        seen: set[str] = set()
        for info in infos:
            name = info.filename
            entry = f"entry {name!r}"
            key = PurePosixPath(name).as_posix().rstrip("/")
            if key in seen:  # a second copy would silently replace the first
                raise SSPError(archive, entry, "duplicate entry name in archive")
            seen.add(key)
            mode = (info.external_attr >> 16) & 0xFFFF
            if "\\" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":"):
                raise SSPError(archive, entry, "absolute path or backslash in archive entry")
            parts = PurePosixPath(name).parts
            if ".." in parts:
                raise SSPError(archive, entry, "'..' in archive entry")
            ftype = stat.S_IFMT(mode)  # 0 when the archiver wrote permission bits only
            if ftype and ftype not in (stat.S_IFREG, stat.S_IFDIR):
                raise SSPError(archive, entry, "links and special files are not allowed in archives")
            target = (root / name).resolve()
            if target != root and root not in target.parents:
                raise SSPError(archive, entry, "entry leaves the extraction folder")
            if not info.is_dir() and target == root:
                raise SSPError(archive, entry, "a file entry names the extraction folder itself")
            try:
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with zf.open(info) as src, open(target, "wb") as out:
                    while True:
                        chunk = src.read(1 << 20)
                        if not chunk:
                            break
                        total += len(chunk)
                        if total > max_bytes:
                            raise SSPError(archive, entry, f"unpacked size exceeds the limit {max_bytes} bytes")
                        out.write(chunk)
            except OSError as exc:  # e.g. a file entry and a folder entry of the same name
                raise SSPError(archive, entry, f"cannot unpack: {exc.strerror or exc}") from None
            except (zipfile.BadZipFile, EOFError, zlib.error) as exc:  # corrupt data or CRC
                raise SSPError(archive, entry, f"corrupt archive entry: {exc}") from None
    return dest


def read_scenario(path: Path, workdir: Path, fmu_dirs: Optional[Sequence[Path]] = None) -> tuple[SystemStructure, dict]:
    """Read an ``.ssp`` or ``.ssd``, locate its FMUs, check everything against them.

    Parameters
    ----------
    path : Path
        ``.ssp`` archive (unpacked into ``workdir/ssp``) or ``.ssd`` file (its
        FMUs: relative to it, then in ``fmu_dirs``, default :func:`default_fmu_dirs`).
    workdir : Path
        A scratch folder that outlives the returned structure.

    Returns
    -------
    (SystemStructure, dict of fmpy ModelDescription by component name)

    Raises
    ------
    SSPError
    """
    path = builtin_scenario(Path(path))
    if not path.exists():
        builtin = ", ".join(sorted(p.name for p in SSP_DIR.glob("*.ssd")))
        raise SSPError(path, "", f"file not found (built-in scenarios, in {SSP_DIR}: {builtin})")
    if path.suffix.lower() == ".ssp":
        unpacked = safe_extract(path, Path(workdir) / "ssp")
        ssd = unpacked / SSD_IN_ARCHIVE
        if not ssd.is_file():
            raise SSPError(path, SSD_IN_ARCHIVE, "the archive has no SystemStructure.ssd")
        structure = read_ssd(ssd, f"{path}!{SSD_IN_ARCHIVE}")
        structure = replace(structure, archive=path.resolve())
        structure = locate_fmus(structure, ())
    elif path.suffix.lower() == ".ssd":
        structure = read_ssd(path)
        structure = locate_fmus(structure, default_fmu_dirs() if fmu_dirs is None else fmu_dirs)
    else:
        raise SSPError(path, "", "expected an .ssp archive or an .ssd file")
    try:
        mds = read_model_descriptions(structure)
        structure = check_against_fmus(structure, mds)
    except SSPError as exc:
        if structure.archive is not None:  # name the archive member, not the unpack folder (removed later)
            raise _in_archive(exc, Path(workdir) / "ssp", path) from None
        raise
    return structure, mds


def _in_archive(exc: SSPError, unpacked: Path, archive: Path) -> SSPError:
    """``exc`` with paths inside the unpack folder ``unpacked`` named as ``archive!member``."""
    def fix(text: str) -> str:
        for root in {str(unpacked), str(unpacked.resolve())}:
            text = text.replace(root + "/", f"{archive}!")
        return text
    return SSPError(fix(exc.file), fix(exc.element), fix(exc.detail))


def pack_ssp(ssd: Path, out: Path, fmu_dirs: Sequence[Path], fmi_versions: Sequence[str] = ("2.0",)) -> Path:
    """Pack an ``.ssp``: SystemStructure.ssd, its .ssv files and resources/*.fmu.

    The SSD is validated first (schema, supported subset; its FMUs are
    checked against it), so a broken scenario is not packed.

    Parameters
    ----------
    ssd : Path
        The ``.ssd`` (its ``.ssv`` sources next to it).
    out : Path
        The ``.ssp`` to write (replaced atomically).
    fmu_dirs : sequence of Path
        Where the FMUs are (by the basename of each component's source).

    Returns
    -------
    Path

    Raises
    ------
    SSPError
    """
    ssd = Path(ssd)
    structure = locate_fmus(read_ssd(ssd), fmu_dirs)
    check_against_fmus(structure, read_model_descriptions(structure, fmi_versions))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    part = out.with_name(out.name + ".part")
    with zipfile.ZipFile(part, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.write(ssd, SSD_IN_ARCHIVE)
        for f in dict.fromkeys(structure.parameter_files):
            if f != "inline":
                z.write(ssd.parent / f, f)
        for c in structure.components:
            z.write(c.fmu, str(PurePosixPath(c.source)), compress_type=zipfile.ZIP_STORED)
    os.replace(part, out)
    return out


def pack_all(out_dir: Path, fmu_dir: Optional[Path] = None, ssp_dir: Path = SSP_DIR,
             fmi_versions: Sequence[str] = ("2.0",)) -> tuple[list[Path], list[str]]:
    """Pack every ``ssp_dir/*.ssd`` whose FMUs exist in ``fmu_dir`` into ``out_dir/<stem>.ssp``.

    Returns
    -------
    (list of Path, list of str)
        The archives written, and one line per SSD skipped (with the reason:
        a missing FMU, e.g. one not built yet).

    Raises
    ------
    SSPError
        For a broken scenario (other than a missing FMU).
    """
    out_dir = Path(out_dir)
    fmu_dir = out_dir if fmu_dir is None else Path(fmu_dir)
    written, skipped = [], []
    for ssd in sorted(Path(ssp_dir).glob("*.ssd")):
        structure = read_ssd(ssd)
        missing = [c for c in structure.components
                   if not (fmu_dir / PurePosixPath(c.source).name).is_file()]
        if missing:
            skipped.append(f"{ssd.name}: skipped, FMU {PurePosixPath(missing[0].source).name} not in {fmu_dir}")
            continue
        written.append(pack_ssp(ssd, out_dir / f"{ssd.stem}.ssp", [fmu_dir], fmi_versions))
    return written, skipped
