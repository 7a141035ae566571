"""Feature tables: rows (dicts) to columns, written as Parquet (pyarrow) or ``.npz`` columns.

Column types: a column of numbers is ``float64`` (``int64`` if every value is an integer),
of strings / None is text (``""`` stands for None in ``.npz``), of booleans ``bool``.
Metadata (the sweep's definition) goes to the Parquet schema metadata key ``rotor_twin``
or the ``.npz`` entry ``meta_json``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from rotor_twin.errors import InputError

FORMATS = (".parquet", ".npz")


def check_out_path(path) -> Path:
    """Refuse an output path early (before the compute), with a one-line error."""
    p = Path(path)
    if p.suffix.lower() not in FORMATS:
        raise InputError(f"--out {str(p)!r}: the table must end in .parquet or .npz")
    if p.exists() and p.is_dir():
        raise InputError(f"--out {str(p)!r}: is a directory")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(
            f"--out {str(p)!r}: cannot create the directory ({err.strerror or err})"
        ) from None
    if not os.access(p.parent, os.W_OK):
        raise InputError(f"--out {str(p)!r}: the directory is not writable")
    return p


def _kind(values):
    seen_str = seen_num = seen_bool = seen_float = seen_none = False
    for v in values:
        if v is None:
            seen_none = True
        elif isinstance(v, (bool, np.bool_)):
            seen_bool = True
        elif isinstance(v, (int, np.integer)):
            seen_num = True
        elif isinstance(v, (float, np.floating)):
            seen_num = seen_float = True
        else:
            seen_str = True
    if seen_str or not (seen_num or seen_bool):
        return "str"
    if seen_bool and not seen_num:
        return "bool" if not seen_none else "str"
    return "int" if not (seen_float or seen_none or seen_bool) else "float"


def _typed(rows):
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    out = {}
    for k in keys:
        vals = [r.get(k) for r in rows]
        out[k] = (_kind(vals), vals)
    return out


def _np_column(kind, vals):
    if kind == "str":
        return np.array(["" if v is None else str(v) for v in vals], dtype=np.str_)
    if kind == "bool":
        return np.array([bool(v) for v in vals], dtype=bool)
    if kind == "int":
        return np.array([int(v) for v in vals], dtype=np.int64)
    return np.array([math.nan if v is None else float(v) for v in vals], dtype=np.float64)


def columns(rows: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    """Rows -> ordered dict of column arrays (keys in first-seen order)."""
    return {k: _np_column(kind, vals) for k, (kind, vals) in _typed(rows).items()}


def write_table(
    rows: Sequence[Mapping[str, Any]], path, meta: Mapping[str, Any] | None = None
) -> Path:
    """Write ``rows`` to ``path`` (.parquet or .npz), atomically."""
    p = check_out_path(path)
    typed = _typed(rows)
    meta_json = json.dumps(meta or {}, sort_keys=True, default=str)
    tmp = p.with_name(p.name + ".part")
    try:
        if p.suffix.lower() == ".parquet":
            import pyarrow as pa
            import pyarrow.parquet as pq

            arrays = {}
            for k, (kind, vals) in typed.items():
                if kind == "str":
                    arrays[k] = pa.array(
                        [None if v is None else str(v) for v in vals], type=pa.string()
                    )
                else:
                    arrays[k] = pa.array(_np_column(kind, vals))
            table = pa.table(arrays).replace_schema_metadata({"rotor_twin": meta_json})
            pq.write_table(table, tmp)
        else:
            cols = {k: _np_column(kind, vals) for k, (kind, vals) in typed.items()}
            with open(tmp, "wb") as fh:
                np.savez(
                    fh,
                    meta_json=np.str_(meta_json),
                    columns=np.array(list(cols), dtype=np.str_),
                    **cols,
                )
        os.replace(tmp, p)
    except OSError as err:
        raise InputError(f"--out {str(p)!r}: cannot write ({err.strerror or err})") from None
    return p


def read_table(path) -> tuple[dict[str, np.ndarray], dict]:
    """Read a table written by :func:`write_table` -> ``(columns, meta)``.

    Text columns come back as ``str`` arrays with ``""`` for missing values in both formats.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{str(p)!r}: no such file")
    try:
        if p.suffix.lower() == ".parquet":
            import pyarrow.parquet as pq

            t = pq.read_table(p)
            meta = json.loads((t.schema.metadata or {}).get(b"rotor_twin", b"{}"))
            import pyarrow as pa

            cols = {}
            for name in t.column_names:
                c = t.column(name)
                if pa.types.is_string(c.type) or pa.types.is_large_string(c.type):
                    cols[name] = np.array(
                        ["" if v is None else v for v in c.to_pylist()], dtype=np.str_
                    )
                else:
                    cols[name] = c.to_numpy()
            return cols, meta
        with np.load(p, allow_pickle=False) as z:
            names = [str(n) for n in z["columns"]]
            meta = json.loads(str(z["meta_json"]))
            return {n: z[n] for n in names}, meta
    except (OSError, ValueError, KeyError) as err:
        raise InputError(f"{str(p)!r}: not a rotor_twin sweep table ({err})") from None
