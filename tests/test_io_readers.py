"""Readers of rotor_twin.io: CWRU .mat, generic .mat, CSV, WAV, run-file .npz, registry."""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.io
import scipy.io.wavfile

from rotor_twin.errors import InputError, ParameterError
from rotor_twin.io import G0, Recording, read_recording, readers, register_reader
from rotor_twin.io import registry as reg


def _cwru(tmp_path, name="12k_Drive_End_IR007_0_105.mat", n=3000, with_ba=True, rpm=1797):
    rng = np.random.default_rng(0)
    d = {
        "X105_DE_time": rng.standard_normal((n, 1)),
        "X105_FE_time": rng.standard_normal((n, 1)),
        "X105RPM": np.array([[rpm]], dtype=np.uint16),
    }
    if with_ba:
        d["X105_BA_time"] = rng.standard_normal((n, 1))
    p = tmp_path / name
    scipy.io.savemat(str(p), d)
    return p, d


def test_cwru_mat_layout(tmp_path):
    p, d = _cwru(tmp_path)
    rec = read_recording(p)
    assert rec.format == "mat" and rec.meta["layout"] == "cwru"
    assert list(rec.channels) == ["DE", "FE", "BA"]
    np.testing.assert_array_equal(rec.channels["FE"], d["X105_FE_time"].ravel())
    assert rec.units == {"DE": "g", "FE": "g", "BA": "g"}
    assert rec.rpm == 1797.0
    assert rec.fs == 12000.0  # from the "12k" in the name
    assert rec.default_channels == ["DE"]
    assert G0 == 9.80665


def test_cwru_mat_without_rate_in_the_name_needs_fs(tmp_path):
    p, _ = _cwru(tmp_path, name="normal_0_97.mat", with_ba=False)
    rec = read_recording(p)
    assert rec.fs is None and list(rec.channels) == ["DE", "FE"]
    assert read_recording(p, fs=48000).fs == 48000.0
    assert read_recording(tmp_path / "normal_0_97.mat", fs="12000").fs == 12000.0
    p48, _ = _cwru(tmp_path, name="48k_Drive_End_B007_0_122.mat")
    assert read_recording(p48).fs == 48000.0


def test_cwru_mat_with_two_records(tmp_path):
    rng = np.random.default_rng(1)
    d = {
        "X098_DE_time": rng.standard_normal((100, 1)),
        "X099_DE_time": rng.standard_normal((120, 1)),
        "X099_FE_time": rng.standard_normal((120, 1)),
        "X099RPM": np.array([[1772.0]]),
    }
    p = tmp_path / "12k_two.mat"
    scipy.io.savemat(str(p), d)
    rec = read_recording(p)
    assert rec.meta["record"] == "X099" and rec.rpm == 1772.0
    assert (
        "DE" in rec.channels and "FE" in rec.channels and "X098_DE" not in rec.channels
    )  # too short


def test_generic_mat(tmp_path):
    t = np.arange(500) / 1000.0
    p = tmp_path / "x.mat"
    scipy.io.savemat(
        str(p),
        {
            "acc_x": np.sin(t),
            "acc_y": np.cos(t)[:, None],
            "fs": 1000.0,
            "rpm": 600.0,
            "label": "hello",
        },
    )
    rec = read_recording(p)
    assert sorted(rec.channels) == ["acc_x", "acc_y"] and rec.fs == 1000.0 and rec.rpm == 600.0
    assert rec.units["acc_x"] is None


def test_csv_with_header_units_and_time(tmp_path):
    t = np.arange(200) / 5000.0
    a, b = np.sin(2 * np.pi * 50 * t), np.cos(2 * np.pi * 70 * t)
    p = tmp_path / "rec.csv"
    rows = ["time_s,DE [g],acc_y (m/s^2),rpm"] + [
        f"{float(ti)!r},{float(ai)!r},{float(bi)!r},1800"
        for ti, ai, bi in zip(t, a, b, strict=True)
    ]
    p.write_text("\n".join(rows) + "\n")
    rec = read_recording(p)
    assert list(rec.channels) == ["DE", "acc_y"]
    assert rec.units == {"DE": "g", "acc_y": "m/s^2"}
    assert rec.fs == pytest.approx(5000.0) and rec.rpm == 1800.0
    np.testing.assert_allclose(rec.channels["DE"], a, rtol=0, atol=1e-15)


def test_csv_without_header_and_other_delimiters(tmp_path):
    x = np.random.default_rng(2).standard_normal((50, 3))
    p = tmp_path / "plain.csv"
    np.savetxt(p, x, delimiter=";")
    rec = read_recording(p, fs=2000)
    assert list(rec.channels) == ["ch0", "ch1", "ch2"] and rec.fs == 2000.0
    np.testing.assert_allclose(rec.channels["ch2"], x[:, 2])
    p2 = tmp_path / "space.txt"
    np.savetxt(p2, x)
    assert read_recording(p2).channels["ch1"].shape == (50,)
    assert read_recording(p2).fs is None


@pytest.mark.parametrize(
    "content, match",
    [
        ("a,b\n1,2\n3,x\n", "non-numeric"),
        ("a,b\n", "no data"),
        ("a,b\n1,2,3\n", "header"),
        ("", "empty"),
    ],
)
def test_csv_errors(tmp_path, content, match):
    p = tmp_path / "bad.csv"
    p.write_text(content)
    with pytest.raises(InputError, match=match):
        read_recording(p)


