"""Durable store of a campaign's runs: SQLite in WAL mode, one row per run.

Written only by the campaign's client process (never by dask workers), one committed
transaction per finished run, the moment its future completes. The primary key
``(run_id, controller)`` makes a second insert of the same run a no-op
(``INSERT OR IGNORE``): a task that dask re-ran after a worker died, or a campaign that
is rerun, cannot duplicate a row. Resuming asks :meth:`RunStore.missing` for the runs
that are not yet stored.

Opening a file that is not an SQLite database, or a damaged one, raises :class:`StoreError`
(one line naming it); :class:`StoreLock` keeps a second campaign off a folder in use.

The ``campaign`` table holds the campaign's identity (scenario, seed, dispersion digest,
...). Reopening a store with a different identity raises :class:`StoreMismatchError`
rather than mixing two campaigns in one file.
"""
from __future__ import annotations

import errno
import fcntl
import json
import math
import os
import sqlite3
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Optional

SCHEMA_VERSION = 1

_SCHEMA = """
CREATE TABLE IF NOT EXISTS campaign (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run_id      INTEGER NOT NULL,
    controller  TEXT    NOT NULL,
    seed        INTEGER NOT NULL,
    inputs      TEXT    NOT NULL,   -- JSON: dispersed parameter values (FMU units)
    outputs     TEXT    NOT NULL,   -- JSON: the run's summary (final_time_s, final_weight_lb, ...)
    status      TEXT    NOT NULL,   -- 'ok' or 'failed'
    error       TEXT    NOT NULL,   -- '' when ok
    wall_time_s REAL    NOT NULL,   -- wall time of the run on its worker, s
    worker      TEXT    NOT NULL,   -- the dask worker that ran it
    finished_at REAL    NOT NULL,   -- UNIX time the client stored it, s
    PRIMARY KEY (run_id, controller)
);
"""


class StoreMismatchError(RuntimeError):
    """The store belongs to another campaign (different identity)."""


class StoreError(RuntimeError):
    """The store cannot be used: damaged, not a campaign store, or in use by another campaign (one line)."""


#: The lock file beside the store.
LOCK_NAME = "campaign.lock"


class StoreLock:
    """An exclusive lock on a campaign folder (``flock`` on ``folder/campaign.lock``).

    Held by one campaign process at a time; a second campaign on the same folder gets
    :class:`StoreError` naming the holder's pid. The kernel drops the lock when its
    process dies (also on SIGKILL), so a killed campaign never blocks its resumption.
    Use as a context manager, or :meth:`acquire` / :meth:`release`.
    """

    def __init__(self, folder: Path | str) -> None:
        self.folder = Path(folder)
        self.path = self.folder / LOCK_NAME
        self._fd: Optional[int] = None

    def acquire(self) -> "StoreLock":
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.read(fd, 64).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise StoreError(f"{self.folder} is in use by another campaign (pid {holder}): wait for it to "
                                 "end or use another --out folder") from None
            raise
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode("ascii"))
        self._fd = fd
        return self

    @staticmethod
    def in_use(folder: Path | str) -> bool:
        """True if another open lock holds ``folder`` now (a probe: nothing is created or kept)."""
        path = Path(folder) / LOCK_NAME
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            return True
        else:
            fcntl.flock(fd, fcntl.LOCK_UN)
            return False
        finally:
            os.close(fd)

    def release(self) -> None:
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)  # drops the flock

    def __enter__(self) -> "StoreLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


@dataclass(frozen=True)
class RunRow:
    """One stored run.

    Attributes
    ----------
    run_id : int
        Index of the dispersion draw.
    controller : str
        Guidance order (``zeroth``, ``first_pulse``, ...) or ``openloop``.
    seed : int
        The campaign seed (the draw is ``SeedSequence(seed, spawn_key=(run_id,))``).
    inputs : dict
        Dispersed parameter values.
    outputs : dict
        The run's summary.
    status : str
        ``ok`` or ``failed``.
    error : str
        Error text ('' when ok).
    wall_time_s : float
        Run wall time, s.
    worker : str
        Dask worker address.
    finished_at : float
        UNIX time of storing, s.
    """

    run_id: int
    controller: str
    seed: int
    inputs: dict
    outputs: dict
    status: str
    error: str
    wall_time_s: float
    worker: str
    finished_at: float


