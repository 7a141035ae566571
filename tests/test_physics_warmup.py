"""rotor_twin.physics.warmup: everything compiled before the first block (issue 13).

With an empty numba cache, warmup() announces the compile once and compiles; afterwards a
stepper that switches rub, inner and outer defects and a speed ramp on live, and an offline
simulate(), trigger no compilation at all (numba's own compile events, not a timing), and
every kernel function has exactly one specialisation. A second process with the same cache
loads it: no announcement, no compilation.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rotor_twin.physics import _warmup

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = r"""
import json
from numba.core import event
from numba.core.registry import CPUDispatcher
import rotor_twin.physics as ph
from rotor_twin.physics import bearing, defects, kernel, randomness, rub
from rotor_twin.physics.params import load_preset
from rotor_twin.physics.rotor import Rotor

msgs = []
with event.install_recorder("numba:compile") as rec0:
    ph.warmup(msgs.append)
with event.install_recorder("numba:compile") as rec:
    r = Rotor(load_preset("healthy"), rub_ready=True)
    st = r.stepper()
    st.advance(1000)
    for change in (
        {"rub.enabled": True},
        {"inner_defect.enabled": True},
        {"outer_defect.enabled": True},
        {"rub.enabled": False},
        {"inner_defect.enabled": False},
        {"speed.ramp_to_hz": 30.0, "speed.ramp_duration_s": 0.05},
        {"slip.fraction": 0.01, "rub.enabled": True},
    ):
        st.update(change)
        st.advance(777)
    Rotor(load_preset("rub_outer")).simulate(0.05, settle_s=0.01)
    Rotor(load_preset("rub_inner").with_updates({"noise.accel_rms_m_per_s2": 0.1})).simulate(
        0.02, settle_s=0.0
    )
sigs = {}
for mod in (kernel, bearing, defects, randomness, rub):
    for name, f in vars(mod).items():
        if isinstance(f, CPUDispatcher):
            sigs[f"{mod.__name__}.{name}"] = len(f.signatures)
print(json.dumps({
    "msgs": msgs,
    "warmup_compiles": len(rec0.buffer),
    "later_compiles": sorted({e.data["dispatcher"].py_func.__name__ for _, e in rec.buffer}),
    "signatures": sigs,
}))
"""


def _run(cache: Path) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=str(ROOT))
    r = subprocess.run(
        [sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=1200
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_cold_warmup_compiles_everything_once(tmp_path: Path) -> None:
    cache = tmp_path / "numba_cache"
    cold = _run(cache)
    assert len(cold["msgs"]) == 1, cold["msgs"]
    assert cold["msgs"][0].startswith("rotor-twin: compiling the simulator (first run only, about ")
    assert cold["warmup_compiles"] > 0  # it really compiled (the cache was empty)
    assert cold["later_compiles"] == [], "compiled after warmup(): " + str(cold["later_compiles"])
    many = {k: n for k, n in cold["signatures"].items() if n > 1}
    assert not many, f"functions compiled more than once (literal or layout variants): {many}"
    assert (cache / _warmup.STAMP_NAME).is_file()
    warm = _run(cache)
    assert warm["msgs"] == [] and warm["warmup_compiles"] == 0
    assert warm["later_compiles"] == []


def test_stamp_decides_the_announcement(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(_warmup, "cache_dir", lambda: tmp_path)
    assert _warmup.expected_compile_s() == _warmup.DEFAULT_COMPILE_S  # no stamp: will compile
    key = _warmup.cache_key()
    _warmup._write_stamp(tmp_path / _warmup.STAMP_NAME, key, 31.0)
    assert _warmup.expected_compile_s() is None  # current: loads only
    stale = {**key, "numba": "0.0"}
    _warmup._write_stamp(tmp_path / _warmup.STAMP_NAME, stale, 31.0)
    assert _warmup.expected_compile_s() == 31.0  # stale: the last measured figure
    (tmp_path / _warmup.STAMP_NAME).write_text("{not json")
    assert _warmup.expected_compile_s() == _warmup.DEFAULT_COMPILE_S
    assert _warmup._about(31.0) == "30" and _warmup._about(1.0) == "5"


def test_warmup_in_process_is_quiet_once_done() -> None:
    import rotor_twin.physics as ph

    ph.warmup()
    msgs: list[str] = []
    assert ph.warmup(msgs.append) == 0.0 and msgs == []
    assert json.loads((_warmup.cache_dir() / _warmup.STAMP_NAME).read_text())["key"] == (
        json.loads(json.dumps(_warmup.cache_key()))
    )
