"""Fuzzed live parameter updates to a running twin (`rotor-twin twin` in its own process).

Wrong types, NaN, +-inf, negative, huge, out of range, arrays, unknown names, changes of
parameters that are not live — and valid, in-range changes of the live ones.  Every update
is judged by an oracle written here from the published parameter table (kind, range,
choices, live), independently of the twin's own validation code:

* every invalid update is refused with a reason that names the parameter;
* every valid one is accepted, and at the end the twin's parameters equal the oracle's;
* the node never dies and never publishes a non-finite sample (waveforms, IMU, joint
  states); a configuration that makes the simulation run away (a valid but violent
  combination) is reported (state ``runaway``) and the test resets the twin, as a user would.

The default run is a seeded set of ~250 updates that covers every parameter with a valid value
and with an invalid one (its range's edges where it has a range), every unknown name, then
random updates; ``ROTOR_TWIN_FUZZ_UPDATES=N`` (e.g. 1000) adds random ones up to N in all (a
soak run).
"""

from __future__ import annotations

import math
import os
import random
import subprocess
import sys
import threading

import numpy as np
import pytest

from rotor_twin.physics.params import SPECS
from rotor_twin import contract as C
from rotor_twin.ros.client import DiagnosticsWatcher, TwinClient
from rotor_twin.ros.testing import Probe, domain_id_for, ros_env, wait_for
from rotor_twin.ros.twin_node import TWIN_PARAM, is_live

#: start DDS nodes / processes; each run takes more than 10 s
pytestmark = [pytest.mark.ros, pytest.mark.slow]

NS = "/fuzz_live"
#: updates in all: the covering set first (~120), then random ones up to this many
N_UPDATES = int(os.environ.get("ROTOR_TWIN_FUZZ_UPDATES", "250"))
BALL_D = SPECS[
    "bearing.ball_diameter_m"
].default  # not live: defects must stay narrower than the ball


def _spec(key):
    return TWIN_PARAM.get(key) or SPECS.get(key)


def _live(key) -> bool:
    return TWIN_PARAM[key].live if key in TWIN_PARAM else is_live(key)


def expected(key, value, current) -> bool:
    """The oracle: is ``key = value`` a valid update of the running twin?"""
    s = _spec(key)
    if s is None or isinstance(value, (list, tuple, bytes)):
        return False
    if s.kind is bool:
        ok = isinstance(value, bool)
    elif s.kind is str:
        ok = isinstance(value, str) and (
            not getattr(s, "choices", None) or value.strip().lower() in s.choices
        )
    elif s.kind is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    else:
        ok = (
            isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        )
    if ok and s.kind in (int, float):
        lo, hi = s.lo, s.hi
        if lo is not None and (value <= lo if getattr(s, "lo_open", False) else value < lo):
            ok = False
        if hi is not None and value > hi:
            ok = False
    if ok and key.endswith("defect.width_m") and not value < BALL_D:
        ok = False
    if not ok:
        return False
    if s.kind is str and getattr(s, "choices", None):
        value = value.strip().lower()  # stored canonical (see TwinNode._pre_set)
    same = (float(value) == float(current)) if s.kind in (int, float) else (value == current)
    return same or _live(key)


def _valid_value(rng, key, current):
    s = _spec(key)
    if s.kind is bool:
        return rng.random() < 0.5
    if s.kind is str:
        return rng.choice(list(s.choices)) if getattr(s, "choices", None) else current
    lo = s.lo if s.lo is not None else -1e3
    hi = s.hi if s.hi is not None else 1e3
    if key.endswith("defect.width_m"):
        hi = min(hi, 0.9 * BALL_D)
    if key == "speed_hz" or key == "speed.ramp_to_hz":
        lo, hi = 5.0, 120.0  # inside the twin's real-time budget on this machine
    if key.startswith("speed.ramp_") and key.endswith("_s"):
        hi = min(hi, 5.0)
    # stiffer live values are valid too, but the automatic time step follows them (more RK4
    # steps per sample, up to 256; tests/test_physics_live_step.py) and the twin then runs
    # slower than real time: keep the fuzzed ones where it keeps up
    if key.endswith("damping_n_s_per_m"):
        hi = 2e4
    if key == "rub.stiffness_n_per_m":
        hi = 5e10
    if s.kind is int:
        return int(rng.randint(int(math.ceil(lo)), int(min(hi, lo + 1000))))
    v = rng.uniform(lo, hi)
    return v if v > lo or not getattr(s, "lo_open", False) else (lo + hi) / 2


