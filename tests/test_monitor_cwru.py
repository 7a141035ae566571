"""Issue 17 on the CWRU dev set (../shared/data/cwru): the benchmark result, the tacho-less
speed estimate, short records, .mat structs, and the resolution rule for the SKF 6203."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from rotor_twin.analysis import fault_orders, get_bearing
from rotor_twin.analysis.speed import estimate_shaft_speed
from rotor_twin.cli import main
from rotor_twin.io import read_recording
from rotor_twin.io.cwru import NOMINAL_RPM, parse_name
from rotor_twin.monitor import MonitorConfig
from rotor_twin.monitor.monitor import segment_for
from rotor_twin.monitor.offline import DiagnoseConfig, Diagnosis, diagnose, plan_window
from tests.helpers.signals import impulse_train, machine

REPO = Path(__file__).resolve().parents[1]
CWRU = REPO.parent / "shared" / "data" / "cwru"

# The dev set ships beside the repository (its absence is a broken checkout: a failure).
FILES = sorted(p for p in CWRU.glob("*.mat") if parse_name(p.name) is not None)


def test_dev_set_present():
    assert len(FILES) >= 11, f"CWRU dev set missing or incomplete in {CWRU}"


# ------------------------------------------------------------------ the benchmark result
#: dev-set result (docs/monitor.md, "CWRU benchmark"): records, flagged right, reference sees,
#: missed though the reference sees it, wrong-type alarms, no verdict
EXPECTED = {
    "12 kHz drive end, ball": (2, 0, 0, 0, 0, 0),
    "12 kHz drive end, inner race": (2, 1, 2, 1, 0, 0),
    "12 kHz drive end, outer race": (2, 1, 1, 0, 0, 0),
    "12 kHz fan end, ball": (1, 0, 0, 0, 0, 0),
    "12 kHz fan end, inner race": (2, 2, 2, 0, 0, 0),
    "48 kHz drive end, ball": (1, 0, 0, 0, 1, 0),
    "healthy": (1, 0, 0, 0, 0, 0),
}


@pytest.mark.slow
def test_benchmark_dev_set_result(tmp_path):
    # the benchmark as a user runs it (scripts/benchmark_cwru.py), its JSON read back
    out = tmp_path / "benchmark_cwru.json"
    script = REPO / "scripts" / "benchmark_cwru.py"
    r = subprocess.run(
        [sys.executable, str(script), str(CWRU), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads(out.read_text())
    rows = res["records"]
    assert [r["file"] for r in rows] == [f.name for f in FILES]
    tab = {
        t["records"]: (
            t["n"],
            t["flagged_right"],
            t["reference_sees"],
            t["missed_though_reference_sees"],
            t["wrong_type"],
            t["no_verdict"],
        )
        for t in res["table"]
    }
    assert tab == EXPECTED, json.dumps(rows, indent=1)
    by = {r["file"]: r for r in rows}
    # every record gets a verdict; the one without a stored rpm says its speed is estimated
    assert all(r["levels"] is not None for r in rows)
    ir028 = by["12k_Drive_End_IR028_1_3002.mat"]
    assert "estimated" in ir028["speed_source"] and ir028["levels"]["outer_race"] == "ok"
    # the fan-end inner races (lines 1.6 Hz from 5x) are found on the right race
    for f in ("12k_Fan_End_IR007_1_279.mat", "12k_Fan_End_IR021_1_271.mat"):
        assert by[f]["right"] and not by[f]["wrong_type"], by[f]
    # the one wrong-type alarm (48 kHz ball record, outer race): the plain reference sees that
    # BPFO line too (>= 10x the median), so it is evidence in the signal, not an artefact
    b48 = by["48k_Drive_End_B007_0_122.mat"]
    assert b48["wrong_type"] == ["outer_race"] and b48["reference"]["outer_race"] >= 10
    # no ball alarm anywhere without cage sidebands, and none on a race record
    assert not any(r["levels"].get("ball", "ok") != "ok" for r in rows)


# ------------------------------------------------------------------ speed without a tacho
def _stored(path: Path) -> tuple[float | None, dict, dict]:
    d = scipy.io.loadmat(str(path))
    rk = [k for k in d if re.match(r"^X\d+RPM$", k)]
    rpm = float(np.ravel(d[rk[0]])[0]) if rk else None
    chans = {k.split("_")[1]: np.ravel(d[k]).astype(float) for k in d if k.endswith("_time")}
    return rpm, chans, parse_name(path.name)


#: record 279 stores 1732 rpm, but all three accelerometers put the shaft comb at 1772 rpm (the
#: nominal speed at 1 hp): the stored value is inconsistent with the signal (asserted below)
BAD_STORED_RPM = {"12k_Fan_End_IR007_1_279.mat"}


def test_speed_estimate_within_half_a_percent_of_the_stored_rpm():
    checked = 0
    for f in FILES:
        rpm, chans, meta = _stored(f)
        nominal = NOMINAL_RPM[meta["load_hp"]] / 60.0
        fs = 1000.0 * meta["rate_khz"]
        est = estimate_shaft_speed(chans[meta["end"]], fs, nominal_hz=nominal)
        if rpm is None:
            assert est.rpm == pytest.approx(NOMINAL_RPM[meta["load_hp"]], rel=0.02)
            continue
        if f.name in BAD_STORED_RPM:
            others = [estimate_shaft_speed(x, fs, nominal_hz=nominal).rpm for x in chans.values()]
            assert max(others) / min(others) - 1 < 1e-3  # DE, FE, BA agree
            assert abs(est.rpm / rpm - 1) > 0.02 and est.rpm == pytest.approx(1772, rel=0.005)
            continue
        assert est.rpm == pytest.approx(rpm, rel=0.005), (f.name, est, rpm)
        checked += 1
    assert checked >= 9


def test_diagnose_without_stored_rpm_estimates_the_speed(capsys):
    f = CWRU / "12k_Drive_End_IR028_1_3002.mat"
    assert main(["diagnose", str(f), "--bearing", "skf6205", "--json"]) == 2
    assert "--rpm-nominal" in capsys.readouterr().err
    assert main(["diagnose", str(f), "--bearing", "6205", "--rpm-nominal", "1772", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["speed_estimated"] is True and "estimated" in rep["speed_source"]
    assert rep["shaft_hz"] == pytest.approx(1772 / 60, rel=0.02)
    assert main(["diagnose", str(f), "--bearing", "6205", "--rpm-nominal", "1772"]) == 0
    assert "estimated from the signal" in capsys.readouterr().out


# ------------------------------------------------------------------ short records, structs
def test_plan_window_adapts_to_short_records():
    assert plan_window(10.0, None, None).window_s == 4.0
    for dur in (1.3, 2.0, 2.7, 4.5):
        p = plan_window(dur, None, None)
        assert p.adapted and p.window_s + 2 * p.update_s <= dur + 1e-9
        assert p.resolution_hz <= 3.0 + 1e-9
    with pytest.raises(ValueError, match="shorter than the analysis window"):
        plan_window(0.3, None, None)


def test_short_48k_record_gets_a_verdict_and_states_its_resolution(tmp_path, capsys):
    src = CWRU / "48k_Drive_End_B007_0_122.mat"
    d = scipy.io.loadmat(str(src))
    k = next(k for k in d if k.endswith("_DE_time"))
    n = int(1.3 * 48000)
    out = tmp_path / "48k_Drive_End_short.mat"
    scipy.io.savemat(str(out), {k: d[k][:n], k.split("_")[0] + "RPM": d[k.split("_")[0] + "RPM"]})
    assert main(["diagnose", str(out), "--bearing", "skf6205", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["window_adapted"] and rep["n_windows"] >= 3 and rep["resolution_hz"] <= 3.0
    assert main(["diagnose", str(out), "--bearing", "skf6205"]) == 0
    assert "resolution" in capsys.readouterr().out


def test_mat_struct_mfpt_layout(tmp_path, capsys):
    fs, fr = 48828.0, 25.0
    rng = np.random.default_rng(0)
    o = fault_orders(get_bearing("skf6205"))
    x = machine(fs, 3.0, fr, rng, noise=0.5) + 2.0 * impulse_train(fs, 3.0, o["bpfo"] * fr, rng)
    p = tmp_path / "mfpt.mat"
    scipy.io.savemat(str(p), {"bearing": {"gs": x[:, None], "sr": fs, "rate": fr, "load": 270}})
    rec = read_recording(p)
    assert (
        rec.fs == fs and rec.rpm == pytest.approx(60 * fr) and list(rec.channels) == ["bearing.gs"]
    )
    d = diagnose(rec, DiagnoseConfig(bearing="skf6205"))
    assert isinstance(d, Diagnosis) and d.levels()["outer_race"] != "ok"
    assert d.levels()["inner_race"] == "ok" and d.report["variable"] == "bearing.gs"
    assert main(["diagnose", str(p), "--variable", "bearing.gs", "--bearing", "6205"]) == 0
    assert "bearing.gs" in capsys.readouterr().out
    assert main(["diagnose", str(p), "--variable", "bearing.nope", "--bearing", "6205"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "bearing.nope" in err[0] and "bearing.gs" in err[0]


def test_resolution_rule_for_lines_near_shaft_harmonics():
    cfg = MonitorConfig(fs=12000.0, channels=["a"], bearing="skf6203")
    # SKF 6203: BPFO / BPFI 0.053x from 3x / 5x -> >= 3 bins of separation at 29.6 Hz
    o = fault_orders(get_bearing("skf6203"))
    seg = segment_for(o, 29.6, cfg)
    assert 1.0 < seg <= cfg.window_s / 2
    assert abs(o["bpfi"] - 5) * 29.6 * seg >= 3.0 - 1e-9 or seg == cfg.window_s / 2
    # SKF 6205 and the simulator's bearing: lines far from shaft harmonics, 1 s (1 Hz) kept
    assert segment_for(fault_orders(get_bearing("skf6205")), 29.6, cfg) == 1.0
    assert segment_for(fault_orders(get_bearing("paper")), 59.94, cfg) == 1.0
