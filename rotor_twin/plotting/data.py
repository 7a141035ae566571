"""Plot-ready data of one body of one run (:class:`BodyData`), computed without matplotlib.

``body_data(run, body)`` reduces a run to the arrays the panels draw: a decimated full
acceleration history, a raw zoom window, phase-portrait and orbit windows, Poincaré points,
a direct spectrum and an envelope spectrum, plus a few headline numbers. The result is small
(kB to a few MB), picklable and independent of the run, so workers of a parallel study can
compute it next to the simulation and ship it to the process that draws.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any
from collections.abc import Mapping

import numpy as np

from rotor_twin.errors import InputError, ParameterError

BODIES = ("disk", "bearing_left", "bearing_right")
BODY_TITLES = {"disk": "disk", "bearing_left": "left bearing", "bearing_right": "right bearing"}
SPECTRUM_KINDS = ("displacement", "acceleration")


@dataclass
class BodyData:
    """Everything the panels of one body need (SI units; the panels scale for display)."""

    body: str
    title: str
    fs: float
    f_r: float  # mean shaft speed, Hz
    bpfo_hz: float
    bpfi_hz: float
    # acceleration history (x): full record min/max-decimated, and a raw zoom window
    t_full: np.ndarray
    a_full_lo: np.ndarray
    a_full_hi: np.ndarray
    t_zoom: np.ndarray
    a_zoom: np.ndarray
    zoom_revs: int
    # phase portrait (x, x') over the last orbit_revs revolutions, and Poincaré points
    ph_x: np.ndarray
    ph_v: np.ndarray
    pc_x: np.ndarray
    pc_v: np.ndarray
    # orbit (x, y) about `orbit_center`, with a clearance circle
    orb_x: np.ndarray
    orb_y: np.ndarray
    orbit_revs: int
    orbit_center: tuple
    orbit_center_label: str
    clearance_m: float | None
    clearance_label: str
    # direct spectrum of x (displacement or acceleration)
    spec_f: np.ndarray
    spec_a: np.ndarray
    spec_kind: str
    # squared-envelope spectrum of the x acceleration
    env_f: np.ndarray
    env_s: np.ndarray
    env_band: tuple | None
    # headline numbers for the summary box
    summary: dict = field(default_factory=dict)


class _View:
    """Uniform access to a physics Run, an ``np.load`` result or a dict of arrays."""

    def __init__(self, run):
        self.run = run
        self.params = self._json("params_json", "params")
        self.info = self._json("info_json", "info")
        fs = getattr(run, "fs", None)
        if fs is None:
            fs = self.get("fs")
        try:
            self.fs = float(np.asarray(fs).reshape(()))
        except (TypeError, ValueError):
            raise InputError("the run has no sample rate 'fs'") from None
        if not (math.isfinite(self.fs) and self.fs > 0):
            raise InputError(f"the run's sample rate fs = {self.fs!r} is not a positive number")

    def get(self, key):
        try:
            return np.asarray(self.run[key])
        except (KeyError, IndexError, TypeError, ValueError):
            return None

    def need(self, key):
        v = self.get(key)
        if v is None or v.ndim != 1 or v.size == 0:
            raise InputError(f"the run has no channel {key!r} (not a rotor_twin run file?)")
        return v.astype(float, copy=False)

    def _json(self, key, attr):
        obj = getattr(self.run, attr, None)
        if isinstance(obj, Mapping):
            return dict(obj)
        try:
            raw = self.run[key]
        except (KeyError, IndexError, TypeError, ValueError):
            return {}
        if isinstance(raw, Mapping):
            return dict(raw)
        try:
            return json.loads(str(np.asarray(raw).reshape(())[()]))
        except (ValueError, TypeError):
            return {}


def minmax_decimate(t, x, n_bins=2000):
    """Per-bin minimum and maximum of ``x`` (a faithful envelope of a long trace for plotting).

    Returns ``(t_bin, lo, hi)``; a trace shorter than ``2 * n_bins`` comes back unchanged
    (``lo is hi``).
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    n = x.size
    if n <= 2 * n_bins:
        return t, x, x
    m = n // n_bins
    k = m * n_bins
    xr = x[:k].reshape(n_bins, m)
    tb = t[:k].reshape(n_bins, m)[:, 0]
    return tb, xr.min(axis=1), xr.max(axis=1)


def _last_revs(phi, n_revs):
    """Slice of the last ``n_revs`` whole revolutions (all samples if fewer)."""
    if phi is None or phi.size < 2:
        return slice(None), 0
    total = (phi[-1] - phi[0]) / (2 * math.pi)
    have = int(math.floor(total))
    use = max(1, min(int(n_revs), have)) if have >= 1 else 0
    if use == 0:
        return slice(None), 0
    start = int(np.searchsorted(phi, phi[-1] - use * 2 * math.pi))
    return slice(start, None), use


def _num(params, key, default=None):
    try:
        return float(params[key])
    except (KeyError, TypeError, ValueError):
        return default