def _edges(key):
    """The invalid values just outside ``key``'s range (empty if it has none)."""
    s = _spec(key)
    out = []
    if s is not None and s.kind in (int, float):
        if s.hi is not None:
            out += [s.hi * 10 + 1, s.hi + abs(s.hi) * 1e-3 + 1e-12]
        if s.lo is not None:
            out += [s.lo - abs(s.lo) * 1e-3 - 1e-12, s.lo - 1]
    return out


def _invalid_value(rng, key, _current):
    s = _spec(key)
    pool = [
        float("nan"),
        float("inf"),
        float("-inf"),
        -1e300,
        1e300,
        "abc",
        [1.0, 2.0],
        [b"\x00", b"\x01"],
        ["a", "b"],
        [True, False],
        [1, 2],
        True,
        2.5,
        -1,
        0,
    ]
    pool += _edges(key)
    if s is not None and s.kind is str:
        pool += ["", " Left ", "centre", 3]
    return rng.choice(pool)


UNKNOWN = [
    "rub.stifness",
    "speed",
    "foo",
    "inner_defect.widthm",
    "sim.fs",
    "rub.enabled.x",
    "Speed_hz",
]


def _waveform_checker(probe, ns, bad):
    """Subscribe to every topic of the twin; record any non-finite value in ``bad``."""
    from sensor_msgs.msg import Imu, JointState, PointCloud2

    from rotor_twin.contract.pointcloud import decode

    counts = {"blocks": 0, "imu": 0, "joint": 0}

    def on_wave(m, s):
        cols = decode(m)
        for k, v in cols.items():
            if not np.all(np.isfinite(v)):
                bad.append((s, k, "non-finite waveform sample"))
        counts["blocks"] += 1

    def on_imu(m, s):
        a = m.linear_acceleration
        if not all(math.isfinite(x) for x in (a.x, a.y, a.z)):
            bad.append((s, "imu", "non-finite"))
        counts["imu"] += 1

    def on_js(m):
        if not all(math.isfinite(x) for x in list(m.position) + list(m.velocity)):
            bad.append(("shaft", "joint_states", "non-finite"))
        counts["joint"] += 1

    for s in C.SENSORS:
        probe.node.create_subscription(
            PointCloud2,
            C.waveform_topic(ns, s),
            lambda m, s=s: on_wave(m, s),
            C.WAVEFORM_QOS.profile(),
        )
        probe.node.create_subscription(
            Imu, C.imu_topic(ns, s), lambda m, s=s: on_imu(m, s), C.IMU_QOS.profile()
        )
    probe.node.create_subscription(
        JointState, C.joint_states_topic(ns), on_js, C.JOINT_STATES_QOS.profile()
    )
    return counts


