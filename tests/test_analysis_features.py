import io
import json
import math

import numpy as np
import pytest
from scipy.signal import fftconvolve

from rotor_twin.analysis import CATALOG, FEATURE_KEYS, fault_orders, run_features

FS = 25600.0
F_SHAFT = 50.0


def synthetic_run(seed=0, T=1.0):
    n = int(T * FS)
    t = 0.5 + np.arange(n) / FS  # run files start after settling
    phi = 2 * np.pi * F_SHAFT * t + 0.2
    rng = np.random.default_rng(seed)
    sag = -2e-5
    disk_x = 1e-5 * np.cos(phi) + 2e-6 * np.cos(2 * phi + 0.5) + 1e-6 * np.cos(0.5 * phi)
    disk_y = sag + 1e-5 * np.sin(phi) + 0.5e-6 * np.cos(phi / 3) + 3e-7 * np.cos(3 * phi)
    center = (0.0, sag)
    r = np.hypot(disk_x - center[0], disk_y - center[1])
    contact = (r > 1.15e-5).astype(np.uint8)
    # outer-race impacts at BPFO exciting a 3 kHz resonance
    bpfo = fault_orders(CATALOG["paper"])["bpfo"] * F_SHAFT
    imp = np.zeros(n)
    imp[np.round(np.arange(0.002, T, 1 / bpfo) * FS).astype(int)] = 1.0
    tt = np.arange(int(0.02 * FS)) / FS
    h = np.exp(-0.05 * 2 * np.pi * 3000 * tt) * np.sin(2 * np.pi * 3000 * tt)
    b = fftconvolve(imp, h)[:n]
    b = 10 * b / b.std() + 10 * rng.standard_normal(n)
    params = {
        "bearing.n_balls": 8,
        "bearing.ball_diameter_m": 23.8e-3,
        "bearing.pitch_diameter_m": 104e-3,
        "rub.clearance_m": 1.15e-5,
        "speed_hz": F_SHAFT,
    }
    info = {"stator_center_m": list(center)}
    return {
        "fs": np.float64(FS),
        "t": t,
        "shaft_angle": phi,
        "speed_hz": np.full(n, F_SHAFT),
        "disk_x": disk_x,
        "disk_y": disk_y,
        "disk_contact": contact,
        "bearing_left_ax": b,
        "disk_ax": 2.0 * rng.standard_normal(n),
        "params_json": np.str_(json.dumps(params)),
        "info_json": np.str_(json.dumps(info)),
    }


def test_run_features_values():
    run = synthetic_run()
    row = run_features(run)
    assert tuple(row) == FEATURE_KEYS
    assert row["fs_hz"] == FS and row["duration_s"] == pytest.approx(1.0)
    assert row["speed_mean_hz"] == pytest.approx(F_SHAFT)
    assert row["bpfo_hz"] == pytest.approx(3.0846 * F_SHAFT, rel=1e-4)
    assert row["disk_x_1x_m"] == pytest.approx(1e-5, rel=5e-3)
    assert row["disk_x_2x_m"] == pytest.approx(2e-6, rel=5e-3)
    assert row["disk_x_0.5x_m"] == pytest.approx(1e-6, rel=5e-3)
    assert row["disk_y_1x_m"] == pytest.approx(1e-5, rel=5e-3)
    assert row["disk_y_0.333x_m"] == pytest.approx(0.5e-6, rel=5e-3)
    assert row["disk_y_3x_m"] == pytest.approx(3e-7, rel=1e-2)
    assert row["disk_x_3x_m"] < 1e-8
    # radius about the stator centre, not about the mean position
    assert row["radius_reference"] == "stator"
    r = np.hypot(run["disk_x"], run["disk_y"] + 2e-5)
    assert row["disk_peak_radius_m"] == pytest.approx(r.max())
    assert row["contact_fraction"] == pytest.approx(run["disk_contact"].mean())
    assert row["rub_class"] == "partial"
    # envelope: the BPFO line stands out on the bearing, not on the disk (pure noise)
    assert row["bearing_left_ax_env_bpfo_ratio"] > 10
    assert row["bearing_left_ax_env_bpfi_ratio"] < 3
    assert row["disk_ax_env_bpfo_ratio"] < 3
    lo, hi = row["bearing_left_ax_env_band_lo_hz"], row["bearing_left_ax_env_band_hi_hz"]
    assert hi - lo >= 4 * row["bpfi_hz"] * 0.999
    # statistics
    assert row["disk_ax_rms"] == pytest.approx(2.0, rel=0.02)
    assert row["disk_ax_kurtosis"] == pytest.approx(3.0, abs=0.1)
    assert row["bearing_left_ax_kurtosis"] > 3.3


def test_run_features_from_npz_file():
    buf = io.BytesIO()
    np.savez(buf, **synthetic_run())
    buf.seek(0)
    with np.load(buf) as z:
        row = run_features(z)
    assert row["disk_x_1x_m"] == pytest.approx(1e-5, rel=5e-3)
    assert row["bearing_left_ax_env_bpfo_ratio"] > 10


def test_run_features_tolerates_missing_keys():
    run = synthetic_run()
    for k in ("shaft_angle", "disk_contact", "info_json", "params_json", "disk_ax"):
        del run[k]
    row = run_features(run, geometry="paper")
    assert tuple(row) == FEATURE_KEYS
    # angle integrated from speed_hz: the amplitudes stay right
    assert row["disk_x_1x_m"] == pytest.approx(1e-5, rel=5e-3)
    assert row["radius_reference"] == "mean"
    assert row["rub_class"] is None and math.isnan(row["contact_fraction"])
    assert math.isnan(row["disk_ax_rms"]) and math.isnan(row["disk_ax_env_bpfo"])
    assert row["bearing_left_ax_env_bpfo_ratio"] > 10
    # almost nothing: only fs and one channel
    row = run_features({"fs": FS, "disk_ax": np.random.default_rng(1).standard_normal(1000)})
    assert tuple(row) == FEATURE_KEYS
    assert math.isnan(row["disk_x_1x_m"]) and row["disk_ax_rms"] > 0
