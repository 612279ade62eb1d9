"""FMU state of the three FMUs: capture, restore, serialization, refusal (fmus/common/state.py, fmus/common/slave.py).

References: a straight run of the same FMU (the state must make a rolled-back
run bit-identical to it), another process (a serialized state must continue
there exactly as here), and states that are not this FMU's (refused, named).
"""
from __future__ import annotations

import hashlib
import json
import math
import pickle
import random
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from fmus.common import state as fmu_state

REPO = Path(__file__).resolve().parent.parent
T0_S, DT_S, N_STEPS = 35.0, 0.5, 24


# ----------------------------------------------------------------------
# Plain Python: the byte format

def test_pack_unpack_round_trip_and_header():
    blob = fmu_state.pack("Vehicle", 3, {"x": 1.5, "t": (1, 2)}, "abc")
    assert fmu_state.unpack(blob, "Vehicle", 3, "abc") == {"x": 1.5, "t": (1, 2)}
    header = fmu_state.read_header(blob)
    assert header["model"] == "Vehicle" and header["version"] == 3 and header["code"] == "abc"


@pytest.mark.parametrize("mutate, match", [
    (lambda b: b"not a state", "does not start with"),
    (lambda b: b[:len(fmu_state.MAGIC) + 4], "unreadable header"),
    (lambda b: b[:-1], "payload of"),
    (lambda b: b[:-3] + bytes([b[-3] ^ 0xFF]) + b[-2:], "does not match its header"),
])
def test_corrupt_states_are_refused_with_the_reason(mutate, match):
    blob = fmu_state.pack("Vehicle", 1, {"x": 1.0}, "abc")
    with pytest.raises(fmu_state.FmuStateError, match=match):
        fmu_state.unpack(mutate(blob), "Vehicle", 1, "abc")


def test_foreign_states_are_refused_naming_both_sides():
    blob = fmu_state.pack("Guidance", 1, {"x": 1.0}, "abc")
    with pytest.raises(fmu_state.FmuStateError, match="belongs to model 'Guidance', not to 'Vehicle'"):
        fmu_state.unpack(blob, "Vehicle", 1, "abc")
    with pytest.raises(fmu_state.FmuStateError, match="layout version 1, this FMU reads version 2"):
        fmu_state.unpack(blob, "Guidance", 2, "abc")
    with pytest.raises(fmu_state.FmuStateError, match="saved by other code"):
        fmu_state.unpack(blob, "Guidance", 1, "abd")


def test_a_state_naming_another_callable_is_refused_before_it_runs():
    """A payload with a valid header and hash that would call os.system on loading is refused."""
    import os

    body = pickle.dumps(os.system)
    header = json.dumps({"format": fmu_state.FORMAT_VERSION, "model": "Vehicle", "version": 1, "code": "abc",
                         "package": "fmus", "payload_sha256": hashlib.sha256(body).hexdigest(),
                         "payload_bytes": len(body)}).encode()
    blob = fmu_state.MAGIC + f"{len(header):08x}".encode() + header + body
    with pytest.raises(fmu_state.FmuStateError, match="not a class of this FMU's code"):
        fmu_state.unpack(blob, "Vehicle", 1, "abc")


# ----------------------------------------------------------------------
# Plain Python: the slaves (no FMU)

def _closed_loop_slaves(order="first_pulse"):
    from fmus.guidance.guidance_fmu import Guidance
    from fmus.vehicle.vehicle_fmu import Vehicle

    v, g = Vehicle(instance_name="v"), Guidance(instance_name="g")
    g.order = order
    for s in (v, g):
        s.setup_experiment(T0_S)
        s.exit_initialization_mode()
    return v, g


def _slave_step(v, g, t):
    for n in ("h_ft", "V_ft_s", "gamma_deg", "weight_lb"):
        setattr(g, n, getattr(v, n))
    assert g.do_step(t, DT_S)
    v.alpha_deg = g.alpha_deg
    assert v.do_step(t, DT_S)
    return (v.h_ft, v.V_ft_s, v.gamma_deg, v.mass_slug, g.alpha_deg, g.lambda_V, g.lambda_gamma, g.t_f_pred_s)


