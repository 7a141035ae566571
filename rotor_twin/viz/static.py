"""The static entities of a twin recording and the colours of every entity.

Series names and colours, point styles, the y-up frames of the 2D views and the stator
clearance circle: logged once (``static=True``) before the data, and again when the geometry
changes.
"""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

from rotor_twin.viz import paths as P
from rotor_twin.viz.config import VizConfig

C_AX = (31, 119, 180)
C_AY = (255, 127, 14)
C_ORBIT = (80, 170, 255)
C_NOW = (255, 255, 255)
C_CONTACT = (230, 30, 30)
C_STATOR = (200, 200, 200)
C_POINCARE = (255, 200, 40)
C_SPECTRUM = (120, 180, 255)
C_MARK = {"1x": (150, 150, 150), "bpfo": (230, 60, 60), "bpfi": (60, 200, 90)}


def circle(center: np.ndarray, radius: float, n: int = 256) -> np.ndarray:
    """``n + 1`` points (closed) of a circle in the plane."""
    a = np.linspace(0.0, 2 * math.pi, n + 1)
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def log_static(rec: rr.RecordingStream, cfg: VizConfig) -> None:
    """Series names/colours, point styles, the y-up frames, the stator circle of ``cfg``."""
    # rerun's 2D views have y down; the twin's y is up
    flip = rr.Transform3D(scale=[1.0, -1.0, 1.0])
    for s in cfg.sensors:
        rec.log(
            P.accel(s),
            rr.SeriesLines(
                names=["ax", "ay"],
                colors=[C_AX, C_AY],
                widths=[1.0, 1.0],
                aggregation_policy="MinMax",
            ),
            static=True,
        )
        rec.log(P.orbit_xy(s), flip, static=True)
        rec.log(
            P.orbit_path(s),
            rr.LineStrips2D.from_fields(colors=[C_ORBIT], radii=rr.Radius.ui_points(1.0)),
            static=True,
        )
        rec.log(
            P.orbit_now(s),
            rr.Points2D.from_fields(colors=[C_NOW], radii=rr.Radius.ui_points(4.0)),
            static=True,
        )
        rec.log(P.poincare_xy(s), flip, static=True)
        rec.log(
            P.poincare_points(s),
            rr.Points2D.from_fields(colors=[C_POINCARE], radii=rr.Radius.ui_points(2.0)),
            static=True,
        )
    rec.log(
        P.SHAFT_SPEED,
        rr.SeriesLines(names=["shaft speed (Hz)"], colors=[(200, 200, 200)]),
        static=True,
    )
    if cfg.has_stator and "disk" in cfg.sensors:
        rec.log(
            P.contact("disk"),
            rr.Points2D.from_fields(colors=[C_CONTACT], radii=rr.Radius.ui_points(2.5)),
            static=True,
        )
        c = np.asarray(cfg.stator_center_m) * P.UM_PER_M
        r = cfg.clearance_m * P.UM_PER_M
        rec.log(
            P.stator("disk"),
            rr.LineStrips2D(
                [circle(c, r)],
                colors=[C_STATOR],
                radii=rr.Radius.ui_points(1.0),
                labels=[f"stator clearance {r:.3g} um"],
                show_labels=False,
            ),
            static=True,
        )
        rec.log(
            P.stator("disk") + "/center",
            rr.Points2D(
                [c],
                colors=[C_STATOR],
                radii=rr.Radius.ui_points(3.0),
                labels=["stator centre"],
                show_labels=False,
            ),
            static=True,
        )
