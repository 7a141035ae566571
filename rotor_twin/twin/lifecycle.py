"""The twin's start and stop without ROS: the warm-up block, the wait for subscribers before
the first block, and the diagnostic values with the publisher's counters.

:class:`rotor_twin.ros.twin_node.TwinNode` wires these to rclpy (publishers' match counts,
the ROS graph, the logger); here they take plain callables, so they are tested without DDS.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from rotor_twin.twin.engine import Block

__all__ = [
    "START_MATCH_S",
    "START_EXPECTED_S",
    "FINAL_ACK_S",
    "FINAL_STATUS_ACK_S",
    "warm_up_block",
    "await_subscribers",
    "with_output_counters",
]

#: at start: longest wait for the subscriptions discovery knows of to be matched (s)
START_MATCH_S = 3.0
#: ... and for the ``start_subscribers`` it was told to expect (s)
START_EXPECTED_S = 30.0
#: at stop: longest wait for the acknowledgement of the last waveforms and final status (s)
FINAL_ACK_S = 1.0
#: ... of which the final status gets at least this much
FINAL_STATUS_ACK_S = 0.3


def warm_up_block(rotor: Any, block_s: float) -> Block:
    """One block of a fresh stepper of ``rotor`` (not the engine's): building its messages
    loads everything the first real block needs (numba entry points, message types)."""
    st = rotor.stepper()
    fs = float(st.params["sim.fs_hz"])
    data = st.advance(max(1, round(block_s * fs)))
    return Block(0, data, 0, fs, True, 0.0, float(st.params["gravity_m_per_s2"]))


def await_subscribers(
    matched: Callable[[], Sequence[int]],
    known: Callable[[], Sequence[int]],
    expected: int,
    timeout_s: float | None = None,
    warn: Callable[[str], None] | None = None,
    poll_s: float = 0.02,
) -> list[int]:
    """Wait until, on every topic, the matched subscriptions (``matched()``, one count per
    topic) reach those discovery knows of (``known()``) and at least ``expected``, at most
    ``timeout_s`` (default START_MATCH_S, or START_EXPECTED_S when ``expected``); returns the
    last matched counts.  Samples published before a reader is matched never reach it
    (volatile): a launcher that starts a recorder first says how many to expect, since
    discovery on a busy machine can take seconds to find them.  Not all expected matched in
    time: ``warn(reason)``, and the caller publishes anyway."""
    if timeout_s is None:
        timeout_s = START_EXPECTED_S if expected else START_MATCH_S
    end = time.monotonic() + timeout_s
    while True:
        got = list(matched())
        need = [max(expected, k) for k in known()]
        if all(m >= k for m, k in zip(got, need, strict=True)):
            return got
        if time.monotonic() >= end:
            if expected and warn is not None:
                warn(
                    f"start: {min(got)} of the {expected} expected subscriptions matched "
                    f"after {timeout_s:g} s; publishing anyway"
                )
            return got
        time.sleep(poll_s)


def with_output_counters(
    values: Mapping[str, str],
    queued: int,
    samples: Mapping[str, int],
    paced: Mapping[str, int] | None = None,
) -> dict[str, str]:
    """The engine's diagnostic ``values`` with the publisher's: ``publish_queue`` right after
    ``faults``, then ``samples_<sensor>`` (published samples per sensor), then ``paced``
    (``{"imu_messages": n, "joint_state_messages": n}``)."""
    out: dict[str, str] = {}
    for k, v in values.items():
        out[k] = v
        if k == "faults":
            out["publish_queue"] = str(queued)
    out.update({f"samples_{s}": str(n) for s, n in samples.items()})
    out.update({k: str(n) for k, n in (paced or {}).items()})
    return out