def test_slave_rollback_is_bit_identical_in_process():
    """Capture both slaves at t, fly on, restore, fly again: the same numbers to the last bit."""
    v, g = _closed_loop_slaves()
    t = T0_S
    for _ in range(4):
        _slave_step(v, g, t)
        t += DT_S
    saved = v._capture_state(), g._capture_state()
    straight = []
    for k in range(4):
        straight.append(_slave_step(v, g, t + k * DT_S))
    assert v._restore_state(saved[0]) is None and g._restore_state(saved[1]) is None
    again = [_slave_step(v, g, t + k * DT_S) for k in range(4)]
    assert again == straight


#: The 3-D case of ssp/launch_3d.ssv and ssp/target_plane_3d.ssv (28.5 deg N due east into 28.5 deg).
LAUNCH_3D = {"launch_latitude_deg": 28.5, "launch_longitude_deg": -80.6, "heading0_deg": 90.0,
             "earth_rate_rad_s": 7.292115e-05}


def _closed_loop_slaves_3d(order="first_pulse"):
    from fmus.guidance.guidance_fmu import Guidance
    from fmus.vehicle.vehicle_fmu import Vehicle

    v, g = Vehicle(instance_name="v"), Guidance(instance_name="g")
    v.model_3d = g.model_3d = True
    for name, value in LAUNCH_3D.items():
        setattr(v, name, value)
    g.earth_rate_rad_s = LAUNCH_3D["earth_rate_rad_s"]
    g.inclination_f_deg = 28.5
    g.order = order
    for s in (v, g):
        s.setup_experiment(T0_S)
        s.exit_initialization_mode()
        assert s._error is None, s._error
    return v, g


def _slave_step_3d(v, g, t):
    for n in ("h_ft", "V_ft_s", "gamma_deg", "weight_lb", "latitude_deg", "longitude_deg", "heading_deg"):
        setattr(g, n, getattr(v, n))
    assert g.do_step(t, DT_S)
    v.alpha_deg, v.bank_deg = g.alpha_deg, g.bank_deg
    assert v.do_step(t, DT_S)
    return (v.h_ft, v.latitude_deg, v.longitude_deg, v.V_ft_s, v.gamma_deg, v.heading_deg, v.mass_slug,
            v.V_inertial_ft_s, v.inclination_deg, g.alpha_deg, g.bank_deg, g.psi_deg, g.node_deg,
            g.lambda_V, g.lambda_gamma, g.t_f_pred_s, g.weight_f_pred_lb, g.status)


def test_slave_rollback_in_3d_is_bit_identical_in_process():
    """3-D vehicle and guidance (issue 14) mid-flight: capture, fly on, restore, fly again: the same bits.

    The 3-D plant state (PlantState3D) and the 3-D law (GuidanceLaw3D, its warm start and pulses)
    are in the FMU state; a state that lost either would fly differently after the restore.
    """
    v, g = _closed_loop_slaves_3d()
    t = T0_S
    for _ in range(40):
        _slave_step_3d(v, g, t)
        t += DT_S
    assert type(v._state).__name__ == "PlantState3D" and type(g._law).__name__ == "GuidanceLaw3D"
    assert v.latitude_deg != pytest.approx(28.5, abs=1e-6) and g.bank_deg != 0.0  # a 3-D flight indeed
    saved = v._capture_state(), g._capture_state()
    straight = [_slave_step_3d(v, g, t + k * DT_S) for k in range(6)]
    assert v._restore_state(saved[0]) is None and g._restore_state(saved[1]) is None
    again = [_slave_step_3d(v, g, t + k * DT_S) for k in range(6)]
    assert again == straight
    # And into fresh instances (the state carries everything, nothing comes from the old objects).
    v2, g2 = _closed_loop_slaves_3d()
    assert v2._restore_state(saved[0]) is None and g2._restore_state(saved[1]) is None
    assert [_slave_step_3d(v2, g2, t + k * DT_S) for k in range(6)] == straight


