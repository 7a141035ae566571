"""MATLAB ``.mat`` files: the CWRU bearing data layout, or plain numeric vectors.

CWRU layout: variables ``X<nnn>_DE_time``, ``X<nnn>_FE_time``, ``X<nnn>_BA_time`` (N x 1,
acceleration in g) and ``X<nnn>RPM`` (the measured speed). Channels are named ``DE``, ``FE``,
``BA``; if a file holds several records, the one with an RPM variable gets the short names
and the others are ``X<nnn>_DE`` etc. The sample rate is not stored: it is taken from a
``12k`` / ``48k`` token in the file name (the data set's naming), else from ``--fs``.

Structs (the MFPT bearing data layout: a struct with the signal ``gs``, the sample rate ``sr``
and the shaft rate ``rate`` in Hz): the signal is the field with a recognised name (``gs``,
``signal``, ``data``, ``x``, ``acc``, ``vibration``) or the one chosen with ``variable`` (a path
such as ``bearing.gs``); ``fs`` and the speed come from sibling fields (``sr``/``fs``/
``sample_rate``; ``rate`` or ``shaft_hz`` in Hz, ``rpm``). The channel is named after the path.

Other .mat files: every numeric vector of the most common length is a channel (unit
unknown); scalars named ``fs``/``Fs``/``sample_rate`` and ``rpm``/``RPM`` are used.
``variable`` names one of them (or a CWRU variable) as the only channel.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.io.recording import Recording

__all__ = ["read_mat"]

_CWRU = re.compile(r"^X(\d+)_(DE|FE|BA)_time$")
_CWRU_RPM = re.compile(r"^X(\d+)RPM$")
_FS_TOKEN = re.compile(r"(?<![0-9])(12|48)k(?![a-z])", re.IGNORECASE)


def _loadmat(path: Path) -> dict:
    import scipy.io

    try:
        return scipy.io.loadmat(str(path))
    except NotImplementedError:
        raise InputError(
            f"{path}: MATLAB v7.3 (HDF5) files are not supported; save with -v7 or older"
        ) from None
    except (ValueError, TypeError, OSError) as err:
        raise InputError(f"{path}: not a readable MATLAB file ({err})") from None


def _scalar(v):
    a = np.asarray(v)
    if a.dtype.kind in "biuf" and a.size == 1:
        return float(a.reshape(-1)[0])
    return None


_SIGNAL_FIELDS = ("gs", "signal", "data", "x", "acc", "vibration", "y")
_FS_FIELDS = ("sr", "fs", "Fs", "FS", "sample_rate", "sampling_rate", "samplerate")
_HZ_FIELDS = ("rate", "shaft_hz", "speed_hz", "shaft_rate")
_RPM_FIELDS = ("rpm", "RPM", "speed_rpm")


def _is_struct(v: object) -> bool:
    a = np.asarray(v)
    return a.dtype.names is not None and a.size >= 1


def _fields(v: object) -> dict:
    """The fields of a MATLAB struct (first element of a struct array), unwrapped."""
    a = np.asarray(v).reshape(-1)[0]
    out = {}
    for name in a.dtype.names:
        x = a[name]
        # loadmat wraps each field in an object array
        while isinstance(x, np.ndarray) and x.dtype == object and x.size == 1:
            x = x.reshape(-1)[0]
        out[name] = x
    return out


def _vector(v: object) -> np.ndarray | None:
    a = np.asarray(v)
    if a.dtype.kind in "biuf" and a.ndim <= 2 and a.size > 1 and min(a.shape) == 1:
        return a.astype(np.float64).reshape(-1)
    return None


def _walk(d: dict, prefix: str = ""):
    """(path, value, parent fields) of every leaf under ``d`` (structs descended)."""
    for k, v in d.items():
        path = f"{prefix}{k}"
        if _is_struct(v):
            f = _fields(v)
            yield from _walk(f, path + ".")
        else:
            yield path, v, d


def _from_struct(path: Path, d: dict, variable: str | None) -> Recording | None:
    leaves = list(_walk(d))
    chosen = None
    if variable is not None:
        for p, v, parent in leaves:
            if p == variable:
                chosen = (p, v, parent)
                break
        if chosen is None:
            names = [p for p, v, _ in leaves if _vector(v) is not None]
            raise InputError(
                f"{path}: variable = {variable!r}: not in the file (numeric vectors: {names})"
            )
    else:
        structs = [(p, v, parent) for p, v, parent in leaves if "." in p]
        for p, v, parent in structs:
            if p.rsplit(".", 1)[1] in _SIGNAL_FIELDS and _vector(v) is not None:
                chosen = (p, v, parent)
                break
        if chosen is None:
            return None
    p, v, parent = chosen
    x = _vector(v)
    if x is None:
        raise InputError(f"{path}: variable = {p!r}: not a numeric vector")
    file_fs, fs_source = None, None
    for key in _FS_FIELDS:
        if key in parent and _scalar(parent[key]):
            file_fs, fs_source = _scalar(parent[key]), f"{p.rsplit('.', 1)[0]}.{key}"
            break
    rpm = None
    speed_source = None
    for key in _HZ_FIELDS:
        if key in parent and _scalar(parent[key]):
            rpm, speed_source = 60.0 * _scalar(parent[key]), f"{key} (Hz)"
            break
    if rpm is None:
        for key in _RPM_FIELDS:
            if key in parent and _scalar(parent[key]):
                rpm, speed_source = _scalar(parent[key]), key
                break
    name = p
    return Recording(
        path=str(path),
        format="mat",
        fs=file_fs,
        channels={name: x},
        rpm=rpm,
        roles={name: "bearing"},
        default_channels=[name],
        meta={
            "layout": "struct" if "." in p else "variable",
            "variable": p,
            "fs_source": fs_source,
            "speed_source": speed_source,
        },
    )


def read_mat(path: Path, fs=None, variable: str | None = None) -> Recording:  # noqa: ARG001
    # ``fs`` (the user's) is applied by read_recording after the reader
    d = {k: v for k, v in _loadmat(path).items() if not k.startswith("__")}
    if variable is not None or any(_is_struct(v) for v in d.values()):
        rec = _from_struct(path, d, variable)
        if rec is not None:
            if rec.fs is None and variable is not None and _CWRU.match(variable):
                m = _FS_TOKEN.search(path.name)
                if m:
                    rec.fs = 1000.0 * float(m.group(1))
            return rec
    records: dict[str, dict] = {}
    rpms: dict[str, float] = {}
    for k, v in d.items():
        m = _CWRU.match(k)
        if m:
            records.setdefault(m.group(1), {})[m.group(2)] = np.asarray(
                v, dtype=np.float64
            ).reshape(-1)
            continue
        m = _CWRU_RPM.match(k)
        if m and _scalar(v) is not None:
            rpms[m.group(1)] = _scalar(v)
    file_fs = None
    fs_source = None
    for key in ("fs", "Fs", "FS", "sample_rate", "sampling_rate"):
        if key in d and _scalar(d[key]):
            file_fs = _scalar(d[key])
            fs_source = f"variable {key}"
            break
    if records:
        primary = next((r for r in sorted(records) if r in rpms), sorted(records)[0])
        chans, units = {}, {}
        # all channels of one recording must have one length: keep the primary's length
        n = min(len(v) for v in records[primary].values())
        for rec in [primary] + [r for r in sorted(records) if r != primary]:
            for pos, a in sorted(
                records[rec].items(), key=lambda kv: ("DE", "FE", "BA").index(kv[0])
            ):
                if len(a) < n:
                    continue
                name = pos if rec == primary else f"X{rec}_{pos}"
                chans[name] = a[:n]
                units[name] = "g"
        if file_fs is None:
            m = _FS_TOKEN.search(path.name)
            if m:
                file_fs = 1000.0 * float(m.group(1))
                fs_source = f"file name ({m.group(0)})"
        rpm = rpms.get(primary)
        default = ["DE"] if "DE" in chans else [next(iter(chans))]
        return Recording(
            path=str(path),
            format="mat",
            fs=file_fs,
            channels=chans,
            units=units,
            rpm=rpm,
            roles={k: "bearing" for k in chans},
            default_channels=default,
            meta={"layout": "cwru", "record": f"X{primary}", "fs_source": fs_source},
        )
    # generic: numeric vectors of the most common length
    vecs = {}
    for k, v in d.items():
        a = np.asarray(v)
        if a.dtype.kind in "biuf" and a.ndim <= 2 and a.size > 1 and min(a.shape) == 1:
            vecs[k] = a.astype(np.float64).reshape(-1)
    if not vecs:
        raise InputError(
            f"{path}: no CWRU variables (X<nnn>_DE_time ...), no struct with a signal field "
            f"({'/'.join(_SIGNAL_FIELDS)}) and no numeric vectors; name one with --variable"
        )
    lengths = [len(v) for v in vecs.values()]
    n = max(set(lengths), key=lengths.count)
    rpm = None
    for key in ("rpm", "RPM", "speed_rpm"):
        if key in d and _scalar(d[key]):
            rpm = _scalar(d[key])
    chans = {
        k: v for k, v in vecs.items() if len(v) == n and k.lower() not in ("t", "time", "time_s")
    }
    return Recording(
        path=str(path),
        format="mat",
        fs=file_fs,
        channels=chans,
        rpm=rpm,
        roles={k: "bearing" for k in chans},
        meta={"layout": "generic", "fs_source": fs_source},
    )
