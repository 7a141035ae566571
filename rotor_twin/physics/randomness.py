"""Counter-based random numbers for ball slip and sensor noise.

Each value is a pure function of (seed, stream, index): a SplitMix64 hash feeds a
Box-Muller transform. Results therefore do not depend on how a run is cut into blocks,
which keeps block-wise stepping bit-identical to a single long call, and runs are
reproducible for the same seed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, uint64

from rotor_twin.physics._jit import JIT

_GOLDEN = uint64(0x9E3779B97F4A7C15)
_M1 = uint64(0xBF58476D1CE4E5B9)
_M2 = uint64(0x94D049BB133111EB)


@njit(**JIT)
def _mix(z: np.uint64) -> np.uint64:
    z = (z ^ (z >> uint64(30))) * _M1
    z = (z ^ (z >> uint64(27))) * _M2
    return z ^ (z >> uint64(31))


@njit(**JIT)
def std_normal(seed: int, stream: int, index: int) -> float:
    """One N(0, 1) draw for (seed, stream, index); all three are non-negative integers."""
    h = _mix(uint64(seed) * _GOLDEN + uint64(stream) * _M1 + uint64(index) * _M2 + _GOLDEN)
    h2 = _mix(h + _GOLDEN)
    u1 = (float(h >> uint64(11)) + 1.0) * (1.0 / 9007199254740992.0)  # (0, 1]
    u2 = float(h2 >> uint64(11)) * (1.0 / 9007199254740992.0)  # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@njit(**JIT)
def normal_block(seed: int, stream: int, first_index: int, n: int, out: np.ndarray) -> None:
    """Fill ``out[:n]`` with draws for indices first_index .. first_index + n - 1."""
    for j in range(n):
        out[j] = std_normal(seed, stream, first_index + j)


def sensor_noise(seed: int, stream: int, first_index: int, n: int, rms: float) -> np.ndarray:
    """Additive white noise of RMS ``rms`` for samples first_index .. first_index+n-1."""
    out = np.empty(n)
    normal_block(seed, stream, first_index, n, out)
    return out * rms
