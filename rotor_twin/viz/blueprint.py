"""The default layout: one column per sensor, alarms and shaft speed along the bottom.

Each sensor column, top to bottom: orbit | Poincaré (side by side), acceleration waveform
(last ``waveform_view_s`` before the time cursor), spectrum, envelope spectrum.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from rotor_twin.viz import paths as P
from rotor_twin.viz.config import VizConfig

__all__ = ["default_blueprint"]

MARK_KEY = " · grey 1x · red BPFO · green BPFI"
_TITLE = {"disk": "disk", "bearing_left": "left bearing", "bearing_right": "right bearing"}


def _bounds(cfg: VizConfig, sensor: str):
    """Initial 2D view (um): the disk around the stator (+-1.6 clearances), a bearing around
    its static equilibrium (+-2.5 bearing clearances); None (auto) when unknown."""
    if sensor == "disk" and cfg.has_stator:
        cx, cy = (v * P.UM_PER_M for v in cfg.stator_center_m)
        r = 1.6 * cfg.clearance_m * P.UM_PER_M
    elif (
        sensor != "disk"
        and cfg.equilibrium_m
        and cfg.bearing_clearance_m
        and sensor in cfg.equilibrium_m
    ):
        cx, cy = (v * P.UM_PER_M for v in cfg.equilibrium_m[sensor])
        r = 2.5 * cfg.bearing_clearance_m * P.UM_PER_M
    else:
        return None
    # the view's own frame has y down (the data frame below it is flipped): bounds in -y
    return rrb.VisualBounds2D(x_range=[cx - r, cx + r], y_range=[-cy - r, -cy + r])


def _column(cfg: VizConfig, s: str):
    title = _TITLE.get(s, s)
    extra = [P.stator(s), P.stator(s) + "/**"] if (s == "disk" and cfg.has_stator) else []
    orbit = rrb.Spatial2DView(
        origin=P.orbit(s), name=f"{title} orbit (um)", visual_bounds=_bounds(cfg, s)
    )
    poincare = rrb.Spatial2DView(
        origin=P.poincare(s),
        contents=["$origin/**", *extra],
        name=f"{title} Poincaré (um)",
        visual_bounds=_bounds(cfg, s),
        time_ranges=rrb.VisibleTimeRange(
            P.TIMELINE,
            start=rrb.TimeRangeBoundary.infinite(),
            end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
        ),
    )
    wave = rrb.TimeSeriesView(
        origin=P.accel(s),
        name=f"{title} acceleration (m/s²)",
        time_ranges=rrb.VisibleTimeRange(
            P.TIMELINE,
            start=rrb.TimeRangeBoundary.cursor_relative(seconds=-cfg.waveform_view_s),
            end=rrb.TimeRangeBoundary.cursor_relative(seconds=0.0),
        ),
        plot_legend=rrb.PlotLegend(corner="RightTop"),
    )
    ch = cfg.spectrum_channel
    spec = rrb.BarChartView(
        origin=P.spectrum(s),
        name=f"{title} spectrum {ch} (m/s²){MARK_KEY}",
        plot_legend=rrb.PlotLegend(visible=False),
    )
    env = rrb.BarChartView(
        origin=P.envelope(s),
        name=f"{title} envelope {ch} ((m/s²)²){MARK_KEY}",
        plot_legend=rrb.PlotLegend(visible=False),
    )
    return rrb.Vertical(
        rrb.Horizontal(orbit, poincare),
        wave,
        spec,
        env,
        row_shares=[3.2, 1.6, 1.6, 1.6],
        name=title,
    )


def default_blueprint(cfg: VizConfig | None = None) -> rrb.Blueprint:
    """The layout sent with every recording (``rr.save``/``connect`` ``default_blueprint``)."""
    cfg = cfg or VizConfig()
    columns = [_column(cfg, s) for s in cfg.sensors]
    bottom = rrb.Horizontal(
        rrb.TextLogView(
            origin=P.ALARMS,
            name="monitor alarms (changes)",
            columns=rrb.TextLogColumns(
                timeline_columns=[rrb.encodings.TimelineColumn(P.TIMELINE)],
                text_log_columns=[
                    rrb.encodings.TextLogColumn("LogLevel"),
                    rrb.encodings.TextLogColumn("EntityPath", visible=False),
                    rrb.encodings.TextLogColumn("Body"),
                ],
            ),
        ),
        rrb.TimeSeriesView(
            origin=P.SHAFT_SPEED, name="shaft speed (Hz)", plot_legend=rrb.PlotLegend(visible=False)
        ),
        column_shares=[2, 1],
    )
    return rrb.Blueprint(
        rrb.Vertical(rrb.Horizontal(*columns), bottom, row_shares=[6, 1.5]),
        rrb.TimePanel(timeline=P.TIMELINE, state="collapsed", play_state="following"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        auto_layout=False,
        auto_views=False,
    )
