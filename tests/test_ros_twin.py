"""The twin node in-process (its own context and domain) seen through DDS by a probe node."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from rotor_twin.physics.params import load_preset
from rotor_twin import contract as C
from rotor_twin.ros.testing import Probe, Spinner, domain_id_for, wait_for

NS = "/twin_test"


class Blocks:
    """Collects decoded disk waveform blocks."""

    def __init__(self, probe, ns=NS, sensor="disk"):
        from sensor_msgs.msg import PointCloud2

        from rotor_twin.contract.pointcloud import decode

        self.items = []
        self.lock = threading.Lock()
        self._decode = decode
        self.sub = probe.node.create_subscription(
            PointCloud2, C.waveform_topic(ns, sensor), self._on, C.WAVEFORM_QOS.profile()
        )

    def _on(self, msg):
        d = self._decode(msg, copy=True)
        with self.lock:
            self.items.append((time.monotonic(), msg.header.frame_id, d))

    def __len__(self):
        with self.lock:
            return len(self.items)

    def since(self, i):
        with self.lock:
            return list(self.items[i:])


@pytest.fixture
def twin_and_probe(request):
    from rotor_twin.ros.client import DiagnosticsWatcher, TwinClient
    from rotor_twin.ros.twin_node import TwinNode

    dom = domain_id_for(request.node.name)
    params = load_preset("healthy").with_updates(getattr(request, "param", None) or {})
    twin = Spinner(dom, lambda ctx: TwinNode(params, NS, context=ctx).start())
    probe = Probe(dom)
    blocks = Blocks(probe)
    diag = DiagnosticsWatcher(probe.node, NS)
    client = TwinClient(probe.node, None, NS)
    try:
        assert wait_for(lambda: len(blocks) >= 3, 30.0), "no waveform from the twin"
        yield twin.obj, blocks, diag, client
    finally:
        probe.close()
        twin.close()


def _speeds(d, fs=25600.0):
    return np.diff(d["shaft_angle"]) * fs / (2 * math.pi)


def test_live_change_at_a_block_boundary_and_refusals_keep_it_running(twin_and_probe):
    twin, blocks, diag, client = twin_and_probe
    bad = {
        "inner_defect.width_m": -0.001,
        "rub.friction": math.nan,
        "speed_hz": math.inf,
        "speed_hz_typo": 3.0,
        "sim.fs_hz": 51200.0,
        "rub.enabled": "yes please",
    }
    res = client.set(bad, atomic=False)
    for key, _value, ok, reason in res:
        assert not ok, key
        assert reason.startswith(f"{key} = ") and (
            "allowed" in reason
            or "cannot change" in reason
            or "unknown" in reason
            or "wrong type" in reason
        ), reason
    assert "cannot change while running" in dict((r[0], r[3]) for r in res)["sim.fs_hz"]
    n0 = len(blocks)
    assert wait_for(lambda: len(blocks) >= n0 + 4, 10.0), "the stream stopped after refused values"
    assert client.get(["speed_hz", "rub.friction"]) == {"speed_hz": 59.94, "rub.friction": 0.1}

    i0 = len(blocks)
    assert client.set({"speed_hz": 30}) == [
        ("speed_hz", 30, True, "")
    ]  # an integer for a double: accepted
    assert client.get(["speed_hz"]) == {"speed_hz": 30.0}
    assert wait_for(
        lambda: any(abs(_speeds(b[2])[-1] - 30.0) < 1e-6 for b in blocks.since(i0)), 10.0
    )
    seen = blocks.since(i0 - 1)
    for _, _, d in seen:
        sp = _speeds(d)
        assert np.ptp(sp) < 1e-6, "a speed change inside a block: must apply at a block boundary"
    ks = [int(round(d["t"][0] * 25600)) for _, _, d in seen]
    assert all(
        b == a + len(seen[i][2]["t"]) for i, (a, b) in enumerate(zip(ks, ks[1:], strict=False))
    ), "gap in t"


# a fixed time step (the automatic one follows a stiffer contact: tests/test_physics_live_step.py)
@pytest.mark.parametrize("twin_and_probe", [{"sim.substeps": 4}], indirect=True)
def test_runaway_stops_the_stream_reports_error_and_reset_recovers(twin_and_probe):
    twin, blocks, diag, client = twin_and_probe
    i0 = len(blocks)
    assert all(r[2] for r in client.set({"rub.enabled": True, "rub.stiffness_n_per_m": 1e13}))
    name = C.twin_status_name(NS)
    assert wait_for(lambda: (diag.latest.get(name) or {}).get("level") == "ERROR", 15.0), (
        diag.latest.get(name)
    )
    st = diag.latest[name]
    assert "ran away" in st["message"] and st["values"]["state"] == "runaway"
    assert "rub contact is too stiff" in st["values"]["runaway_cause"]
    time.sleep(0.6)
    n_stop = len(blocks)
    time.sleep(1.0)
    assert len(blocks) == n_stop, "waveforms must stop after a runaway"
    seen = blocks.since(i0)
    last = seen[-1][2]
    assert len(last["t"]) < 1280 and np.all(np.isfinite(last["ay"])), (
        "the valid part of the block comes last"
    )
    ks = [(int(round(d["t"][0] * 25600)), len(d["t"])) for _, _, d in seen]
    assert all(a + n == b for (a, n), (b, _) in zip(ks, ks[1:], strict=False))

    # heal while stopped (applies at the reset), then reset
    assert all(r[2] for r in client.set({"rub.enabled": False}))
    ok, msg = client.reset()
    assert ok and "static equilibrium" in msg, msg
    assert wait_for(lambda: len(blocks) > n_stop + 2, 10.0), "no stream after reset"
    first = blocks.since(n_stop)[0][2]
    assert first["t"][0] == 0.0
    assert wait_for(
        lambda: (diag.latest.get(name) or {}).get("values", {}).get("state") == "running", 5.0
    )
    assert diag.latest[name]["values"]["resets"] == "1"


def test_reset_while_running_returns_to_equilibrium(twin_and_probe):
    twin, blocks, diag, client = twin_and_probe
    assert wait_for(lambda: blocks.since(0)[-1][2]["t"][-1] > 0.5, 15.0)
    ok, msg = client.reset()
    assert ok, msg
    n = len(blocks)
    assert wait_for(lambda: len(blocks) > n + 1, 10.0)
    new = [d for _, _, d in blocks.since(n - 2) if d["t"][0] == 0.0]
    assert new, "t did not restart at 0"
    eq = twin.rotor.equilibrium
    d = new[0]
    assert (
        abs(d["y"][0] - eq[3]) < 1e-9 and abs(d["x"][0] - eq[2]) < 1e-9
    )  # disk starts at equilibrium
    assert blocks.since(0)[-1][1] == C.frame_id(NS, "disk")


def test_block_length_is_live_and_the_schedule_stays_contiguous(twin_and_probe):
    twin, blocks, diag, client = twin_and_probe
    i0 = len(blocks)
    assert client.set({"block_s": 0.1})[0][2]
    assert wait_for(lambda: any(len(b[2]["t"]) == 2560 for b in blocks.since(i0)), 10.0)
    seen = blocks.since(i0 - 1)
    ks = [(int(round(d["t"][0] * 25600)), len(d["t"])) for _, _, d in seen]
    assert all(a + n == b for (a, n), (b, _) in zip(ks, ks[1:], strict=False)), "gap in t"
    assert {n for _, n in ks} <= {1280, 2560}


def _synthetic_blocks(fs=25600.0, n=1280, shaft_hz=30.0):
    """Endless (k0, {sensor: columns}) of a plausible signal (1x + noise)."""
    rng = np.random.default_rng(5)
    k0 = 0
    while True:
        k = np.arange(k0, k0 + n)
        t = k / fs
        phi = 2 * np.pi * shaft_hz * t
        cols = {}
        for s in C.SENSORS:
            a = 0.3 * np.sin(phi) + 0.05 * rng.standard_normal(n)
            cols[s] = {
                "t": t,
                "x": 1e-6 * np.sin(phi),
                "y": 1e-6 * np.cos(phi),
                "ax": a,
                "ay": a,
                "shaft_angle": phi,
            }
        yield k0, cols
        k0 += n


def test_monitor_node_reports_gaps_and_restarts_and_publishes_spectra(request):
    from sensor_msgs.msg import PointCloud2

    from rotor_twin.ros.client import DiagnosticsWatcher
    from rotor_twin.ros.monitor_node import MonitorNode
    from rotor_twin.contract.pointcloud import decode, pack, to_pointcloud

    ns = "/mon_test"
    dom = domain_id_for(request.node.name)
    mon = Spinner(
        dom,
        lambda ctx: MonitorNode(
            ns, {"bearing": "paper", "window_s": 1.0, "update_s": 0.5}, context=ctx
        ),
    )
    probe = Probe(dom)
    try:
        pubs = {
            s: probe.node.create_publisher(
                PointCloud2, C.waveform_topic(ns, s), C.WAVEFORM_QOS.profile()
            )
            for s in C.SENSORS
        }
        spectra = []
        probe.node.create_subscription(
            PointCloud2,
            C.spectrum_topic(ns, "bearing_left"),
            lambda m: spectra.append(decode(m, copy=True)),
            C.SPECTRUM_QOS.profile(),
        )
        diag = DiagnosticsWatcher(probe.node, ns)
        assert wait_for(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()), 20.0)
        stream = C.stream_status_name(ns)

        def send(_k0, cols):
            for s in C.SENSORS:
                f = C.waveform_fields(s)
                msg = to_pointcloud(PointCloud2(), f, pack(f, cols[s]))
                msg.header.frame_id = C.frame_id(ns, s)
                pubs[s].publish(msg)

        gen = _synthetic_blocks()
        k0, cols = next(gen)  # joining: the first block reaches one subscription only
        f = C.waveform_fields("disk")
        pubs["disk"].publish(to_pointcloud(PointCloud2(), f, pack(f, cols["disk"])))
        for _ in range(50):  # 2.5 s, faster than real time
            send(*next(gen))
            time.sleep(0.01)
        assert wait_for(lambda: len(spectra) > 0, 10.0), "no envelope spectrum"
        assert (
            set(spectra[-1]) == {"frequency", "amplitude", "floor"}
            and spectra[-1]["frequency"].size > 10
        )
        # evaluations > 0, not state == "monitoring": that state lasts only STALE_S (2 s)
        # after the last block, and a status published later on a loaded machine reads stale
        assert wait_for(
            lambda: (
                int((diag.latest.get(stream) or {}).get("values", {}).get("evaluations", 0)) > 0
            ),
            15.0,
        ), diag.latest.get(stream)
        assert (
            diag.latest[stream]["values"]["gaps"] == "0"
            and diag.latest[stream]["values"]["dropped"] == "0"
        )
        next(gen)  # one block never sent: a gap
        for _ in range(3):
            last = next(gen)
            send(*last)
            time.sleep(0.01)
        assert wait_for(
            lambda: (diag.latest.get(stream) or {}).get("values", {}).get("gaps") == "1", 15.0
        ), diag.latest.get(stream)
        st = diag.latest[stream]
        assert (
            st["level"] == "WARN"
            and st["values"]["missing_samples"] == "1280"
            and "gap" in st["message"]
        )
        send(*last)  # a duplicated block: not analysed, reported as dropped
        # (one sensor block each: 3)
        assert wait_for(lambda: diag.latest[stream]["values"].get("dropped") == "3", 5.0), str(
            diag.latest[stream]["values"]
        )
        assert diag.latest[stream]["values"]["gaps"] == "1"
        # t back to 0, the old stream silent: a restart (twin reset), not a gap, once the new
        # stream has gone on for CONFIRM_BLOCKS blocks
        from rotor_twin.monitor.stream import CONFIRM_BLOCKS

        gen = _synthetic_blocks()
        for _ in range(CONFIRM_BLOCKS):
            send(*next(gen))
            time.sleep(0.01)
        assert wait_for(lambda: diag.latest[stream]["values"].get("restarts") == "1", 5.0)
        assert diag.latest[stream]["values"]["gaps"] == "1"
        fault = diag.latest[C.monitor_status_name(ns, "bearing_left", "inner_race")]
        assert (
            fault["values"]["sensor"] == "bearing_left"
            and fault["hardware_id"] == f"{ns}/bearing_left"  # unique per rig (issue 12)
        )
    finally:
        probe.close()
        mon.close()


def test_rub_switched_on_live_engages_without_a_runaway(twin_and_probe):
    """The healthy orbit is larger than the rub clearance: the twin engages the stator when
    the disk is inside it (before this, ~1/3 of live rub injections ran away)."""
    twin, blocks, diag, client = twin_and_probe
    name = C.twin_status_name(NS)
    for i in range(4):
        assert client.set({"rub.enabled": True})[0][2]
        assert wait_for(
            lambda: twin.stepper.params["rub.enabled"] and not twin.stepper.rub_pending, 5.0
        ), "rub never engaged"
        n = len(blocks)
        assert wait_for(lambda n=n: len(blocks) >= n + 10, 5.0)
        assert twin.state == "running", (
            (diag.latest.get(name) or {}).get("values", {}).get("runaway_cause")
        )
        assert client.set({"rub.enabled": False})[0][2]
        time.sleep(0.05 * (i + 1.37))  # a different phase each time


def test_final_status_counts_every_published_sample_and_the_last_blocks_arrive(request):
    """The twin's samples_<sensor> counters, and the final status (state stopped) its stop()
    publishes after the reliable subscribers acknowledged the last waveforms: a subscriber's
    stream ends exactly at the published count (k starts at 0, no reset)."""
    from rotor_twin.ros.client import DiagnosticsWatcher
    from rotor_twin.ros.twin_node import TwinNode

    dom = domain_id_for(request.node.name)
    twin = Spinner(
        dom,
        lambda ctx: TwinNode(load_preset("healthy"), NS, context=ctx, check_conflict_s=0).start(),
    )
    probe = Probe(dom)
    closed = False
    try:
        got = {s: Blocks(probe, sensor=s) for s in C.SENSORS}
        diag = DiagnosticsWatcher(probe.node, NS)
        assert wait_for(lambda: all(len(b) >= 10 for b in got.values()), 30.0), (
            "no waveforms from the twin"
        )
        assert wait_for(
            lambda: int((diag.twin() or {}).get("values", {}).get("samples_disk", 0)) >= 10 * 1280,
            5.0,
        )
        v = diag.twin()["values"]
        assert {k for k, _ in C.TWIN_DIAG_VALUES} == set(v), (
            "twin status keys differ from the contract"
        )
        twin.close()
        closed = True
        assert wait_for(
            lambda: (diag.twin() or {}).get("values", {}).get("state") == "stopped", 5.0
        ), diag.twin()
        final = diag.twin()
        assert final["level"] == "OK" and final["message"].startswith("stopped after"), final
        for s, b in got.items():
            items = b.since(0)
            ks = [(int(round(d["t"][0] * 25600)), len(d["t"])) for _, _, d in items]
            assert all(a + n == c for (a, n), (c, _) in zip(ks, ks[1:], strict=False)), (
                f"{s}: gap in t"
            )
            end = ks[-1][0] + ks[-1][1]
            assert int(final["values"][f"samples_{s}"]) == end, (s, final["values"], end)
        assert int(final["values"]["blocks"]) * 1280 == end
    finally:
        probe.close()
        if not closed:
            twin.close()
