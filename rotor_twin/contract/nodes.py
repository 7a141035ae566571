"""The nodes' own ROS parameters (besides the model parameters) and the values each node
reports on /diagnostics: part of the topic contract (:mod:`rotor_twin.contract`)."""

from __future__ import annotations

from rotor_twin.contract.topics import DEFAULT_NAMESPACE, NodeParam, SENSORS

__all__ = [
    "TWIN_READY_LOG",
    "TWIN_PARAMS",
    "MONITOR_PARAMS",
    "TWIN_DIAG_VALUES",
    "MONITOR_DIAG_VALUES",
    "STREAM_DIAG_VALUES",
]


#: the start of the twin's log line when it starts streaming (``twin running in <ns>: ...``):
#: ``up --fleet`` starts the next rig once the previous one's twin has said it
TWIN_READY_LOG = "twin running in "

# ----------------------------------------------------------------------------- node parameters
#: Twin node parameters besides the model parameters (every key of physics.params.SPECS is a
#: parameter of the twin node too, with its type; live ones change at the next block boundary).
TWIN_PARAMS: tuple[NodeParam, ...] = (
    NodeParam(
        "block_s",
        float,
        0.05,
        "s",
        "length of a waveform block (rounded to whole samples); the schedule "
        "stays absolute across a change",
        lo=0.01,
        hi=1.0,
        live=True,
    ),
    NodeParam(
        "imu_rate_hz",
        float,
        250.0,
        "Hz",
        "rate of the decimated IMU messages (at most fs / 20)",
        lo=10.0,
        hi=2000.0,
    ),
    NodeParam(
        "joint_rate_hz", float, 100.0, "Hz", "rate of the joint-state messages", lo=50.0, hi=1000.0
    ),
    NodeParam(
        "start_subscribers",
        int,
        0,
        "",
        "before the first block, wait (at most 30 s) until this many subscriptions are "
        "matched on every waveform topic, so readers started first get the stream from t = 0 "
        "(`up` sets it to its recorder, monitor and viewer; 0: wait only for the ones "
        "discovery already knows of, at most 3 s)",
        lo=0,
        hi=100,
    ),
    NodeParam(
        "diagnostics_period_s",
        float,
        1.0,
        "s",
        "period of the twin's /diagnostics",
        lo=0.1,
        hi=10.0,
    ),
    NodeParam(
        "rub_ready_substeps",
        bool,
        True,
        "",
        "when sim.substeps = 0 (auto), choose the time step for the rub "
        "contact even if rub starts disabled, so that enabling rub live stays "
        "accurate (costs ~2x CPU for a "
        "healthy start)",
    ),
    NodeParam(
        "namespace",
        str,
        DEFAULT_NAMESPACE,
        "",
        "the namespace of the topics (read-only: set with --namespace)",
    ),
)
MONITOR_PARAMS: tuple[NodeParam, ...] = (
    NodeParam(
        "bearing",
        str,
        "twin",
        "",
        "bearing geometry for the fault frequencies: 'twin' (read bearing.n_balls, "
        "bearing.ball_diameter_m, bearing.pitch_diameter_m from the twin node) or a catalog name "
        "(paper, skf6205, ...)",
    ),
    NodeParam(
        "axis", str, "y", "", "acceleration axis analysed on every sensor", choices=("x", "y")
    ),
    NodeParam("window_s", float, 4.0, "s", "analysis window", lo=0.5, hi=60.0),
    NodeParam(
        "update_s",
        float,
        0.5,
        "s",
        "evaluation period (window_s / update_s must be an integer)",
        lo=0.05,
        hi=10.0,
    ),
    NodeParam("persistence", int, 3, "", "consecutive windows to raise an alarm", lo=1, hi=100),
    NodeParam(
        "clear_persistence", int, 3, "", "consecutive windows to clear an alarm", lo=1, hi=100
    ),
    NodeParam("detect_ball", bool, True, "", "ball-fault detection (2 x BSF with FTF sidebands)"),
    NodeParam(
        "diagnostics_period_s",
        float,
        1.0,
        "s",
        "period of the monitor's /diagnostics",
        lo=0.1,
        hi=10.0,
    ),
    NodeParam(
        "namespace",
        str,
        DEFAULT_NAMESPACE,
        "",
        "the namespace of the topics (read-only: set with --namespace)",
    ),
)