def test_wav_int16_stereo_and_float(tmp_path):
    fs = 8000
    t = np.arange(fs) / fs
    stereo = np.stack(
        [0.5 * np.sin(2 * np.pi * 100 * t), 0.25 * np.cos(2 * np.pi * 50 * t)], axis=1
    )
    p = tmp_path / "s.wav"
    scipy.io.wavfile.write(str(p), fs, (stereo * 32767).astype(np.int16))
    rec = read_recording(p)
    assert rec.fs == 8000.0 and list(rec.channels) == ["ch0", "ch1"]
    np.testing.assert_allclose(rec.channels["ch0"], stereo[:, 0], atol=1e-4)
    assert rec.units["ch0"] is None
    p2 = tmp_path / "f.wav"
    scipy.io.wavfile.write(str(p2), 12000, stereo[:, 1].astype(np.float32))
    rec2 = read_recording(p2)
    assert rec2.fs == 12000.0 and rec2.channels["ch0"].max() == pytest.approx(0.25, abs=1e-6)
    bad = tmp_path / "bad.wav"
    bad.write_bytes(b"RIFF0000WAVEjunk")
    with pytest.raises(InputError, match="WAV"):
        read_recording(bad)


def test_run_file_npz(tmp_path):
    n = 1000
    rng = np.random.default_rng(3)
    data = {
        f"{b}_{q}": rng.standard_normal(n)
        for b in ("disk", "bearing_left", "bearing_right")
        for q in ("x", "y", "vx", "vy", "ax", "ay")
    }
    params = {
        "bearing.n_balls": 8,
        "bearing.ball_diameter_m": 0.0238,
        "bearing.pitch_diameter_m": 0.104,
        "rub.enabled": True,
        "rub.clearance_m": 9.5e-6,
    }
    info = {"stator_center_m": [0.0, -1.5e-5]}
    p = tmp_path / "run.npz"
    np.savez(
        p,
        fs=np.float64(25600.0),
        t=np.arange(n) / 25600.0,
        shaft_angle=np.linspace(0, 10, n),
        speed_hz=np.full(n, 60.0),
        disk_contact=np.zeros(n, np.uint8),
        params_json=np.str_(json.dumps(params)),
        info_json=np.str_(json.dumps(info)),
        **data,
    )
    rec = read_recording(p)
    assert rec.fs == 25600.0 and rec.format == "npz"
    assert sorted(rec.channels) == sorted(
        f"{b}_{a}" for b in ("disk", "bearing_left", "bearing_right") for a in ("ax", "ay")
    )
    assert rec.roles["disk_ax"] == "disk" and rec.roles["bearing_left_ay"] == "bearing"
    assert rec.units["disk_ay"] == "m/s^2"
    assert rec.displacement["disk_ax"] == ("disk_x", "disk_y") and "disk_x" in rec.extra
    assert rec.meta["clearance_m"] == 9.5e-6 and rec.meta["stator_center_m"] == (0.0, -1.5e-5)
    assert rec.bearing["n_balls"] == 8 and rec.shaft_angle.shape == (n,)
    params["rub.enabled"] = False  # no stator: no clearance passed on
    np.savez(p, fs=np.float64(25600.0), params_json=np.str_(json.dumps(params)), **data)
    rec = read_recording(p)
    assert "clearance_m" not in rec.meta and rec.displacement == {}


def test_errors_missing_file_unknown_type_bad_fs(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        read_recording(tmp_path / "nope.mat")
    p = tmp_path / "x.xyz"
    p.write_text("1")
    with pytest.raises(InputError, match="unknown file type"):
        read_recording(p)
    good, _ = _cwru(tmp_path)
    for bad in (0, -1, "abc", float("nan")):
        with pytest.raises(ParameterError, match="fs"):
            read_recording(good, fs=bad)
    junk = tmp_path / "junk.mat"
    junk.write_bytes(b"not a mat file at all" * 10)
    with pytest.raises(InputError):
        read_recording(junk)
    with pytest.raises(InputError, match="directory"):
        (tmp_path / "d.csv").mkdir()
        read_recording(tmp_path / "d.csv")


def test_registry_hook_for_new_formats(tmp_path):
    calls = []

    def read_fake(path, fs):
        calls.append((path.name, fs))
        return Recording(
            path=str(path), format="fake", fs=fs or 100.0, channels={"a": np.arange(10.0)}
        )

    try:
        register_reader("fake", (".fake",), read_fake)
        with pytest.raises(ParameterError):
            register_reader("fake", (".fake",), read_fake)  # no silent override
        p = tmp_path / "r.FAKE"
        p.write_text("x")
        rec = read_recording(p, fs=50)
        assert rec.format == "fake" and rec.fs == 50.0 and calls == [("r.FAKE", 50.0)]
        assert readers()["fake"] == (".fake",)
        # directory readers claim by content (as the rosbag2 reader does with metadata.yaml)
        folder = tmp_path / "rec_dir"
        folder.mkdir()
        (folder / "fake.marker").write_text("x")
        register_reader("fakedir", (), read_fake, accepts=lambda q: (q / "fake.marker").is_file())
        assert read_recording(folder).format == "fake"
        assert "bag" in readers()  # rotor_twin.io.bag is registered
    finally:
        reg._READERS.pop("fake", None)
        reg._READERS.pop("fakedir", None)
    assert "fake" not in readers()


def test_recording_checks_lengths():
    with pytest.raises(InputError, match="samples"):
        Recording(path="x", format="t", fs=1.0, channels={"a": np.zeros(5), "b": np.zeros(6)})
    with pytest.raises(InputError, match="no signal"):
        Recording(path="x", format="t", fs=1.0, channels={})
    rec = Recording(path="x", format="t", fs=10.0, channels={"a": [1, 2, 3]})
    assert rec.duration_s == pytest.approx(0.3) and rec.channel("a").dtype == np.float64
    with pytest.raises(ParameterError, match="channel"):
        rec.channel("b")
