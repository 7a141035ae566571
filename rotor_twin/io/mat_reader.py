"""MATLAB ``.mat`` files: the CWRU bearing data layout, or plain numeric vectors.

CWRU layout: variables ``X<nnn>_DE_time``, ``X<nnn>_FE_time``, ``X<nnn>_BA_time`` (N x 1,
acceleration in g) and ``X<nnn>RPM`` (the measured speed). Channels are named ``DE``, ``FE``,
``BA``; if a file holds several records, the one with an RPM variable gets the short names
and the others are ``X<nnn>_DE`` etc. The sample rate is not stored: it is taken from a
``12k`` / ``48k`` token in the file name (the data set's naming), else from ``--fs``.

Other .mat files: every numeric vector of the most common length is a channel (unit
unknown); scalars named ``fs``/``Fs``/``sample_rate`` and ``rpm``/``RPM`` are used.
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


def read_mat(path: Path, fs=None) -> Recording:
    d = {k: v for k, v in _loadmat(path).items() if not k.startswith("__")}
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
        raise InputError(f"{path}: no CWRU variables (X<nnn>_DE_time ...) and no numeric vectors")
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