def body_data(
    run,
    body="disk",
    zoom_revs=5,
    orbit_revs=30,
    spectrum="displacement",
    fmax=None,
    env_fmax=None,
    skip_s=0.0,
    max_decimated=2000,
) -> BodyData:
    """Reduce ``run`` to the plot data of ``body`` (``disk``, ``bearing_left``, ``bearing_right``).

    Parameters
    ----------
    run : physics Run, ``np.load`` result of a run file, or dict of arrays
    body : str
    zoom_revs : int
        Revolutions in the zoomed time history (the last ones of the record).
    orbit_revs : int
        Revolutions drawn in the phase portrait and the orbit (the last ones).
    spectrum : {"displacement", "acceleration"}
        Signal of the direct spectrum (x direction).
    fmax : float, optional
        Upper frequency of the direct spectrum (Hz); default 10.5 x the shaft speed for
        displacement, 4.5 x BPFI for acceleration.
    env_fmax : float, optional
        Upper frequency of the envelope spectrum (Hz); default 4.5 x BPFI.
    skip_s : float
        Seconds dropped from the start of the record.
    """
    if body not in BODIES:
        raise ParameterError("body", body, "allowed: " + ", ".join(BODIES))
    if spectrum not in SPECTRUM_KINDS:
        raise ParameterError("spectrum", spectrum, "allowed: " + ", ".join(SPECTRUM_KINDS))
    from rotor_twin.analysis import (
        amplitude_spectrum,
        envelope_spectrum,
        fault_frequencies,
        get_bearing,
        order_amplitudes,
        poincare_section,
        signal_stats,
    )
    from rotor_twin.analysis.bearing_frequencies import BearingGeometry

    v = _View(run)
    fs = v.fs
    x = v.need(f"{body}_x")
    y = v.need(f"{body}_y")
    vx = v.need(f"{body}_vx")
    ax_ = v.need(f"{body}_ax")
    n = min(x.size, y.size, vx.size, ax_.size)
    t = v.get("t")
    t = np.arange(n) / fs if t is None or t.size < n else t[:n].astype(float)
    phi = v.get("shaft_angle")
    speed = v.get("speed_hz")
    if phi is None or phi.size < n:
        if speed is not None and speed.size >= n:
            sp = speed[:n].astype(float)
        else:
            sp = np.full(n, _num(v.params, "speed_hz", 0.0))
        phi = 2 * math.pi * np.concatenate(([0.0], np.cumsum(0.5 * (sp[1:] + sp[:-1])) / fs))
    phi = phi[:n].astype(float)
    i0 = int(round(skip_s * fs)) if skip_s else 0
    if i0 >= n - 16:
        raise InputError(
            f"--skip {skip_s:g} s leaves fewer than 16 samples of the {n / fs:g} s record"
        )
    t, phi, x, y, vx, ax_ = (a[i0:n] for a in (t, phi, x, y, vx, ax_))
    n = x.size
    duration = n / fs
    f_r = float((phi[-1] - phi[0]) / (2 * math.pi) / (duration - 1 / fs)) if n > 1 else 0.0
    if not (math.isfinite(f_r) and f_r > 0):
        f_r = _num(v.params, "speed_hz", 0.0) or 0.0

    # bearing geometry -> defect frequencies at the mean speed
    try:
        geom = BearingGeometry(
            int(v.params["bearing.n_balls"]),
            float(v.params["bearing.ball_diameter_m"]),
            float(v.params["bearing.pitch_diameter_m"]),
        )
    except (KeyError, TypeError, ValueError):
        geom = get_bearing("paper")
    ff = fault_frequencies(geom, f_r) if f_r > 0 else {"bpfo": float("nan"), "bpfi": float("nan")}
    bpfo, bpfi = float(ff["bpfo"]), float(ff["bpfi"])

    # time histories
    tb, lo, hi = minmax_decimate(t, ax_, max_decimated)
    zs, zrevs = _last_revs(phi, zoom_revs)
    t_zoom, a_zoom = t[zs].copy(), ax_[zs].copy()

    # reference point and clearance for phase portrait / orbit
    if body == "disk":
        c = v.info.get("stator_center_m")
        try:
            center = (float(c[0]), float(c[1]))
            center_label = "stator centre"
        except (TypeError, ValueError, IndexError, KeyError):
            center = (float(np.mean(x)), float(np.mean(y)))
            center_label = "mean position"
        clearance = _num(v.params, "rub.clearance_m")
        clearance_label = "stator clearance δ"
    else:
        center = (0.0, 0.0)
        center_label = "bearing centre"
        clearance = _num(v.params, "bearing.clearance_m")
        clearance_label = "bearing clearance γ"
    os_, orevs = _last_revs(phi, orbit_revs)
    xc = x - center[0]
    ph_x, ph_v = xc[os_].copy(), vx[os_].copy()
    orb_x, orb_y = xc[os_].copy(), (y - center[1])[os_].copy()
    try:
        ps = poincare_section(phi, xc, vx)
        pc_x, pc_v = ps.points[:, 0].copy(), ps.points[:, 1].copy()
    except (InputError, ParameterError):
        pc_x = pc_v = np.zeros(0)

    # direct spectrum
    sig = xc if spectrum == "displacement" else ax_
    f, a = amplitude_spectrum(sig - np.mean(sig), fs)
    if fmax is None:
        fmax = 10.5 * f_r if spectrum == "displacement" else 4.5 * bpfi
    if not (math.isfinite(fmax) and fmax > 0):
        fmax = fs / 2
    keep = f <= fmax
    spec_f, spec_a = f[keep].copy(), a[keep].copy()

    # envelope spectrum of the x acceleration (automatic band as in run_features)
    if env_fmax is None:
        env_fmax = 4.5 * bpfi if math.isfinite(bpfi) else fs / 2
    env_f = env_s = np.zeros(0)
    band = None
    if n >= 256 and np.all(np.isfinite(ax_)) and math.isfinite(bpfi):
        try:
            env_f, env_s, band = envelope_spectrum(
                ax_,
                fs,
                band="kurtogram",
                min_bandwidth_hz=min(4 * bpfi, 0.24 * fs),
                max_freq=min(env_fmax, fs / 2),
                return_band=True,
            )
        except (InputError, ParameterError):
            pass

    rms, kurt = signal_stats(ax_)
    summary = {
        "duration_s": duration,
        "speed_hz": f_r,
        "accel_rms_m_per_s2": rms,
        "accel_kurtosis": kurt,
    }
    try:
        oa = order_amplitudes(xc, phi, fs, orders=(1, 2, 3, 0.5))
        summary.update(
            {
                "x_1x_m": float(oa[1]),
                "x_2x_m": float(oa[2]),
                "x_3x_m": float(oa[3]),
                "x_0.5x_m": float(oa[0.5]),
            }
        )
    except (InputError, ParameterError):
        pass
    r = np.hypot(xc, y - center[1])
    summary["peak_radius_m"] = float(np.max(r))
    if body == "disk":
        contact = v.get("disk_contact")
        if contact is not None and contact.size >= n + i0:
            summary["contact_fraction"] = float(np.mean(contact[i0 : i0 + n] > 0))
    return BodyData(
        body=body,
        title=BODY_TITLES[body],
        fs=fs,
        f_r=f_r,
        bpfo_hz=bpfo,
        bpfi_hz=bpfi,
        t_full=tb,
        a_full_lo=lo,
        a_full_hi=hi,
        t_zoom=t_zoom,
        a_zoom=a_zoom,
        zoom_revs=zrevs,
        ph_x=ph_x,
        ph_v=ph_v,
        pc_x=pc_x,
        pc_v=pc_v,
        orb_x=orb_x,
        orb_y=orb_y,
        orbit_revs=orevs,
        orbit_center=center,
        orbit_center_label=center_label,
        clearance_m=clearance,
        clearance_label=clearance_label,
        spec_f=spec_f,
        spec_a=spec_a,
        spec_kind=spectrum,
        env_f=env_f,
        env_s=env_s,
        env_band=band,
        summary=summary,
    )


