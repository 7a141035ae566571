"""Shared helpers of the paper report: the paper's numbers and number formatting."""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np

PAPER_T3 = {  # Table 3 of the paper: theory, numerical (Hz), harmonics 1..4
    "bpfo": ([184.90, 369.79, 554.68, 739.58], [185.10, 370.21, 555.31, 740.22]),
    "bpfi": ([294.64, 589.27, 883.91, 1178.54], [294.99, 589.80, 884.79, 1179.60]),
}
PAPER_PEAKS = {"healthy": 0.000120, "k1": 0.000320, "e1": 0.000328, "e2": 0.000335, "e3": 0.000343}


# ------------------------------------------------------------------ formatting helpers


def _um(v, nd=3):
    return "n/a" if v is None or not np.isfinite(v) else f"{v * 1e6:.{nd}f} µm"


def _pct(v, nd=2):
    return "n/a" if v is None or not np.isfinite(v) else f"{v * 100:+.{nd}f} %"


def _g(v, nd=3):
    return "n/a" if v is None or not np.isfinite(v) else f"{v:.{nd}g}"


def _mean_std(vals):
    v = np.asarray([x for x in vals if np.isfinite(x)], dtype=float)
    if v.size == 0:
        return math.nan, math.nan
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0


def _git_commit(root: Path) -> str:
    try:
        h = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=root,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
        return (h or "unknown") + (" (+ uncommitted changes)" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _linear_transmissibility(params, f_hz):
    """|X_disk / X_bearing| of the disk equation driven by one bearing's motion at f_hz (linear)."""
    k, m, c = (
        params["shaft.stiffness_n_per_m"],
        params["disk.mass_kg"],
        params["disk.damping_n_s_per_m"],
    )
    w = 2 * math.pi * f_hz
    return abs(k / complex(2 * k - m * w * w, c * w))
