"""Figures assembled from panels; matplotlib's object API with the Agg canvas (no pyplot,
no GUI, no global backend state), so it is safe in workers and on headless machines."""

from __future__ import annotations

import os
from pathlib import Path
from collections.abc import Sequence

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.plotting.data import BODIES, body_data, describe_text, run_description
from rotor_twin.plotting.panels import DRAW, PANEL_TITLES, PANELS, UM, draw_summary


def new_figure(width_in, height_in, layout=None):
    """A Figure on an Agg canvas. ``layout="constrained"`` for small pages; the multi-panel
    pages place their axes by hand (constrained layout costs a second draw pass)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _subplots(fig, *args, **kw):
    """``fig.subplots`` with fixed title positions (automatic title placement measures every
    axis)."""
    import matplotlib

    with matplotlib.rc_context({"axes.titley": 1.0, "axes.titlepad": 4.0}):
        return fig.subplots(*args, **kw)


def save_figure(fig, path, dpi=110) -> Path:
    """Write ``fig`` as PNG (atomically: a temporary file, then rename)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".part")
        fig.savefig(tmp, dpi=dpi, format="png")
        os.replace(tmp, path)
    except OSError as err:
        raise InputError(f"{str(path)!r}: cannot write ({err.strerror or err})") from None
    return path


def run_figure(d, title=""):
    """All panels of one body on one page (2 x 4 grid; the last cell holds the numbers)."""
    W, H = 19.0, 8.6
    fig = new_figure(W, H)
    axes = _subplots(
        fig,
        2,
        4,
        gridspec_kw=dict(
            left=0.75 / W,
            right=1 - 0.2 / W,
            bottom=0.6 / H,
            top=1 - 0.75 / H,
            wspace=0.27,
            hspace=0.3,
        ),
    )
    order = ("time", "zoom", "phase", "poincare", "orbit", "spectrum", "envelope")
    for ax, name in zip(axes.flat, order, strict=False):
        DRAW[name](ax, d)
    draw_summary(axes.flat[7], d)
    fig.suptitle(f"{d.title}: {title}" if title else d.title, fontsize=11)
    return fig


def panel_figure(d, panel, title=""):
    """One panel of one body on its own page."""
    fig = new_figure(6.4, 4.6 if panel != "orbit" else 5.4, layout="constrained")
    ax = fig.subplots()
    DRAW[panel](ax, d)
    if title:
        fig.suptitle(f"{d.title}: {title}", fontsize=9)
    return fig


def comparison_figure(
    cases: Sequence[tuple[str, object]], panels: Sequence[str] = PANELS, title=""
):
    """Cases side by side: one row per case (``(label, BodyData)``), one column per panel."""
    nr, nc = len(cases), len(panels)
    W, H = 3.4 * nc + 0.6, 2.6 * nr + 0.9
    fig = new_figure(W, H)
    axes = np.atleast_2d(
        _subplots(
            fig,
            nr,
            nc,
            squeeze=False,
            gridspec_kw=dict(
                left=1.05 / W,
                right=1 - 0.15 / W,
                bottom=0.5 / H,
                top=1 - 0.65 / H,
                wspace=0.38,
                hspace=0.42,
            ),
        )
    )
    for i, (label, d) in enumerate(cases):
        for j, name in enumerate(panels):
            ax = axes[i, j]
            DRAW[name](ax, d, show_title=False)
            if i == 0:
                ax.set_title(PANEL_TITLES[name], fontsize=9)
            if j == 0:
                ax.annotate(
                    label,
                    xy=(0, 0.5),
                    xycoords="axes fraction",
                    xytext=(-48, 0),
                    textcoords="offset points",
                    ha="right",
                    va="center",
                    rotation=90,
                    fontsize=9,
                    fontweight="bold",
                )
            if name == "envelope" and ax.get_legend() is not None and i > 0:
                ax.get_legend().remove()
    if title:
        fig.suptitle(title, fontsize=11)
    return fig


