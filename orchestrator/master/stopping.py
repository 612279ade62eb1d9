"""Stopping a run cleanly: SIGTERM/SIGINT, a wall-time limit, a per-step wall-clock limit.

* :class:`StopRequest` is set by the signal handlers that :func:`stop_on_signals`
  installs (SIGTERM -> ``terminated``, SIGINT -> ``interrupted``). The handlers only
  set the flag: raising inside a handler would raise inside whatever Python code runs
  -- for a pythonfmu FMU, inside its doStep, which would turn it into fmi2Fatal. The
  master checks the flag between steps and stops with a marked summary.
  A second signal takes the default action (SIGINT: KeyboardInterrupt; SIGTERM: the
  process ends at once; a later start sweeps its temp folders).
* :class:`StepCaller` runs each doStep on a helper thread and waits for it, so that the
  master stays responsive while an FMU computes: a step over the per-step limit, or a
  stop requested while a step does not return within :data:`STOP_GRACE_S`, abandons the
  step (:class:`StepAbandoned`). An abandoned instance may still be running: no further
  FMI call may be made on any instance of the run, and the process should exit without
  waiting for it (the thread is a daemon).
"""
from __future__ import annotations

import contextlib
import queue
import signal
import threading
import time
from typing import Any, Callable, Iterator, Optional

#: How long a step may still run after a stop was requested, s.
STOP_GRACE_S = 5.0
#: Poll interval while waiting for a step, s.
POLL_S = 0.1
#: Signal -> (failure kind, exit code).
SIGNALS = {signal.SIGTERM: ("terminated", 143), signal.SIGINT: ("interrupted", 130)}


class StopRequest:
    """A stop asked for from outside (a signal); ``reason`` and ``signum`` once set."""

    def __init__(self) -> None:
        self.reason: Optional[str] = None
        self.signum: Optional[int] = None
        self.time: float = float("nan")

    def set(self, reason: str, signum: Optional[int] = None) -> None:
        if self.reason is None:
            self.reason, self.signum, self.time = reason, signum, time.monotonic()

    def __bool__(self) -> bool:
        return self.reason is not None

    @property
    def exit_code(self) -> int:
        return SIGNALS.get(self.signum, ("", 1))[1] if self.signum is not None else 1


@contextlib.contextmanager
def stop_on_signals(stop: Optional[StopRequest] = None) -> Iterator[StopRequest]:
    """Install SIGTERM/SIGINT handlers that set ``stop`` (main thread only; restored after)."""
    stop = stop or StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    old = {}

    def handler(signum, frame):  # noqa: ARG001
        if stop:  # a second signal: the default action (SIGINT: KeyboardInterrupt; SIGTERM: exit now)
            signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL)
            signal.raise_signal(signum)
            return
        stop.set(SIGNALS[signum][0], signum)

    for s in SIGNALS:
        old[s] = signal.signal(s, handler)
    try:
        yield stop
    finally:
        for s, h in old.items():
            signal.signal(s, h)


class StepAbandoned(Exception):
    """A call that did not return in time.

    ``kind``: ``step_timeout`` (over the per-step limit), ``wall_timeout`` (past the run's
    deadline) or the stop's reason (``terminated``/``interrupted``: a stop was requested
    and the call did not return within :data:`STOP_GRACE_S`).
    """

    def __init__(self, kind: str, elapsed_s: float) -> None:
        self.kind = kind
        self.elapsed_s = elapsed_s
        super().__init__(kind)


