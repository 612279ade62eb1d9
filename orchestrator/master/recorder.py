"""Recording of a co-simulation run: CSV written as it happens, summary.json, a PNG plot.

* :class:`CsvRecorder` writes one row per communication point, each whole or
  not at all (raw writes, cut back on a failed write), so a run that dies at
  step 700 leaves its first rows on disk and no half row; a failed write raises
  :class:`OutputError` naming the file.
  Columns: ``time [s]`` then ``component.variable [unit]`` for every output of
  every FMU (:func:`column_name`); Booleans are written 1/0, Reals with
  ``repr`` (round-trip precision), NaN as ``nan``.
* :class:`RowCounter` counts the rows of a run whose CSV nobody keeps (a campaign's
  scratch run) and writes nothing; :class:`ColumnPeak` keeps the running maximum of
  one column as rows are recorded (the run's peak dynamic pressure, without reading
  the CSV back).
* :func:`write_summary` writes ``summary.json`` atomically (NaN/inf become
  null: strict JSON); a failure raises :class:`OutputError` naming the file.
* :func:`plot_trajectories` draws alpha, h, V and gamma against time into a PNG
  with matplotlib's Agg canvas (no pyplot, no global backend switch).
* :func:`environment_versions` and :func:`sha256_file` give the provenance
  fields of the summary.

No module-level mutable state.
"""
from __future__ import annotations

import csv
import functools
import hashlib
import io
import itertools
import json
import math
import operator
import os
import platform
import sys
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

#: Unit shown for Integer and Boolean columns.
DIMENSIONLESS = "1"

#: Cell types of the recorder's fast path (:meth:`CsvRecorder.record`).
_NUMBER_TYPES = frozenset((float, int, bool))


def column_name(component: str, variable: str, unit: Optional[str]) -> str:
    """``component.variable [unit]`` (``[1]`` when the variable has no unit)."""
    return f"{component}.{variable} [{unit or DIMENSIONLESS}]"


def _cell(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, float):  # numpy's float64 too: repr(np.float64(x)) is 'np.float64(x)' (numpy >= 2)
        return repr(float(v))
    return str(v)


class OutputError(OSError):
    """A result file or folder could not be written; the message names it (one line).

    ``OutputError(errno, message)``: ``str()`` is the message alone.
    """

    def __init__(self, errno: Optional[int], message: str) -> None:
        super().__init__(message)
        self.errno = errno
        self.message = message

    def __str__(self) -> str:
        return self.message


#: The raw write used by :class:`CsvRecorder` (a module attribute so that a test can fail it).
_write = os.write


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = _write(fd, view)
        if n <= 0:
            raise OSError(f"write returned {n}")
        view = view[n:]