def _json(obj: Any) -> str:
    """Strict JSON (NaN/inf become null: SQLite JSON must stay parseable everywhere)."""
    def clean(o):
        if isinstance(o, float) and not math.isfinite(o):
            return None
        if isinstance(o, Mapping):
            return {str(k): clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        return o
    return json.dumps(clean(obj), sort_keys=True, allow_nan=False, default=str)


class RunStore:
    """A campaign's SQLite store (see the module docstring).

    Parameters
    ----------
    path : Path
        The database file (created with its folder if missing).
    identity : mapping, optional
        The campaign's identity; stored on first open, checked on later opens.
    timeout_s : float, optional
        SQLite busy timeout, s.
    """

    def __init__(self, path: Path | str, identity: Optional[Mapping[str, Any]] = None,
                 timeout_s: float = 30.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._con = sqlite3.connect(str(self.path), timeout=timeout_s, isolation_level=None)
        try:
            self._con.execute("PRAGMA journal_mode=WAL")
            self._con.execute("PRAGMA synchronous=FULL")  # a committed run survives a power cut
            problems = [r[0] for r in self._con.execute("PRAGMA quick_check")]
            if problems != ["ok"]:
                raise sqlite3.DatabaseError("; ".join(problems[:3]))
            self._con.executescript(_SCHEMA)
            self.duplicates_ignored = 0
            if identity is not None:
                self._check_identity(dict(identity))
        except sqlite3.DatabaseError as exc:
            self._con.close()
            raise StoreError(f"store {self.path} is damaged or not a campaign store ({exc}): move it away "
                             "or use another --out folder") from None
        except BaseException:
            self._con.close()
            raise

    # ------------------------------------------------------------------
    def _check_identity(self, identity: dict) -> None:
        identity = {"schema_version": SCHEMA_VERSION, **identity}
        stored = self.identity()
        if not stored:
            with self._con:
                self._con.execute("BEGIN IMMEDIATE")
                self._con.executemany("INSERT OR IGNORE INTO campaign(key, value) VALUES (?, ?)",
                                      [(k, _json(v)) for k, v in identity.items()])
            stored = self.identity()
        want = json.loads(_json(identity))
        diff = {k: (stored.get(k), v) for k, v in want.items() if stored.get(k) != v}
        if diff:
            raise StoreMismatchError(
                f"store {self.path} belongs to another campaign: "
                + "; ".join(f"{k}: stored {a!r}, requested {b!r}" for k, (a, b) in diff.items())
                + " (use another --out folder or delete the store)")

    def identity(self) -> dict:
        """The stored campaign identity ({} for a new store)."""
        return {k: json.loads(v) for k, v in self._con.execute("SELECT key, value FROM campaign")}

    def journal_mode(self) -> str:
        """SQLite journal mode ('wal')."""
        return self._con.execute("PRAGMA journal_mode").fetchone()[0]

    # ------------------------------------------------------------------
    def insert(self, run_id: int, controller: str, seed: int, inputs: Mapping, outputs: Mapping,
               status: str, error: str = "", wall_time_s: float = math.nan, worker: str = "") -> bool:
        """Store one finished run (committed before returning).

        Returns
        -------
        bool
            True if the row is new, False if ``(run_id, controller)`` was already stored
            (the row is left unchanged: first result wins).
        """
        if status not in ("ok", "failed"):
            raise ValueError(f"status = {status!r}: expected 'ok' or 'failed'")
        cur = self._con.execute(
            "INSERT OR IGNORE INTO runs(run_id, controller, seed, inputs, outputs, status, error, "
            "wall_time_s, worker, finished_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (int(run_id), str(controller), int(seed), _json(inputs), _json(outputs), status,
             str(error), float(wall_time_s) if math.isfinite(wall_time_s) else -1.0, str(worker),
             time.time()))
        new = cur.rowcount == 1
        if not new:
            self.duplicates_ignored += 1
        return new

    def done(self) -> set[tuple[int, str]]:
        """The stored ``(run_id, controller)`` pairs."""
        return {(r, c) for r, c in self._con.execute("SELECT run_id, controller FROM runs")}

    def missing(self, run_ids: Iterable[int], controllers: Iterable[str]) -> list[tuple[int, str]]:
        """The requested ``(run_id, controller)`` pairs not yet stored, in order."""
        done = self.done()
        return [(r, c) for c in controllers for r in run_ids if (r, c) not in done]

    def count(self) -> int:
        """Number of stored runs."""
        return self._con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]

    def rows(self, controller: Optional[str] = None) -> Iterator[RunRow]:
        """Stored runs (optionally of one controller), by controller then run id."""
        sql = ("SELECT run_id, controller, seed, inputs, outputs, status, error, wall_time_s, worker, "
               "finished_at FROM runs")
        args: tuple = ()
        if controller is not None:
            sql += " WHERE controller = ?"
            args = (controller,)
        for r in self._con.execute(sql + " ORDER BY controller, run_id", args):
            yield RunRow(r[0], r[1], r[2], json.loads(r[3]), json.loads(r[4]), r[5], r[6], r[7], r[8], r[9])

    def close(self) -> None:
        """Close the connection (checkpoints the WAL)."""
        self._con.close()

    def __enter__(self) -> "RunStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
