"""The simulator: parameters (:mod:`.params`), the rotor model (:mod:`.rotor`), its compiled
kernel (:mod:`.kernel`) and :func:`warmup`, which compiles or loads that kernel up front.

Importing this package is cheap: nothing here imports numba or scipy.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["warmup"]


def warmup(progress: Callable[[str], None] | None = None) -> float:
    """Compile (or load from numba's cache) every kernel a twin may need; seconds taken.

    ``progress`` is called once, before compiling, only when the cache is empty or stale:
    ``"rotor-twin: compiling the simulator (first run only, about N s)…"``. Call it before
    the first block (see :mod:`rotor_twin.physics._warmup`).
    """
    from rotor_twin.physics._warmup import warmup as _warmup

    return _warmup(progress)
