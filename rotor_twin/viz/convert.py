"""Offline: a recorded bag (or a simulator run file) -> a rerun recording, as fast as the
data can be decoded (no real-time pacing).

>>> summary = bag_to_rrd("recordings/demo/bag", "recordings/demo/viewer.rrd")   # doctest: +SKIP
>>> print(summary["open"])                                                        # doctest: +SKIP
rerun recordings/demo/viewer.rrd

Geometry (stator circle, fault-frequency marks): the ``params`` passed in, else the twin's
parameters the recorder stored in the bag (``metadata.yaml`` custom_data
``rotor_twin.twin_params``), else none.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin import contract as C
from rotor_twin.viz import paths as P
from rotor_twin.viz.config import VizConfig

if TYPE_CHECKING:
    from rotor_twin.viz.logger import TwinLogger

__all__ = [
    "bag_to_rrd",
    "run_to_rrd",
    "rrd_beside_bag",
    "params_from_twin_values",
    "bag_namespace",
    "open_recording",
]


def params_from_twin_values(values: dict):
    """A validated ``Params`` from the twin node's parameter values (model keys only), or None
    if they do not make a valid set."""
    from rotor_twin.errors import RotorTwinError
    from rotor_twin.physics.params import SPECS, Params

    model = {k: v for k, v in values.items() if k in SPECS and v is not None}
    if not model:
        return None
    try:
        return Params(model)
    except RotorTwinError:
        return None


def bag_namespace(topics) -> str | None:
    """The twin namespace of a bag, from its waveform topic names (None if there is none)."""
    found = sorted({t[: -len("/disk/waveform")] for t in topics if t.endswith("/disk/waveform")})
    if not found:
        found = sorted({t.rsplit("/", 2)[0] for t in topics if t.endswith("/waveform")})
    return found[0] if found else None


def open_recording(sinks, cfg: VizConfig, recording_id: str | None = None, name: str | None = None):
    """A RecordingStream on ``sinks`` (a :class:`rotor_twin.viz.sinks.Sinks` or a list of
    rerun sinks), with the default blueprint, log-time/tick timelines off."""
    import rerun as rr

    from rotor_twin.viz.blueprint import default_blueprint

    rec = rr.RecordingStream(P.APP_ID, recording_id=recording_id)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    sink_list = sinks.sinks if hasattr(sinks, "sinks") else list(sinks)
    rec.set_sinks(*sink_list, default_blueprint=default_blueprint(cfg))
    if name:
        rec.send_recording_name(name)
    return rec


def _cfg_for(params, source, settings):
    if params is not None:
        return VizConfig.from_params(params, source=source, **settings)
    return VizConfig(geometry_source="none", **settings)


def _start(
    kind: str, path: str | Path, cfg: VizConfig, sinks: Any, out: str | Path | None
) -> tuple[Any, Any, TwinLogger]:
    """The sinks (``--save out`` unless given), the recording of ``path`` (a ``kind`` =
    "bag" or "run") on them, and a logger that has logged the static entities."""
    from rotor_twin.viz.logger import TwinLogger
    from rotor_twin.viz.sinks import Sinks

    if sinks is None:
        if out is None:
            raise InputError(
                f"{kind} conversion needs an output: --save FILE.rrd (or --spawn / --serve)"
            )
        sinks = Sinks.open(save=out)
    rec = open_recording(
        sinks, cfg, recording_id=f"{kind}:{Path(path).resolve()}", name=Path(path).name
    )
    logger = TwinLogger(rec, cfg)
    logger.log_static()
    return sinks, rec, logger


def bag_to_rrd(
    bag, out=None, *, params=None, namespace=None, sinks=None, settings=None, progress=None
) -> dict:
    """Convert bag directory / ``.mcap`` ``bag`` to rerun (``out`` .rrd and/or ``sinks``).

    Returns a summary dict: ``namespace``, ``geometry`` (where it came from), ``counts``
    (TwinLogger counts), ``sim_s`` (simulation time span), ``wall_s``, ``speedup``,
    ``out`` and ``open`` (the command that opens it).
    """
    from rotor_twin.bag import BagReader
    from rotor_twin.viz.feed import Feeder

    settings = dict(settings or {})
    t_wall = time.perf_counter()
    with BagReader(bag) as reader:
        info = reader.info()
        topics = [t["name"] for t in info.get("topics", [])] or list(reader.topics)
        ns = C.normalize_namespace(namespace) if namespace else bag_namespace(topics)
        if ns is None:
            raise InputError(
                f"bag {str(bag)!r}: no <ns>/<sensor>/waveform topic (is it a rotor_twin bag?)"
            )
        source = "given parameters"
        if params is None:
            raw = (info.get("custom_data") or {}).get("rotor_twin.twin_params")
            if raw:
                try:
                    params = params_from_twin_values(json.loads(raw))
                except (ValueError, TypeError):
                    params = None
                source = "the twin's parameters stored in the bag"
        cfg = _cfg_for(params, source if params is not None else "none", settings)
        sinks, rec, logger = _start("bag", bag, cfg, sinks, out)
        feeder = Feeder(logger, ns)
        wanted = [t for t in topics if feeder.topic_kind(t) is not None]
        n = 0
        for m in reader.messages(topics=wanted):
            try:
                msg = reader.decode(m)
            except Exception as err:  # noqa: BLE001 - any decoder failure: counted, reported, skipped
                logger.counts["decode_errors"] += 1
                if logger.counts["decode_errors"] == 1 and progress:
                    progress(
                        f"skipping undecodable message on {m.topic} ({err.__class__.__name__})"
                    )
                continue
            feeder.feed(m.topic, msg)
            n += 1
            if progress and n % 2000 == 0:
                progress(f"{n} messages, sim time {logger.t_last or 0:.2f} s")
        logger.flush()
    sinks.close(rec)
    return _summary(logger, ns, cfg, out, time.perf_counter() - t_wall)


def run_to_rrd(path, out=None, *, params=None, sinks=None, settings=None, block_s=0.05) -> dict:
    """Convert a simulator run file (``rotor-twin simulate`` .npz) the same way (blocks of
    ``block_s``, like the twin's topics; the disk carries the shaft angle)."""
    from rotor_twin.physics.params import Params

    settings = dict(settings or {})
    t_wall = time.perf_counter()
    try:
        z = np.load(path)
        data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as err:
        raise InputError(
            f"run file {str(path)!r}: cannot read ({err.__class__.__name__})"
        ) from None
    need = ["t", "shaft_angle", "speed_hz"] + [
        f"{s}_{c}" for s in C.SENSORS for c in ("x", "y", "ax", "ay")
    ]
    missing = [k for k in need if k not in data]
    if missing:
        raise InputError(
            f"run file {str(path)!r}: missing {', '.join(missing)} (not a rotor-twin "
            f"simulate file?)"
        )
    source = "given parameters"
    if params is None and "params_json" in data:
        params = Params.from_json(str(data["params_json"]))
        source = "the run file's parameters"
    cfg = _cfg_for(params, source if params is not None else "none", settings)
    sinks, rec, logger = _start("run", path, cfg, sinks, out)
    fs = float(data["fs"]) if "fs" in data else cfg.fs_hz or 25600.0
    b = max(1, int(round(block_s * fs)))
    t = data["t"]
    for k in range(0, t.size, b):
        sl = slice(k, k + b)
        for s in cfg.sensors:
            logger.waveform(
                s,
                t[sl],
                data[f"{s}_x"][sl],
                data[f"{s}_y"][sl],
                data[f"{s}_ax"][sl],
                data[f"{s}_ay"][sl],
                shaft_angle=data["shaft_angle"][sl] if s == "disk" else None,
            )
    step = max(1, int(fs // 100))
    logger.shaft_speed_columns(t[::step], data["speed_hz"][::step])
    logger.flush()
    sinks.close(rec)
    return _summary(logger, None, cfg, out, time.perf_counter() - t_wall)


def _summary(logger, ns, cfg, out, wall):
    span = (logger.t_last - logger.t_first) if logger.t_first is not None else 0.0
    return {
        "namespace": ns,
        "geometry": cfg.geometry_source,
        "counts": dict(logger.counts),
        "sim_s": span,
        "wall_s": wall,
        "speedup": (span / wall) if wall > 0 else float("inf"),
        "out": None if out is None else str(out),
        "open": None if out is None else f"rerun {out}",
    }


def rrd_beside_bag(bag, out=None, log=print) -> Path:
    """The ``rotor-twin demo`` hook: convert ``bag`` to ``<bag>.rrd`` beside it (or ``out``),
    print how to open it, return the path."""
    bag = Path(bag)
    out = Path(out) if out is not None else bag.parent / (bag.name.removesuffix(".mcap") + ".rrd")
    s = bag_to_rrd(bag, out)
    if log is not None:
        log(
            f"viewer recording: {out} ({s['sim_s']:.1f} s of simulation, converted in "
            f"{s['wall_s']:.1f} s)"
        )
        log(f"  open it with:  rerun {out}      (or: rotor-twin view {bag} --spawn / --serve)")
    return out