class CsvRecorder:
    """A CSV file written row by row; every row reaches the file whole or not at all.

    Each row is formatted first and written with raw ``os.write`` calls (no buffer that
    could flush half a row later). A write that fails (full disk, file size limit,
    I/O error) is cut back (``ftruncate``) to the end of the last whole row and raises
    :class:`OutputError` naming the file; the rows before it stay on disk.

    Parameters
    ----------
    path : Path
        The CSV file (created, parent folders too; an existing file is replaced).
    columns : sequence of str
        Column names after ``time [s]``.

    Attributes
    ----------
    rows : int
        Data rows written so far.
    """

    def __init__(self, path: Path, columns: Sequence[str]) -> None:
        self.path = Path(path)
        self.columns = ["time [s]"] + list(columns)
        self.rows = 0
        self._size = 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fd: Optional[int] = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as exc:
            raise OutputError(exc.errno, f"cannot create {self.path}: {exc.strerror or exc}") from None
        self._append(self.columns)

    def _append(self, cells: Sequence[str], plain: bool = False) -> None:
        """Write one row of ``cells`` (``plain``: none needs CSV quoting, joined directly)."""
        if plain:
            data = (",".join(cells) + "\r\n").encode("ascii")  # what csv.writer writes for such cells
        else:
            buf = io.StringIO()
            csv.writer(buf).writerow(cells)
            data = buf.getvalue().encode("utf-8")
        try:
            _write_all(self._fd, data)
        except OSError as exc:
            try:
                os.ftruncate(self._fd, self._size)
            except OSError:
                pass
            raise OutputError(exc.errno, f"writing {self.path} failed after {self.rows} rows: "
                              f"{exc.strerror or exc}") from None
        self._size += len(data)

    def record(self, time_s: float, values: Sequence[Any]) -> None:
        """Write one row (``time_s`` then ``values`` in column order), whole or not at all."""
        if len(values) != len(self.columns) - 1:
            raise ValueError(f"{len(values)} values for {len(self.columns) - 1} columns")
        if self._fd is None:
            raise OutputError(None, f"{self.path} is closed")
        if values and set(map(type, values)) <= _NUMBER_TYPES:
            # The common row (every cell a float, int or bool) in C-level passes: v * 1 is v for
            # floats (-0.0, nan and inf included) and ints, and 1/0 for True/False; then repr.
            self._append((repr(float(time_s)), ",".join(map(repr, map(operator.mul, values, itertools.repeat(1))))),
                         True)
            self.rows += 1
            return
        cells = [repr(float(time_s))]
        plain = True
        for v in values:
            tv = type(v)
            if tv is float:
                cells.append(repr(v))
            elif tv is bool:
                cells.append("1" if v else "0")
            elif tv is int:
                cells.append(repr(v))
            else:  # strings (may need quoting), numpy scalars, ...
                cells.append(_cell(v))
                plain = False
        self._append(cells, plain)
        self.rows += 1

    def close(self) -> None:
        """Close the file (idempotent)."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)

    def __enter__(self) -> "CsvRecorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class RowCounter:
    """The recorder of a run whose rows nobody keeps: it counts them and writes nothing.

    A campaign's run without ``--keep-runs`` (orchestrator/campaign/runners.py) recorded its CSV
    into a scratch folder that was removed after the run: formatting its rows (``repr`` of every
    output, about 25 us per row with 46 outputs) was work that nobody read. Same interface as
    :class:`CsvRecorder`; ``path`` is None.

    Parameters
    ----------
    columns : sequence of str
        Column names after ``time [s]`` (checked against each row's length, as the CSV is).
    """

    path = None

    def __init__(self, columns: Sequence[str]) -> None:
        self.columns = ["time [s]"] + list(columns)
        self.rows = 0
        self._n = len(self.columns) - 1
        self._closed = False

    def record(self, time_s: float, values: Sequence[Any]) -> None:
        """Count one row (``values`` in column order, as for :meth:`CsvRecorder.record`)."""
        if len(values) != self._n:
            raise ValueError(f"{len(values)} values for {self._n} columns")
        if self._closed:
            raise OutputError(None, "the row counter is closed")
        self.rows += 1

    def close(self) -> None:
        """Close (idempotent)."""
        self._closed = True

    def __enter__(self) -> "RowCounter":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def remove_stale(path: Path) -> None:
    """Remove ``path`` if it exists (a result file of an earlier run that this run does not write); a failure
    raises :class:`OutputError` naming the file."""
    try:
        Path(path).unlink(missing_ok=True)
    except OSError as exc:
        raise OutputError(exc.errno, f"cannot remove the stale {path}: {exc.strerror or exc}") from None


class ColumnPeak:
    """The running maximum of one recorded column and the time of its first occurrence.

    What ``numpy.nanargmax`` gives on the column of the CSV read back (:func:`read_csv`), row by
    row as the rows are recorded: NaN (and cells that are no number, which :func:`read_csv` reads
    as NaN) skipped, the first row of the maximum; :attr:`found` only once a finite value was seen
    (the column of a run that never had one gives no peak).

    Parameters
    ----------
    index : int
        The column's index in the recorded values (0: the first column after ``time [s]``).

    Attributes
    ----------
    value : float
        The maximum so far (NaN before any number).
    time_s : float
        The time of the row of the maximum, s (NaN before any number).
    found : bool
        A finite value was recorded.
    """

    __slots__ = ("index", "value", "time_s", "found")

    def __init__(self, index: int) -> None:
        self.index = int(index)
        self.value = math.nan
        self.time_s = math.nan
        self.found = False

    def add(self, time_s: float, values: Sequence[Any]) -> None:
        """Take the column's value in one row (``values`` as given to the recorder)."""
        v = values[self.index]
        if type(v) is not float:
            if not isinstance(v, (int, float, np.integer, np.floating, np.bool_)):
                return  # a string: NaN in the CSV read back
            v = float(v)
        if v != v:  # NaN
            return
        if v > self.value or self.value != self.value:  # a new maximum, or the first number
            self.value, self.time_s = v, float(time_s)
        if not self.found and math.isfinite(v):
            self.found = True


def read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    """Read a recorder CSV: (column names, float array rows x columns; strings become NaN)."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = []
        for r in reader:
            vals = []
            for x in r:
                try:
                    vals.append(float(x))
                except ValueError:
                    vals.append(math.nan)
            rows.append(vals)
    data = np.array(rows, dtype=float).reshape(len(rows), len(header))
    return header, data


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, (np.floating,)):
        return _json_safe(float(obj))
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Mapping):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_summary(path: Path, summary: Mapping[str, Any]) -> Path:
    """Write ``summary`` as strict JSON (NaN/inf -> null), atomically (temp file + rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".part")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(_json_safe(summary), indent=2, allow_nan=False) + "\n", encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise OutputError(exc.errno, f"writing {path} failed: {exc.strerror or exc}") from None
    return path


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def environment_versions() -> dict[str, str]:
    """Versions of python, numpy, scipy, fmpy, pythonfmu, lxml, matplotlib and the platform (a new dict)."""
    return dict(_environment_versions())


@functools.lru_cache(maxsize=1)
def _environment_versions() -> tuple[tuple[str, str], ...]:
    """:func:`environment_versions` once per process: the metadata lookups and ``platform.platform()`` take
    about 11 ms, which every run's summary paid (a sixth of a campaign run's fixed cost); the interpreter
    and the packages a process has loaded do not change while it runs."""
    from importlib import metadata

    out = {"python": sys.version.split()[0], "platform": platform.platform()}
    for dist in ("numpy", "scipy", "fmpy", "pythonfmu", "lxml", "matplotlib"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return tuple(out.items())


def plot_trajectories(time_s: np.ndarray, series: Sequence[tuple[str, np.ndarray, bool]],
                      png: Path, title: str = "") -> Path:
    """Plot series against time, one panel each, into a PNG (Agg canvas).

    Parameters
    ----------
    time_s : ndarray
        Communication points, s.
    series : sequence of (label, values, held)
        ``held``: the value is held over the step that ends at its time (a
        controller output), drawn as steps ending at each point.
    png : Path
        Output file.
    title : str, optional
        Figure title.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = max(1, len(series))
    fig = Figure(figsize=(8.0, 2.1 * n + 0.6), dpi=100)
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for ax, (label, y, held) in zip(axes, series):
        if held:
            ax.plot(time_s, y, drawstyle="steps-pre", lw=1.0)
        else:
            ax.plot(time_s, y, lw=1.0)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time from lift-off [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    png.write_bytes(buf.getvalue())
    return png
