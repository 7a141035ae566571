"""rerun visualisation without ROS: the logger fed numpy blocks, read back from the .rrd;
the blueprint; the offline run-file conversion through the CLI; the sinks' bind address."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

import rerun as rr  # a dependency: missing means a broken install

from rotor_twin.viz import TwinLogger, VizConfig, default_blueprint  # noqa: E402
from rotor_twin.viz import paths as P  # noqa: E402
from rotor_twin.viz.rrd import rrd_summary  # noqa: E402

FS = 25600.0
F_R = 50.0
BLOCK = 1280


def _blocks(n_blocks, t0=0.0, radius=10e-6, center=(0.0, -15e-6)):
    """A circular whirl at F_R: (t, x, y, ax, ay, phi) blocks, phi = 2 pi F_R t."""
    for b in range(n_blocks):
        t = t0 + (np.arange(BLOCK) + b * BLOCK) / FS
        phi = 2 * math.pi * F_R * t
        w = 2 * math.pi * F_R
        x = center[0] + radius * np.cos(phi)
        y = center[1] + radius * np.sin(phi)
        yield t, x, y, -w * w * (x - center[0]), -w * w * (y - center[1]), phi


def _recording(path, cfg):
    rec = rr.RecordingStream(P.APP_ID, recording_id=f"test-{os.getpid()}-{path.name}")
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    rec.save(str(path), default_blueprint=default_blueprint(cfg))
    return rec


def _cfg(**kw):
    base = dict(
        fs_hz=FS,
        clearance_m=9.5e-6,
        stator_center_m=(0.0, -15e-6),
        fault_orders={"ftf": 0.4, "bpfo": 3.085, "bpfi": 4.915, "bsf": 2.0},
        speed_hz=F_R,
        geometry_source="test",
    )
    base.update(kw)
    return VizConfig(**base)


def test_logger_entities_rows_and_times(tmp_path):
    cfg = _cfg()
    out = tmp_path / "synthetic.rrd"
    rec = _recording(out, cfg)
    lg = TwinLogger(rec, cfg)
    n_blocks = 20  # 1 s, 50 revolutions
    for t, x, y, ax, ay, phi in _blocks(n_blocks, t0=0.0013):
        for s in cfg.sensors:
            lg.waveform(s, t, x, y, ax, ay, shaft_angle=phi if s == "disk" else None)
        lg.joint_state(t[-1], phi[-1], 2 * math.pi * F_R)
    lg.diagnostics(
        1.0, [("/rotor_twin/monitor: disk/rub", 2, "rub", {"t_s": "0.9"})], namespace="/rotor_twin"
    )
    lg.flush()
    rec.disconnect()
    s = rrd_summary(out)
    n = n_blocks * BLOCK
    for sensor in cfg.sensors:
        assert s[P.accel(sensor)].rows == n == lg.counts[f"samples/{sensor}"]
        t = s[P.accel(sensor)].times
        assert t.size == n and np.all(np.diff(t) > 0)
        # crossings of phi = 2 pi k in (phi_0, phi_end]: one Poincaré point per revolution, every
        # sensor
        revs = math.floor(F_R * (0.0013 + (n - 1) / FS)) - math.floor(F_R * 0.0013)
        assert s[P.poincare_points(sensor)].rows == revs
        assert np.all(np.diff(s[P.poincare_points(sensor)].times) > 0)
        assert s[P.orbit_path(sensor)].rows >= 9  # 10 Hz over 1 s
        assert s[P.spectrum(sensor) + "/amplitude"].rows >= 1
        assert s[P.envelope(sensor) + "/amplitude"].rows >= 1  # computed here: no monitor topic
        for mark in P.MARKS:
            assert s[P.spectrum(sensor) + "/" + mark].rows >= 1
    assert s[P.stator("disk")].static_rows >= 1
    assert s[P.contact("disk")].rows >= 1  # radius 10 um > clearance 9.5 um
    assert s[P.orbit_xy("disk")].static_rows >= 1  # the y-up transform
    assert s[P.SHAFT_SPEED].rows == n_blocks
    assert s[P.alarms("disk")].rows == 1
    assert s[P.alarms("disk")].times[0] == pytest.approx(0.9)  # the status's own stream time


def test_poincare_waits_for_the_shaft_angle(tmp_path):
    """A bearing block that arrives before the disk block of the same time still gets its
    Poincaré points (topics are not ordered with each other)."""
    cfg = _cfg()
    rec = _recording(tmp_path / "order.rrd", cfg)
    lg = TwinLogger(rec, cfg)
    for t, x, y, ax, ay, phi in _blocks(10):
        lg.waveform("bearing_left", t, x, y, ax, ay)
        lg.waveform("bearing_right", t, x, y, ax, ay)
        lg.waveform("disk", t, x, y, ax, ay, shaft_angle=phi)
    lg.flush()
    assert (
        lg.counts["poincare/bearing_left"]
        == lg.counts["poincare/disk"]
        == lg.counts["poincare/bearing_right"]
        > 0
    )


def test_alarms_log_changes_only(tmp_path):
    cfg = _cfg()
    rec = _recording(tmp_path / "alarms.rrd", cfg)
    lg = TwinLogger(rec, cfg)
    st = [
        ("/rotor_twin/monitor: bearing_left/outer_race", b"\x00", "ok", {}),
        ("/rotor_twin/monitor: disk/rub", 0, "ok", {}),
        ("/other/monitor: disk/rub", 2, "another twin", {}),
        ("/rotor_twin/twin: simulator", 0, "running", {}),
    ]
    assert lg.diagnostics(1.0, st, namespace="/rotor_twin") == 3  # first status of each
    assert lg.diagnostics(2.0, st, namespace="/rotor_twin") == 0  # nothing changed
    st[0] = ("/rotor_twin/monitor: bearing_left/outer_race", b"\x02", "BPFO 31 dB", {"t_s": "2.5"})
    assert lg.diagnostics(3.0, st, namespace="/rotor_twin") == 1
    assert lg.alarm_levels()["bearing_left/outer_race"] == 2
    assert (
        lg.diagnostics(None, [("/rotor_twin/monitor: disk/rub", 1, "x", {})]) == 0
    )  # no time yet: later


def test_twin_reset_keeps_the_timeline_monotonic(tmp_path):
    cfg = _cfg(sensors=("disk",))
    out = tmp_path / "reset.rrd"
    rec = _recording(out, cfg)
    lg = TwinLogger(rec, cfg)
    for blk in list(_blocks(5)) + list(_blocks(5)):  # the second run restarts at t = 0
        t, x, y, ax, ay, phi = blk
        lg.waveform("disk", t, x, y, ax, ay, shaft_angle=phi)
    lg.flush()
    rec.disconnect()
    s = rrd_summary(out)
    t = s[P.accel("disk")].times
    assert t.size == 10 * BLOCK and np.all(np.diff(t) > 0)
    assert s[P.alarms("twin")].rows == 1 and lg.counts["resets_seen"] == 1


def test_blueprint_with_and_without_geometry(tmp_path):
    for cfg in (VizConfig(), _cfg(), _cfg(sensors=("bearing_left",))):
        bp = default_blueprint(cfg)
        rec = rr.RecordingStream(P.APP_ID, recording_id="bp")
        rec.save(str(tmp_path / "bp.rrd"), default_blueprint=bp)
        rec.disconnect()


def test_config_from_params_matches_the_twin():
    from rotor_twin.physics.params import load_preset
    from rotor_twin.physics.rotor import Rotor

    p = load_preset("rub")
    cfg = VizConfig.from_params(p)
    assert cfg.clearance_m == p["rub.clearance_m"]
    assert cfg.stator_center_m == pytest.approx(tuple(Rotor(p).stator_center))
    assert cfg.fault_orders["bpfo"] == pytest.approx(3.085, abs=1e-3)
    assert not VizConfig.from_params(load_preset("healthy")).has_stator


def test_view_run_file_offline(cli, tmp_path):
    from rotor_twin.physics.params import load_preset
    from rotor_twin.physics.rotor import Rotor

    run = Rotor(load_preset("rub")).simulate(0.6, settle_s=0.2)
    npz = run.save(tmp_path / "rub.npz")
    out = tmp_path / "rub.rrd"
    r = cli("view", npz, "--save", out, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "open it with: rerun" in r.stdout
    s = rrd_summary(out)
    n = len(run["t"])
    assert s[P.accel("disk")].rows == n
    assert s[P.contact("disk")].rows > 0 and s[P.stator("disk")].static_rows > 0
    assert s[P.poincare_points("bearing_right")].rows > 0


@pytest.mark.parametrize(
    "args, needle",
    [
        (("view",), "choose an output"),
        (("view", "--spawn", "--serve"), "choose one viewer"),
        (("view", "no/such/bag", "--save", "x.rrd"), "no such file"),
        (("view", "--save", "out.txt"), "must end in .rrd"),
    ],
)
def test_view_errors_are_one_line(cli, tmp_path, args, needle):
    r = cli(*args, cwd=tmp_path, timeout=120)
    assert r.returncode == 2
    assert needle in r.stderr and r.stderr.count("\n") == 1


def test_spawn_without_display_is_refused(cli, cli_env, tmp_path):
    cli_env.pop("DISPLAY", None)
    cli_env.pop("WAYLAND_DISPLAY", None)
    run = _tiny_npz(tmp_path)
    r = cli("view", run, "--spawn", "--grpc-port", "0", timeout=300)
    assert r.returncode == 2 and "no display" in r.stderr


def _tiny_npz(tmp_path):
    """A tiny, valid run file (no physics needed for the refusal path)."""
    t = np.arange(256) / FS
    d = {
        "t": t,
        "shaft_angle": 2 * np.pi * F_R * t,
        "speed_hz": np.full(t.size, F_R),
        "fs": np.float64(FS),
    }
    for s in ("disk", "bearing_left", "bearing_right"):
        for c in ("x", "y", "ax", "ay"):
            d[f"{s}_{c}"] = np.zeros(t.size)
    path = tmp_path / "tiny.npz"
    np.savez(path, **d)
    return path


def test_serve_binds_localhost_only():
    import psutil as psutil  # a dependency: missing means a broken install
    from rotor_twin.viz.sinks import Sinks

    sinks = Sinks.open(serve=True, grpc_port=0, web_port=0)
    try:
        pid = sinks.server.pid
        conns = [
            c
            for c in psutil.Process(pid).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN
        ]
        assert conns, "the rerun server listens on nothing"
        assert {c.laddr.ip for c in conns} == {"127.0.0.1"}
        assert sinks.url.startswith("http://127.0.0.1:") and "proxy" in sinks.url
    finally:
        sinks.close()
    assert sinks.server is None and not psutil.pid_exists(pid)
