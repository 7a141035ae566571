"""Reader for rosbag2 bags recorded from the twin (``rotor-twin record``): the waveforms.

``read_bag(path, fs=None) -> Recording`` for the reader registry (``rotor-twin diagnose BAG``):

* channels: one per sensor found on ``<ns>/<sensor>/waveform`` (``bearing_left``,
  ``bearing_right``, ``disk``), the acceleration axis the live monitor analyses (``ay``
  unless the recorded monitor parameters say otherwise), in m/s^2; role ``disk`` for the
  disk (rub), ``bearing`` otherwise -- the same names and roles as the live monitor node, so
  the alarm timelines compare one to one;
* ``shaft_angle``: the disk waveform's ``shaft_angle``; ``fs`` from the ``t`` field;
* ``extra``: every other waveform field as ``<sensor>_<field>`` (``t`` included);
* ``bearing``: the twin's bearing geometry recorded in the bag (``custom_data``
  ``rotor_twin.twin_params``), else the monitor's catalog bearing, else None;
* the stream starts where the live monitor's analysis started when the bag holds the
  monitor's ``stream`` status (so the evaluation windows line up), else at the first
  sample all sensors have; it ends at the first gap or restart of ``t``;
* ``meta``: ``t0_s`` (stream time of the first sample), ``namespace``, ``live_alarms`` (the
  alarm changes the live monitor published on /diagnostics: ``{t, sensor, fault, from,
  to}``), ``monitor_params``, ``bag`` (path, topics, counts), ``notes``.

Pure numpy: CDR is decoded with the message definitions stored in the bag.
"""

from __future__ import annotations

import json
import logging
import re
from pathlib import Path

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.io.recording import Recording

_log = logging.getLogger(__name__)

__all__ = ["read_bag", "is_bag", "live_alarms", "alarm_changes", "SENSORS"]

SENSORS = ("bearing_left", "bearing_right", "disk")
_WAVE = re.compile(r"^(?P<ns>(/[^/]+)*)/(?P<sensor>bearing_left|bearing_right|disk)/waveform$")
_STATUS = re.compile(r"^(?P<ns>/\S*)/monitor: (?P<sensor>\w+)/(?P<fault>\w+)$")
_LEVELS = {0: "ok", 1: "warn", 2: "error", 3: "stale"}


