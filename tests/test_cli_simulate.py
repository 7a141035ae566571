import json

import numpy as np
import pytest

from rotor_twin.physics.runfile import Run

BODIES = ("disk", "bearing_left", "bearing_right")


def test_simulate_writes_the_documented_npz(cli, tmp_path):
    out = tmp_path / "run.npz"
    r = cli(
        "simulate",
        "--preset",
        "rub_inner",
        "--duration",
        "0.6",
        "--set",
        "rub.friction=0.2",
        "--out",
        out,
    )
    assert r.returncode == 0, r.stderr
    assert "1x amplitude" in r.stdout and "contact" in r.stdout and str(out) in r.stdout
    with np.load(out) as z:
        keys = set(z.files)
        assert float(z["fs"]) == 25600.0
        n = len(z["t"])
        assert n == round(0.6 * 25600)
        assert z["t"][0] == pytest.approx(0.5)  # the settling time is dropped, time runs on
        params = json.loads(str(z["params_json"]))
        assert params["rub.friction"] == 0.2 and params["inner_defect.enabled"] is True
        info = json.loads(str(z["info_json"]))
        assert info["hertz_stiffness_n_per_m1_5"] == pytest.approx(1.6e10, rel=0.03)
    for b in BODIES:
        for q in ("x", "y", "vx", "vy", "ax", "ay"):
            assert f"{b}_{q}" in keys
    assert {"shaft_angle", "speed_hz", "disk_contact"} <= keys
    run = Run.load(out)
    assert run.params["rub.friction"] == 0.2 and run.duration_s == pytest.approx(0.6)


def test_config_file_and_set(cli, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text('preset = "outer"\nspeed_hz = 40.0\n[outer_defect]\nwidth_m = 3e-3\n')
    out = tmp_path / "o.npz"
    r = cli("simulate", "--config", cfg, "--duration", "0.2", "--out", out, "--quiet")
    assert r.returncode == 0, r.stderr
    run = Run.load(out)
    assert run.params["speed_hz"] == 40.0 and run.params["outer_defect.width_m"] == 3e-3
    assert np.mean(run["speed_hz"]) == pytest.approx(40.0)


@pytest.mark.parametrize(
    "args,needle",
    [
        (["--preset", "nope"], "preset = 'nope'"),
        (["--set", "disk.mass_kg=-3"], "disk.mass_kg = -3"),
        (["--set", "rub.clearance_m=0"], "rub.clearance_m = 0"),
        (["--set", "speed_hz=nan"], "speed_hz = nan"),
        (["--set", "inner_defect.bearing=middle"], "inner_defect.bearing = 'middle'"),
        (["--set", "nonsense=1"], "nonsense = '1': unknown parameter"),
        (["--set", "rub.friction"], "expected key=value"),
        (["--duration", "-1"], "--duration = '-1'"),
        (["--config", "/nonexistent.toml"], "no such file"),
        (["--out", "x.txt"], "must end in .npz"),
    ],
)
def test_bad_input_is_one_line_exit_2(cli, tmp_path, args, needle):
    r = cli("simulate", "--duration", "0.05", *args, cwd=tmp_path)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rotor-twin: error: ")
    assert needle in lines[0]


def test_presets_and_params(cli):
    r = cli("presets")
    assert r.returncode == 0
    for name in ("healthy", "rub", "inner", "outer", "rub_inner", "rub_outer"):
        assert name in r.stdout
    r = cli("params", "rub_outer")
    assert r.returncode == 0
    assert "rub.stiffness_n_per_m" in r.stdout and "N/m" in r.stdout and "BPFO" in r.stdout
    r = cli("params", "healthy", "--toml")
    assert r.returncode == 0 and "[rub]" in r.stdout
    r = cli("params", "healthy", "--json")
    assert json.loads(r.stdout)["derived"]["substeps"] >= 2


def test_python_api_in_two_lines():
    from rotor_twin import Rotor, load_preset

    run = Rotor(load_preset("outer")).simulate(0.1)
    assert run["bearing_left_ax"].shape == (2560,)


@pytest.mark.parametrize("content", [b"", b"PK\x03\x04garbage", b"not a zip at all"])
def test_run_load_refuses_bad_files_with_input_error(tmp_path, content):
    from rotor_twin.errors import InputError

    f = tmp_path / "bad.npz"
    f.write_bytes(content)
    with pytest.raises(InputError, match="not a rotor_twin run file"):
        Run.load(f)
