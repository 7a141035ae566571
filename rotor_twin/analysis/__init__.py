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
from rotor_twin.analysis.envelope import (
    Kurtogram,
    bandpass,
    envelope,
    envelope_spectrum,
    kurtogram,
    select_band,
    spectral_kurtosis,
)
from rotor_twin.analysis.features import FEATURE_KEYS, run_features, signal_stats
from rotor_twin.analysis.orbit import contact_arcs_per_rev, orbit_metrics, per_rev_contact_fraction
from rotor_twin.analysis.orders import (
    DEFAULT_ORDERS,
    OrderAmplitudes,
    angular_resample,
    order_amplitudes,
)
from rotor_twin.analysis.poincare import PoincareSection, poincare_section
from rotor_twin.analysis.speed import SpeedEstimate, estimate_shaft_speed
from rotor_twin.analysis.spectrum import amplitude_spectrum, peak_near, welch_amplitude, welch_psd

__all__ = [
    "BearingGeometry",
    "fault_frequencies",
    "fault_orders",
    "CATALOG",
    "get_bearing",
    "amplitude_spectrum",
    "peak_near",
    "welch_psd",
    "welch_amplitude",
    "bandpass",
    "spectral_kurtosis",
    "kurtogram",
    "Kurtogram",
    "select_band",
    "envelope",
    "envelope_spectrum",
    "angular_resample",
    "order_amplitudes",
    "OrderAmplitudes",
    "DEFAULT_ORDERS",
    "poincare_section",
    "PoincareSection",
    "orbit_metrics",
    "contact_arcs_per_rev",
    "per_rev_contact_fraction",
    "run_features",
    "FEATURE_KEYS",
    "signal_stats",
    "estimate_shaft_speed",
    "SpeedEstimate",
]
