"""rotor-twin plot and rotor_twin.plotting: files, contents of the plot data, one-line errors."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from rotor_twin.cli import main

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def run_file(tmp_path_factory):
    from rotor_twin.physics.params import load_preset
    from rotor_twin.physics.rotor import Rotor

    run = Rotor(load_preset("rub_inner")).simulate(0.4, settle_s=0.1)
    path = tmp_path_factory.mktemp("plot") / "run.npz"
    run.save(path)
    return path


def _png_size(path):
    data = path.read_bytes()
    assert data[:8] == PNG
    w, h = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    return w, h


def test_plot_writes_one_readable_page_per_body(run_file, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["plot", str(run_file), "--out", str(out)]) == 0
    printed = capsys.readouterr().out.split()
    for body in ("disk", "bearing_left", "bearing_right"):
        p = out / f"{body}.png"
        assert str(p) in printed
        w, h = _png_size(p)
        assert w > 1500 and h > 700  # 19 x 8.6 in at 110 dpi
        assert p.stat().st_size > 50_000  # not an empty canvas


def test_plot_separate_panels_and_options(run_file, tmp_path):
    out = tmp_path / "sep"
    rc = main(
        [
            "plot",
            str(run_file),
            "--out",
            str(out),
            "--bodies",
            "disk",
            "--separate",
            "--spectrum",
            "acceleration",
            "--fmax",
            "2000",
            "--zoom-revs",
            "3",
            "--orbit-revs",
            "10",
            "--dpi",
            "60",
            "--prefix",
            "a_",
        ]
    )
    assert rc == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["a_disk.png"]
        + [
            f"a_disk_{k}.png"
            for k in ("time", "zoom", "phase", "poincare", "orbit", "spectrum", "envelope")
        ]
    )
    for p in out.iterdir():
        _png_size(p)


def test_body_data_holds_what_the_panels_show(run_file):
    from rotor_twin.plotting import body_data, load_run

    run = load_run(run_file)
    d = body_data(run, "disk", zoom_revs=4, orbit_revs=10)
    info = run.info
    assert d.orbit_center == pytest.approx(tuple(info["stator_center_m"]))
    assert d.clearance_m == run.params["rub.clearance_m"]
    f_r = run.params["speed_hz"]
    assert d.f_r == pytest.approx(f_r, rel=1e-6)
    # one Poincaré point per revolution, zoom and orbit windows as asked
    assert abs(d.pc_x.size - 0.4 * f_r) <= 1
    assert (d.t_zoom[-1] - d.t_zoom[0]) * f_r == pytest.approx(4, abs=0.01)
    assert d.zoom_revs == 4 and d.orbit_revs == 10
    # the direct spectrum of the disk displacement peaks at 1x; its amplitude matches the order
    # amplitude
    i = int(np.argmax(d.spec_a))
    assert d.spec_f[i] == pytest.approx(f_r, abs=2 * (d.spec_f[1] - d.spec_f[0]))
    assert d.summary["x_1x_m"] == pytest.approx(d.spec_a[i], rel=0.2)
    # envelope spectrum covers BPFI and its harmonics; the bearing shows the BPFI line
    b = body_data(run, "bearing_left")
    assert b.env_f[-1] >= 4 * b.bpfi_hz
    k = np.argmin(abs(b.env_f - b.bpfi_hz))
    assert b.env_s[k - 2 : k + 3].max() > 5 * np.median(b.env_s)
    assert b.clearance_m == run.params["bearing.clearance_m"] and b.orbit_center == (0.0, 0.0)
    # decimated full history keeps the extremes of the raw signal
    assert d.a_full_hi.max() == pytest.approx(run["disk_ax"].max())
    assert d.a_full_lo.min() == pytest.approx(run["disk_ax"].min())


@pytest.mark.parametrize(
    "kind", ["missing", "directory", "text", "empty", "foreign_npz", "truncated_zip"]
)
def test_bad_input_is_a_one_line_error(kind, tmp_path, capsys):
    p = tmp_path / "x.npz"
    if kind == "directory":
        p.mkdir()
    elif kind == "text":
        p.write_text("hello\n")
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "foreign_npz":
        np.savez(p, a=np.ones(3))
    elif kind == "truncated_zip":
        np.savez(p, fs=1.0, disk_x=np.ones(1000))
        p.write_bytes(p.read_bytes()[:200])
    rc = main(["plot", str(p), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("rotor-twin: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists() or not any((tmp_path / "o").iterdir())


@pytest.mark.parametrize(
    "args",
    [
        ["--bodies", "rotor"],
        ["--zoom-revs", "0"],
        ["--fmax", "-3"],
        ["--skip", "99"],
        ["--dpi", "x"],
    ],
)
def test_bad_options_are_one_line_errors(run_file, tmp_path, capsys, args):
    rc = main(["plot", str(run_file), "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("rotor-twin: error: "), err


def test_out_is_a_file(run_file, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["plot", str(run_file), "--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_no_pyplot_no_gui_and_physics_analysis_do_not_import_plotting(run_file, tmp_path):
    code = f"""
import sys
import rotor_twin.physics, rotor_twin.analysis, rotor_twin.physics.rotor
assert 'rotor_twin.plotting' not in sys.modules, 'physics/analysis pulled in plotting'
assert 'matplotlib' not in sys.modules, 'physics/analysis pulled in matplotlib'
from rotor_twin.plotting import plot_run, load_run
plot_run(load_run({str(run_file)!r}), {str(tmp_path / 'p')!r}, bodies=('disk',), dpi=40)
assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'
print('ok')
"""
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "MPLBACKEND": "TkAgg"},
    )  # a GUI backend asked for, never used
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
    assert (tmp_path / "p" / "disk.png").exists()
