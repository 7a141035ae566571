"""Regime maps: 2-D fields over (x parameter, rub clearance δ), with the paper's point marked.

Matplotlib's object API on the Agg canvas, as the rest of :mod:`rotor_twin.plotting`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rotor_twin.plotting.figures import _subplots, new_figure

CLASS_COLORS = ("#d9d9d9", "#fdae61", "#d7191c")  # none, partial, full annular


def _edges(v: np.ndarray, log: bool) -> np.ndarray:
    """Cell edges around the (possibly uneven) grid values, for pcolormesh."""
    v = np.asarray(v, dtype=float)
    w = np.log10(v) if log else v
    if w.size == 1:
        e = np.array([w[0] - 0.5, w[0] + 0.5])
    else:
        mid = (w[1:] + w[:-1]) / 2
        e = np.concatenate([[w[0] - (mid[0] - w[0])], mid, [w[-1] + (w[-1] - mid[-1])]])
    return 10**e if log else e


def _axes_setup(ax: Any, x_log: bool, x_label: str) -> None:
    if x_log:
        ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(x_label, fontsize=8)
    ax.set_ylabel("clearance δ [µm]", fontsize=8)
    ax.tick_params(labelsize=7)


def map_panel(
    ax: Any,
    x: Sequence[float],
    y_um: Sequence[float],
    z: np.ndarray,
    title: str,
    x_log: bool = False,
    x_label: str = "",
    kind: str = "value",
    mark: tuple | None = None,
    cmap: str = "viridis",
    log_color: bool = False,
    contour: float | None = None,
    fmt: str = "{:.2g}",
) -> None:
    """One map: ``kind="value"`` (colour + numbers), ``"class"`` (none/partial/full) or
    ``"holds"`` (green = holds, grey = not, white = failed). ``mark`` = (x, δ µm) of the paper."""
    from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm

    xa, ya = np.asarray(x, float), np.asarray(y_um, float)
    z = np.asarray(z, float)
    xe, ye = _edges(xa, x_log), _edges(ya, True)
    if kind == "class":
        cm = ListedColormap(CLASS_COLORS)
        mesh = ax.pcolormesh(xe, ye, z, cmap=cm, norm=BoundaryNorm([-0.5, 0.5, 1.5, 2.5], 3))
    elif kind == "holds":
        cm = ListedColormap(["#bdbdbd", "#1a9641"])
        mesh = ax.pcolormesh(xe, ye, z, cmap=cm, norm=BoundaryNorm([-0.5, 0.5, 1.5], 2))
    else:
        zz = np.where(np.isfinite(z), z, np.nan)
        norm = None
        if log_color:
            pos = zz[np.isfinite(zz) & (zz > 0)]
            if pos.size:
                norm = LogNorm(vmin=pos.min(), vmax=max(pos.max(), pos.min() * 1.01))
            zz = np.where(zz > 0, zz, np.nan)
        mesh = ax.pcolormesh(xe, ye, zz, cmap=cmap, norm=norm)
        cb = ax.figure.colorbar(mesh, ax=ax, fraction=0.046, pad=0.02)
        cb.ax.tick_params(labelsize=6)
        if (
            contour is not None
            and np.isfinite(zz).sum() > 3
            and zz.shape[0] > 1
            and zz.shape[1] > 1
        ):
            X, Y = np.meshgrid(xa, ya)
            lo, hi = np.nanmin(zz), np.nanmax(zz)
            if lo < contour < hi:
                ax.contour(X, Y, np.nan_to_num(zz, nan=lo), levels=[contour], colors="w",
                           linewidths=1.2)  # fmt: skip
        if z.size <= 160:
            for j, yv in enumerate(ya):
                for i, xv in enumerate(xa):
                    if np.isfinite(z[j, i]):
                        ax.text(xv, yv, fmt.format(z[j, i]), ha="center", va="center",
                                fontsize=5, color="k")  # fmt: skip
    bad = ~np.isfinite(z)
    if bad.any():
        jj, ii = np.nonzero(bad)
        ax.plot(xa[ii], ya[jj], "x", color="#7b3294", ms=4, mew=1, label="failed / runaway")
    if mark is not None:
        ax.plot([mark[0]], [mark[1]], marker="*", ms=11, color="#2c7bb6", mec="k", mew=0.6,
                ls="none", label="paper")  # fmt: skip
    _axes_setup(ax, x_log, x_label)
    ax.set_title(title, fontsize=8)
    del mesh


def regime_figure(
    x: Sequence[float],
    y_um: Sequence[float],
    panels: Sequence[Mapping[str, Any]],
    x_label: str,
    x_log: bool = False,
    mark: tuple | None = None,
    title: str = "",
    ncols: int = 4,
) -> Any:
    """A page of :func:`map_panel` maps over the same grid; ``panels`` are keyword dicts
    (``z``, ``title``, ``kind``, ...)."""
    n = len(panels)
    ncols = min(ncols, n)
    nrows = (n + ncols - 1) // ncols
    fig = new_figure(4.3 * ncols, 3.3 * nrows + 0.5, layout="constrained")
    axes = np.atleast_1d(_subplots(fig, nrows, ncols, squeeze=False)).ravel()
    for ax, pk in zip(axes[:n], panels, strict=True):
        map_panel(ax, x, y_um, x_log=x_log, x_label=x_label, mark=mark, **pk)
    for ax in axes[n:]:
        ax.set_visible(False)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