def test_slave_rollback_under_a_q_limit_is_bit_identical_in_process():
    """Guidance with q_max_lbf_ft2 = 750 (issue 13, Appendix C): the q-limit strategy is in the state."""
    v, g = _closed_loop_slaves()
    g.q_max_lbf_ft2 = v.q_max_lbf_ft2 = 750.0
    for s in (v, g):
        s.exit_initialization_mode()
    t = T0_S
    for _ in range(30):
        _slave_step(v, g, t)
        t += DT_S
    assert g.q_limit_status in (1, 2, 3), g.q_limit_status  # the limit is on (not 0 off, not 4 infeasible)
    saved = v._capture_state(), g._capture_state()
    straight = [_slave_step(v, g, t + k * DT_S) + (g.q_limit_status,) for k in range(6)]
    assert v._restore_state(saved[0]) is None and g._restore_state(saved[1]) is None
    assert [_slave_step(v, g, t + k * DT_S) + (g.q_limit_status,) for k in range(6)] == straight


def test_slave_refuses_a_foreign_state_keeps_its_own_and_blocks_do_step():
    v, g = _closed_loop_slaves("zeroth")
    before = v._capture_state()
    why = v._restore_state(g._capture_state())
    assert "belongs to model 'Guidance', not to 'Vehicle'" in why
    assert v._capture_state() == before  # nothing changed
    assert v.do_step(T0_S, DT_S) is False and "setFMUstate refused" in v.log_queue[-1].msg
    assert v._restore_state(before) is None and v.do_step(T0_S, DT_S) is True


# ----------------------------------------------------------------------
# Through the FMUs (fmpy)

def _outputs(inst):
    return {v.name: inst.get(v.name) for v in inst.model_description.modelVariables
            if v.causality == "output" and v.name != "update_time_s"}  # update_time_s: a wall time


@pytest.fixture(scope="module")
def straight(built_fmus, tmp_path_factory):
    """A straight closed loop of the Vehicle and Guidance (first_pulse) FMUs: inputs and outputs per step."""
    from tests.conftest import FmuInstance

    v = FmuInstance(built_fmus["Vehicle"], "straight_v")
    g = FmuInstance(built_fmus["Guidance"], "straight_g")
    try:
        v.initialize(T0_S)
        g.initialize(T0_S, {"order": "first_pulse"})
        rec = {"v_out": [_outputs(v)], "g_out": [_outputs(g)], "g_in": [], "alpha": []}
        for k in range(N_STEPS):
            t = T0_S + k * DT_S
            gin = {n: v.get(n) for n in ("h_ft", "V_ft_s", "gamma_deg", "weight_lb")}
            g.set(**gin)
            g.do_step(t, DT_S)
            alpha = g.get("alpha_deg")
            v.set(alpha_deg=alpha)
            v.do_step(t, DT_S)
            rec["g_in"].append(gin)
            rec["alpha"].append(alpha)
            rec["v_out"].append(_outputs(v))
            rec["g_out"].append(_outputs(g))
    finally:
        v.free()
        g.free()
    return rec


class _Driver:
    """Steps one FMU of the straight run with the recorded inputs and compares with it."""

    def __init__(self, inst, kind, rec):
        self.inst, self.kind, self.rec = inst, kind, rec

    def step(self, k):
        if self.kind == "Vehicle":
            self.inst.set(alpha_deg=self.rec["alpha"][k])
        elif self.kind == "Guidance":
            self.inst.set(**self.rec["g_in"][k])
        self.inst.do_step(T0_S + k * DT_S, DT_S)

    def reference(self, k):
        return self.rec[{"Vehicle": "v_out", "Guidance": "g_out"}[self.kind]][k] if self.kind != "OpenLoop" \
            else self.rec["o_out"][k]


