"""Per-test wall and CPU time, for deciding what is ``slow`` on a busy machine.

Wall time on a loaded machine says little about a quiet one; CPU time (this process plus the
children it reaped) does. With ``ROTOR_TWIN_TEST_TIMES=FILE.json`` set, the session writes
``{nodeid: {"wall_s", "cpu_s", "children_cpu_s", "markers"}}`` (setup + call + teardown) and the
load averages at start and end to FILE.json. Registered as a plugin by tests/conftest.py.
"""

from __future__ import annotations

import json
import os
import resource
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ENV = "ROTOR_TWIN_TEST_TIMES"
_times: dict[str, dict[str, object]] = {}
_load_start = os.getloadavg()


def _cpu() -> tuple[float, float]:
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    del nextitem  # part of the hook's signature
    if not os.environ.get(ENV):
        return (yield)
    t0, (c0, k0) = time.monotonic(), _cpu()
    try:
        return (yield)
    finally:
        c1, k1 = _cpu()
        _times[item.nodeid] = {
            "wall_s": round(time.monotonic() - t0, 3),
            "cpu_s": round(c1 - c0, 3),
            "children_cpu_s": round(k1 - k0, 3),
            "markers": sorted({m.name for m in item.iter_markers()} & {"ros", "slow"}),
        }


def pytest_sessionfinish(session: pytest.Session) -> None:
    del session
    out = os.environ.get(ENV)
    if out and _times:
        Path(out).write_text(
            json.dumps(
                {"load_start": _load_start, "load_end": os.getloadavg(), "tests": _times},
                indent=1,
            )
        )
