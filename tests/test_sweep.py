"""rotor-twin sweep / bifurcation: grids, validation, local and Dask execution, tables."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rotor_twin.cli import main
from rotor_twin.errors import InputError, ParameterError
from rotor_twin.sweep import grid_points, parse_vary, parse_varies, read_table, write_table

KC = "rub.stiffness_n_per_m"
ECC = "unbalance.eccentricity_m"


# ------------------------------------------------------------------ grid parsing


def test_parse_vary_forms():
    v = parse_vary(f"{KC}=1e10:3e10:3")
    assert v.key == KC and v.values == (1e10, 2e10, 3e10)
    assert parse_vary(f"{ECC}=4.7e-5,5e-5,6e-5").values == (4.7e-5, 5e-5, 6e-5)
    lg = parse_vary(f"{KC}=1e9:1e11:3:log").values
    assert lg[0] == 1e9 and lg[-1] == 1e11 and lg[1] == pytest.approx(1e10)
    assert (
        parse_vary("speed_hz=20:200:400").values[-1] == 200.0
        and len(parse_vary("speed_hz=20:200:400")) == 400
    )
    assert parse_vary("bearing.n_balls=6:10:3").values == (6, 8, 10)
    assert all(isinstance(x, int) for x in parse_vary("bearing.n_balls=6:10:3").values)
    assert parse_vary("speed_hz=50:50:1").values == (50.0,)


@pytest.mark.parametrize(
    "item, words",
    [
        ("rub.stifness_n_per_m=1:2:3", ["rub.stifness_n_per_m", "did you mean", KC]),
        ("nope=1:2:3", ["nope", "unknown parameter"]),
        (f"{KC}=1e10:3e10:0", [KC, "count", ">= 1"]),
        (f"{KC}=1e10:3e10:-2", [KC, "count"]),
        (f"{KC}=1e10:3e10:2.5", [KC, "count", "integer"]),
        (f"{KC}=abc:3e10:3", [KC, "start", "not a number"]),
        (f"{KC}=1e10:x:3", [KC, "stop", "not a number"]),
        (f"{KC}=1e10:nan:3", [KC, "finite"]),
        (f"{KC}=1e10:3e10", ["start:stop:count"]),
        (f"{KC}", ["key=start:stop:count"]),
        (f"{KC}=1e10,,2e10", [KC, "empty"]),
        ("rub.friction=0:5:3", ["rub.friction", "2.5", "[0, 2]"]),
        ("rub.enabled=0:1:2", ["rub.enabled", "numeric"]),
        ("inner_defect.bearing=0:1:2", ["inner_defect.bearing", "numeric"]),
        ("bearing.n_balls=6:9:3", ["bearing.n_balls", "integer"]),
        (f"{KC}=1e10:2e10:1", [KC, "count 1"]),
        (f"{KC}=0:1e10:3:log", ["log", "> 0"]),
    ],
)
def test_parse_vary_errors_name_the_field(item, words):
    with pytest.raises((InputError, ParameterError)) as ei:
        parse_vary(item)
    msg = str(ei.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)


def test_grid_is_the_cartesian_product_first_vary_outermost():
    vs = parse_varies([f"{KC}=1e10:2e10:2", f"{ECC}=4e-5,5e-5,6e-5"])
    pts = grid_points(vs)
    assert len(pts) == 6
    assert (
        pts[0] == {KC: 1e10, ECC: 4e-5}
        and pts[1] == {KC: 1e10, ECC: 5e-5}
        and pts[3] == {KC: 2e10, ECC: 4e-5}
    )
    with pytest.raises(InputError, match="already swept"):
        parse_varies([f"{KC}=1:2:2", f"{KC}=3:4:2"])
    with pytest.raises(InputError, match="also fixed by --set"):
        parse_varies([f"{KC}=1:2:2"], {KC: "5"})


def test_table_roundtrip_parquet_and_npz(tmp_path):
    rows = [
        {"run_index": 0, KC: 1e10, "status": "ok", "error": "", "x": 1.5, "cls": "partial", "n": 3},
        {
            "run_index": 1,
            KC: 2e10,
            "status": "runaway",
            "error": "ran away",
            "x": math.nan,
            "cls": None,
            "n": None,
        },
    ]
    for ext in ("parquet", "npz"):
        p = write_table(rows, tmp_path / f"t.{ext}", {"hello": 1})
        cols, meta = read_table(p)
        assert meta == {"hello": 1}
        assert list(cols) == ["run_index", KC, "status", "error", "x", "cls", "n"]
        assert cols["run_index"].dtype == np.int64 and list(cols[KC]) == [1e10, 2e10]
        assert list(cols["status"]) == ["ok", "runaway"] and list(cols["cls"]) == ["partial", ""]
        assert cols["x"][0] == 1.5 and math.isnan(cols["x"][1]) and math.isnan(cols["n"][1])


# ------------------------------------------------------------------ the sweep command

SWEEP = [
    "sweep",
    "--preset",
    "rub",
    "--vary",
    f"{KC}=1e10:3e10:2",
    "--vary",
    f"{ECC}=4.7e-5,6e-5",
    "--duration",
    "0.25",
    "--settle",
    "0.1",
    "--quiet",
]


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    p = d / "s.parquet"
    assert main([*SWEEP, "--jobs", "2", "--out", str(p)]) == 0
    return read_table(p)


def test_sweep_rows_features_and_parameters(local_sweep):
    from rotor_twin.analysis import FEATURE_KEYS

    cols, meta = local_sweep
    assert list(cols["run_index"]) == [0, 1, 2, 3]
    assert list(cols[KC]) == [1e10, 1e10, 3e10, 3e10] and list(cols[ECC]) == [
        4.7e-5,
        6e-5,
        4.7e-5,
        6e-5,
    ]
    assert set(FEATURE_KEYS) <= set(cols)
    assert list(cols["status"]) == ["ok"] * 4
    for k in (
        "disk_x_1x_m",
        "disk_x_2x_m",
        "disk_x_3x_m",
        "disk_x_0.5x_m",
        "disk_peak_radius_m",
        "contact_fraction",
        "bearing_left_ax_rms",
        "bearing_left_ax_kurtosis",
        "disk_ax_env_bpfi",
        "bearing_left_ax_env_bpfo",
    ):
        assert np.all(np.isfinite(cols[k])), k
    assert np.all(cols["contact_fraction"] > 0)  # rub preset: the disk touches
    assert np.all(cols["duration_s"] == pytest.approx(0.25))
    # the 1x grows with the eccentricity at both stiffnesses
    x1 = cols["disk_x_1x_m"]
    assert x1[1] > x1[0] and x1[3] > x1[2]
    assert (
        meta["vary"][0]["key"] == KC
        and meta["base_params"]["rub.enabled"] is True
        and meta["n_runs"] == 4
    )


def test_sweep_npz_equals_parquet_and_serial_equals_parallel(local_sweep, tmp_path):
    p = tmp_path / "s.npz"
    assert main([*SWEEP, "--jobs", "1", "--out", str(p)]) == 0
    a, _ = local_sweep
    b, _ = read_table(p)
    _same_results(a, b)


def _same_results(a, b):
    assert set(a) == set(b)
    for k in a:
        if k in ("sim_wall_s", "feature_wall_s", "sim_cpu_s", "feature_cpu_s"):
            continue
        if a[k].dtype.kind == "f":
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
        else:
            assert list(a[k]) == list(b[k]), k


def test_runaway_points_become_rows_not_crashes(tmp_path):
    p = tmp_path / "r.npz"
    rc = main(
        [
            "sweep",
            "--preset",
            "healthy",
            "--vary",
            "speed_hz=60,190",
            "--set",
            "sim.runaway_clearances=2",
            "--duration",
            "0.2",
            "--settle",
            "0.2",
            "--jobs",
            "1",
            "--quiet",
            "--out",
            str(p),
        ]
    )
    assert rc == 0
    cols, _ = read_table(p)
    assert list(cols["status"]) == ["ok", "runaway"]
    assert "ran away" in cols["error"][1] and cols["error"][0] == ""
    assert np.isfinite(cols["disk_x_1x_m"][0]) and np.isnan(cols["disk_x_1x_m"][1])


@pytest.mark.parametrize(
    "args, words",
    [
        (["--vary", "nope=1:2:3"], ["nope"]),
        (["--vary", f"{KC}=1:2:0"], ["count"]),
        (["--vary", f"{KC}=a:2:3"], ["start"]),
        ([], ["--vary"]),
        (["--vary", f"{KC}=1e10:2e10:2", "--set", f"{KC}=3e10"], ["--set"]),
        (["--vary", f"{KC}=1e10:2e10:2", "--jobs", "0"], ["--jobs"]),
        (["--vary", f"{KC}=1e10:2e10:2", "--duration", "0"], ["--duration"]),
        (["--vary", f"{KC}=1e10:2e10:2", "--out-ext", "csv"], ["--out"]),
        (["--vary", "inner_defect.width_m=1e-3:3e-2:2"], ["inner_defect.width_m", "grid point"]),
    ],
)
def test_sweep_errors_are_one_line(args, words, tmp_path, capsys):
    out = tmp_path / ("x.csv" if "--out-ext" in args else "x.npz")
    args = [a for a in args if a not in ("--out-ext", "csv")]
    rc = main(["sweep", "--preset", "rub", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("rotor-twin: error: ") and err.count("\n") == 1, err
    for w in words:
        assert w in err
    assert not out.exists()


def test_sweep_on_a_dask_cluster_gives_the_local_results(local_sweep, tmp_path):
    from dask.distributed import LocalCluster

    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    ) as cl:
        p = tmp_path / "d.parquet"
        assert main([*SWEEP, "--scheduler", cl.scheduler_address, "--out", str(p)]) == 0
        b, meta = read_table(p)
        assert meta["scheduler"] == cl.scheduler_address
        # bifurcation through the same cluster
        png = tmp_path / "bif.png"
        assert (
            main(
                [
                    "bifurcation",
                    "--preset",
                    "rub",
                    "--vary",
                    "speed_hz=40:60:2",
                    "--duration",
                    "0.2",
                    "--settle",
                    "0.1",
                    "--scheduler",
                    cl.scheduler_address,
                    "--quiet",
                    "--out",
                    str(png),
                ]
            )
            == 0
        )
    _same_results(local_sweep[0], b)
    assert png.exists() and png.with_suffix(".npz").exists()


def test_unreachable_scheduler_is_a_one_line_error(tmp_path, capsys):
    rc = main(
        [
            *SWEEP,
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--connect-timeout",
            "2",
            "--out",
            str(tmp_path / "x.npz"),
        ]
    )
    err = capsys.readouterr().err
    assert rc == 2 and "--scheduler" in err and err.count("\n") == 1, err


# ------------------------------------------------------------------ bifurcation


def test_bifurcation_png_and_data(tmp_path, capsys):
    png = tmp_path / "bif.png"
    rc = main(
        [
            "bifurcation",
            "--preset",
            "rub",
            "--vary",
            "speed_hz=40:80:3",
            "--duration",
            "0.25",
            "--settle",
            "0.1",
            "--jobs",
            "2",
            "--out",
            str(png),
        ]
    )
    assert rc == 0
    assert "3 values" in capsys.readouterr().out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(png.with_suffix(".npz")) as z:
        assert str(z["key"]) == "speed_hz" and str(z["unit"]) == "Hz"
        assert list(z["values"]) == [40.0, 60.0, 80.0] and list(z["status"]) == ["ok"] * 3
        n = z["n_points"]
        # one point per revolution of the recorded 0.25 s
        assert list(n) == [pytest.approx(0.25 * f, abs=1) for f in (40, 60, 80)]
        assert z["x_m"].size == n.sum() == z["index"].size == z["vx_m_per_s"].size
        assert np.all(np.abs(z["x_m"]) < 20e-6)  # bounded by the clearance region
        assert list(np.bincount(z["index"])) == list(n)


def test_bifurcation_revs_option(tmp_path):
    png = tmp_path / "b.png"
    assert (
        main(
            [
                "bifurcation",
                "--preset",
                "healthy",
                "--set",
                "bearing.model=linear",
                "--vary",
                "speed_hz=40,80",
                "--revs",
                "12",
                "--settle",
                "0.3",
                "--jobs",
                "1",
                "--quiet",
                "--out",
                str(png),
            ]
        )
        == 0
    )
    with np.load(png.with_suffix(".npz")) as z:
        assert list(z["n_points"]) == [pytest.approx(12, abs=1)] * 2
        # linear bearings, no rub: a period-1 response, all points of one speed coincide (with Hertz
        # bearings the varying compliance at BPFO makes it quasi-periodic)
        x = z["x_m"][z["index"] == 0]
        assert np.ptp(x) < 0.05 * np.abs(x).max() + 1e-7


@pytest.mark.parametrize(
    "args, word",
    [
        (["--vary", "speed_hz=40:60:2", "--vary", f"{KC}=1e10:2e10:2"], "exactly one"),
        (["--vary", "speed_hz=40:60:2", "--out-jpg"], ".png"),
        (["--vary", "speed_hz=40:60:2", "--angle", "x"], "--angle"),
    ],
)
def test_bifurcation_errors(args, word, tmp_path, capsys):
    out = tmp_path / ("b.jpg" if "--out-jpg" in args else "b.png")
    args = [a for a in args if a != "--out-jpg"]
    rc = main(["bifurcation", *args, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and word in err and err.count("\n") == 1, err