def bifurcation_figure(values, index, points, key, unit="", status=None, coordinate="x", title=""):
    """Poincaré points (m) of every grid value (the standard bifurcation diagram)."""
    values = np.asarray(values, dtype=float)
    index = np.asarray(index, dtype=int)
    points = np.asarray(points, dtype=float)
    fig = new_figure(10, 6, layout="constrained")
    ax = fig.subplots()
    if points.size:
        ms = 1.0 if points.size > 20000 else 2.0
        ax.plot(
            values[index], points * UM, ",", color="#1f4e79", alpha=0.8
        ) if points.size > 200000 else ax.plot(
            values[index], points * UM, ".", color="#1f4e79", ms=ms, alpha=0.7, mec="none"
        )
    if status is not None:
        bad = np.array([s != "ok" for s in status])
        if bad.any():
            y0 = ax.get_ylim()[0] if points.size else 0.0
            ax.plot(
                values[bad],
                np.full(int(bad.sum()), y0),
                "x",
                color="#c0392b",
                ms=5,
                label=f"failed / ran away ({int(bad.sum())})",
            )
            ax.legend(fontsize=8, loc="upper left")
    ax.set_xlabel(f"{key} [{unit}]" if unit and unit != "-" else key, fontsize=10)
    ax.set_ylabel(f"disk {coordinate} − stator centre at the Poincaré section [µm]", fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.5)
    ax.set_title(
        title or f"bifurcation diagram: disk {coordinate} once per revolution vs {key}", fontsize=11
    )
    return fig


# ---------------------------------------------------------------------------- run files


def load_run(path):
    """Load a run file for plotting; any problem -> one-line InputError."""
    from rotor_twin.physics.runfile import Run

    p = Path(path)
    if not p.exists():
        raise InputError(f"{str(p)!r}: no such file")
    if p.is_dir():
        raise InputError(f"{str(p)!r}: is a directory, not a run file")
    try:
        with open(p, "rb") as fh:
            magic = fh.read(4)
    except OSError as err:
        raise InputError(f"{str(p)!r}: cannot read ({err.strerror or err})") from None
    if magic != b"PK\x03\x04":
        raise InputError(f"{str(p)!r}: not a rotor_twin run file (not an .npz archive)")
    try:
        run = Run.load(p)
    except InputError:
        raise
    except Exception as err:  # noqa: BLE001 - np.load: EOFError, zipfile errors, ... -> InputError
        raise InputError(
            f"{str(p)!r}: not a rotor_twin run file ({err.__class__.__name__}: {err})"
        ) from None
    missing = [
        k for b in BODIES for k in (f"{b}_x", f"{b}_y", f"{b}_vx", f"{b}_ax") if k not in run
    ]
    if missing:
        raise InputError(
            f"{str(p)!r}: not a rotor_twin run file (missing {', '.join(missing[:3])}"
            f"{', ...' if len(missing) > 3 else ''})"
        )
    if np.asarray(run["disk_x"]).size < 16:
        raise InputError(f"{str(p)!r}: the run holds fewer than 16 samples")
    return run


def plot_run(
    run, out_dir, bodies=BODIES, separate=False, dpi=110, prefix="", **data_kw
) -> list[Path]:
    """Write ``<prefix><body>.png`` (all panels) for each body, and with ``separate`` also
    ``<prefix><body>_<panel>.png``. ``data_kw`` go to :func:`body_data`. Returns the paths."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {str(out)!r}: exists and is not a directory")
    title = describe_text(run_description(run))
    written = []
    for body in bodies:
        d = body_data(run, body, **data_kw)
        written.append(save_figure(run_figure(d, title), out / f"{prefix}{body}.png", dpi=dpi))
        if separate:
            for name in PANELS:
                written.append(
                    save_figure(
                        panel_figure(d, name, title), out / f"{prefix}{body}_{name}.png", dpi=dpi
                    )
                )
    return written
