"""The simulator's Python API: :class:`Rotor` (a configured model) and :class:`Stepper`
(its stateful, block-wise time integration).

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
from rotor_twin.errors import ParameterError, RunawayError
from rotor_twin.physics import kernel as K
from rotor_twin.physics.bearing import BearingGeometry, hertz_stiffness
from rotor_twin.physics.defects import extra_clearance, half_angle
from rotor_twin.physics.equilibrium import bearing_jacobian, static_equilibrium
from rotor_twin.physics.params import SPECS, Params
from rotor_twin.physics.randomness import sensor_noise
from rotor_twin.physics.speed import SpeedProfile

if TYPE_CHECKING:
    from rotor_twin.physics.runfile import Run

BODIES = ("bearing_left", "disk", "bearing_right")  # kernel order
#: Rub switched on while running engages at the first check (every RUB_ENGAGE_CHECK samples,
#: on the absolute sample grid) at which the disk is inside this fraction of the clearance,
#: or after one revolution at the latest: a stator that appears around a disk already beyond
#: the clearance would hit it with an impulse no real rub produces (the default healthy orbit,
#: 15 um, is larger than the 9.5 um clearance), and friction then makes such runs run away.
RUB_ENGAGE_FRACTION = 0.9
RUB_ENGAGE_CHECK = 16
CHANNELS = tuple(
    f"{b}_{q}"
    for b in ("disk", "bearing_left", "bearing_right")
    for q in ("x", "y", "vx", "vy", "ax", "ay")
)
_BODY_INDEX = {"bearing_left": 0, "disk": 1, "bearing_right": 2}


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


class Stepper:
    """Stateful integration of a :class:`Rotor`, block by block.

    ``advance(n)`` returns a dict of arrays for samples k .. k+n-1 (keys as in the run file:
    ``t``, ``shaft_angle``, ``speed_hz``, ``<body>_x`` ... ``<body>_ay``, ``disk_contact``).
    Advancing 10 s in one call or in many blocks gives bit-identical samples.
    """

    def __init__(self, rotor: Rotor):
        self.rotor = rotor
        self.params = rotor.params
        self._P = rotor._P.copy()
        self._S, self._W, self._B, self._E = K.scratch_arrays(rotor.n_balls)
        self.reset()

    # -- state
    def reset(self) -> None:
        """Back to the static equilibrium at t = 0 (keeps the current parameters)."""
        self.k = 0
        self.y = np.zeros(K.N_STATE)
        self.y[:6] = self.rotor.equilibrium
        self.speed = SpeedProfile.from_params(self.params)
        self.modes = np.zeros(2 * self.rotor.n_balls + 1, dtype=np.int8)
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
