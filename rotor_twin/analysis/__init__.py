"""Signal analysis for rotor_twin: pure functions over numpy arrays with an explicit ``fs``.

See ``docs/analysis.md`` for the list of functions, units and scalings.
"""

from rotor_twin.analysis.bearing_frequencies import (
    CATALOG,
    BearingGeometry,
    fault_frequencies,
    fault_orders,
    get_bearing,
)

__all__ = [
    "BearingGeometry", "fault_frequencies", "fault_orders", "CATALOG", "get_bearing",
]
