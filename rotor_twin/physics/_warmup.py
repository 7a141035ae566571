"""Compile (or load from numba's cache) every kernel the simulator may need, before it runs.

The kernel is one compiled function per entry point, with runtime flags for rub, defects,
cage slip, speed ramps and the linearised bearings, called with the same argument types
throughout (see the note on literals in :mod:`.kernel`). One pass through a rotor with every
feature switched on therefore compiles, or loads, all of it: after :func:`warmup`, switching
a fault on while running compiles nothing.

Whether the cache is usable is known only to numba, after the fact. To say *before* that a
compile is coming (and roughly how long it takes), a stamp file beside numba's cache records
the last successful warm-up: numba, Python and CPU, the size and modification time of every
physics source file (what numba's own cache index checks), and the measured compile time.
No stamp, or a different one, means numba will compile.
"""

from __future__ import annotations

import json
import logging
import math
import os
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: cold compile of the whole kernel measured on the project's 2-core machine class (s):
#: the figure shown before the first compile on a machine without a stamp
DEFAULT_COMPILE_S = 20.0
STAMP_NAME = "rotor_twin_warmup.json"
_SOURCES = (
    "_jit.py",
    "kernel.py",
    "bearing.py",
    "defects.py",
    "rub.py",
    "randomness.py",
)
_done = False


def cache_dir() -> Path:
    """Where numba caches the physics kernels (NUMBA_CACHE_DIR, else beside the sources).

    Read from numba's config when numba is imported already, else from the environment as
    numba reads it: `up` asks before starting its children and need not import numba (0.8 s)
    for that."""
    if "numba" in sys.modules:
        from numba.core import config

        configured = getattr(config, "CACHE_DIR", "")
    else:
        configured = os.environ.get("NUMBA_CACHE_DIR", "")
    if configured:
        return Path(configured)
    return Path(__file__).resolve().parent / "__pycache__"


def _numba_version() -> str:
    if "numba" in sys.modules:
        return str(sys.modules["numba"].__version__)
    from importlib.metadata import version

    return version("numba")


def cache_key() -> dict[str, Any]:
    """What the compiled cache depends on (numba recompiles when any of it changes)."""
    here = Path(__file__).resolve().parent
    files = {}
    for name in _SOURCES:
        st = (here / name).stat()
        files[name] = [st.st_size, st.st_mtime]
    return {
        "numba": _numba_version(),
        "python": sys.version.split()[0],
        "machine": platform.machine(),
        "sources": str(here),
        "files": files,
    }


def _read_stamp(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return {}
    except (OSError, ValueError) as err:
        log.info("ignoring the warm-up stamp %s: %s", path, err)
        return {}
    return data if isinstance(data, dict) else {}


def _write_stamp(path: Path, key: dict[str, Any], compile_s: float) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(json.dumps({"key": key, "compile_s": round(compile_s, 1)}, indent=1))
        tmp.replace(path)
    except OSError as err:  # a read-only cache: the next run just announces the compile again
        log.info("cannot write the warm-up stamp %s: %s", path, err)


def expected_compile_s() -> float | None:
    """Seconds the next warm-up will spend compiling (the last measured cold compile, or
    DEFAULT_COMPILE_S), or None if the cache is current and it will only load."""
    stamp = _read_stamp(cache_dir() / STAMP_NAME)
    if stamp.get("key") == cache_key():
        return None
    figure = stamp.get("compile_s")
    if isinstance(figure, (int, float)) and math.isfinite(figure) and figure > 0:
        return float(figure)
    return DEFAULT_COMPILE_S


def _about(seconds: float) -> str:
    return f"{max(5, 5 * round(seconds / 5)):d}"


def _exercise() -> None:
    """Run every compiled entry point once with the argument types the simulator uses."""
    from rotor_twin.physics.params import Params
    from rotor_twin.physics.rotor import Rotor

    base = {
        "slip.fraction": 0.01,
        "noise.accel_rms_m_per_s2": 0.01,
        "noise.disp_rms_m": 1e-9,
        "sim.settle_s": 0.0,
    }
    # the linearised bearings (their Jacobian, P[I_LIN]) and the Hertz model with every fault
    Rotor(Params({**base, "bearing.model": "linear"})).stepper().advance(4)
    rotor = Rotor(Params(base), rub_ready=True)
    st = rotor.stepper()
    st.advance(4)
    for change in (
        {"rub.enabled": True},
        {"inner_defect.enabled": True},
        {"outer_defect.enabled": True},
        {"speed.ramp_to_hz": 50.0, "speed.ramp_duration_s": 0.01},
    ):
        st.update(change)
        st.advance(40)  # more than RUB_ENGAGE_CHECK: a pending rub engages within it
    st.step_stats()
    st.reset()
    rotor.simulate(8 / rotor.params["sim.fs_hz"], settle_s=4 / rotor.params["sim.fs_hz"])


def warmup(progress: Callable[[str], None] | None = None) -> float:
    """Compile or load every simulator kernel now; returns the seconds it took.

    Only when numba has to compile (empty or stale cache) ``progress`` is called, once,
    before it starts, with ``"rotor-twin: compiling the simulator (first run only, about N
    s)…"`` (N: the last measured cold compile on this machine, else DEFAULT_COMPILE_S). Cheap
    after the first call in a process. Entry points call it before the first block, so that a
    fault injected live never waits for the compiler.
    """
    global _done
    t0 = time.perf_counter()
    if _done:
        return 0.0
    expected = expected_compile_s()
    if expected is not None and progress is not None:
        progress(
            f"rotor-twin: compiling the simulator (first run only, about {_about(expected)} s)…"
        )
    from numba.core import event

    with event.install_recorder("numba:compile") as rec:
        _exercise()
    elapsed = time.perf_counter() - t0
    compiled = len(rec.buffer) > 0
    if compiled or expected is not None:
        _write_stamp(cache_dir() / STAMP_NAME, cache_key(), elapsed if compiled else expected or 0)
    _done = True
    return elapsed
