"""Stopping a run (orchestrator/master/stopping.py): signal flags and the per-call wall-clock limit."""
from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from orchestrator.master.stopping import StepAbandoned, StepCaller, StopRequest, stop_on_signals


def test_sigterm_sets_the_flag_and_the_old_handler_comes_back():
    before = signal.getsignal(signal.SIGTERM)
    with stop_on_signals() as stop:
        assert not stop
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.01)
        assert stop.reason == "terminated" and stop.exit_code == 143
    assert signal.getsignal(signal.SIGTERM) is before


def test_call_returns_values_and_raises_what_the_call_raised():
    c = StepCaller(limit_s=5.0)
    assert c.call(lambda a, b: a + b, 2, 3) == 5
    assert c.call(threading.current_thread).name == "fmi-step"
    with pytest.raises(ZeroDivisionError):
        c.call(lambda: 1 / 0)
    c.close()


def test_without_limits_calls_are_direct():
    c = StepCaller()
    assert c.call(threading.current_thread) is threading.current_thread()


def test_hung_call_is_abandoned_after_the_limit_and_no_further_call_is_made():
    c = StepCaller(limit_s=0.3)
    release = threading.Event()
    t0 = time.monotonic()
    with pytest.raises(StepAbandoned) as e:
        c.call(release.wait, 30.0)
    assert e.value.kind == "step_timeout" and 0.3 <= time.monotonic() - t0 < 2.0
    with pytest.raises(RuntimeError, match="abandoned"):
        c.call(lambda: 1)
    release.set()


def test_deadline_and_stop_request_abandon_a_hung_call(monkeypatch):
    import orchestrator.master.stopping as st

    release = threading.Event()
    c = StepCaller(deadline=time.monotonic() + 0.2)
    with pytest.raises(StepAbandoned, match="wall_timeout"):
        c.call(release.wait, 30.0)
    monkeypatch.setattr(st, "STOP_GRACE_S", 0.2)
    stop = StopRequest()
    stop.set("terminated", signal.SIGTERM)
    c = StepCaller(limit_s=60.0, stop=stop)
    with pytest.raises(StepAbandoned, match="terminated"):
        c.call(release.wait, 30.0)
    release.set()
