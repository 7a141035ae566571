"""Validation of the twin's parameters (model keys of physics.params.SPECS and the node
parameters of contract.TWIN_PARAMS), without ROS: what a live ``set_parameters`` or a
starting twin's ``--ros-args -p`` may change."""

from __future__ import annotations

from typing import Any

from rotor_twin import contract as C
from rotor_twin.errors import ParameterError
from rotor_twin.physics.params import SPECS, Params, coerce_one

__all__ = ["TWIN_PARAM", "is_live", "why_not_live", "validate_changes", "node_values"]

TWIN_PARAM = {p.key: p for p in C.TWIN_PARAMS}


def is_live(key: str) -> bool:
    """Whether the twin applies a change of model parameter ``key`` while running."""
    return SPECS[key].live


def why_not_live(key: str) -> str:
    """The reason a model parameter is fixed while running, if the model gives one."""
    return getattr(SPECS[key], "why_not_live", "") if key in SPECS else ""


def _ros_kind(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    return type(value).__name__


_KIND_NAME = {float: "double", int: "integer", bool: "bool", str: "string"}


def node_values(node_params: dict | None, fs_hz: float, namespace: str) -> dict:
    """The node parameters of a starting twin: defaults, then ``node_params``, checked
    against each other and the sample rate (ParameterError)."""
    vals = {p.key: p.default for p in C.TWIN_PARAMS}
    for k, v in (node_params or {}).items():
        if k not in TWIN_PARAM:
            raise ParameterError(
                k, v, "unknown twin node parameter; allowed: " + ", ".join(TWIN_PARAM)
            )
        vals[k] = TWIN_PARAM[k].coerce(v)
    vals["namespace"] = namespace
    if vals["imu_rate_hz"] > fs_hz / 20:
        raise ParameterError(
            "imu_rate_hz",
            vals["imu_rate_hz"],
            f"allowed: at most sim.fs_hz / 20 = {fs_hz / 20:g} Hz",
        )
    if vals["joint_rate_hz"] > fs_hz / 2:
        raise ParameterError(
            "joint_rate_hz",
            vals["joint_rate_hz"],
            f"allowed: at most sim.fs_hz / 2 = {fs_hz / 2:g} Hz",
        )
    if round(vals["block_s"] * fs_hz) < 1:
        raise ParameterError("block_s", vals["block_s"], "allowed: at least one sample")
    return vals


def validate_changes(
    model: Params, node: dict, changes: dict, at_start: bool = False
) -> tuple[Params, dict, dict]:
    """Validate ``{name: value}`` against the current model parameters and node parameters.

    Returns ``(new_model_params, model_changes, node_changes)`` where the changes contain only
    values that differ from the current ones. Raises ParameterError (nothing changed) on an
    unknown name, a wrong type, a bad value, or a change of a parameter that is not live.
    ``at_start``: the values of a starting twin (``-p`` / ``--params-file`` of
    ``--ros-args``): parameters that are not live are accepted too.
    """
    model_changes: dict = {}
    node_changes: dict = {}
    for key, value in changes.items():
        np_ = TWIN_PARAM.get(key)
        spec = SPECS.get(key)
        kind = np_.kind if np_ is not None else (spec.kind if spec is not None else None)
        if (
            kind is not None
            and value is not None
            and _ros_kind(value) != _KIND_NAME[kind]
            and not (kind is float and _ros_kind(value) == "integer")
        ):
            allowed = np_.allowed() if np_ is not None else spec.allowed()  # type: ignore[union-attr]
            if at_start:
                raise ParameterError(key, value, f"{allowed} (a ROS {_ros_kind(value)} was given)")
            raise ParameterError(
                key, value, f"wrong type {_ros_kind(value)}, expected {_KIND_NAME[kind]}; {allowed}"
            )
        if value is None:
            raise ParameterError(key, value, "cannot be unset")
        if at_start and key == "namespace":
            raise ParameterError(
                key, value, "read-only: set the namespace with --namespace or -r __ns:=NS"
            )
        if np_ is not None:
            v = np_.coerce(value)
            if v != node[key]:
                if not np_.live and not at_start:
                    raise ParameterError(
                        key,
                        value,
                        "cannot change while running (restart the twin with the new value)",
                    )
                node_changes[key] = v
            continue
        v = coerce_one(key, value)  # unknown name -> "did you mean ...?"
        if v != model[key]:
            if not is_live(key) and not at_start:
                why = f" ({why_not_live(key)})" if why_not_live(key) else ""
                raise ParameterError(
                    key,
                    value,
                    f"cannot change while running{why} (restart the twin with the new value)",
                )
            model_changes[key] = v
    new = model.with_updates(model_changes) if model_changes else model
    if "block_s" in node_changes:
        n = round(node_changes["block_s"] * new["sim.fs_hz"])
        if n < 1:
            raise ParameterError("block_s", node_changes["block_s"], "allowed: at least one sample")
    return new, model_changes, node_changes
