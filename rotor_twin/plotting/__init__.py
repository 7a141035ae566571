"""Figures of runs, parameter studies and bifurcation diagrams (matplotlib, Agg canvas).

Never imported by ``rotor_twin.physics`` or ``rotor_twin.analysis``.

>>> from rotor_twin.plotting import plot_run, load_run          # doctest: +SKIP
>>> plot_run(load_run("run.npz"), "figs/")                       # doctest: +SKIP

* :func:`body_data` reduces a run to the plot data of one body (:class:`BodyData`,
  picklable, no matplotlib);
* ``draw_*`` in :mod:`rotor_twin.plotting.panels` draw one view onto an Axes;
* :func:`run_figure`, :func:`comparison_figure`, :func:`bifurcation_figure` assemble pages;
  :func:`save_figure` writes PNG.
"""

from rotor_twin.plotting.data import (
    BODIES,
    BodyData,
    body_data,
    describe_text,
    minmax_decimate,
    run_description,
)
from rotor_twin.plotting.figures import (
    bifurcation_figure,
    comparison_figure,
    load_run,
    new_figure,
    panel_figure,
    plot_run,
    run_figure,
    save_figure,
)
from rotor_twin.plotting.panels import PANELS

__all__ = [
    "BODIES",
    "BodyData",
    "body_data",
    "describe_text",
    "run_description",
    "minmax_decimate",
    "bifurcation_figure",
    "comparison_figure",
    "load_run",
    "new_figure",
    "panel_figure",
    "plot_run",
    "run_figure",
    "save_figure",
    "PANELS",
]
