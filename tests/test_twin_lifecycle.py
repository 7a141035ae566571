"""The twin's start/stop logic without ROS (rotor_twin.twin.lifecycle), and the size limits
of issue 15 for the modules split along it."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from rotor_twin.twin import lifecycle as L

ROOT = Path(__file__).resolve().parents[1]


def test_await_returns_at_once_when_every_known_subscription_is_matched() -> None:
    t0 = time.monotonic()
    got = L.await_subscribers(lambda: [1, 1, 1], lambda: [1, 1, 1], 0, timeout_s=5.0)
    assert got == [1, 1, 1]
    assert time.monotonic() - t0 < 1.0


def test_await_waits_for_known_but_unmatched_subscriptions() -> None:
    calls = {"n": 0}

    def matched() -> list[int]:
        calls["n"] += 1
        return [1, 1, 1] if calls["n"] >= 4 else [0, 1, 1]

    got = L.await_subscribers(matched, lambda: [1, 1, 1], 0, timeout_s=5.0, poll_s=0.001)
    assert got == [1, 1, 1]
    assert calls["n"] == 4


def test_await_expected_subscribers_warns_after_the_timeout() -> None:
    warned: list[str] = []
    got = L.await_subscribers(
        lambda: [1, 2, 2], lambda: [1, 2, 2], 2, timeout_s=0.05, warn=warned.append, poll_s=0.01
    )
    assert got == [1, 2, 2]
    assert len(warned) == 1
    assert "1 of the 2 expected subscriptions" in warned[0]


def test_await_nothing_known_nothing_expected_does_not_wait() -> None:
    t0 = time.monotonic()
    assert L.await_subscribers(lambda: [0, 0], lambda: [0, 0], 0) == [0, 0]
    assert time.monotonic() - t0 < 1.0


def test_default_timeouts() -> None:
    assert L.START_EXPECTED_S > L.START_MATCH_S > 0
    assert L.FINAL_ACK_S > L.FINAL_STATUS_ACK_S > 0


def test_output_counters_follow_faults() -> None:
    out = L.with_output_counters(
        {"state": "running", "faults": "none", "blocks": "3"},
        2,
        {
            "disk": 10,
            "bearing_left": 11,
        },
    )
    assert list(out) == [
        "state",
        "faults",
        "publish_queue",
        "blocks",
        "samples_disk",
        "samples_bearing_left",
    ]
    assert out["publish_queue"] == "2" and out["samples_bearing_left"] == "11"


def test_warm_up_block_is_one_block_of_a_fresh_stepper() -> None:
    from rotor_twin import Rotor, load_preset

    rotor = Rotor(load_preset("healthy"))
    b = L.warm_up_block(rotor, 0.01)
    fs = rotor.params["sim.fs_hz"]
    assert b.k0 == 0 and b.reset and b.fs == fs
    assert b.n == round(0.01 * fs)
    assert b.data["t"][0] == 0.0


@pytest.mark.parametrize(
    ("path", "limit"),
    [
        ("rotor_twin/ros/twin_node.py", 300),
        ("rotor_twin/physics/rotor.py", 600),
        ("rotor_twin/physics/stepper.py", 600),
    ],
)
def test_split_modules_stay_under_their_size_limit(path: str, limit: int) -> None:
    n = len((ROOT / path).read_text().splitlines())
    assert n < limit, f"{path}: {n} lines, issue 15 asks for fewer than {limit}"
