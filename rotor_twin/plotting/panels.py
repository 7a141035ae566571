"""Panels: each function draws one view of a :class:`BodyData` onto a matplotlib Axes.

Display units: acceleration m/s^2, displacement um, velocity mm/s, frequency Hz, time s.
"""

from __future__ import annotations

import math

import numpy as np

from rotor_twin.plotting.data import BodyData

UM = 1e6  # m -> um
MMS = 1e3  # m/s -> mm/s

C_TRACE = "#1f4e79"
C_POINT = "#c0392b"
C_HARM = "#7f7f7f"
C_BPFO = "#d35400"
C_BPFI = "#1e8449"
C_CLEAR = "#8e44ad"

PANELS = ("time", "zoom", "phase", "poincare", "orbit", "spectrum", "envelope")
PANEL_TITLES = {
    "time": "x acceleration",
    "zoom": "x acceleration (zoom)",
    "phase": "phase portrait (x, x')",
    "poincare": "Poincaré section (1/rev)",
    "orbit": "shaft-centre orbit",
    "spectrum": "spectrum of x",
    "envelope": "envelope spectrum of x acceleration",
}


def _finish(ax, title, show_title=True):
    if show_title:
        ax.set_title(title, fontsize=9)
    # few ticks: tick artists dominate the drawing time of many-panel pages
    ax.locator_params(axis="x", nbins=5)
    if ax.get_yscale() == "linear":
        ax.locator_params(axis="y", nbins=5)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.tick_params(labelsize=7.5)


def _empty(ax, msg):
    ax.text(
        0.5, 0.5, msg, ha="center", va="center", transform=ax.transAxes, fontsize=8, color="0.4"
    )


def draw_time(ax, d: BodyData, color=C_TRACE, show_title=True):
    """Full acceleration history (min/max envelope when decimated)."""
    if d.a_full_lo is d.a_full_hi:
        ax.plot(d.t_full, d.a_full_lo, color=color, lw=0.5)
    else:
        ax.fill_between(d.t_full, d.a_full_lo, d.a_full_hi, color=color, lw=0.3, alpha=0.9)
    ax.set_xlabel("time [s]", fontsize=8)
    ax.set_ylabel("x acceleration [m/s²]", fontsize=8)
    if d.t_zoom.size:
        ax.axvspan(d.t_zoom[0], d.t_zoom[-1], color="#f1c40f", alpha=0.25, lw=0)
    ax.margins(x=0)
    _finish(ax, PANEL_TITLES["time"], show_title)


def draw_zoom(ax, d: BodyData, color=C_TRACE, show_title=True):
    """Raw acceleration over the last few revolutions, revolution marks as ticks."""
    if not d.t_zoom.size:
        _empty(ax, "record too short")
    else:
        ax.plot(d.t_zoom, d.a_zoom, color=color, lw=0.7)
        ax.margins(x=0)
        if d.f_r > 0:
            t0 = d.t_zoom[0]
            _vline_labels(
                ax,
                [t0 + k / d.f_r for k in range(d.zoom_revs + 1)],
                [""] * (d.zoom_revs + 1),
                C_HARM,
                ls=":",
                lw=0.4,
                alpha=1.0,
            )
    ax.set_xlabel("time [s]", fontsize=8)
    ax.set_ylabel("x acceleration [m/s²]", fontsize=8)
    _finish(ax, f"{PANEL_TITLES['zoom']}, last {d.zoom_revs} rev", show_title)


def draw_phase(ax, d: BodyData, color=C_TRACE, show_title=True):
    """x vs x' over the last revolutions, with the Poincaré points on top."""
    ax.plot(d.ph_x * UM, d.ph_v * MMS, color=color, lw=0.35, alpha=0.8)
    if d.pc_x.size:
        ax.plot(d.pc_x * UM, d.pc_v * MMS, ".", color=C_POINT, ms=2.5)
    ax.set_xlabel(f"x − x_ref [µm] (ref: {d.orbit_center_label})", fontsize=8)
    ax.set_ylabel("x' [mm/s]", fontsize=8)
    _finish(ax, f"{PANEL_TITLES['phase']}, last {d.orbit_revs} rev", show_title)