class StepCaller:
    """Runs calls on one daemon helper thread with wall-clock limits (see the module docstring).

    Parameters
    ----------
    limit_s : float or None
        Per-call wall-clock limit, s (None: none).
    deadline : float or None
        ``time.monotonic()`` past which no call may run (the run's wall-time limit).
    stop : StopRequest, optional
        A stop request checked while waiting.

    Without a limit or a deadline the calls are made directly (no thread; a stop request is
    then honoured between calls).
    """

    def __init__(self, limit_s: Optional[float] = None, deadline: Optional[float] = None,
                 stop: Optional[StopRequest] = None) -> None:
        self.limit_s = limit_s
        self.deadline = deadline
        self.stop = stop
        self.abandoned = False
        self.direct = limit_s is None and deadline is None
        self._jobs: "queue.SimpleQueue[Any]" = queue.SimpleQueue()
        self._thread: Optional[threading.Thread] = None

    def _loop(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            fn, args, box, done = job
            try:
                box.append((True, fn(*args)))
            except BaseException as exc:  # noqa: BLE001 -- handed back to the caller
                box.append((False, exc))
            done.set()

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        """``fn(*args)`` (on the helper thread); raises what it raised, or :class:`StepAbandoned`."""
        if self.abandoned:
            raise RuntimeError("a call was abandoned: no further call may be made")
        if self.direct:
            return fn(*args)
        if self._thread is None:
            self._thread = threading.Thread(target=self._loop, name="fmi-step", daemon=True)
            self._thread.start()
        box: list = []
        done = threading.Event()
        t0 = time.monotonic()
        self._jobs.put((fn, args, box, done))
        while not done.wait(POLL_S):
            now = time.monotonic()
            kind = None
            if self.limit_s is not None and now - t0 > self.limit_s:
                kind = "step_timeout"
            elif self.deadline is not None and now > self.deadline:
                kind = "wall_timeout"
            elif self.stop and now - max(self.stop.time, t0) > STOP_GRACE_S:
                kind = self.stop.reason or "terminated"
            if kind is not None:
                self.abandoned = True
                raise StepAbandoned(kind, now - t0)
        ok, value = box[0]
        if ok:
            return value
        raise value

    def close(self) -> None:
        """Let the helper thread end (unless a call was abandoned: it is still in that call)."""
        if self._thread is not None and not self.abandoned:
            self._jobs.put(None)
            self._thread.join(timeout=1.0)
        self._thread = None


class RunLimits:
    """Limits of one run: wall time, per-step wall clock, and an outside stop request.

    Parameters
    ----------
    max_wall_time_s : float, optional
        The run stops (status ``timeout``, rows kept) once its wall time exceeds this, s.
    max_step_wall_time_s : float, optional
        A doStep that does not return within this is abandoned (status ``timeout``), s.
    stop : StopRequest, optional
        Checked between steps (SIGTERM/SIGINT: status ``failed``, kind ``terminated`` /
        ``interrupted``).
    """

    def __init__(self, max_wall_time_s: Optional[float] = None, max_step_wall_time_s: Optional[float] = None,
                 stop: Optional[StopRequest] = None) -> None:
        for name, v in (("max_wall_time_s", max_wall_time_s), ("max_step_wall_time_s", max_step_wall_time_s)):
            if v is not None and not (v > 0.0 and v < float("inf")):
                raise ValueError(f"{name} = {v!r}: expected a finite number > 0")
        self.max_wall_time_s = max_wall_time_s
        self.max_step_wall_time_s = max_step_wall_time_s
        self.stop = stop
        self.deadline: Optional[float] = None

    def start(self) -> None:
        """Start the wall clock (the deadline counts from here)."""
        if self.max_wall_time_s is not None:
            self.deadline = time.monotonic() + self.max_wall_time_s

    def caller(self) -> StepCaller:
        """A :class:`StepCaller` enforcing these limits."""
        return StepCaller(self.max_step_wall_time_s, self.deadline, self.stop)

    def check(self) -> Optional[str]:
        """Between steps: ``"wall_timeout"``, the stop's reason, or None to go on."""
        if self.stop:
            return self.stop.reason
        if self.deadline is not None and time.monotonic() > self.deadline:
            return "wall_timeout"
        return None


def stop_message(kind: str, t: float, limits: Optional[RunLimits], rows: int, elapsed_s: float = float("nan")) -> str:
    """One line: why the run stopped at ``t`` (a limit or a signal)."""
    lim = limits or RunLimits()
    if kind == "wall_timeout":
        return (f"stopped at t = {t!r} s after {rows} rows: the run's wall time exceeded --max-wall-time = "
                f"{lim.max_wall_time_s!r} s")
    if kind == "step_timeout":
        return (f"no answer after {elapsed_s:.1f} s, over --max-step-wall-time = {lim.max_step_wall_time_s!r} s "
                "(the instance is abandoned: no further FMI call)")
    sig = {"terminated": "SIGTERM", "interrupted": "SIGINT"}.get(kind, kind)
    return f"stopped at t = {t!r} s after {rows} rows: {kind} ({sig})"
