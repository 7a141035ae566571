"""The simulator's Python API: :class:`Rotor` (a configured model: derived constants, static
equilibria, the time step) and :class:`Stepper` (its stateful, block-wise time integration,
defined in :mod:`.stepper` and importable from here).

>>> from rotor_twin import Rotor, load_preset
>>> run = Rotor(load_preset("rub_inner")).simulate(1.0)       # doctest: +SKIP
>>> run["bearing_left_ax"].shape                              # doctest: +SKIP
(25600,)

The stepper is what the ROS twin node drives: ``stepper.advance(n)`` returns the next ``n``
samples; parameter changes (``stepper.update({...})``) take effect at the next call.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any
from collections.abc import Mapping

import numpy as np

from rotor_twin.bearing_geometry import fault_orders
from rotor_twin.errors import ParameterError
from rotor_twin.physics import kernel as K
from rotor_twin.physics.bearing import BearingGeometry, hertz_stiffness
from rotor_twin.physics.defects import extra_clearance, half_angle
from rotor_twin.physics.equilibrium import bearing_jacobian, static_equilibrium
from rotor_twin.physics.params import Params
from rotor_twin.physics.stepper import (
    _BODY_INDEX,
    RUB_ENGAGE_CHECK,
    RUB_ENGAGE_FRACTION,
    Stepper,
    fill_live,
)

if TYPE_CHECKING:
    from rotor_twin.physics.runfile import Run

__all__ = [
    "Rotor",
    "Stepper",
    "auto_substeps",
    "step_text",
    "fill_live",
    "MAX_SUBSTEPS",
    "RUB_ENGAGE_FRACTION",
    "RUB_ENGAGE_CHECK",
]

BODIES = ("bearing_left", "disk", "bearing_right")  # kernel order
CHANNELS = tuple(
    f"{b}_{q}"
    for b in ("disk", "bearing_left", "bearing_right")
    for q in ("x", "y", "vx", "vy", "ax", "ay")
)


def _fault_frequencies(geom: BearingGeometry, f_r: float) -> dict[str, float]:
    """Kinematic defect frequencies (Hz) at shaft speed ``f_r`` ({"ftf_hz", ...})."""
    fr = float(f_r)
    return {f"{k}_hz": float(v * fr) for k, v in fault_orders(geom).items()}


#: most RK4 steps per output sample (automatic step)
MAX_SUBSTEPS = 256


def auto_substeps(omega_max: float, fs_hz: float, omega_h: float = 0.2, minimum: int = 2) -> int:
    """Steps per sample so that omega_max * h <= omega_h (RK4), at least ``minimum``."""
    return max(minimum, math.ceil(omega_max / (fs_hz * omega_h)))


def step_text(info: Mapping[str, Any]) -> str:
    """The RK4 step of ``Rotor.info()`` in words, e.g. "9.77 us (4 per sample) near the stator,
    19.5 us (2) elsewhere"."""
    text = f"{info['step_s'] * 1e6:.3g} us ({info['substeps']} per sample)"
    if info.get("substeps_free", info["substeps"]) != info["substeps"]:
        text += (
            f" near the stator, {info['step_free_s'] * 1e6:.3g} us ({info['substeps_free']})"
            " elsewhere"
        )
    return text