@pytest.fixture(scope="module")
def openloop_cache(tmp_path_factory):
    """A solution cache shared by this module's OpenLoop instances (one shooting solve)."""
    return str(tmp_path_factory.mktemp("openloop_cache"))


@pytest.fixture(scope="module")
def openloop_straight(built_fmus, openloop_cache):
    from tests.conftest import FmuInstance

    o = FmuInstance(built_fmus["OpenLoop"], "straight_o")
    try:
        o.initialize(T0_S, {"cache_dir": openloop_cache})
        out = [_outputs(o)]
        for k in range(N_STEPS):
            o.do_step(T0_S + k * DT_S, DT_S)
            out.append(_outputs(o))
    finally:
        o.free()
    return _Rows(out, openloop_cache)


class _Rows(list):
    """Rows of outputs, with the OpenLoop cache folder that produced them."""

    def __init__(self, rows, cache_dir):
        super().__init__(rows)
        self.cache_dir = cache_dir


def _start(built_fmus, fmu_instance, kind, straight, openloop_straight):
    inst = fmu_instance(built_fmus[kind], f"state_{kind}")
    params = {"Guidance": {"order": "first_pulse"}, "OpenLoop": {"cache_dir": openloop_straight.cache_dir}}
    inst.initialize(T0_S, params.get(kind))
    rec = dict(straight, o_out=openloop_straight)
    return _Driver(inst, kind, rec)


@pytest.mark.parametrize("kind", ["Vehicle", "Guidance", "OpenLoop"])
def test_get_step_set_step_again_is_bit_identical(kind, built_fmus, fmu_instance, straight, openloop_straight):
    """FMI: get the state at t, step on, set it back, step again: the outputs of the straight run, exactly.
    Also: the model description declares canGetAndSetFMUstate and canSerializeFMUstate."""
    d = _start(built_fmus, fmu_instance, kind, straight, openloop_straight)
    cs = d.inst.model_description.coSimulation
    assert cs.canGetAndSetFMUstate and cs.canSerializeFMUstate
    for k in range(5):
        d.step(k)
    state = d.inst.fmu.getFMUstate()
    for k in range(5, 9):
        d.step(k)
    assert _outputs(d.inst) == d.reference(9)
    d.inst.fmu.setFMUstate(state)
    assert _outputs(d.inst) == d.reference(5)
    for k in range(5, 9):
        d.step(k)
        assert _outputs(d.inst) == d.reference(k + 1)
    d.inst.fmu.freeFMUstate(state)


@pytest.mark.parametrize("kind", ["Vehicle", "Guidance", "OpenLoop"])
def test_100_random_get_set_step_sequences_equal_the_straight_run(kind, built_fmus, fmu_instance, straight,
                                                                   openloop_straight):
    """Rollback demonstration (issue 11): 100 random sequences of get / set / serialize+deserialize / step;
    after every operation the outputs equal the straight run's at the same step, bit for bit."""
    d = _start(built_fmus, fmu_instance, kind, straight, openloop_straight)
    fmu = d.inst.fmu
    rng = random.Random(11)
    saved = {0: fmu.getFMUstate()}
    k = 0
    steps = 0
    for _ in range(100):
        key = rng.choice(sorted(saved))
        fmu.setFMUstate(saved[key])
        k = key
        assert _outputs(d.inst) == d.reference(k)
        for _ in range(rng.randint(2, 6)):
            op = rng.random()
            if op < 0.55 and k < N_STEPS:
                d.step(k)
                k += 1
                steps += 1
            elif op < 0.75:
                if k in saved:
                    fmu.freeFMUstate(saved[k])
                saved[k] = fmu.getFMUstate()
            elif op < 0.85:
                blob = fmu.serializeFMUstate(fmu.getFMUstate())
                if k in saved:
                    fmu.freeFMUstate(saved[k])
                saved[k] = fmu.deSerializeFMUstate(blob)
            else:
                k = rng.choice(sorted(saved))
                fmu.setFMUstate(saved[k])
            assert _outputs(d.inst) == d.reference(k), (kind, k)
    assert not [m for m in d.inst.messages if m[0] >= 2]  # no warning, discard or error on the way
    assert steps > 100
    for s in saved.values():
        fmu.freeFMUstate(s)


