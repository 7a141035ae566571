"""Block-wise time integration of a configured rotor: :class:`Stepper` (state, live
parameter changes, rub engagement, the kernel call, channels of the raw output).

A :class:`rotor_twin.physics.rotor.Rotor` holds what is fixed for a run (derived constants,
equilibria, the time step); its ``stepper()`` returns a Stepper at the static equilibrium.
``stepper.advance(n)`` returns the next ``n`` samples; parameter changes
(``stepper.update({...})``) take effect at the next call.  Import it from either module.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from rotor_twin.errors import ParameterError, RunawayError
from rotor_twin.physics import kernel as K
from rotor_twin.physics.bearing import BearingGeometry
from rotor_twin.physics.defects import extra_clearance, half_angle
from rotor_twin.physics.params import SPECS, Params
from rotor_twin.physics.randomness import sensor_noise
from rotor_twin.physics.speed import SpeedProfile

if TYPE_CHECKING:
    from rotor_twin.physics.rotor import Rotor

__all__ = ["Stepper", "fill_live", "RUB_ENGAGE_FRACTION", "RUB_ENGAGE_CHECK"]

#: the stepper's work arrays share one block of memory aligned to this many bytes (a page)
ARENA_ALIGN = 4096
_SLOT_ALIGN = 64  # each array starts on a cache line

#: Rub switched on while running engages at the first check (every RUB_ENGAGE_CHECK samples,
#: on the absolute sample grid) at which the disk is inside this fraction of the clearance,
#: or after one revolution at the latest: a stator that appears around a disk already beyond
#: the clearance would hit it with an impulse no real rub produces (the default healthy orbit,
#: 15 um, is larger than the 9.5 um clearance), and friction then makes such runs run away.
RUB_ENGAGE_FRACTION = 0.9
RUB_ENGAGE_CHECK = 16
_BODY_INDEX = {"bearing_left": 0, "disk": 1, "bearing_right": 2}


def fill_live(P: np.ndarray, p: Params, g: BearingGeometry) -> None:
    """Write the parameters that may change while running into the kernel vector P."""
    P[K.I_CR] = p["disk.damping_n_s_per_m"]
    P[K.I_CB] = p["bearing.damping_n_s_per_m"]
    P[K.I_E] = p["unbalance.eccentricity_m"]
    P[K.I_UPH] = p["unbalance.phase_rad"]
    P[K.I_RUB] = 1.0 if p["rub.enabled"] else 0.0
    P[K.I_KC] = p["rub.stiffness_n_per_m"]
    P[K.I_DELTA] = p["rub.clearance_m"]
    P[K.I_FRIC] = p["rub.friction"]
    r_ball = g.ball_diameter_m / 2
    for d, (part, race_d) in enumerate(
        (
            ("inner_defect", p["bearing.inner_race_diameter_m"]),
            ("outer_defect", p["bearing.outer_race_diameter_m"]),
        )
    ):
        base = K.I_IN_ON if d == 0 else K.I_OUT_ON
        P[base] = 1.0 if p[f"{part}.enabled"] else 0.0
        P[base + 1] = 0.0 if p[f"{part}.bearing"] == "left" else 1.0
        P[base + 2] = half_angle(p[f"{part}.width_m"], race_d / 2)
        P[base + 3] = extra_clearance(p[f"{part}.width_m"], p[f"{part}.depth_m"], r_ball)
        P[base + 4] = p[f"{part}.angle_rad"]
    P[K.I_SLIP_SIG] = p["slip.fraction"] * 2 * math.pi / g.n_balls  # per ball spacing
    P[K.I_SLIP_SEED] = p["slip.seed"]
    scale = max(
        p["bearing.clearance_m"],
        p["rub.clearance_m"] if p["rub.enabled"] else 0.0,
        p["unbalance.eccentricity_m"],
    )
    P[K.I_BOUND] = p["sim.runaway_clearances"] * scale


def _in_arena(*arrays: np.ndarray) -> tuple[np.ndarray, ...]:
    """Copies of ``arrays`` (C-contiguous, same dtypes and shapes) packed into one
    page-aligned block, each on a cache line: the kernel's speed then does not depend on
    where the heap happens to put its work arrays (it did, by up to 20 %, with whatever the
    process had imported before)."""
    offsets, size = [], 0
    for a in arrays:
        size += -size % _SLOT_ALIGN
        offsets.append(size)
        size += a.nbytes
    raw = np.empty(size + ARENA_ALIGN, dtype=np.uint8)
    base = -raw.ctypes.data % ARENA_ALIGN
    out = []
    for a, off in zip(arrays, offsets, strict=True):
        start = base + off
        view = raw[start : start + a.nbytes].view(a.dtype).reshape(a.shape)
        view[...] = a
        out.append(view)
    return tuple(out)


class Stepper:
    """Stateful integration of a :class:`Rotor`, block by block.

    ``advance(n)`` returns a dict of arrays for samples k .. k+n-1 (keys as in the run file:
    ``t``, ``shaft_angle``, ``speed_hz``, ``<body>_x`` ... ``<body>_ay``, ``disk_contact``).
    Advancing 10 s in one call or in many blocks gives bit-identical samples.
    """

    def __init__(self, rotor: Rotor):
        self.rotor = rotor
        self.params = rotor.params
        n = rotor.n_balls
        S, W, B, E = K.scratch_arrays(n)
        self._P, self._S, self._W, self._B, self._E, self.y, self.modes = _in_arena(
            rotor._P, S, W, B, E, np.zeros(K.N_STATE), np.zeros(2 * n + 1, dtype=np.int8)
        )
        self.reset()

    # -- state
    def reset(self) -> None:
        """Back to the static equilibrium at t = 0 (keeps the current parameters)."""
        self.k = 0
        self.y[:] = 0.0
        self.y[:6] = self.rotor.equilibrium
        self.speed = SpeedProfile.from_params(self.params)
        self.modes[:] = 0
        K.slip_reset(self._P, self._W)
        K.init_modes(self.y, self._P, self.modes, self._W)
        K.clear_step_stats(self._S)
        self.failed: RunawayError | None = None
        self._rub_wait = 0
        self.rub_pending = (
            False  # rub requested live, waiting for the disk to be inside the clearance
        )
        self.rub_engaged_at: float | None = None  # sim time of the last live engagement

    @property
    def substeps(self) -> int:
        """RK4 steps per sample now (the automatic step follows live changes, see
        Rotor.substeps_for)."""
        return int(self._P[K.I_NSUB])

    @property
    def substeps_free(self) -> int:
        """RK4 steps per sample now for samples that start clear of the stator (see
        kernel.advance)."""
        return int(self._P[K.I_NSUBF])

    def step_stats(self) -> dict:
        """Counters of the contact-refined step since the last reset: ``samples``,
        ``contact_step_samples`` (samples in which the disk touched or could reach the stator,
        run at the contact step ``substeps``; 0 with rub off), ``coarse_contact_onsets`` (contacts
        that began inside a sample at the free-flight step: the reach estimate missed them; the
        event is still located exactly, the rest of that sample runs at the coarser step) and
        ``contact_step_fraction``."""
        onsets, fine, total = K.step_stats(self._S)
        return {
            "samples": int(total),
            "contact_step_samples": int(fine),
            "coarse_contact_onsets": int(onsets),
            "contact_step_fraction": fine / total if total else 0.0,
        }

    @property
    def t(self) -> float:
        """Simulation time of the next sample (s)."""
        return self.k / self.params["sim.fs_hz"]

    # -- live changes
    def update(self, changes: Mapping[str, Any]) -> Params:
        """Apply parameter changes from the next sample on (live fault injection).

        Only parameters marked live may change (speed, unbalance, damping, rub, defects, slip,
        noise, runaway bound); the rest need a new Rotor. Raises ParameterError and changes
        nothing if any value is invalid. Returns the new parameter set.

        ``rub.enabled = True`` while the disk is beyond the clearance engages the stator at the
        first instant the disk is inside it (``rub_pending`` until then, at most one revolution;
        ``rub_engaged_at`` gives the time), see RUB_ENGAGE_FRACTION.
        """
        for key in changes:
            spec = SPECS.get(key)
            if spec is not None and not spec.live and changes[key] != self.params[key]:
                raise ParameterError(
                    key,
                    changes[key],
                    "cannot change while running (restart the twin with the new value)",
                )
        new = self.params.with_updates(changes)
        substeps = self.rotor.substeps_for(new)  # ParameterError: too stiff for any step
        rub_request = new["rub.enabled"] and not self.params["rub.enabled"]
        speed_keys = ("speed_hz", "speed.ramp_to_hz", "speed.ramp_start_s", "speed.ramp_duration_s")
        speed_changed = any(new[k] != self.params[k] for k in speed_keys)
        self.params = new
        fill_live(self._P, new, self.rotor.geometry)
        self._P[K.I_NSUB] = substeps  # automatic step: follows the stiffest live mode
        self._P[K.I_NSUBF] = self.rotor.substeps_free_for(new, substeps)
        # (the cage-slip random walk in self._W is state: it carries on with the new values)
        if not new["rub.enabled"]:
            self.rub_pending = False
        elif (
            rub_request
            and self.k > 0
            and self._disk_radius() >= RUB_ENGAGE_FRACTION * new["rub.clearance_m"]
        ):
            self.rub_pending = True
        if self.rub_pending:
            self._P[K.I_RUB] = 0.0
        # modes must describe the current state under the new geometry
        K.init_modes(self.y, self._P, self.modes, self._W)
        if speed_changed:
            ramp = new["speed.ramp_duration_s"]
            target = new["speed.ramp_to_hz"] if ramp > 0 else new["speed_hz"]
            self.speed.change(self.k, target, ramp)
        return new

    def _disk_radius(self) -> float:
        xs, ys = self.rotor.stator_center
        return math.hypot(self.y[2] - xs, self.y[3] - ys)

    def _engage_rub_if_inside(self, waited: int) -> None:
        p = self.params
        limit = p["sim.fs_hz"] / max(p["speed_hz"], 1.0)  # one revolution
        if self._disk_radius() < RUB_ENGAGE_FRACTION * p["rub.clearance_m"] or waited >= limit:
            self._P[K.I_RUB] = 1.0
            K.init_modes(self.y, self._P, self.modes, self._W)
            self.rub_pending = False
            self.rub_engaged_at = self.t

    def set_speed(self, speed_hz: float, ramp_s: float = 0.0) -> None:
        """Change the speed from the next sample on: a step, or a linear ramp over ``ramp_s``."""
        self.speed.change(self.k, float(speed_hz), float(ramp_s))
        self.params = self.params.with_updates(
            {"speed_hz": float(speed_hz), "speed.ramp_duration_s": 0.0}
        )

    # -- integration
    def advance(
        self, n: int, raw: bool = False, out: np.ndarray | None = None, col: int = 0
    ) -> dict[str, np.ndarray] | np.ndarray:
        """Integrate ``n`` samples. Returns the dict of channels (or the raw (21, n) array if
        ``raw``; ``out``: a (21, >= col + n) array to write them into, at columns col ..
        col+n-1, returned as that view). On a runaway raises RunawayError carrying the valid
        samples in ``.block``; the stepper then refuses to advance until :meth:`reset`."""
        if self.failed is not None:
            raise self.failed
        n = int(n)
        col = int(col)
        if out is None:
            buf, c0 = np.empty((K.N_OUT, n)), 0
        elif out.flags.c_contiguous:
            buf, c0 = out, col
        else:  # the kernel takes whole C-contiguous arrays (one compilation): fill a copy
            buf, c0 = np.empty((K.N_OUT, n)), 0
        done = 0
        fs = self.params["sim.fs_hz"]
        status = K.STATUS_OK
        while done < n:
            k_a, k_b, om_a, alpha, phi_a = self.speed.segment(self.k)
            chunk = n - done if k_b is None else min(n - done, k_b - self.k)
            if self.rub_pending:  # check on an absolute sample grid, so blocks do not matter
                chunk = min(chunk, RUB_ENGAGE_CHECK - self.k % RUB_ENGAGE_CHECK)
            self._P[K.I_TA] = k_a / fs
            self._P[K.I_OMA] = om_a
            self._P[K.I_ALPHA] = alpha
            self._P[K.I_PHIA] = phi_a
            m, status = K.advance(
                self.y,
                self.modes,
                self._S,
                self._W,
                self._B,
                self._E,
                self.k,
                chunk,
                self._P,
                buf,
                c0 + done,
            )
            self.k += m
            done += m
            if status != K.STATUS_OK:
                break
            if self.rub_pending:
                self._rub_wait += m
                if self.k % RUB_ENGAGE_CHECK == 0:
                    self._engage_rub_if_inside(self._rub_wait)
            else:
                self._rub_wait = 0
        written = buf[:, c0 : c0 + n]
        if out is not None and buf is not out:
            out[:, col : col + n] = written
            written = out[:, col : col + n]
        block = written if raw else self._channels(written[:, :done], self.k - done)
        if status != K.STATUS_OK:
            err = RunawayError(self._runaway_message(status), t=self.t)
            err.block = block
            self.failed = err
            raise err
        return block

    def _channels(self, out: np.ndarray, k0: int, copy: bool = True) -> dict:
        """Channels of the raw kernel output ``out`` (samples k0 ..); ``copy=False``: rows of
        ``out`` itself (it must be C-contiguous, and is then owned by the result)."""
        p = self.params
        fs = p["sim.fs_hz"]
        n = out.shape[1]
        row = (lambda r: out[r].copy()) if copy else (lambda r: out[r])
        d = {
            "t": (np.arange(k0, k0 + n, dtype=np.float64)) / fs,
            "shaft_angle": row(K.COL_PHI),
            "speed_hz": out[K.COL_OMEGA] / (2 * math.pi),
        }
        for body, i in _BODY_INDEX.items():
            d[f"{body}_x"] = row(K.COL_POS + 2 * i)
            d[f"{body}_y"] = row(K.COL_POS + 2 * i + 1)
            d[f"{body}_vx"] = row(K.COL_VEL + 2 * i)
            d[f"{body}_vy"] = row(K.COL_VEL + 2 * i + 1)
            d[f"{body}_ax"] = row(K.COL_ACC + 2 * i)
            d[f"{body}_ay"] = row(K.COL_ACC + 2 * i + 1)
        d["disk_contact"] = out[K.COL_CONTACT].astype(np.uint8)
        a_rms, x_rms = p["noise.accel_rms_m_per_s2"], p["noise.disp_rms_m"]
        if (a_rms > 0 or x_rms > 0) and n:
            seed = p["noise.seed"]
            for body, i in _BODY_INDEX.items():
                for j, ax in enumerate("xy"):
                    if a_rms > 0:
                        d[f"{body}_a{ax}"] += sensor_noise(seed, 2 * i + j, k0, n, a_rms)
                    if x_rms > 0:
                        d[f"{body}_{ax}"] += sensor_noise(seed, 6 + 2 * i + j, k0, n, x_rms)
        return d

    def _runaway_message(self, status: int) -> str:
        p = self.params
        what = (
            "the state became non-finite"
            if status == K.STATUS_NONFINITE
            else f"a displacement left the bound of {self._P[K.I_BOUND] * 1e3:.3g} mm from "
            f"equilibrium ({p['sim.runaway_clearances']:g} clearances, sim.runaway_clearances)"
        )
        if p["rub.enabled"] and p["rub.stiffness_n_per_m"] > 0:
            h = 1.0 / (p["sim.fs_hz"] * self.substeps)
            w = math.sqrt(p["rub.stiffness_n_per_m"] / p["disk.mass_kg"])
            if w * h > 2.0:
                cause = (
                    "the rub contact is too stiff for the time step "
                    f"(sqrt(k_c/m_r) * h = {w * h:.2f} > 2): "
                    f"set sim.substeps above {self.substeps} or lower rub.stiffness_n_per_m"
                )
            else:
                cause = (
                    f"friction-driven rub instability (rub.friction = {p['rub.friction']:g}, "
                    f"rub.stiffness_n_per_m = {p['rub.stiffness_n_per_m']:g}, stator offset "
                    f"{p['rub.stator_offset_x_m']:g}, {p['rub.stator_offset_y_m']:g} m): "
                    "lower the friction or the contact stiffness, or align the stator"
                )
        else:
            cause = (
                "unbounded resonance or an unphysical parameter set (check speed against the "
                "critical speed, damping, eccentricity)"
            )
        return f"simulation ran away at t = {self.t:.6f} s: {what}; likely cause: {cause}"