class Rotor:
    """A configured rotor model: parameters, derived constants, static equilibrium.

    Parameters
    ----------
    params : Params or mapping of dotted keys (validated), default: all defaults (healthy).
    """

    def __init__(self, params: Params | Mapping[str, Any] | None = None, rub_ready: bool = False):
        """``rub_ready``: with automatic substeps (``sim.substeps = 0``), choose the step as if
        rub were on even when it starts off (the twin: rub may be switched on live), at most
        MAX_SUBSTEPS."""
        self.params = params if isinstance(params, Params) else Params(params or {})
        p = self.params
        self.geometry = BearingGeometry.from_params(p)
        ks = hertz_stiffness(self.geometry)
        self.hertz_stiffness_computed = ks["ball"]
        kb = p["bearing.hertz_stiffness_n_per_m1_5"] or ks["ball"]
        self.hertz_stiffness = kb
        n = p["bearing.n_balls"]
        self.n_balls = n
        P = np.zeros(K.N_P)
        P[K.I_MB] = p["bearing.mass_kg"]
        P[K.I_MR] = p["disk.mass_kg"]
        P[K.I_K] = p["shaft.stiffness_n_per_m"]
        P[K.I_CR] = p["disk.damping_n_s_per_m"]
        P[K.I_CB] = p["bearing.damping_n_s_per_m"]
        P[K.I_G] = p["gravity_m_per_s2"]
        P[K.I_KB] = kb
        P[K.I_GAM] = p["bearing.clearance_m"]
        P[K.I_NB] = n
        P[K.I_RHO] = self.geometry.cage_ratio
        P[K.I_CD] = math.cos(2 * math.pi / n)
        P[K.I_SD] = math.sin(2 * math.pi / n)
        P[K.I_FS] = p["sim.fs_hz"]
        self._P = P
        self._S, self._W, self._B, self._E = K.scratch_arrays(n)
        fill_live(P, p, self.geometry)
        K.slip_reset(P, self._W)
        # stator centre: the disk's static equilibrium with healthy bearings (rub cannot act there)
        P_h = P.copy()
        for i in (K.I_RUB, K.I_IN_ON, K.I_OUT_ON, K.I_SLIP_SIG, K.I_LIN):
            P_h[i] = 0.0
        weight = (2 * p["bearing.mass_kg"] + p["disk.mass_kg"]) * max(p["gravity_m_per_s2"], 1e-3)
        self._weight = weight
        gam = p["bearing.clearance_m"]
        sag_b = -(gam + (weight / 2 / (1.5 * kb)) ** (2 / 3))
        guess = np.array(
            [
                0.0,
                sag_b,
                0.0,
                sag_b
                - p["disk.mass_kg"] * p["gravity_m_per_s2"] / (2 * p["shaft.stiffness_n_per_m"]),
                0.0,
                sag_b,
            ]
        )
        if p["gravity_m_per_s2"] == 0.0:
            guess[:] = 0.0  # no load: centred journals are in equilibrium (balls unloaded)
        modes0 = np.zeros(2 * n + 1, dtype=np.int8)
        self.healthy_equilibrium = static_equilibrium(P_h, modes0, self._S, self._W, guess, weight)
        self.stator_center = self.healthy_equilibrium[2:4] + np.array(
            [p["rub.stator_offset_x_m"], p["rub.stator_offset_y_m"]]
        )
        P[K.I_XS], P[K.I_YS] = self.stator_center
        # linearised bearings (validation mode): Jacobian at the healthy equilibrium
        if p["bearing.model"] == "linear":
            for side in (0, 1):
                F0, Km = bearing_jacobian(
                    P_h, modes0, self._S, self._W, self.healthy_equilibrium, side
                )
                P[K.I_F0 + 2 * side : K.I_F0 + 2 * side + 2] = F0
                P[K.I_KLIN + 4 * side : K.I_KLIN + 4 * side + 4] = Km.ravel()
            P[K.I_LIN] = 1.0
        P[K.I_EQ : K.I_EQ + 6] = self.healthy_equilibrium
        # starting equilibrium with this run's faults (balls at their phi = 0 positions)
        y0 = np.zeros(K.N_STATE)
        y0[:6] = self.healthy_equilibrium
        modes = np.zeros(2 * n + 1, dtype=np.int8)
        K.init_modes(y0, P, modes, self._W)
        self.equilibrium = static_equilibrium(
            P, modes, self._S, self._W, self.healthy_equilibrium, weight
        )
        y0[:6] = self.equilibrium
        K.init_modes(y0, P, modes, self._W)
        if modes[2 * n]:  # misaligned stator: equilibrium with the stator pushing
            self.equilibrium = static_equilibrium(
                P, modes, self._S, self._W, self.equilibrium, weight
            )
        P[K.I_EQ : K.I_EQ + 6] = self.equilibrium
        # time step: fixed, or chosen from the stiffest active mode
        kb_lin = max(
            np.max(
                np.abs(
                    bearing_jacobian(P_h, modes0, self._S, self._W, self.healthy_equilibrium, s)[1]
                )
            )
            for s in (0, 1)
        )
        w_bearing = math.sqrt((kb_lin + p["shaft.stiffness_n_per_m"]) / p["bearing.mass_kg"])
        w_disk = math.sqrt(2 * p["shaft.stiffness_n_per_m"] / p["disk.mass_kg"])
        self._omega_fixed = max(w_bearing, w_disk)  # of the parameters that cannot change live
        self.omega_max = max(self._omega_fixed, self.live_rate(p)[0])
        self.auto_step = p["sim.substeps"] == 0
        self.substeps = p["sim.substeps"] or auto_substeps(self.omega_max, p["sim.fs_hz"])
        if self.substeps > MAX_SUBSTEPS:
            raise ParameterError(
                "sim.substeps",
                p["sim.substeps"],
                f"auto step needs {self.substeps} RK4 steps per sample for the stiffest mode "
                f"({self.omega_max:.3g} rad/s); allowed at most {MAX_SUBSTEPS}: raise sim.fs_hz "
                "or check the masses and stiffnesses",
            )
        if rub_ready and self.auto_step and not p["rub.enabled"] and p["rub.stiffness_n_per_m"] > 0:
            w_rub = self.live_rate(p.with_updates({"rub.enabled": True}))[0]
            self.substeps = max(
                self.substeps,
                min(MAX_SUBSTEPS, auto_substeps(max(w_rub, self.omega_max), p["sim.fs_hz"])),
            )
        # steps per sample while the disk is clear of the stator (the contact mode does not act)
        self._free_fixed = p["sim.substeps_free"] or (0 if self.auto_step else self.substeps)
        self.substeps_free = min(self.substeps, self._free_fixed or self._auto_free(p))
        P[K.I_NSUB] = self.substeps
        P[K.I_NSUBF] = self.substeps_free

    def _auto_free(self, p: Params) -> int:
        rate = self.live_rate(p.with_updates({"rub.enabled": False}))[0]
        return auto_substeps(max(self._omega_fixed, rate), p["sim.fs_hz"])

    @staticmethod
    def live_rate(p: Params) -> tuple[float, str]:
        """The fastest rate (rad/s or 1/s) set by parameters that may change while running, and
        the parameter responsible: the rub contact frequency sqrt((k_c + 2k)/m_r) when rub is
        on, and the damping rates c/m (an overdamped mode decays at about c/m; RK4 needs
        |lambda| h <= 2.8 to stay stable, and the same omega h <= 0.2 keeps it accurate)."""
        rates = [
            (p["disk.damping_n_s_per_m"] / p["disk.mass_kg"], "disk.damping_n_s_per_m"),
            (p["bearing.damping_n_s_per_m"] / p["bearing.mass_kg"], "bearing.damping_n_s_per_m"),
        ]
        if p["rub.enabled"]:
            rates.append(
                (
                    math.sqrt(
                        (p["rub.stiffness_n_per_m"] + 2 * p["shaft.stiffness_n_per_m"])
                        / p["disk.mass_kg"]
                    ),
                    "rub.stiffness_n_per_m",
                )
            )
        return max(rates)

    def substeps_for(self, p: Params) -> int:
        """RK4 steps per sample the live parameters ``p`` need (automatic step: never fewer
        than this rotor was built with; fixed ``sim.substeps``: that number).  Raises
        ParameterError naming the responsible parameter if more than MAX_SUBSTEPS are needed."""
        if not self.auto_step:
            return self.substeps
        rate, key = self.live_rate(p)
        need = max(self.substeps, auto_substeps(max(self._omega_fixed, rate), p["sim.fs_hz"]))
        if need > MAX_SUBSTEPS:
            raise ParameterError(
                key,
                p[key],
                f"needs {need} RK4 steps per sample (rate {rate:.3g} 1/s at "
                f"{p['sim.fs_hz']:g} Hz); allowed: at most {MAX_SUBSTEPS}, i.e. a rate up to "
                f"{0.2 * p['sim.fs_hz'] * MAX_SUBSTEPS:.3g} 1/s",
            )
        return need

    def substeps_free_for(self, p: Params, substeps: int) -> int:
        """RK4 steps per sample away from the stator for the live parameters ``p`` (at most
        ``substeps``, the contact step; automatic: never fewer than this rotor was built with)."""
        if self._free_fixed:
            return min(substeps, self._free_fixed)
        return min(substeps, max(self.substeps_free, self._auto_free(p)))

    def info(self) -> dict:
        """Derived values (reported in run files and by `rotor-twin params`)."""
        g = self.geometry
        p = self.params
        out = {
            "hertz_stiffness_n_per_m1_5": self.hertz_stiffness,
            "hertz_stiffness_computed_n_per_m1_5": self.hertz_stiffness_computed,
            "cage_ratio": g.cage_ratio,
            "stator_center_m": [float(v) for v in self.stator_center],
            "equilibrium_m": {
                b: [float(self.equilibrium[2 * i]), float(self.equilibrium[2 * i + 1])]
                for b, i in _BODY_INDEX.items()
            },
            "fault_frequencies_hz": _fault_frequencies(g, p["speed_hz"]),
            "fault_orders": _fault_frequencies(g, 1.0),
            "inner_defect_half_angle_rad": half_angle(
                p["inner_defect.width_m"], p["bearing.inner_race_diameter_m"] / 2
            ),
            "outer_defect_half_angle_rad": half_angle(
                p["outer_defect.width_m"], p["bearing.outer_race_diameter_m"] / 2
            ),
            "inner_defect_extra_clearance_m": extra_clearance(
                p["inner_defect.width_m"], p["inner_defect.depth_m"], g.ball_diameter_m / 2
            ),
            "outer_defect_extra_clearance_m": extra_clearance(
                p["outer_defect.width_m"], p["outer_defect.depth_m"], g.ball_diameter_m / 2
            ),
            "runaway_bound_m": float(self._P[K.I_BOUND]),
            "substeps": int(self.substeps),
            "substeps_free": int(self.substeps_free),
            "step_s": 1.0 / (p["sim.fs_hz"] * self.substeps),
            "step_free_s": 1.0 / (p["sim.fs_hz"] * self.substeps_free),
            "omega_max_rad_per_s": float(self.omega_max),
        }
        return out

    # ------------------------------------------------------------------ running
    def stepper(self) -> Stepper:
        """A fresh stepper at the static equilibrium (t = 0)."""
        return Stepper(self)

    def simulate(
        self, duration_s: float, settle_s: float | None = None, progress: bool = False
    ) -> Run:
        """Simulate ``duration_s`` seconds after dropping ``settle_s`` (default ``sim.settle_s``).

        Returns a :class:`rotor_twin.physics.runfile.Run` (its ``info``: :meth:`info` plus
        ``step_stats``, the stepper's counters over settling and record).
        """
        from rotor_twin.physics.runfile import Run

        if not (
            isinstance(duration_s, (int, float)) and math.isfinite(duration_s) and duration_s > 0
        ):
            raise ParameterError("duration_s", duration_s, "allowed: a finite number > 0 s")
        settle = self.params["sim.settle_s"] if settle_s is None else settle_s
        if not (math.isfinite(settle) and settle >= 0):
            raise ParameterError("settle_s", settle, "allowed: a finite number >= 0 s")
        fs = self.params["sim.fs_hz"]
        n_settle = int(round(settle * fs))
        n = int(round(duration_s * fs))
        if n < 1:
            raise ParameterError(
                "duration_s", duration_s, f"allowed: at least one sample (1/{fs:g} s)"
            )
        st = self.stepper()
        chunk = int(fs // 2)
        bar = None
        if progress:
            from tqdm import tqdm

            bar = tqdm(
                total=round((n_settle + n) / fs, 3),
                unit="sim s",
                desc="simulating",
                leave=False,
                dynamic_ncols=True,
            )
        try:
            left = n_settle
            scratch = np.empty((K.N_OUT, min(chunk, n_settle))) if n_settle else None
            while left > 0:
                m = min(chunk, left)
                st.advance(m, raw=True, out=scratch)
                left -= m
                if bar:
                    bar.update(round(m / fs, 3))
            k0 = st.k
            raw = np.empty((K.N_OUT, n))  # the kernel writes the record in place
            done = 0
            while done < n:
                m = min(chunk, n - done)
                st.advance(m, raw=True, out=raw, col=done)
                done += m
                if bar:
                    bar.update(round(m / fs, 3))
        finally:
            if bar:
                bar.close()
        data = st._channels(raw, k0, copy=False)  # rows of ``raw``: no copy of the record
        return Run(
            fs=fs,
            data=data,
            params=self.params,
            info={**self.info(), "step_stats": st.step_stats()},
        )
