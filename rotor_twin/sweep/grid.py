"""Parameter grids: ``--vary key=start:stop:count`` specifications and their cartesian product."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from rotor_twin.errors import InputError, ParameterError
from rotor_twin.validate import integer
from rotor_twin.validate import number as number_rule

#: A sweep of more points than this is refused (a typo in a count, most likely).
MAX_POINTS = 200_000

_EXAMPLE = "e.g. --vary rub.stiffness_n_per_m=1e10:3e10:3"


@dataclass(frozen=True)
class Vary:
    """One swept parameter: its dotted key and the values it takes (validated, in order)."""

    key: str
    values: tuple
    text: str = ""  # the specification as given

    def __len__(self):
        return len(self.values)


_FINITE = number_rule()
_COUNT = integer(lo=1, hi=MAX_POINTS)


def _number(item: str, key: str, field: str, text: str) -> float:
    """One number of a ``--vary`` item, validated by :mod:`rotor_twin.validate`."""
    try:
        return _FINITE.check(f"--vary {key} {field}", text.strip())
    except ParameterError as err:
        raise InputError(
            f"--vary {item!r}: {field} {text.strip()!r} of {key} is not a number "
            f"({err.allowed}; {_EXAMPLE})"
        ) from None


def _count(item: str, key: str, text: str) -> int:
    """The count of a ``--vary`` item (``3`` or ``3.0``), checked by :mod:`rotor_twin.validate`."""
    t = text.strip()
    try:
        value: object = float(t) if "." in t or "e" in t.lower() else t
    except ValueError:
        value = t
    try:
        return int(_COUNT.check(f"--vary {key} count", value))
    except ParameterError as err:
        raise InputError(
            f"--vary {item!r}: count {t!r} of {key} must be an integer >= 1 ({err.allowed})"
        ) from None


def parse_vary(item: str) -> Vary:
    """Parse one ``--vary`` item.

    Forms: ``key=start:stop:count`` (``count`` evenly spaced values, both ends included),
    ``key=start:stop:count:log`` (geometric spacing, start and stop > 0) and
    ``key=v1,v2,...`` (an explicit list). The key must be a numeric (float or integer)
    parameter; every value is checked against the parameter's range.

    >>> parse_vary("rub.stiffness_n_per_m=1e10:3e10:3").values
    (10000000000.0, 20000000000.0, 30000000000.0)
    """
    from rotor_twin.physics.params import SPECS, coerce_one

    if not isinstance(item, str):
        raise InputError(f"--vary {item!r}: expected key=start:stop:count ({_EXAMPLE})")
    key, sep, spec = item.partition("=")
    key, spec = key.strip(), spec.strip()
    if not sep or not key or not spec:
        raise InputError(f"--vary {item!r}: expected key=start:stop:count ({_EXAMPLE})")
    if key not in SPECS:
        coerce_one(key, spec)  # raises the schema's "unknown parameter; did you mean ...?" error
    s = SPECS[key]
    if s.kind not in (float, int):
        kind = "a switch (true/false)" if s.kind is bool else "a text choice"
        raise ParameterError(
            f"--vary {key}",
            spec,
            f"{key} is {kind}; only numeric parameters can be swept (vary it with separate runs "
            "and --set)",
        )
    if ":" in spec:
        parts = spec.split(":")
        log = False
        if len(parts) == 4 and parts[3].strip().lower() in ("log", "geom"):
            log = True
            parts = parts[:3]
        if len(parts) != 3:
            raise InputError(
                f"--vary {item!r}: expected key=start:stop:count or key=start:stop:count:log "
                f"({_EXAMPLE})"
            )
        start = _number(item, key, "start", parts[0])
        stop = _number(item, key, "stop", parts[1])
        count = _count(item, key, parts[2])
        if count == 1 and start != stop:
            raise InputError(
                f"--vary {item!r}: count 1 needs start = stop (one value); use key=VALUE for a "
                "single value"
            )
        if log:
            if not (start > 0 and stop > 0):
                raise InputError(f"--vary {item!r}: log spacing needs start and stop > 0")
            raw = np.geomspace(start, stop, count)
        else:
            raw = np.linspace(start, stop, count)
        raw = [float(v) for v in raw]
        if count > 1:
            raw[0], raw[-1] = start, stop  # exact ends
    else:
        texts = [t for t in spec.split(",")]
        if any(not t.strip() for t in texts):
            raise InputError(f"--vary {item!r}: empty value in the list of {key}")
        raw = [_number(item, key, f"value #{i + 1}", t) for i, t in enumerate(texts)]
        if len(raw) > MAX_POINTS:
            raise InputError(f"--vary {item!r}: {len(raw)} values of {key} exceed {MAX_POINTS}")
    values = []
    for v in raw:
        if s.kind is int:
            if abs(v - round(v)) > 1e-9 * max(1.0, abs(v)):
                raise ParameterError(
                    key,
                    v,
                    f"{key} is an integer parameter: choose start, stop and count so that every "
                    "value is an integer",
                )
            v = int(round(v))
        values.append(s.coerce(v))  # range check, error names the key
    if len(set(values)) != len(values):
        raise InputError(
            f"--vary {item!r}: the values of {key} repeat "
            f"({', '.join(f'{v:g}' for v in values[:6])}...)"
        )
    return Vary(key, tuple(values), item)


def parse_varies(items: Sequence[str] | None, fixed: Mapping[str, Any] | None = None) -> list[Vary]:
    """Parse every ``--vary`` item; a key may be swept once and not also be fixed by ``--set``."""
    out: list[Vary] = []
    seen = set()
    for item in items or []:
        v = parse_vary(item)
        if v.key in seen:
            raise InputError(f"--vary {item!r}: {v.key} is already swept by another --vary")
        if fixed and v.key in fixed:
            raise InputError(f"--vary {item!r}: {v.key} is also fixed by --set; drop one of them")
        seen.add(v.key)
        out.append(v)
    total = math.prod(len(v) for v in out) if out else 0
    if total > MAX_POINTS:
        raise InputError(f"--vary: the grid has {total} points, more than {MAX_POINTS}")
    return out


def grid_points(varies: Sequence[Vary]) -> list[dict[str, Any]]:
    """Cartesian product of the swept values, the first ``--vary`` outermost (slowest)."""
    if not varies:
        return [{}]
    keys = [v.key for v in varies]
    return [
        dict(zip(keys, combo, strict=True))
        for combo in itertools.product(*(v.values for v in varies))
    ]


def validate_points(base, points: Sequence[Mapping[str, Any]]):
    """``base.with_updates(point)`` for every point (cross-checks included); the first invalid
    combination raises its ParameterError, prefixed with the point."""
    out = []
    for pt in points:
        try:
            out.append(base.with_updates(pt))
        except ParameterError as err:
            where = ", ".join(f"{k}={v:g}" for k, v in pt.items())
            raise ParameterError(
                err.key, err.value, f"{err.allowed} (at grid point {where})"
            ) from None
    return out