@pytest.fixture
def running_twin(request):
    dom = domain_id_for(request.node.name)
    env = ros_env(dom)
    proc = subprocess.Popen(
        [sys.executable, "-m", "rotor_twin", "twin", "--namespace", NS],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []
    threading.Thread(target=lambda: [lines.append(x) for x in proc.stdout], daemon=True).start()
    probe = Probe(dom, "fuzzer")
    try:
        assert wait_for(lambda: any("twin running" in x for x in lines), 90.0), "".join(lines[-20:])
        yield proc, probe, lines
    finally:
        probe.close()
        if proc.poll() is None:
            proc.terminate()
            proc.wait(10)


def _updates(rng, keys):
    """``(key, kind)`` in order, kind = how to draw the value when the update is sent (from the
    state then): the covering set (every key with a valid value, and with an edge of its range
    or another invalid one; every unknown name), then random updates up to :data:`N_UPDATES`."""
    out = [(key, "valid") for key in keys]
    out += [(key, "edge" if _edges(key) else "invalid") for key in keys]
    rng.shuffle(out)
    out += [(name, "unknown") for name in UNKNOWN]
    while len(out) < N_UPDATES:
        r = rng.random()
        if r < 0.08:
            out.append((rng.choice(UNKNOWN), "unknown"))
        else:
            out.append((rng.choice(keys), "valid" if r < 0.5 else "invalid"))
    return out


def _value(rng, key, kind, current):
    if kind == "unknown":
        return rng.choice([1.0, True, "x", 3])
    if kind == "valid":
        return _valid_value(rng, key, current)
    if kind == "edge":
        return rng.choice(_edges(key))
    return _invalid_value(rng, key, current)


def test_fuzzed_live_updates(running_twin):
    proc, probe, lines = running_twin
    bad: list = []
    counts = _waveform_checker(probe, NS, bad)
    diag = DiagnosticsWatcher(probe.node, NS)
    cli = TwinClient(probe.node, None, NS)
    keys = sorted(set(SPECS) | set(TWIN_PARAM))
    state = cli.get(keys, timeout=30.0)
    assert wait_for(lambda: counts["blocks"] > 10, 30.0), "no waveforms"

    rng = random.Random(20261214)
    tally = {"applied": 0, "refused": 0, "resets": 0}
    wrong = []
    updates = _updates(rng, keys)
    for i, (key, kind) in enumerate(updates):
        value = _value(rng, key, kind, state.get(key))
        want = expected(key, value, state.get(key))
        ((_k, _v, ok, reason),) = cli.set({key: value}, atomic=False, timeout=20.0)
        if ok != want or (not ok and not reason):
            wrong.append((key, value, ok, reason))
        if ok:
            tally["applied"] += 1
            s = _spec(key)
            state[key] = (
                float(value)
                if s.kind is float
                else (value.strip().lower() if getattr(s, "choices", None) else value)
            )
        else:
            tally["refused"] += 1
            if key not in UNKNOWN and _spec(key) is not None:
                assert key in reason, (key, value, reason)
        if i % 50 == 49:
            assert proc.poll() is None, "the twin died: " + "".join(lines[-20:])
            twin = diag.twin() or {}
            if (twin.get("values") or {}).get("state") == "runaway":
                ok_reset, msg = cli.reset(timeout=20.0)
                assert ok_reset, msg
                tally["resets"] += 1

    assert not wrong, f"{len(wrong)} updates judged differently from the oracle, e.g. {wrong[:5]}"
    assert proc.poll() is None, "the twin died: " + "".join(lines[-20:])
    # the twin's parameters are what the accepted updates made them
    final = cli.get(keys, timeout=30.0)
    differ = {
        k: (final[k], state[k])
        for k in keys
        if (
            float(final[k]) != float(state[k])
            if _spec(k).kind in (int, float)
            else final[k] != state[k]
        )
    }
    assert not differ, differ
    # still alive and streaming, with finite samples only
    cli.set(
        {
            "rub.enabled": False,
            "inner_defect.enabled": False,
            "outer_defect.enabled": False,
            "speed_hz": 30.0,
        }
    )
    cli.reset(timeout=20.0)
    n0 = counts["blocks"]
    assert wait_for(lambda: counts["blocks"] > n0 + 30, 30.0), (
        "the twin stopped streaming: " + "".join(lines[-20:])
    )
    assert not bad, bad[:5]
    print(
        f"fuzzed live updates: {len(updates)}: applied {tally['applied']}, "
        f"refused {tally['refused']}, runaway resets {tally['resets']}; "
        f"{counts['blocks']} waveform blocks, {counts['imu']} IMU and "
        f"{counts['joint']} joint-state messages checked, 0 non-finite"
    )
