"""Model parameters: validated sets of dotted keys, and the presets.

The same dotted keys are used in TOML files (``[rub] stiffness_n_per_m = 1e10``),
on the command line (``--set rub.stiffness_n_per_m=1e10``) and as ROS parameters. The schema
of the keys (:class:`Spec`, :data:`SCHEMA`) is :mod:`rotor_twin.physics.schema`; it is
re-exported here, where its callers import it from.

>>> p = load_preset("rub_inner").with_updates({"rub.friction": 0.2})
>>> p["rub.friction"]
0.2
"""

from __future__ import annotations

import json
import math
import tomllib
from collections.abc import Iterator, Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

from rotor_twin.errors import InputError, ParameterError
from rotor_twin.physics.schema import DEFAULTS, SCHEMA, SPECS, Spec, coerce_one, unknown_key

__all__ = [
    "DEFAULTS",
    "PRESETS",
    "SCHEMA",
    "SPECS",
    "Params",
    "Spec",
    "coerce_one",
    "describe",
    "load_preset",
    "parse_set",
    "preset_path",
]


def _flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in tree.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


class Params(Mapping[str, Any]):
    """An immutable, validated parameter set (flat mapping of dotted keys to values).

    Construct from any subset of keys (the rest take their defaults); every value is
    type-checked and range-checked, then cross-checked (e.g. ball smaller than the
    pitch diameter). Errors name the key, the value and what is allowed.
    """

    __slots__ = ("_v",)

    def __init__(self, values: Mapping[str, Any] | None = None):
        v = dict(DEFAULTS)
        for key, value in _flatten(values or {}).items():
            spec = SPECS.get(key)
            if spec is None:
                raise unknown_key(key, value)
            v[key] = spec.coerce(value)
        _cross_check(v)
        object.__setattr__(self, "_v", v)

    _v: dict[str, Any]

    def __getitem__(self, key: str) -> Any:
        return self._v[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._v)

    def __len__(self) -> int:
        return len(self._v)

    def __repr__(self) -> str:
        changed = {k: v for k, v in self._v.items() if v != DEFAULTS[k]}
        return f"Params({changed!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Params) and self._v == other._v

    def __hash__(self) -> int:
        return hash(tuple(sorted(self._v.items())))

    def with_updates(self, updates: Mapping[str, Any]) -> Params:
        """A new Params with ``updates`` (dotted or nested keys) applied and validated."""
        merged = dict(self._v)
        for key, value in _flatten(updates).items():
            if key not in SPECS:
                raise unknown_key(key, value)
            merged[key] = value
        return Params(merged)

    def to_dict(self) -> dict[str, Any]:
        return dict(self._v)

    def to_json(self) -> str:
        return json.dumps(self._v, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> Params:
        return cls(json.loads(text))

    def to_toml(self) -> str:
        import tomli_w

        tree: dict[str, Any] = {}
        for key, value in self._v.items():
            node = tree
            *parents, leaf = key.split(".")
            for p in parents:
                node = node.setdefault(p, {})
            node[leaf] = value
        top = {k: v for k, v in tree.items() if not isinstance(v, dict)}
        return tomli_w.dumps({**top, **{k: v for k, v in tree.items() if isinstance(v, dict)}})

    @classmethod
    def from_toml(cls, path: str | Path) -> Params:
        """Read a TOML file. A ``preset = "NAME"`` key starts from that preset."""
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise InputError(f"--config {str(path)!r}: no such file") from None
        except (OSError, UnicodeDecodeError) as err:
            raise InputError(
                f"--config {str(path)!r}: cannot read ({err.__class__.__name__})"
            ) from None
        except tomllib.TOMLDecodeError as err:
            raise InputError(f"--config {str(path)!r}: not valid TOML ({err})") from None
        base = data.pop("preset", None)
        start = load_preset(base) if base is not None else cls()
        return start.with_updates(data)


def _cross_check(v: dict[str, Any]) -> None:
    d, D = v["bearing.ball_diameter_m"], v["bearing.pitch_diameter_m"]
    di, do = v["bearing.inner_race_diameter_m"], v["bearing.outer_race_diameter_m"]
    if not d < D:
        raise ParameterError(
            "bearing.ball_diameter_m", d, f"must be smaller than bearing.pitch_diameter_m = {D:g} m"
        )
    if not di < D < do:
        raise ParameterError(
            "bearing.pitch_diameter_m",
            D,
            f"must lie between the inner ({di:g} m) and outer ({do:g} m) raceway diameters",
        )
    if abs((do - di) / 2 - d) > 0.25 * d:
        raise ParameterError(
            "bearing.outer_race_diameter_m",
            do,
            (
                f"(outer - inner raceway diameter)/2 must be close to the ball diameter {d:g} m "
                "(within 25 %)"
            ),
        )
    n = v["bearing.n_balls"]
    if n * d >= math.pi * D:
        raise ParameterError(
            "bearing.n_balls", n, f"{n} balls of {d:g} m do not fit on a pitch circle of {D:g} m"
        )
    for part in ("inner_defect", "outer_defect"):
        race_d = di if part == "inner_defect" else do
        w = v[f"{part}.width_m"]
        if w >= min(d, race_d):
            raise ParameterError(
                f"{part}.width_m", w, f"must be smaller than the ball diameter {d:g} m"
            )
    if v["bearing.model"] == "linear":
        for part in ("inner_defect", "outer_defect"):
            if v[f"{part}.enabled"]:
                raise ParameterError(
                    f"{part}.enabled",
                    True,
                    (
                        "a race defect acts through the Hertz contact: it needs bearing.model = "
                        "'hertz'"
                    ),
                )
    if v["sim.substeps"] and v["sim.substeps_free"] > v["sim.substeps"]:
        raise ParameterError(
            "sim.substeps_free",
            v["sim.substeps_free"],
            f"allowed: 0 (auto) or at most sim.substeps = {v['sim.substeps']}",
        )
    if v["sim.settle_s"] * v["sim.fs_hz"] > 1e9:
        raise ParameterError(
            "sim.settle_s",
            v["sim.settle_s"],
            "settling time times sample rate must stay below 1e9 samples",
        )


# ---------------------------------------------------------------------------- presets

PRESETS: dict[str, str] = {
    "healthy": "healthy rotor: unbalance, Hertzian bearings with clearance, no fault",
    "rub": "rotor-stator rub-impact at the disk (k_c 1e10 N/m, clearance 9.5 um, f 0.1)",
    "inner": "2 mm inner-race defect on the left bearing",
    "outer": "2 mm outer-race defect on the left bearing (bottom of the load zone)",
    "rub_inner": "rub-impact and a 2 mm inner-race defect on the left bearing",
    "rub_outer": "rub-impact and a 2 mm outer-race defect on the left bearing",
    "paper_regime": "the paper's rub picture: 150 Hz, clearance 70 um, k_c 2e8 N/m (flower orbit)",
    "paper_regime_runup": "110 -> 150 Hz run-up: healthy ellipse inside the clearance -> petals",
}


def preset_path(name: str) -> Traversable:
    return resources.files("rotor_twin").joinpath("presets", f"{name}.toml")


def load_preset(name: str) -> Params:
    """The validated parameter set of preset ``name`` (see ``PRESETS``)."""
    if not isinstance(name, str) or name not in PRESETS:
        raise ParameterError("preset", name, "allowed: " + ", ".join(PRESETS))
    data = tomllib.loads(preset_path(name).read_text())
    data.pop("preset", None)
    return Params(data)


def parse_set(items: list[str] | None) -> dict[str, Any]:
    """Parse ``--set key=value`` items into a dict (values are validated by Params)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise InputError(f"--set {item!r}: expected key=value, e.g. rub.friction=0.2")
        if key not in SPECS:
            raise unknown_key(key, value)
        out[key] = value
    return out


def describe(params: Params) -> list[tuple[str, Any, str, str]]:
    """Rows (key, value, unit, description) for display."""
    return [(s.key, params[s.key], s.unit, s.doc) for s in SCHEMA]
