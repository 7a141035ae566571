"""The simulator's run files (``.npz``, docs/architecture.md "Run file").

Acceleration channels ``<body>_ax`` / ``<body>_ay`` (m/s^2) become the vibration channels
(bearing bodies: role ``bearing``; the disk: role ``disk``); displacements, velocities and
the contact flag go to ``extra``. The bearing geometry comes from the run's parameters. The
rub clearance and stator centre are passed on (for the orbit indicator) only when the run
has a stator (``rub.enabled``) -- with rub disabled the model has no stator at all.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.io.recording import Recording

__all__ = ["read_npz"]

_BODIES = ("bearing_left", "bearing_right", "disk")


def read_npz(path: Path, fs: float | None = None) -> Recording:  # noqa: ARG001
    # ``fs`` (the user's) is applied by read_recording after the reader (registry protocol)
    try:
        with np.load(str(path), allow_pickle=False) as z:
            files = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise InputError(f"{path}: not a readable .npz file ({err})") from None
    params, info = {}, {}
    try:
        if "params_json" in files:
            params = json.loads(str(files["params_json"]))
        if "info_json" in files:
            info = json.loads(str(files["info_json"]))
    except ValueError as err:
        raise InputError(f"{path}: bad params_json/info_json ({err})") from None
    file_fs = float(files["fs"]) if "fs" in files and np.asarray(files["fs"]).size == 1 else None
    chans, units, roles, extra = {}, {}, {}, {}
    for body in _BODIES:
        for ax in ("ax", "ay"):
            k = f"{body}_{ax}"
            if k in files:
                chans[k] = np.asarray(files[k], dtype=np.float64)
                units[k] = "m/s^2"
                roles[k] = "disk" if body == "disk" else "bearing"
        for q in ("x", "y", "vx", "vy"):
            k = f"{body}_{q}"
            if k in files:
                extra[k] = np.asarray(files[k], dtype=np.float64)
    if "disk_contact" in files:
        extra["disk_contact"] = np.asarray(files["disk_contact"])
    if not chans:
        # a plain npz: every 1-D float array of the most common length
        vec = {
            k: np.asarray(v, dtype=np.float64)
            for k, v in files.items()
            if np.asarray(v).ndim == 1
            and np.asarray(v).dtype.kind in "biuf"
            and np.asarray(v).size > 1
            and k not in ("t", "shaft_angle", "speed_hz")
        }
        if not vec:
            raise InputError(f"{path}: no signal arrays (expected a rotor_twin run file)")
        n = max(set(len(v) for v in vec.values()), key=[len(v) for v in vec.values()].count)
        chans = {k: v for k, v in vec.items() if len(v) == n}
        roles = {k: "bearing" for k in chans}
    angle = np.asarray(files["shaft_angle"], dtype=np.float64) if "shaft_angle" in files else None
    speed = np.asarray(files["speed_hz"], dtype=np.float64) if "speed_hz" in files else None
    bearing = None
    if all(
        k in params
        for k in ("bearing.n_balls", "bearing.ball_diameter_m", "bearing.pitch_diameter_m")
    ):
        bearing = {
            "n_balls": int(params["bearing.n_balls"]),
            "ball_diameter_m": float(params["bearing.ball_diameter_m"]),
            "pitch_diameter_m": float(params["bearing.pitch_diameter_m"]),
        }
    meta = {"params": params, "info": info}
    if "t" in files and np.asarray(files["t"]).size:
        meta["t0_s"] = float(np.asarray(files["t"]).reshape(-1)[0])  # simulation time of sample 0
    displacement = {}
    if params.get("rub.enabled"):
        meta["clearance_m"] = float(params["rub.clearance_m"])
        sc = info.get("stator_center_m")
        if sc is not None and len(sc) == 2:
            meta["stator_center_m"] = (float(sc[0]), float(sc[1]))
        if "disk_x" in extra and "disk_y" in extra:
            displacement = {k: ("disk_x", "disk_y") for k, r in roles.items() if r == "disk"}
    default = list(chans)
    return Recording(
        path=str(path),
        format="npz",
        fs=file_fs,
        channels=chans,
        units=units,
        shaft_angle=angle,
        speed_hz=speed,
        extra=extra,
        roles=roles,
        displacement=displacement,
        bearing=bearing,
        default_channels=default,
        meta=meta,
    )