def is_bag(path) -> bool:
    """A rosbag2 directory (metadata.yaml or .mcap files inside) or an ``.mcap`` file."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file() or any(p.glob("*.mcap"))
    return p.suffix.lower() == ".mcap"


def _columns(msg: dict) -> dict:
    """``{field: float64 array}`` of a decoded PointCloud2 dict (the bag's CDR decoder): the
    layout is read by :func:`rotor_twin.contract.pointcloud.decode`, the one PointCloud2 reader."""
    from types import SimpleNamespace

    from rotor_twin.contract.pointcloud import decode

    view = SimpleNamespace(
        point_step=msg["point_step"],
        width=msg["width"],
        height=msg["height"],
        is_bigendian=msg["is_bigendian"],
        data=msg["data"],
        fields=[
            SimpleNamespace(
                name=f["name"], offset=f["offset"], datatype=f["datatype"], count=f.get("count", 1)
            )
            for f in msg["fields"]
        ],
    )
    return {k: np.asarray(v, dtype=np.float64) for k, v in decode(view).items() if v.ndim == 1}


def _stamp(msg):
    s = msg["header"]["stamp"]
    return int(s["sec"]) * 1_000_000_000 + int(s["nanosec"])


def live_alarms(bag, ns: str):
    """``(alarms, stream_start_t)`` from the monitor's /diagnostics in ``bag``.

    alarms: the level changes of every ``<ns>/monitor: <sensor>/<fault>`` status, in order
    (``t`` = the stream time at which the level was entered); stream_start_t: stream time of
    the first sample the live monitor analysed (None if unknown).
    """
    if "/diagnostics" not in bag.topics:
        return [], None
    from rotor_twin.bag.cdr import CdrError

    arrays = []
    for m in bag.messages(topics=["/diagnostics"]):
        try:
            arrays.append(bag.decode(m))
        except (CdrError, InputError) as err:  # a corrupt status (or no schema) is skipped
            _log.warning("a /diagnostics message was skipped: cannot decode it (%s)", err)
            continue
    return alarm_changes(arrays, ns)


def alarm_changes(arrays, ns: str):
    """:func:`live_alarms` over decoded ``DiagnosticArray`` dicts (in publication order)."""
    level = {}
    out = []
    start = None
    stream_name = f"{ns}/monitor: stream"
    for arr in arrays:
        for st in arr.get("status", []):
            name = st.get("name", "")
            vals = {kv["key"]: kv["value"] for kv in st.get("values", [])}
            if name == stream_name and start is None:
                try:
                    samples = int(vals.get("samples") or 0)
                    t_last = float(vals.get("stream_time_s") or "nan")
                    fs = float(vals.get("fs_hz") or "nan")
                    if (
                        samples > 0
                        and int(vals.get("restarts") or 0) == 0
                        and int(vals.get("gaps") or 0) == 0
                        and np.isfinite(t_last)
                        and fs > 0
                    ):
                        start = t_last - (samples - 1) / fs
                except ValueError:
                    pass
                continue
            mm = _STATUS.match(name)
            if not mm or mm["ns"] != ns or mm["sensor"] == "stream":
                continue
            key = (mm["sensor"], mm["fault"])
            lv = vals.get("level") or _LEVELS.get(int(st.get("level", 0)), "ok")
            prev = level.get(key, "ok")
            if lv != prev:
                t = vals.get("since_t_s") or vals.get("t_s") or ""
                try:
                    t = float(t)
                except ValueError:
                    t = None
                out.append({"t": t, "sensor": key[0], "fault": key[1], "from": prev, "to": lv})
                level[key] = lv
    return out, start


def read_bag(path: Path, fs=None) -> Recording:
    from rotor_twin.bag.cdr import CdrError
    from rotor_twin.bag.reader import BagReader

    notes = []
    with BagReader(path) as bag:
        waves = {}
        for name in bag.topics:
            m = _WAVE.match(name)
            if m:
                waves.setdefault(m["ns"], {})[m["sensor"]] = name
        if not waves:
            raise InputError(
                f"{path}: no <namespace>/<sensor>/waveform topic in the bag "
                f"(it has {', '.join(sorted(bag.topics)) or 'no topics'})"
            )
        ns = max(
            waves,
            key=lambda k: (
                len(waves[k]),
                sum(bag.topics[t].message_count for t in waves[k].values()),
            ),
        )
        if len(waves) > 1:
            notes.append(f"several namespaces recorded ({', '.join(sorted(waves))}); using {ns}")
        topics = waves[ns]
        custom = (bag.meta or {}).get("custom_data") or {}
        mon_params = _json(custom.get("rotor_twin.monitor_params"))
        twin_params = _json(custom.get("rotor_twin.twin_params"))
        axis = "a" + str(mon_params.get("axis", "y"))
        blocks = {s: [] for s in topics}
        by_topic = {t: s for s, t in topics.items()}
        for m in bag.messages(topics=list(topics.values())):
            s = by_topic[m.topic]
            try:
                cols = _columns(bag.decode(m))
            except (CdrError, KeyError, ValueError, TypeError) as err:  # a malformed message
                raise InputError(f"{path}: cannot decode {m.topic} ({err})") from None
            if "t" not in cols or cols["t"].size == 0:
                continue
            blocks[s].append(cols)
        alarms, live_start = live_alarms(bag, ns)
        info = bag.info()
    sensors = [s for s in SENSORS if blocks.get(s)]
    if not sensors:
        raise InputError(f"{path}: the waveform topics hold no samples")
    # sample rate from t
    fs_file = None
    for b in blocks[sensors[0]]:
        if b["t"].size >= 2:
            fs_file = round((b["t"].size - 1) / (float(b["t"][-1]) - float(b["t"][0])), 3)
            break
    if fs_file is None and fs is None:
        raise InputError(f"{path}: cannot tell the sample rate (blocks of one sample); use --fs")
    rate = float(fs) if fs is not None else fs_file
    series = {}
    for s in sensors:
        series[s] = _contiguous(blocks[s], rate, s, notes)
    k_start = max(int(v["k"][0]) for v in series.values())
    if live_start is not None:
        k_live = int(round(live_start * rate))
        if k_live >= k_start:
            k_start = k_live
            notes.append(
                f"starts at t = {k_live / rate:.4f} s, where the live monitor's analysis started"
            )
        else:
            notes.append(
                f"the live monitor started at t = {live_start:.4f} s, before the bag's common "
                f"start t = {k_start / rate:.4f} s: alarm times may differ"
            )
    k_end = min(int(v["k"][-1]) for v in series.values())
    if k_end < k_start:
        raise InputError(f"{path}: the sensors' waveforms do not overlap in time")
    chans, extra = {}, {}
    for s in sensors:
        v = series[s]
        i0 = int(k_start - v["k"][0])
        i1 = int(k_end - v["k"][0]) + 1
        for f, arr in v["cols"].items():
            if f == axis:
                chans[s] = arr[i0:i1]
            extra[f"{s}_{f}"] = arr[i0:i1]
        if s not in chans:
            raise InputError(f"{path}: {topics[s]} has no field {axis!r}")
    shaft = extra.get("disk_shaft_angle")
    bearing = None
    if all(
        k in twin_params
        for k in ("bearing.n_balls", "bearing.ball_diameter_m", "bearing.pitch_diameter_m")
    ):
        bearing = {
            "n_balls": int(twin_params["bearing.n_balls"]),
            "ball_diameter_m": float(twin_params["bearing.ball_diameter_m"]),
            "pitch_diameter_m": float(twin_params["bearing.pitch_diameter_m"]),
        }
    elif mon_params.get("bearing") not in (None, "", "twin"):
        bearing = str(mon_params["bearing"])
    roles = {s: ("disk" if s == "disk" else "bearing") for s in sensors}
    meta = {
        "t0_s": k_start / rate,
        "namespace": ns,
        "live_alarms": alarms,
        "live_start_t_s": live_start,
        "monitor_params": mon_params,
        "notes": notes,
        "bag": {
            "path": info["path"],
            "files": info["files"],
            "complete": info["complete"],
            "topics": {t["name"]: t["message_count"] for t in info["topics"]},
            "problems": info["problems"],
        },
    }
    return Recording(
        path=str(path),
        format="bag",
        fs=rate,
        channels=chans,
        units={s: "m/s^2" for s in chans},
        shaft_angle=shaft,
        extra=extra,
        roles=roles,
        bearing=bearing,
        default_channels=list(chans),
        meta=meta,
    )


def _contiguous(blocks, fs, sensor, notes):
    """Concatenate a sensor's blocks (in the order received) up to the first gap/restart."""
    keep = []
    next_k = None
    for b in blocks:
        k = np.rint(b["t"] * fs).astype(np.int64)
        if next_k is not None and int(k[0]) != next_k:
            if int(k[0]) < next_k and int(k[-1]) < next_k and float(b["t"][0]) >= 1.0:
                continue  # a duplicate block
            what = (
                "restarts (twin reset)"
                if int(k[0]) < next_k
                else f"has a gap of {int(k[0]) - next_k} samples"
            )
            notes.append(f"{sensor}: t {what} at {float(b['t'][0]):.4f} s; analysed up to there")
            break
        if k.size > 1 and not np.all(np.diff(k) == 1):
            notes.append(
                f"{sensor}: gap inside the block at {float(b['t'][0]):.4f} s; analysed up to there"
            )
            break
        keep.append(b)
        next_k = int(k[-1]) + 1
    cols = {f: np.concatenate([b[f] for b in keep]) for f in keep[0]}
    return {"k": np.rint(cols["t"] * fs).astype(np.int64), "cols": cols}


def _json(s):
    if not s:
        return {}
    try:
        v = json.loads(s)
    except ValueError:
        return {}
    return v if isinstance(v, dict) else {}