_CHILD = textwrap.dedent('''
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import fmus
    from tests.conftest import FmuInstance
    job = json.load(open(sys.argv[2]))
    out = {}
    for kind, spec in job.items():
        inst = FmuInstance(spec["fmu"], "child_" + kind)
        state = inst.fmu.deSerializeFMUstate(bytes.fromhex(spec["state"]))
        inst.fmu.setFMUstate(state)
        rows = []
        for k, inputs in spec["steps"]:
            if inputs:
                inst.set(**inputs)
            try:
                inst.fmu.doStep(currentCommunicationPoint=35.0 + k * 0.5, communicationStepSize=0.5)
            except Exception as exc:
                raise RuntimeError(f"{kind} step {k}: {exc}; log: {inst.messages}") from None
            rows.append({v.name: inst.get(v.name) for v in inst.model_description.modelVariables
                         if v.causality == "output" and v.name != "update_time_s"})
        out[kind] = rows
        inst.free()
    print(json.dumps(out))
''')


def test_serialized_state_continues_identically_in_another_process(built_fmus, fmu_instance, straight,
                                                                    openloop_straight, tmp_path):
    """Serialize at step 6, deserialize in a fresh instance of a new process, fly 5 steps: identical outputs."""
    job = {}
    for kind in ("Vehicle", "Guidance", "OpenLoop"):
        d = _start(built_fmus, fmu_instance, kind, straight, openloop_straight)
        for k in range(6):
            d.step(k)
        blob = d.inst.fmu.serializeFMUstate(d.inst.fmu.getFMUstate())
        steps = []
        for k in range(6, 11):
            inputs = ({"alpha_deg": straight["alpha"][k]} if kind == "Vehicle"
                      else straight["g_in"][k] if kind == "Guidance" else None)
            steps.append((k, inputs))
        job[kind] = {"fmu": str(built_fmus[kind]), "state": bytes(blob).hex(), "steps": steps}
    (tmp_path / "job.json").write_text(json.dumps(job))
    proc = subprocess.run([sys.executable, "-c", _CHILD, str(REPO), str(tmp_path / "job.json")],
                          capture_output=True, text=True, timeout=300, cwd=str(REPO))
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    rec = dict(straight, o_out=openloop_straight)
    for kind, key in (("Vehicle", "v_out"), ("Guidance", "g_out"), ("OpenLoop", "o_out")):
        for i, k in enumerate(range(6, 11)):
            ref = {n: (bool(x) if isinstance(x, bool) else x) for n, x in rec[key][k + 1].items()}
            assert got[kind][i] == ref, (kind, k)


def test_fmu_refuses_a_foreign_state_with_a_logged_error_and_discards_until_a_valid_one(
        built_fmus, fmu_instance):
    """A Guidance state set into the Vehicle FMU: an error naming both models, doStep discarded, and the
    vehicle's own state set again makes it step."""
    from fmpy.fmi1 import FMICallException

    v = fmu_instance(built_fmus["Vehicle"], "refuse_v")
    g = fmu_instance(built_fmus["Guidance"], "refuse_g")
    v.initialize(T0_S)
    g.initialize(T0_S)
    own = v.fmu.getFMUstate()
    foreign = v.fmu.deSerializeFMUstate(g.fmu.serializeFMUstate(g.fmu.getFMUstate()))
    v.fmu.setFMUstate(foreign)
    assert any(m[0] == 3 and "belongs to model 'Guidance', not to 'Vehicle'" in m[2] for m in v.messages)
    with pytest.raises(FMICallException):
        v.do_step(T0_S, DT_S)
    v.fmu.setFMUstate(own)
    v.do_step(T0_S, DT_S)
    assert v.get("time_s") == T0_S + DT_S and math.isfinite(v.get("h_ft"))
