"""The twin's real-time engine without ROS or numba: a fake clock and a fake stepper, so the
schedule, overruns, pending changes, resets and runaways are checked in milliseconds."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from rotor_twin.errors import ParameterError, RunawayError
from rotor_twin.physics.params import load_preset
from rotor_twin.twin.engine import TwinEngine


class Clock:
    def __init__(self) -> None:
        self.now = 100.0
        self.waits: list[float] = []

    def __call__(self) -> float:
        return self.now

    def wait(self, event: threading.Event, seconds: float) -> bool:
        self.waits.append(seconds)
        self.now += seconds
        return event.is_set()


class FakeStepper:
    """Advances ``k``; each advance costs ``cost_s`` of fake time; can run away."""

    substeps = 2
    substeps_free = 2
    rub_engaged_at = None
    rub_pending = False

    def __init__(self, params, clock: Clock, cost_s: float = 0.001):
        self.params, self.clock, self.cost_s = params, clock, cost_s
        self.k = 0
        self.updates: list[tuple[int, dict]] = []
        self.fail_at: int | None = None

    @property
    def t(self) -> float:
        return self.k / self.params["sim.fs_hz"]

    def advance(self, n: int) -> dict:
        self.clock.now += self.cost_s
        fs = self.params["sim.fs_hz"]
        m = n
        if self.fail_at is not None and self.k + n > self.fail_at:
            m = self.fail_at - self.k
        k = np.arange(self.k, self.k + m)
        data = {"t": k / fs, "speed_hz": np.full(m, self.params["speed_hz"])}
        self.k += m
        if m < n:
            err = RunawayError("runaway: |x| > bound", t=self.t)
            err.block = data
            raise err
        return data

    def update(self, changes: dict) -> None:
        self.updates.append((self.k, dict(changes)))
        self.params = self.params.with_updates(changes)

    def step_stats(self) -> dict:
        return {"contact_step_fraction": 0.0}


class FakeRotor:
    def __init__(self, params, clock: Clock, built: list):
        self.params, self.clock = params, clock
        built.append(self)
        self.steppers: list[FakeStepper] = []

    def stepper(self) -> FakeStepper:
        st = FakeStepper(self.params, self.clock)
        self.steppers.append(st)
        return st

    def substeps_for(self, params) -> int:
        if params["speed_hz"] > 900:
            raise ParameterError(
                "speed_hz", params["speed_hz"], "allowed: a step the model can take"
            )
        return 2


@pytest.fixture
def eng():
    clock = Clock()
    built: list = []
    logs: list = []
    params = load_preset("healthy").with_updates({"sim.fs_hz": 1000.0})
    e = TwinEngine(
        params,
        {"block_s": 0.05, "imu_rate_hz": 10.0, "joint_rate_hz": 50.0},
        "/t",
        build=lambda p, _r: FakeRotor(p, clock, built),
        clock=clock,
        wait=clock.wait,
        stamp_ns=lambda: 7_000_000_000,
        log=lambda level, msg: logs.append((level, msg)),
    )
    e.clock, e.built, e.logs = clock, built, logs
    return e


def test_blocks_are_contiguous_and_due_on_an_absolute_schedule(eng):
    blocks = [eng.step() for _ in range(5)]
    assert [b.k0 for b in blocks] == [0, 50, 100, 150, 200]
    assert all(b.n == 50 for b in blocks)
    t0 = blocks[0].due - 0.05
    assert np.allclose([b.due - t0 for b in blocks], [0.05, 0.1, 0.15, 0.2, 0.25])
    assert [b.stamp_ns for b in blocks] == [7_000_000_000 + 50_000_000 * i for i in range(5)]
    assert blocks[0].reset and not any(b.reset for b in blocks[1:])
    assert eng.state == "running" and eng.stats["overruns"] == 0


def test_run_waits_for_each_deadline_and_counts_overruns(eng):
    got = []

    def emit(b):
        got.append((b.k0, eng.clock.now))
        if len(got) == 3:
            eng.stepper.cost_s = 0.2  # a block slower than real time: late, caught up
        if len(got) == 6:
            eng.stop()

    eng.run(emit, lambda: None)
    ks = [k for k, _ in got]
    assert ks == [0, 50, 100, 150, 200, 250]
    assert eng.stats["overruns"] >= 2 and eng.stats["max_lateness_s"] > 0.1
    # on time, every block was handed over exactly at its deadline
    assert abs(got[1][1] - got[0][1] - 0.05) < 1e-9


def test_changes_apply_between_blocks_and_refusals_change_nothing(eng):
    eng.step()
    mc, nc = eng.submit({"speed_hz": 40.0, "block_s": 0.1})
    assert mc == {"speed_hz": 40.0} and nc == {"block_s": 0.1}
    assert eng.stepper.updates == []  # pending until the next block
    b = eng.step()
    assert eng.stepper.updates == [(50, {"speed_hz": 40.0})]
    assert b.k0 == 50 and b.n == 100 and eng.block_s == 0.1
    for bad in ({"sim.fs_hz": 2000.0}, {"speed_hz": -1.0}, {"rub.enabled": 1}, {"speed_hz": 950.0}):
        with pytest.raises(ParameterError):
            eng.submit(bad)
    assert "speed_hz = 950.0" in eng.last_refusal
    eng.step()
    assert len(eng.stepper.updates) == 1 and eng.model["speed_hz"] == 40.0


def test_runaway_hands_over_the_valid_part_then_waits_for_a_reset(eng):
    eng.step()
    eng.stepper.fail_at = 70
    b = eng.step()
    assert b.k0 == 50 and b.n == 20 and eng.state == "runaway"
    assert eng.step() is None
    ok_box = {}
    t = threading.Thread(target=lambda: ok_box.update(r=eng.reset(2.0)))
    t.start()
    while not eng._reset_req.is_set():
        pass
    b = eng.step()  # the stepping thread rebuilds the model, back at t = 0
    t.join()
    assert ok_box["r"][0] and "t = 0" in ok_box["r"][1]
    assert b.k0 == 0 and b.reset and eng.state == "running" and eng.stats["resets"] == 1
    assert len(eng.built) == 2


def test_run_reports_a_runaway_once(eng):
    calls = []
    eng.stepper.fail_at = 120

    def on_runaway():
        calls.append(eng.runaway_cause)
        eng.stop()

    eng.run(lambda _b: None, on_runaway)
    assert calls == ["runaway: |x| > bound"]


def test_diagnostic_values(eng):
    eng.step()
    eng.clock.now += 1.0
    v = eng.diagnostics_values()
    assert v["state"] == "running" and v["faults"] == "none" and v["block_s"] == "0.05"
    assert float(v["real_time_factor"]) == pytest.approx(0.05 / 1.001, rel=1e-3)
    assert v["sim_time_s"] == "0.0500"


def _run_with_one_slow_block(eng, slow_s: float) -> list[int]:
    """run() until 8 blocks went out; the 4th block computed costs ``slow_s`` (a stepping
    thread without CPU for that long); returns the k0 of the blocks handed over."""
    got: list[int] = []
    calls = {"n": 0}
    advance = eng.stepper.advance

    def slow_advance(n):
        calls["n"] += 1
        eng.stepper.cost_s = slow_s if calls["n"] == 4 else 0.001
        return advance(n)

    eng.stepper.advance = slow_advance

    def emit(b):
        got.append(b.k0)
        if len(got) == 8:
            eng.stop()

    eng.run(emit, lambda: None)
    return got


@pytest.mark.parametrize("lookahead, overruns", [(1, 0), (0, 1)])
def test_a_block_computed_ahead_absorbs_a_stall_of_most_of_two_periods(lookahead, overruns):
    """With one block of lookahead (the default) a block is computed two periods before its
    deadline: an 80 ms stall of the stepping thread (blocks of 50 ms) is no overrun; without
    it, it is one. Either way every block goes out, contiguous."""
    clock = Clock()
    params = load_preset("healthy").with_updates({"sim.fs_hz": 1000.0})
    eng = TwinEngine(
        params,
        {"block_s": 0.05, "imu_rate_hz": 10.0, "joint_rate_hz": 50.0},
        "/t",
        build=lambda p, _r: FakeRotor(p, clock, []),
        clock=clock,
        wait=clock.wait,
        lookahead=lookahead,
    )
    got = _run_with_one_slow_block(eng, 0.08)
    assert got == [50 * i for i in range(8)]
    assert eng.stats["overruns"] == overruns


def test_run_resets_after_a_runaway_and_drops_nothing_already_due(eng):
    """A runaway's valid part goes out, then run() waits; a reset from another thread starts
    the stream again at k0 = 0 (the computed-ahead block of the old stream is not handed
    over: it was not due yet)."""
    got: list[tuple[int, int]] = []
    eng.stepper.fail_at = 120

    def on_runaway():
        threading.Thread(target=lambda: eng.reset(5.0), daemon=True).start()

    def emit(b):
        got.append((b.k0, b.n))
        if len(got) == 6:
            eng.stop()

    eng.run(emit, on_runaway)
    assert got[:3] == [(0, 50), (50, 50), (100, 20)]  # the valid part of the third block
    assert got[3:] == [(0, 50), (50, 50), (100, 50)]  # after the reset: t = 0 again
    assert eng.stats["resets"] == 1
