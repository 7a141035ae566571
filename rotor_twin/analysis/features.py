"""One flat row of scalar features per simulation run (used by the sweep command).

The row always has the same keys (see :data:`FEATURE_KEYS`); a feature that
cannot be computed from the run (missing optional key, record too short) is
``nan`` (``None`` for ``rub_class``).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np

from rotor_twin.analysis.bearing_frequencies import (
    CATALOG,
    BearingGeometry,
    fault_frequencies,
    get_bearing,
)
from rotor_twin.analysis.envelope import envelope_spectrum
from rotor_twin.analysis.orbit import orbit_metrics
from rotor_twin.analysis.orders import order_amplitudes
from rotor_twin.analysis.spectrum import peak_near
from rotor_twin.errors import InputError, ParameterError

__all__ = ["run_features", "FEATURE_KEYS", "signal_stats"]

_NAN = float("nan")
_TWO_PI = 2.0 * math.pi

#: order -> label used in the feature names
ORDER_LABELS = {1: "1x", 2: "2x", 3: "3x", 0.5: "0.5x", 1 / 3: "0.333x"}
ENVELOPE_CHANNELS = ("bearing_left_ax", "disk_ax")
_LINES = ("bpfo", "bpfi")


def _feature_keys():
    keys = [
        "fs_hz",
        "duration_s",
        "n_samples",
        "speed_mean_hz",
        "speed_min_hz",
        "speed_max_hz",
        "bearing",
        "ftf_hz",
        "bpfo_hz",
        "bpfi_hz",
        "bsf_hz",
        "n_revs",
    ]
    for axis in ("x", "y"):
        keys += [f"disk_{axis}_{lab}_m" for lab in ORDER_LABELS.values()]
    keys += [
        "disk_peak_radius_m",
        "disk_mean_radius_m",
        "radius_reference",
        "contact_fraction",
        "contact_arcs_per_rev",
        "rub_class",
    ]
    for ch in ENVELOPE_CHANNELS:
        keys += [f"{ch}_rms", f"{ch}_kurtosis", f"{ch}_env_band_lo_hz", f"{ch}_env_band_hi_hz"]
        for line in _LINES:
            keys += [f"{ch}_env_{line}", f"{ch}_env_{line}_ratio"]
    return tuple(keys)


#: Every key :func:`run_features` returns, in order.
FEATURE_KEYS = _feature_keys()


def signal_stats(x):
    """RMS (mean removed) and kurtosis (Pearson, 3 for a Gaussian) of a signal.

    Parameters
    ----------
    x : array_like
        Samples, any unit ``U``.

    Returns
    -------
    (float, float)
        ``(rms in U, kurtosis dimensionless)``; kurtosis is ``nan`` for a
        constant signal.

    Examples
    --------
    >>> signal_stats(np.array([1.0, -1.0, 1.0, -1.0]))
    (1.0, 1.0)
    """
    x = np.asarray(x, dtype=float)
    d = x - x.mean()
    d *= d  # squared deviations (d ** 4 would go through pow, several times slower)
    m2 = float(np.mean(d))
    if m2 <= 0:
        return 0.0, _NAN
    return math.sqrt(m2), float(np.mean(d * d) / (m2 * m2))


class _RunView:
    """Uniform access to a dict / NpzFile / physics Run (missing keys -> None)."""

    def __init__(self, run):
        self.run = run

    def array(self, key):
        try:
            v = self.run[key]
        except (KeyError, IndexError, TypeError, ValueError):
            return None
        return np.asarray(v)

    def scalar(self, key):
        v = self.array(key)
        if v is None:
            v = getattr(self.run, key, None)
            if v is None:
                return None
        try:
            return float(np.asarray(v).reshape(()))
        except (TypeError, ValueError):
            return None

    def json(self, key, attr):
        try:
            raw = self.run[key]
        except (KeyError, IndexError, TypeError, ValueError):
            raw = None
        if isinstance(raw, Mapping):
            return dict(raw)
        v = None if raw is None else np.asarray(raw)
        if v is not None:
            try:
                return json.loads(str(v.reshape(())[()] if v.ndim == 0 else v))
            except (ValueError, TypeError):
                return {}
        obj = getattr(self.run, attr, None)
        if isinstance(obj, Mapping):
            return dict(obj)
        return {}


def _geometry_from(geometry, params):
    if geometry is not None:
        return get_bearing(geometry)
    try:
        return BearingGeometry(
            int(params["bearing.n_balls"]),
            float(params["bearing.ball_diameter_m"]),
            float(params["bearing.pitch_diameter_m"]),
            float(params.get("bearing.contact_angle_rad", 0.0)),
            "params",
        )
    except (KeyError, TypeError, ValueError):
        return CATALOG["paper"]


def run_features(
    run,
    geometry=None,
    skip_s=0.0,
    envelope_band="kurtogram",
    bandwidth_factor=4.0,
    line_rel_tol=0.02,
):
    """Scalar features of one run (a mapping in the run-file format).

    Parameters
    ----------
    run : mapping
        ``dict`` of arrays, an ``np.load`` result of a run ``.npz``, or a
        physics ``Run``. Used keys (all optional except ``fs`` or ``t``):
        ``fs``, ``t``, ``shaft_angle``, ``speed_hz``, ``disk_x``, ``disk_y``,
        ``disk_contact``, ``bearing_left_ax``, ``disk_ax``, ``params_json``,
        ``info_json``. Without ``shaft_angle`` the angle is integrated from
        ``speed_hz`` (or the ``speed_hz`` parameter if constant).
    geometry : BearingGeometry or str, optional
        Bearing for the defect frequencies. Default: from ``params_json``
        (``bearing.n_balls``, ``bearing.ball_diameter_m``,
        ``bearing.pitch_diameter_m``), else the ``paper`` bearing.
    skip_s : float, optional
        Seconds dropped from the start of the record. Default 0 (run files
        start after settling).
    envelope_band : str or (lo, hi), optional
        Demodulation band for :func:`envelope_spectrum`, default ``"kurtogram"``
        with ``min_bandwidth_hz = bandwidth_factor * bpfi_hz`` (capped below fs/4).
    bandwidth_factor : float, optional
        Default 4.
    line_rel_tol : float, optional
        Search half-width for the defect lines, relative to the line
        frequency. Default 0.02.

    Returns
    -------
    dict
        Keys :data:`FEATURE_KEYS`:

        * ``fs_hz``, ``duration_s``, ``n_samples``, ``speed_mean_hz``,
          ``speed_min_hz``, ``speed_max_hz``, ``n_revs`` (revolutions used for orders);
        * ``bearing`` (geometry name), ``ftf_hz``, ``bpfo_hz``, ``bpfi_hz``,
          ``bsf_hz`` at the mean speed;
        * ``disk_{x,y}_{1x,2x,3x,0.5x,0.333x}_m``: order amplitudes (m, peak);
        * ``disk_peak_radius_m``, ``disk_mean_radius_m`` about the stator
          centre (``info_json["stator_center_m"]``) or, if absent, the mean
          position (``radius_reference`` = ``"stator"`` or ``"mean"``);
        * ``contact_fraction``, ``contact_arcs_per_rev``, ``rub_class``
          (from ``disk_contact``; else from ``rub.clearance_m`` when the
          stator centre is known);
        * per channel ``bearing_left_ax`` and ``disk_ax``: ``_rms`` (m/s^2,
          mean removed), ``_kurtosis`` (Pearson, 3 = Gaussian),
          ``_env_band_lo_hz``/``_hi_hz`` (demodulation band),
          ``_env_bpfo`` / ``_env_bpfi`` (line height in the squared-envelope
          amplitude spectrum, (m/s^2)^2) and ``_env_bpfo_ratio`` /
          ``_env_bpfi_ratio`` (line over the median of the envelope spectrum
          within +-50 % of the line frequency).

    Notes
    -----
    The envelope lines are read at ``order * mean speed``; with a speed ramp
    they smear (compare ``speed_min_hz``/``speed_max_hz``).

    Examples
    --------
    >>> fs, n = 2560.0, 2560
    >>> t = np.arange(n) / fs
    >>> phi = 2 * np.pi * 20.0 * t
    >>> row = run_features({"fs": fs, "t": t, "shaft_angle": phi, "disk_x": 1e-5 * np.cos(phi)})
    >>> round(row["disk_x_1x_m"] * 1e6, 3), row["rub_class"]
    (10.0, None)
    """
    view = _RunView(run)
    out = {k: _NAN for k in FEATURE_KEYS}
    out["rub_class"] = None
    out["bearing"] = None
    out["radius_reference"] = None
    params = view.json("params_json", "params")
    info = view.json("info_json", "info")

    t = view.array("t")
    fs = view.scalar("fs")
    if fs is None and t is not None and t.size > 1:
        fs = 1.0 / float(np.median(np.diff(t)))
    if fs is None or not (math.isfinite(fs) and fs > 0):
        raise InputError("run_features: the run has neither a valid 'fs' nor a time vector 't'")

    chans = {}
    for key in ("shaft_angle", "speed_hz", "disk_x", "disk_y", "disk_contact", *ENVELOPE_CHANNELS):
        a = view.array(key)
        if a is not None and a.ndim == 1 and a.size > 0:
            chans[key] = a
    lengths = {a.size for a in chans.values()} | (
        {t.size} if t is not None and t.ndim == 1 else set()
    )
    if not lengths:
        raise InputError("run_features: the run holds no signal")
    n_all = min(lengths)
    i0 = min(int(round(float(skip_s) * fs)), n_all - 1) if skip_s else 0
    chans = {k: a[i0:n_all] for k, a in chans.items()}
    n = n_all - i0
    out["fs_hz"] = fs
    out["n_samples"] = n
    out["duration_s"] = n / fs

    # shaft angle and speed
    phi = chans.get("shaft_angle")
    speed = chans.get("speed_hz")
    if speed is None and phi is not None and n > 1:
        speed = np.gradient(phi) * fs / _TWO_PI
    if speed is None and "speed_hz" in params:
        try:
            speed = np.full(n, float(params["speed_hz"]))
        except (TypeError, ValueError):
            speed = None
    if phi is None and speed is not None:
        phi = _TWO_PI * np.concatenate(([0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1])) / fs))
    if speed is not None:
        speed = np.asarray(speed, dtype=float)
        out["speed_mean_hz"] = float(np.mean(speed))
        out["speed_min_hz"] = float(np.min(speed))
        out["speed_max_hz"] = float(np.max(speed))
    if phi is not None:
        phi = np.asarray(phi, dtype=float)

    # bearing defect frequencies
    geom = _geometry_from(geometry, params)
    out["bearing"] = geom.name or "custom"
    ff = None
    if math.isfinite(out["speed_mean_hz"]) and out["speed_mean_hz"] > 0:
        ff = fault_frequencies(geom, out["speed_mean_hz"])
        for k in ("ftf", "bpfo", "bpfi", "bsf"):
            out[f"{k}_hz"] = float(ff[k])

    # disk order amplitudes
    if phi is not None:
        for axis in ("x", "y"):
            x = chans.get(f"disk_{axis}")
            if x is None:
                continue
            try:
                res = order_amplitudes(x, phi, fs, orders=tuple(ORDER_LABELS))
            except (InputError, ParameterError):
                continue
            out["n_revs"] = res.n_revs
            for k, lab in ORDER_LABELS.items():
                out[f"disk_{axis}_{lab}_m"] = float(res[k])

    # orbit about the stator centre
    dx, dy = chans.get("disk_x"), chans.get("disk_y")
    if dx is not None and dy is not None:
        center = info.get("stator_center_m") if isinstance(info, Mapping) else None
        try:
            center = (float(center[0]), float(center[1]))
            out["radius_reference"] = "stator"
        except (TypeError, ValueError, IndexError, KeyError):
            center = "mean"
            out["radius_reference"] = "mean"
        contact = chans.get("disk_contact")
        clearance = None
        if contact is None and center != "mean":
            try:
                clearance = float(params["rub.clearance_m"])
            except (KeyError, TypeError, ValueError):
                clearance = None
        angle = phi if (phi is not None and phi.size == dx.size) else None
        try:
            m = orbit_metrics(
                dx, dy, center=center, clearance=clearance, contact=contact, shaft_angle=angle
            )
        except (InputError, ParameterError):
            m = None
        if m is not None:
            out["disk_peak_radius_m"] = m["peak_radius_m"]
            out["disk_mean_radius_m"] = m["mean_radius_m"]
            out["contact_fraction"] = m["contact_fraction"]
            out["contact_arcs_per_rev"] = m.get("contact_arcs_per_rev", _NAN)
            out["rub_class"] = m["rub"]

    # accelerations: statistics and envelope lines
    for ch in ENVELOPE_CHANNELS:
        x = chans.get(ch)
        if x is None:
            continue
        x = x.astype(float)
        out[f"{ch}_rms"], out[f"{ch}_kurtosis"] = signal_stats(x)
        if ff is None or x.size < 256 or not np.all(np.isfinite(x)):
            continue
        min_bw = min(bandwidth_factor * float(ff["bpfi"]), 0.24 * fs)
        try:
            f, S, band = envelope_spectrum(
                x,
                fs,
                band=envelope_band,
                min_bandwidth_hz=min_bw,
                return_band=True,
                max_freq=min(fs / 2, 3.0 * float(ff["bpfi"])),
            )
        except (InputError, ParameterError):
            continue
        if band is not None:
            out[f"{ch}_env_band_lo_hz"], out[f"{ch}_env_band_hi_hz"] = band
        for line in _LINES:
            fl = float(ff[line])
            _, a = peak_near(f, S, fl, rel_tol=line_rel_tol)
            sel = (f >= 0.5 * fl) & (f <= 1.5 * fl)
            bg = float(np.median(S[sel])) if np.any(sel) else _NAN
            out[f"{ch}_env_{line}"] = a
            out[f"{ch}_env_{line}_ratio"] = a / bg if bg > 0 else _NAN
    return out
