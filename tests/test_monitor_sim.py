"""The monitor on the simulator (short version of scripts/validate_monitor.py)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import pytest

from rotor_twin.monitor.validation import healthy_rms, onset, steady
from rotor_twin.physics.params import load_preset
from rotor_twin.physics.rotor import Rotor


def rotor_for(preset: str, updates: Mapping[str, Any]) -> Rotor:
    return Rotor(load_preset(preset).with_updates(dict(updates)))


@pytest.fixture(scope="module")
def noise_rms():
    return healthy_rms(rotor_for, 1.0)


@pytest.mark.parametrize("fault", ["inner", "outer"])
def test_1mm_defect_with_slip_and_noise_is_flagged_error_within_2s_of_the_first_full_window(
    fault, noise_rms
):
    r = onset(rotor_for, fault, 1e-3, noisy=True, lead_s=5.0, after_s=6.5, noise_rms=noise_rms)
    assert r["alarms_before_onset"] == []
    assert r["wrong_alarms"] == []  # inner never called outer and vice versa
    assert r["delay_after_first_full_window_s"] is not None
    assert r["delay_after_first_full_window_s"] <= 2.0, r
    assert r["t_error"]["bearing_right_ax"] is None and r["t_error"]["bearing_right_ay"] is None
    assert r["pass"]


def test_clean_2mm_outer_defect_is_flagged_on_the_left_bearing_only():
    r = onset(rotor_for, "outer", 2e-3, noisy=False, lead_s=5.0, after_s=6.5)
    assert r["pass"], r
    assert all(k.startswith("bearing_left") for k in r["final_alarms"])


@pytest.mark.parametrize("preset", ["healthy", "rub"])
def test_healthy_and_rub_raise_no_bearing_alarm_and_rub_only_on_rub(preset):
    r = steady(rotor_for, preset, 15.0)
    assert r["bearing_alarm_windows"] == 0, r["bearing_alarm_examples"]
    if preset == "rub":
        assert set(r["rub_final"].values()) <= {"warn", "error"} and r["rub_final"]
    else:
        assert r["rub_levels_seen"] == {"disk_ax": ["ok"], "disk_ay": ["ok"]}
    assert r["pass"]
