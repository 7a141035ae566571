"""rotor-twin simulate: run the model offline and write a .npz run file."""

from __future__ import annotations

import sys

HELP = "simulate a preset or config for a duration and write a .npz run file"


def add_arguments(p):
    from rotor_twin.cli._common import SECONDS, SECONDS_OR_ZERO, add_param_arguments

    add_param_arguments(p)
    p.add_argument(
        "--duration",
        type=SECONDS,
        default="2.0",
        metavar="S",
        help="recorded duration in seconds, after the settling time (default 2)",
    )
    p.add_argument(
        "--settle",
        type=SECONDS_OR_ZERO,
        default=None,
        metavar="S",
        help="settling time dropped first (default: sim.settle_s = 0.5 s)",
    )
    p.add_argument(
        "--out",
        default="recordings/run.npz",
        metavar="FILE.npz",
        help="output file (default recordings/run.npz)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar or summary")


def run(args) -> int:
    from rotor_twin.cli._common import params_from_args, warmup_simulator
    from rotor_twin.physics.rotor import Rotor

    params = params_from_args(args)
    duration, settle = args.duration, args.settle
    warmup_simulator()
    rotor = Rotor(params)
    show = not args.quiet and sys.stderr.isatty() and duration > 3
    run_ = rotor.simulate(duration, settle_s=settle, progress=show)
    path = run_.save(args.out)
    if not args.quiet:
        print(summary(run_, path))
    return 0


def summary(run, path=None) -> str:
    """A short human summary of a run: 1x amplitudes, contact, defect lines found."""
    import numpy as np

    from rotor_twin.analysis import envelope_spectrum, order_amplitudes, peak_near
    from rotor_twin.physics.rotor import step_text

    info = run.info
    fs = run.fs
    lines = []
    if path is not None:
        lines.append(f"wrote {path} ({run.duration_s:g} s at {fs:g} Hz, {len(run['t'])} samples)")
    lines.append(
        f"k_b = {info['hertz_stiffness_n_per_m1_5']:.4g} N/m^1.5, RK4 step {step_text(info)}"
    )
    for body in ("disk", "bearing_left", "bearing_right"):
        ox = order_amplitudes(run[f"{body}_x"], run["shaft_angle"], fs=fs)
        oy = order_amplitudes(run[f"{body}_y"], run["shaft_angle"], fs=fs)
        lines.append(
            f"{body:14s} 1x amplitude x {ox[1] * 1e6:7.3f} um, y {oy[1] * 1e6:7.3f} um; "
            f"2x x {ox[2] * 1e6:6.3f} um"
        )
    if run.params["rub.enabled"]:
        lines.append(
            "disk in contact with the stator "
            f"{100 * float(np.mean(run['disk_contact'])):.1f} % of the time"
        )
    ff = info["fault_frequencies_hz"]
    f_r = float(np.mean(run["speed_hz"]))
    if run.duration_s >= 0.5:
        for body in ("bearing_left", "bearing_right"):
            f, S = envelope_spectrum(
                run[f"{body}_ax"], fs, band="kurtogram", min_bandwidth_hz=4 * ff["bpfi_hz"]
            )
            found = []
            for name in ("bpfo", "bpfi"):
                f0 = (
                    ff[f"{name}_hz"] * f_r / run.params["speed_hz"]
                    if run.params["speed_hz"] > 0
                    else 0
                )
                if f0 <= 0:
                    continue
                fp, ap = peak_near(f, S, f0, rel_tol=0.02)
                band = (f > 0.5 * f0) & (f < 1.5 * f0)
                floor = float(np.median(S[band])) if band.any() else 0.0
                if np.isfinite(ap) and floor > 0 and ap > 10 * floor:
                    found.append(f"{name.upper()} {fp:.2f} Hz ({ap / floor:.0f}x background)")
            lines.append(
                f"{body:14s} envelope lines: "
                + (", ".join(found) if found else "none above 10x background")
            )
    return "\n".join(lines)
