"""`rotor-twin diagnose`: CWRU recordings end to end (subprocess), other formats, bad input."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rotor_twin.analysis import fault_orders, get_bearing
from rotor_twin.cli import main
from tests.helpers.signals import impulse_train, machine

REPO = Path(__file__).resolve().parents[1]
CWRU = REPO.parent / "shared" / "data" / "cwru"
IR = CWRU / "12k_Drive_End_IR007_0_105.mat"
OR = CWRU / "12k_Drive_End_OR007@6_0_130.mat"
BALL = CWRU / "12k_Drive_End_B007_0_118.mat"
NORMAL = CWRU / "normal_0_97_first_half.mat"
# The CWRU recordings ship beside the repository (../shared/data/cwru) on every machine and in
# CI: their absence is a broken checkout, reported as a failure rather than skipped.
needs_cwru = pytest.mark.usefixtures("cwru_present")


@pytest.fixture
def cwru_present():
    missing = [p.name for p in (IR, OR, BALL, NORMAL) if not p.exists()]
    assert not missing, f"CWRU data missing in {CWRU}: {missing}"


def _exe():
    exe = shutil.which("rotor-twin", path=str(Path(sys.executable).parent))
    return [exe] if exe else [sys.executable, "-m", "rotor_twin"]


def rt(*args, timeout=300):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return subprocess.run(
        _exe() + ["diagnose", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=timeout,
    )


def rt_json(*args):
    p = rt(*args, "--json")
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


# ------------------------------------------------------------------ CWRU, end to end
@needs_cwru
def test_cwru_inner_race_file_is_flagged_inner_not_outer():
    rep = rt_json(IR, "--bearing", "skf6205")
    f = rep["faults"]
    assert f["inner_race"]["level"] == "error"
    assert f["outer_race"]["level"] == "ok"
    assert f["inner_race"]["frequency_hz"] == pytest.approx(5.4152 * rep["shaft_hz"], rel=0.02)
    assert f["inner_race"]["score"] >= 12.0
    assert (
        rep["shaft_hz"] == pytest.approx(1797 / 60, rel=1e-3)
        and "from the file" in rep["speed_source"]
    )
    assert set(f) >= {"outer_race", "inner_race", "ball", "rub"} and f["rub"]["evaluated"] is False
    assert rep["severity"]["zone"] in "ABCD" and rep["severity"]["unit"] == "g"
    assert any(e["fault"] == "inner_race" and e["to"] == "error" for e in rep["timeline"])


@needs_cwru
def test_cwru_outer_race_file_is_flagged_outer_not_inner():
    rep = rt_json(OR, "--bearing", "skf6205")
    f = rep["faults"]
    assert f["outer_race"]["level"] == "error" and f["inner_race"]["level"] == "ok"
    assert f["outer_race"]["frequency_hz"] == pytest.approx(3.5848 * rep["shaft_hz"], rel=0.02)
    assert f["outer_race"]["score"] >= 12.0


@needs_cwru
def test_cwru_healthy_file_has_no_bearing_alarm():
    rep = rt_json(NORMAL, "--bearing", "skf6205", "--fs", "12000")
    for fault in ("outer_race", "inner_race", "ball"):
        assert rep["faults"][fault]["level"] == "ok", fault
    assert not [e for e in rep["timeline"] if e["fault"] in ("outer_race", "inner_race", "ball")]


@needs_cwru
def test_cwru_ball_file_no_race_fault_at_error():
    rep = rt_json(BALL, "--bearing", "skf6205")
    assert rep["faults"]["outer_race"]["level"] != "error"
    assert rep["faults"]["inner_race"]["level"] != "error"
    assert rep["faults"]["ball"]["score"] is None or rep["faults"]["ball"]["score"] < 40


@needs_cwru
def test_cwru_readable_summary_and_custom_geometry(capsys):
    rc = main(
        [
            "diagnose",
            str(IR),
            "--balls",
            "9",
            "--ball-diameter",
            "7.9400",
            "--pitch-diameter",
            "39.0398",
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0
    assert "inner_race  ERROR" in out and "alarm timeline:" in out and "zone" in out
    assert "BPFI 162.1" in out


@needs_cwru
def test_cwru_fan_end_channel_with_the_wrong_bearing_finds_nothing(capsys):
    rc = main(["diagnose", str(IR), "--channel", "FE", "--bearing", "skf6203", "--json"])
    rep = json.loads(capsys.readouterr().out)
    assert rc == 0 and list(rep["channels"]) == ["FE"]
    assert all(rep["faults"][f]["level"] == "ok" for f in ("outer_race", "inner_race", "ball"))


# ------------------------------------------------------------------ bad input: exit 2, one line
def _bad_subprocess(args, key):
    p = rt(*args)
    assert p.returncode == 2, (args, p.stdout, p.stderr)
    assert "Traceback" not in p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("rotor-twin: error:") and key in lines[0], (
        p.stderr
    )


def _bad(args, key, capsys):
    """Same contract, in process (the CLI's main() is what the console script runs; a number
    refused by argparse's type= exits through SystemExit, as under the console script)."""
    try:
        rc = main(["diagnose", *map(str, args)])
    except SystemExit as e:  # argparse: type=arg(rule) refused a value
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2, (args, err)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("rotor-twin: error:") and key in lines[0], err


def test_bad_input_missing_file_exits_2(tmp_path):
    _bad_subprocess([tmp_path / "nope.mat", "--bearing", "skf6205"], "no such file")


@needs_cwru
def test_bad_input_unknown_bearing_exits_2():
    _bad_subprocess([IR, "--bearing", "skf9999"], "--bearing")


@needs_cwru
@pytest.mark.parametrize(
    "args, key",
    [
        (["--channel", "XX", "--bearing", "skf6205"], "--channel"),
        (["--bearing", "nonsense"], "--bearing"),
        (["--bearing", "skf6205", "--fs", "0"], "--fs"),
        (["--bearing", "skf6205", "--fs", "-12000"], "--fs"),
        (["--bearing", "skf6205", "--fs", "abc"], "--fs"),
        (["--bearing", "skf6205", "--rpm", "0"], "--rpm"),
        (["--balls", "9"], "--ball-diameter"),
        (["--bearing", "skf6205", "--balls", "9"], "--balls"),
        (["--balls", "9", "--ball-diameter", "40", "--pitch-diameter", "39"], "--ball-diameter"),
        (["--balls", "2", "--ball-diameter", "4", "--pitch-diameter", "39"], "--balls"),
        ([], "--bearing"),
        (["--bearing", "skf6205", "--window", "60"], "--window"),
        (["--bearing", "skf6205", "--window", "4", "--update", "0.3"], "--update"),
        (["--bearing", "skf6205", "--unit", "furlong"], "--unit"),
    ],
)
def test_bad_input_exit_code_2(args, key, capsys):
    _bad([IR, *args], key, capsys)


@needs_cwru
def test_bad_input_cwru_file_without_sample_rate(capsys):
    _bad([NORMAL, "--bearing", "skf6205"], "--fs", capsys)


def test_bad_input_without_cwru(tmp_path, capsys):
    p = tmp_path / "x.xyz"
    p.write_text("1")
    _bad([p, "--bearing", "paper"], "unknown file type", capsys)
    _bad([tmp_path / "nope.csv", "--bearing", "paper"], "no such file", capsys)
    csv = tmp_path / "r.csv"
    np.savetxt(csv, np.random.default_rng(0).standard_normal((100, 2)), delimiter=",")
    _bad([csv, "--bearing", "paper", "--rpm", "1800"], "--fs", capsys)  # CSV without a time column
    _bad([csv, "--bearing", "paper", "--fs", "1000"], "--rpm", capsys)  # no speed anywhere
    _bad(
        [csv, "--bearing", "paper", "--fs", "1000", "--rpm", "1800"],
        "shorter than the analysis window",
        capsys,
    )


# ------------------------------------------------------------------ other formats (in process)
def _outer_signal(fs, dur, fr, seed=0):
    rng = np.random.default_rng(seed)
    o = fault_orders(get_bearing("skf6205"))
    return machine(fs, dur, fr, rng, noise=0.5) + 2.0 * impulse_train(fs, dur, o["bpfo"] * fr, rng)


def test_csv_and_wav_through_the_cli(tmp_path, capsys):
    fs, fr = 16000.0, 20.0
    x = _outer_signal(fs, 6.0, fr)
    csv = tmp_path / "outer.csv"
    t = np.arange(x.size) / fs
    np.savetxt(
        csv, np.stack([t, x], axis=1), delimiter=",", header="time_s,acc [m/s^2]", comments=""
    )
    assert (
        main(["diagnose", str(csv), "--bearing", "skf6205", "--rpm", str(60 * fr), "--json"]) == 0
    )
    rep = json.loads(capsys.readouterr().out)
    assert rep["fs"] == pytest.approx(fs) and rep["channels"]["acc"]["unit"] == "m/s^2"
    assert (
        rep["faults"]["outer_race"]["level"] == "error"
        and rep["faults"]["inner_race"]["level"] == "ok"
    )
    import scipy.io.wavfile

    wav = tmp_path / "outer.wav"
    scipy.io.wavfile.write(str(wav), int(fs), (x / np.abs(x).max() * 0.9 * 32767).astype(np.int16))
    assert main(["diagnose", str(wav), "--bearing", "6205", "--rpm", str(60 * fr), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["faults"]["outer_race"]["level"] == "error"
    assert (
        rep["severity"]["zone"] is None and "unit" in rep["severity"]["note"]
    )  # WAV: unit unknown
    assert (
        main(
            [
                "diagnose",
                str(wav),
                "--bearing",
                "6205",
                "--rpm",
                str(60 * fr),
                "--unit",
                "g",
                "--json",
            ]
        )
        == 0
    )
    assert json.loads(capsys.readouterr().out)["severity"]["zone"] in "ABCD"


def test_plot_output(tmp_path, capsys):
    fs, fr = 16000.0, 20.0
    csv = tmp_path / "outer.csv"
    x = _outer_signal(fs, 5.0, fr, seed=1)
    np.savetxt(csv, x[:, None], header="acc", comments="")
    png = tmp_path / "out.png"
    assert (
        main(
            [
                "diagnose",
                str(csv),
                "--bearing",
                "skf6205",
                "--rpm",
                str(60 * fr),
                "--fs",
                str(fs),
                "--plot",
                str(png),
            ]
        )
        == 0
    )
    assert png.stat().st_size > 10000 and png.read_bytes()[:4] == b"\x89PNG"
    assert "outer_race  ERROR" in capsys.readouterr().out


def test_run_file_through_the_cli(tmp_path, capsys):
    from rotor_twin.physics.params import load_preset
    from rotor_twin.physics.rotor import Rotor

    path = tmp_path / "outer.npz"
    Rotor(load_preset("outer")).simulate(5.0).save(path)
    assert main(["diagnose", str(path), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["bearing"]["n_balls"] == 8 and rep["channels"]["disk_ax"]["role"] == "disk"
    assert rep["faults"]["outer_race"]["level"] == "error"
    assert rep["faults"]["outer_race"]["sensor"].startswith("bearing_left")
    assert rep["faults"]["inner_race"]["level"] == "ok"
    assert rep["faults"]["rub"]["level"] == "ok" and rep["faults"]["rub"]["sensor"].startswith(
        "disk"
    )
    for s in ("bearing_right_ax", "bearing_right_ay"):
        assert rep["sensors"][s]["outer_race"]["level"] == "ok"
    assert main(["diagnose", str(path), "--channel", "bearing_left_ay", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert (
        list(rep["channels"]) == ["bearing_left_ay"] and rep["faults"]["rub"]["evaluated"] is False
    )
