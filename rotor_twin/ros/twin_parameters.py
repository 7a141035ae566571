"""The twin node's ROS parameters: declaration (every model parameter and the contract's node
parameters, with descriptions) and the canonical form of values before validation."""

from __future__ import annotations

from typing import Any

from rotor_twin import contract as C
from rotor_twin.physics.params import SPECS, Params
from rotor_twin.twin.params import TWIN_PARAM, is_live

__all__ = ["declare_twin_parameters", "canonical_values"]


def declare_twin_parameters(node: Any, model: Params, node_values: dict) -> None:
    """Declare the model and node parameters on ``node`` with their current values (any
    ``--ros-args`` override is in them already: the command validated and applied it)."""
    from rcl_interfaces.msg import ParameterDescriptor

    for spec in SPECS.values():
        live = (
            "live: changes apply at the next block boundary"
            if is_live(spec.key)
            else "not live: fixed while running"
        )
        unit = f" [{spec.unit}]" if spec.unit not in ("", "-") else ""
        desc = f"{spec.doc}{unit}; {spec.allowed()}; {live}"
        d = ParameterDescriptor(description=desc, dynamic_typing=True)
        node.declare_parameter(spec.key, model[spec.key], d, ignore_override=True)
    for p in C.TWIN_PARAMS:
        live = "live" if p.live else "not live: fixed while running"
        desc = f"{p.doc}; {p.allowed()}; {live}"
        d = ParameterDescriptor(description=desc, dynamic_typing=True)
        node.declare_parameter(p.key, node_values[p.key], d, ignore_override=True)


def canonical_values(params: list) -> list:
    """Canonical values before validation, so the node stores what the model uses: an
    integer for a double becomes a double (60 -> 60.0), a choice is stripped and lower-cased
    ('LEFT' -> 'left').  Nothing else is converted: 0 / 1 for a bool, 2.0 for an integer or
    '60' for a double are refused as wrong types by the validation."""
    from rclpy.parameter import Parameter

    out = []
    for p in params:
        spec = TWIN_PARAM.get(p.name) or SPECS.get(p.name)
        v = p.value
        if spec is not None and spec.kind is float and type(v) is int:
            p = Parameter(p.name, value=float(v))
        elif (
            spec is not None
            and getattr(spec, "choices", None)
            and isinstance(v, str)
            and v.strip().lower() in spec.choices
            and v != v.strip().lower()
        ):
            p = Parameter(p.name, value=v.strip().lower())
        out.append(p)
    return out
