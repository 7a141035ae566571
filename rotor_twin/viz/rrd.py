"""Read an .rrd back with the rerun SDK (``rerun.chunk.RrdReader``): per entity, the number
of rows and their ``sim_time`` values. Used by the tests and handy to check a conversion.

>>> s = rrd_summary("recordings/demo/viewer.rrd")          # doctest: +SKIP
>>> s["/disk/accel"].rows, s["/disk/accel"].times[:3]      # doctest: +SKIP
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from rotor_twin.viz import paths as P

__all__ = ["EntityRows", "rrd_summary"]


@dataclass
class EntityRows:
    rows: int = 0  # temporal rows
    static_rows: int = 0
    components: set = field(default_factory=set)
    _times: list = field(default_factory=list, repr=False)

    @property
    def times(self) -> np.ndarray:
        """``sim_time`` of the temporal rows in file order (s)."""
        if not self._times:
            return np.empty(0)
        return np.concatenate(self._times).astype(np.int64) / 1e9


def rrd_summary(path, timeline: str = P.TIMELINE) -> dict:
    """``{entity path: EntityRows}`` of the (first) recording in ``path``."""
    import rerun as rr

    out: dict = defaultdict(EntityRows)
    for ch in rr.chunk.RrdReader(str(path)).stream():
        e = out[ch.entity_path]
        rb = ch.to_record_batch()
        e.components.update(n for n in rb.schema.names if ":" in n)
        if ch.is_static:
            e.static_rows += ch.num_rows
            continue
        e.rows += ch.num_rows
        if timeline in rb.schema.names:
            col = rb.column(timeline)
            e._times.append(np.asarray(col.cast("int64").to_numpy(zero_copy_only=False)))
    return dict(out)