def run_description(run) -> dict[str, Any]:
    """A few parameters that identify a run (for titles): speed, e, rub, defects."""
    v = _View(run)
    p = v.params
    out: dict[str, Any] = {
        "speed_hz": _num(p, "speed_hz"),
        "eccentricity_m": _num(p, "unbalance.eccentricity_m"),
    }
    if p.get("rub.enabled"):
        out["rub_k_c_n_per_m"] = _num(p, "rub.stiffness_n_per_m")
        out["rub_friction"] = _num(p, "rub.friction")
    for part in ("inner_defect", "outer_defect"):
        if p.get(f"{part}.enabled"):
            out[f"{part}_width_m"] = _num(p, f"{part}.width_m")
            out[f"{part}_bearing"] = p.get(f"{part}.bearing")
    return out


def describe_text(desc: Mapping[str, Any]) -> str:
    """One line for a figure title from :func:`run_description`."""
    parts = []
    if desc.get("speed_hz") is not None:
        parts.append(f"{desc['speed_hz']:.2f} Hz")
    if desc.get("eccentricity_m") is not None:
        parts.append(f"e = {desc['eccentricity_m'] * 1e3:.3g} mm")
    if "rub_k_c_n_per_m" in desc:
        parts.append(f"rub k_c = {desc['rub_k_c_n_per_m']:.3g} N/m, f = {desc['rub_friction']:g}")
    else:
        parts.append("no rub")
    for part, name in (("inner_defect", "inner"), ("outer_defect", "outer")):
        if f"{part}_width_m" in desc:
            parts.append(
                f"{name}-race defect {desc[f'{part}_width_m'] * 1e3:g} mm "
                f"({desc[f'{part}_bearing']})"
            )
    return ", ".join(parts)