# ----------------------------------------------------------------------------- diagnostics values
TWIN_DIAG_VALUES = (
    (
        "state",
        "running | runaway | starting | stopped (the final status, published "
        "once when the node stops)",
    ),
    (
        "real_time_factor",
        "simulated seconds per wall-clock second over the last period (1.0 = on schedule)",
    ),
    ("overruns", "blocks ready after their deadline since start (caught up, never dropped)"),
    ("overruns_last_period", "overruns in the last diagnostics period"),
    ("max_lateness_s", "worst lateness of a block since start (s)"),
    ("compute_load", "stepping time / wall time over the last period (fraction of one core)"),
    ("blocks", "blocks published since start"),
    ("sim_time_s", "simulation time of the next sample computed (s; one block ahead)"),
    ("speed_hz", "shaft speed (Hz)"),
    ("fs_hz", "sample rate (Hz)"),
    ("block_s", "block length (s)"),
    (
        "substeps",
        "RK4 steps per sample (with rub on: in samples where the disk touches or "
        "can reach the stator)",
    ),
    (
        "substeps_free",
        "RK4 steps per sample while the disk is clear of the stator (docs/convergence.md)",
    ),
    ("contact_step_fraction", "fraction of the samples since start (or reset) run at `substeps`"),
    ("faults", "active faults (inner_defect, outer_defect, rub) or none"),
    ("publish_queue", "blocks waiting to be published"),
    ("resets", "resets since start"),
    ("last_change", "the last accepted parameter change"),
    ("last_refusal", "the last refused parameter change and why"),
    ("runaway_cause", "the RunawayError message (state runaway only)"),
    *(
        (
            f"samples_{s}",
            f"waveform samples published on <ns>/{s}/waveform since start (resets included)",
        )
        for s in SENSORS
    ),
    (
        "imu_messages",
        "Imu messages published since start, all sensors (0 while nobody subscribes: the "
        "paced topics are sent only to subscribers)",
    ),
    ("joint_state_messages", "JointState messages published since start (as imu_messages)"),
)
MONITOR_DIAG_VALUES = (
    ("fault", "the fault of this status"),
    ("sensor", "the sensor (hardware_id is '<ns>/<sensor>', e.g. /rig2/bearing_left)"),
    ("level", "ok | warn | error (after persistence and hysteresis)"),
    ("raw_level", "what the latest window alone supports"),
    (
        "score",
        "bearing: series score (dB over the noise floor); rub: indicator points; "
        "severity: RMS velocity (mm/s)",
    ),
    ("score_unit", "dB | points | mm/s"),
    ("threshold_warn", "score threshold for WARN"),
    ("threshold_error", "score threshold for ERROR"),
    ("frequency_hz", "bearing: fundamental found; rub: shaft speed"),
    ("expected_frequency_hz", "bearing: kinematic fault frequency at the current speed"),
    ("t_s", "stream time (simulation time) of the window's last sample"),
    ("since_t_s", "stream time at which the level was entered"),
    (
        "evidence",
        "JSON: everything the decision used (lines, sidebands, modulation, indicators...)",
    ),
)
STREAM_DIAG_VALUES = (
    ("state", "waiting | warming_up | monitoring | stale"),
    ("fs_hz", "sample rate read from the waveform t field"),
    ("stream_time_s", "t of the last sample analysed"),
    ("samples", "samples analysed per sensor"),
    ("gaps", "discontinuities found in the t sequence (any sensor)"),
    ("missing_samples", "samples missing in those gaps"),
    ("last_gap", "where the last gap was"),
    (
        "restarts",
        "times the stream restarted at t ~ 0 (twin reset: the new stream went on for 4 blocks "
        "with the old one silent)",
    ),
    (
        "dropped",
        "blocks received but not analysed: unusable (bad fields), duplicated or out of order, or "
        "beyond the backlog kept while the bearing geometry was unknown",
    ),
    (
        "foreign",
        "blocks from t ~ 0 interleaved with the running stream (another publisher on the "
        "topic, e.g. a second twin started in the namespace before it refused): ignored",
    ),
    ("lag_s", "ROS time now minus stamp of the last sample analysed"),
    ("speed_hz", "shaft speed (Hz) over the last block: the disk waveform's shaft_angle"),
    ("bearing", "bearing geometry used for the fault frequencies"),
    ("evaluations", "monitor evaluations so far"),
)