def draw_poincare(ax, d: BodyData, color=C_POINT, show_title=True):
    """Once-per-revolution samples of (x, x') over the whole record."""
    if not d.pc_x.size:
        _empty(ax, "fewer than one revolution")
    else:
        ax.plot(d.pc_x * UM, d.pc_v * MMS, ".", color=color, ms=3 if d.pc_x.size < 300 else 1.5)
        # keep a little room around a single-point (periodic-1) section
        if np.ptp(d.pc_x) < 1e-9 and np.ptp(d.pc_v) < 1e-6:
            ax.set_xlim(d.pc_x[0] * UM - 1, d.pc_x[0] * UM + 1)
            ax.set_ylim(d.pc_v[0] * MMS - 1, d.pc_v[0] * MMS + 1)
    ax.set_xlabel("x − x_ref [µm]", fontsize=8)
    ax.set_ylabel("x' [mm/s]", fontsize=8)
    _finish(ax, f"{PANEL_TITLES['poincare']}, {d.pc_x.size} points", show_title)


def draw_orbit(ax, d: BodyData, color=C_TRACE, show_title=True):
    """(x, y) about the reference centre with the clearance circle, equal axes."""
    ax.plot(d.orb_x * UM, d.orb_y * UM, color=color, lw=0.4, alpha=0.85)
    lim = float(np.max(np.hypot(d.orb_x, d.orb_y))) * UM if d.orb_x.size else 1.0
    if d.clearance_m:
        th = np.linspace(0, 2 * math.pi, 361)
        r = d.clearance_m * UM
        ax.plot(
            r * np.cos(th),
            r * np.sin(th),
            color=C_CLEAR,
            lw=1.0,
            ls="--",
            label=f"{d.clearance_label} = {r:.3g} µm",
        )
        lim = max(lim, r)
        ax.legend(fontsize=6.5, loc="upper right", framealpha=0.7)
    ax.plot([0], [0], "+", color=C_CLEAR, ms=6)
    lim = 1.15 * lim if lim > 0 else 1.0
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"x [µm] about the {d.orbit_center_label}", fontsize=8)
    ax.set_ylabel("y [µm]", fontsize=8)
    _finish(ax, f"{PANEL_TITLES['orbit']}, last {d.orbit_revs} rev", show_title)


def _vline_labels(ax, freqs, labels, color, ls="--", lw=0.8, alpha=0.9, y=0.98, fontsize=6.5):
    """Vertical marker lines (one collection, cheap to draw) with rotated labels at the top."""
    lo, hi = ax.get_xlim()
    keep = [
        (f0, lab)
        for f0, lab in zip(freqs, labels, strict=False)
        if math.isfinite(f0) and lo <= f0 <= hi
    ]
    if not keep:
        return
    ax.vlines(
        [f for f, _ in keep],
        0,
        1,
        transform=ax.get_xaxis_transform(),
        colors=color,
        linestyles=ls,
        linewidths=lw,
        alpha=alpha,
        zorder=0,
    )
    for f0, lab in keep:
        if lab:
            ax.text(
                f0,
                y,
                lab,
                transform=ax.get_xaxis_transform(),
                rotation=90,
                ha="right",
                va="top",
                fontsize=fontsize,
                color=color,
            )


def draw_spectrum(ax, d: BodyData, color=C_TRACE, show_title=True, n_harmonics=3):
    """Direct amplitude spectrum of x (log amplitude) with 1x, 2x, 3x marked."""
    if d.spec_kind == "displacement":
        scale, unit = UM, "µm"
    else:
        scale, unit = 1.0, "m/s²"
    if not d.spec_f.size:
        _empty(ax, "no spectrum")
        _finish(ax, PANEL_TITLES["spectrum"], show_title)
        return
    a = d.spec_a * scale
    top = float(np.max(a[1:])) if a.size > 1 else 1.0
    floor = top * 1e-5 if top > 0 else 1e-12
    ax.semilogy(d.spec_f, np.maximum(a, floor * 0.5), color=color, lw=0.6)
    from matplotlib.ticker import NullLocator

    ax.yaxis.set_minor_locator(NullLocator())  # minor log ticks: many artists, little information
    ax.set_xlim(0, d.spec_f[-1])
    ax.set_ylim(floor, top * 3 if top > 0 else 1)
    ks = range(1, n_harmonics + 1)
    _vline_labels(ax, [k * d.f_r for k in ks], [f"{k}×" for k in ks], C_HARM)
    ax.set_xlabel("frequency [Hz]", fontsize=8)
    ax.set_ylabel(f"amplitude [{unit}]", fontsize=8)
    res = d.fs / max(1, int(round(d.summary.get("duration_s", 1.0) * d.fs)))
    _finish(ax, f"{PANEL_TITLES['spectrum']} {d.spec_kind} (Δf = {res:.2g} Hz)", show_title)


