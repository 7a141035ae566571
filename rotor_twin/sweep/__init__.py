"""Parameter sweeps, bifurcation diagrams and the paper's parameter studies.

* :mod:`~rotor_twin.sweep.grid` -- ``--vary key=start:stop:count`` parsing and the cartesian grid;
* :mod:`~rotor_twin.sweep.worker` -- per-point work (simulate + features / Poincaré points);
* :mod:`~rotor_twin.sweep.runner` -- local process pool or Dask cluster, tqdm progress;
* :mod:`~rotor_twin.sweep.table` -- Parquet / ``.npz`` feature tables;
* :mod:`~rotor_twin.sweep.sweep` -- the high-level :func:`run_sweep` and :func:`run_bifurcation`;
* :mod:`~rotor_twin.sweep.paper` -- the studies of Liu et al. 2026 and what is measured in them;
* :mod:`~rotor_twin.sweep.paper_claims` (+ ``paper_claims_more``) -- the claims as typed results;
* :mod:`~rotor_twin.sweep.paper_render` -- the markdown of the report, ``claims.json``;
* :mod:`~rotor_twin.sweep.paper_report` -- running everything (``reproduce``);
* :mod:`~rotor_twin.sweep.regime` / ``regime_report`` -- where the paper's claims hold (maps);
* :mod:`~rotor_twin.sweep.printed` -- the paper's nondimensional equations as printed (scipy).

The command-line side (argparse) is in :mod:`rotor_twin.cli`; nothing here imports it.

Imports nothing heavy at package import.
"""

from rotor_twin.sweep.grid import Vary, grid_points, parse_vary, parse_varies, validate_points
from rotor_twin.sweep.runner import local_cores, run_tasks
from rotor_twin.sweep.table import columns, read_table, write_table

__all__ = [
    "Vary",
    "grid_points",
    "parse_vary",
    "parse_varies",
    "validate_points",
    "local_cores",
    "run_tasks",
    "columns",
    "read_table",
    "write_table",
]
