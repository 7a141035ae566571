"""Fixed-capacity ring buffer for 1-D sample streams (no allocation on the hot path)."""

from __future__ import annotations

from typing import Any

import numpy as np

from rotor_twin.errors import ParameterError

__all__ = ["RingBuffer"]


class RingBuffer:
    """A circular buffer of the last ``capacity`` samples of a stream.

    Parameters
    ----------
    capacity : int
        Number of samples kept (>= 1).
    dtype : numpy dtype, optional
        Default float64.

    Notes
    -----
    ``extend`` copies at most ``capacity`` samples (the newest ones), so feeding a block
    longer than the buffer is fine. ``latest(n)`` returns a fresh contiguous array,
    oldest sample first. ``total`` counts every sample ever written.
    """

    __slots__ = ("_buf", "_pos", "_len", "total")

    def __init__(self, capacity: int, dtype: Any = np.float64) -> None:
        try:
            cap = int(capacity)
        except (TypeError, ValueError):
            raise ParameterError("capacity", capacity, "an integer >= 1") from None
        if cap < 1 or cap != capacity:
            raise ParameterError("capacity", capacity, "an integer >= 1")
        self._buf = np.zeros(cap, dtype=dtype)
        self._pos = 0  # index of the next write
        self._len = 0  # valid samples (<= capacity)
        self.total = 0

    @property
    def capacity(self) -> int:
        return self._buf.shape[0]

    def __len__(self) -> int:
        return self._len

    @property
    def full(self) -> bool:
        return self._len == self.capacity

    def clear(self) -> None:
        self._pos = 0
        self._len = 0
        self.total = 0

    def extend(self, x: np.ndarray) -> None:
        """Append samples (1-D array-like); the oldest fall out when full."""
        x = np.asarray(x, dtype=self._buf.dtype).reshape(-1)
        n = x.shape[0]
        if n == 0:
            return
        cap = self.capacity
        self.total += n
        if n >= cap:
            self._buf[:] = x[n - cap :]
            self._pos = 0
            self._len = cap
            return
        end = self._pos + n
        if end <= cap:
            self._buf[self._pos : end] = x
        else:
            k = cap - self._pos
            self._buf[self._pos :] = x[:k]
            self._buf[: n - k] = x[k:]
        self._pos = end % cap
        self._len = min(cap, self._len + n)

    def latest(self, n: int | None = None) -> np.ndarray:
        """The newest ``n`` samples (default: all valid ones), oldest first, as a copy."""
        if n is None:
            n = self._len
        n = int(n)
        if n < 0 or n > self._len:
            raise ParameterError("n", n, f"0 <= n <= {self._len} (samples held)")
        cap = self.capacity
        start = (self._pos - n) % cap
        if start + n <= cap:
            return self._buf[start : start + n].copy()
        return np.concatenate((self._buf[start:], self._buf[: (start + n) - cap]))