def draw_envelope(ax, d: BodyData, color=C_TRACE, show_title=True, n_harmonics=4, sidebands=True):
    """Squared-envelope spectrum with BPFO, BPFI, their harmonics and +-1x sidebands marked."""
    if not d.env_f.size:
        _empty(ax, "record too short for an envelope spectrum")
        _finish(ax, PANEL_TITLES["envelope"], show_title)
        return
    ax.plot(d.env_f, d.env_s, color=color, lw=0.6)
    ax.set_xlim(0, d.env_f[-1])
    ax.set_ylim(bottom=0)
    _vline_labels(ax, [d.f_r, 2 * d.f_r], ["1×", "2×"], C_HARM, lw=0.6)
    ks = range(1, n_harmonics + 1)
    for f0, name, col in ((d.bpfo_hz, "BPFO", C_BPFO), (d.bpfi_hz, "BPFI", C_BPFI)):
        _vline_labels(ax, [k * f0 for k in ks], [name if k == 1 else f"{k}{name}" for k in ks], col)
        if sidebands:
            sb = [k * f0 + s * d.f_r for k in ks for s in (-1, 1)]
            _vline_labels(ax, sb, [""] * len(sb), col, ls=":", lw=0.6, alpha=0.6)
    ax.set_xlabel("frequency [Hz]", fontsize=8)
    ax.set_ylabel("squared-envelope amplitude [(m/s²)²]", fontsize=8)
    band = "" if d.env_band is None else f", band {d.env_band[0]:.0f}–{d.env_band[1]:.0f} Hz"
    _finish(ax, f"envelope spectrum{band}", show_title)
    # legend for the marker styles
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], color=C_BPFO, ls="--", lw=0.8, label=f"BPFO {d.bpfo_hz:.1f} Hz ×k"),
        Line2D([], [], color=C_BPFI, ls="--", lw=0.8, label=f"BPFI {d.bpfi_hz:.1f} Hz ×k"),
        Line2D([], [], color="0.4", ls=":", lw=0.6, label="±1× sidebands"),
    ]
    ax.legend(handles=handles, fontsize=6, loc="center right", framealpha=0.7)


def draw_summary(ax, d: BodyData, title_lines=()):
    """A text box with the headline numbers of the body."""
    ax.axis("off")
    s = d.summary
    lines = list(title_lines) + [
        f"{d.title}",
        f"shaft speed {d.f_r:.2f} Hz, {s.get('duration_s', float('nan')):.3g} s",
    ]

    def add(label, key, scale, unit, fmt=".3g"):
        val = s.get(key)
        if val is not None and math.isfinite(val):
            lines.append(f"{label}: {val * scale:{fmt}} {unit}")

    add("1× amplitude x", "x_1x_m", UM, "µm")
    add("2× amplitude x", "x_2x_m", UM, "µm")
    add("3× amplitude x", "x_3x_m", UM, "µm")
    add("½× amplitude x", "x_0.5x_m", UM, "µm")
    add("peak radius", "peak_radius_m", UM, "µm")
    add("contact fraction", "contact_fraction", 100, "%", ".1f")
    add("x accel. RMS", "accel_rms_m_per_s2", 1, "m/s²")
    add("x accel. kurtosis", "accel_kurtosis", 1, "")
    lines.append(f"BPFO {d.bpfo_hz:.2f} Hz, BPFI {d.bpfi_hz:.2f} Hz")
    ax.text(
        0.02,
        0.98,
        "\n".join(lines),
        transform=ax.transAxes,
        va="top",
        ha="left",
        fontsize=8,
        family="monospace",
    )


DRAW = {
    "time": draw_time,
    "zoom": draw_zoom,
    "phase": draw_phase,
    "poincare": draw_poincare,
    "orbit": draw_orbit,
    "spectrum": draw_spectrum,
    "envelope": draw_envelope,
}
