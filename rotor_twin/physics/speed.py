"""Shaft speed as a time-varying input: a piecewise-linear profile of knots on the sample grid.

The shaft angle is the exact integral of the speed (phi' = Omega), so a speed change never
makes the phase jump. Knot times are rounded to output samples. Between knots the speed is
linear (constant, run-up from rest, coast-down); a knot may repeat a sample index to make a
step change (requested while running), and after the last knot the speed stays constant.
The unbalance force uses Omega and Omega' of the current segment; across a step change
Omega' would be an impulse, which the model does not apply (a real drive cannot step its
speed: use a short ramp for a physical change).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from rotor_twin.errors import ParameterError


@dataclass
class SpeedProfile:
    fs_hz: float
    knots: list[tuple[int, float, float]] = field(
        default_factory=list
    )  # (sample, Hz, shaft angle rad)

    @classmethod
    def from_params(cls, p: Mapping[str, Any]) -> SpeedProfile:
        fs = p["sim.fs_hz"]
        prof = cls(fs, [(0, p["speed_hz"], 0.0)])
        if p["speed.ramp_duration_s"] > 0:
            k0 = round(p["speed.ramp_start_s"] * fs)
            k1 = max(round((p["speed.ramp_start_s"] + p["speed.ramp_duration_s"]) * fs), k0 + 1)
            if k0 > 0:
                prof._append(k0, p["speed_hz"])
            prof._append(k1, p["speed.ramp_to_hz"])
        return prof

    def _append(self, k: int, hz: float) -> None:
        k_a, f_a, phi_a = self.knots[-1]
        phi = phi_a + 2 * math.pi * 0.5 * (f_a + hz) * (k - k_a) / self.fs_hz if k > k_a else phi_a
        self.knots.append((k, hz, phi))

    def _index(self, k: int) -> int:
        idx = 0
        for j, kn in enumerate(self.knots):
            if kn[0] <= k:
                idx = j
        return idx

    def segment(self, k: int) -> tuple[int, int | None, float, float, float]:
        """(start sample, end sample or None, Omega at start (rad/s), Omega' (rad/s^2),
        shaft angle at start (rad)) of the segment that applies from sample k on."""
        idx = self._index(k)
        k_a, f_a, phi_a = self.knots[idx]
        if idx + 1 < len(self.knots):
            k_b, f_b, _ = self.knots[idx + 1]
            alpha = 2 * math.pi * (f_b - f_a) / ((k_b - k_a) / self.fs_hz)
            return k_a, k_b, 2 * math.pi * f_a, alpha, phi_a
        return k_a, None, 2 * math.pi * f_a, 0.0, phi_a

    def hz_at(self, k: int) -> float:
        k_a, _, om_a, alpha, _ = self.segment(k)
        return (om_a + alpha * (k - k_a) / self.fs_hz) / (2 * math.pi)

    def angle_at(self, k: int) -> float:
        k_a, _, om_a, alpha, phi_a = self.segment(k)
        tau = (k - k_a) / self.fs_hz
        return phi_a + om_a * tau + 0.5 * alpha * tau * tau

    def change(self, k_now: int, target_hz: float, ramp_s: float = 0.0) -> None:
        """From sample k_now, go to ``target_hz`` as a step (ramp_s = 0) or a linear ramp."""
        if not (
            isinstance(target_hz, (int, float))
            and math.isfinite(target_hz)
            and 0.0 <= target_hz <= 1000.0
        ):
            raise ParameterError("speed_hz", target_hz, "allowed: a finite number in [0, 1000] Hz")
        if not (isinstance(ramp_s, (int, float)) and math.isfinite(ramp_s) and ramp_s >= 0.0):
            raise ParameterError("speed.ramp_duration_s", ramp_s, "allowed: a finite number >= 0 s")
        now_hz, now_phi = self.hz_at(k_now), self.angle_at(k_now)
        self.knots = [kn for kn in self.knots if kn[0] < k_now]
        if ramp_s > 0:
            self.knots.append((k_now, now_hz, now_phi))
            self._append(k_now + max(1, round(ramp_s * self.fs_hz)), target_hz)
        else:
            self.knots.append((k_now, target_hz, now_phi))
