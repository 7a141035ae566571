"""The soak's figures and checks (``scripts/soak.py``): the bag's waveform contiguity, the
receive rate, RSS growth of the children, and the pass/fail list with its summary text.

Separate from the run (which starts ``rotor-twin up --record`` and watches it) so that the
checks can be tested on figures made up for the purpose (``tests/test_soak.py``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from rotor_twin import contract as C
from rotor_twin.bag import BagReader

__all__ = ["MB", "PROCS", "bag_waveforms", "evaluate", "receive_rate", "rss_figures", "summary"]

MB = 1e6
#: the children of ``rotor-twin up --record`` the soak watches
PROCS = ("twin", "monitor", "recorder")


# ---------------------------------------------------------------------- the bag
def bag_waveforms(path: Path, ns: str, fs: float):
    """Per sensor: blocks, samples, the contiguity of ``t`` (missing / duplicated samples,
    bad steps) and ``(log_time_ns, k0, n)`` of every block."""
    out = {}
    with BagReader(path) as bag:
        info = bag.info()
        for s in C.SENSORS:
            topic = C.waveform_topic(ns, s)
            blocks, bad_steps, off_grid = [], 0, 0
            missing = duplicated = gaps = dups = 0
            next_k = None
            first_k = None
            if topic in bag.topics:
                for m in bag.messages(topics=[topic]):
                    d = bag.decode(m)
                    n, step = int(d["width"]) * int(d["height"]), int(d["point_step"])
                    off = next(int(f["offset"]) for f in d["fields"] if f["name"] == "t")
                    t = np.ndarray(
                        (n,),
                        "<f8" if not d["is_bigendian"] else ">f8",
                        buffer=d["data"],
                        offset=off,
                        strides=(step,),
                    )
                    kf = t * fs
                    k = np.rint(kf).astype(np.int64)
                    off_grid += int(np.count_nonzero(np.abs(kf - k) > 1e-3))
                    bad_steps += int(np.count_nonzero(np.diff(k) != 1))
                    if n == 0:
                        continue
                    k0 = int(k[0])
                    if first_k is None:
                        first_k = k0
                    if next_k is not None and k0 != next_k:
                        if k0 > next_k:
                            gaps += 1
                            missing += k0 - next_k
                        else:
                            dups += 1
                            duplicated += next_k - k0
                    next_k = int(k[-1]) + 1 if next_k is None else max(next_k, int(k[-1]) + 1)
                    blocks.append((m.log_time, k0, n))
            samples = sum(b[2] for b in blocks)
            out[s] = {
                "topic": topic,
                "blocks": len(blocks),
                "samples": samples,
                "first_k": first_k,
                "end_k": next_k,
                "gaps": gaps,
                "missing_samples": missing,
                "duplicate_blocks": dups,
                "duplicated_samples": duplicated,
                "bad_steps_in_blocks": bad_steps,
                "off_grid_samples": off_grid,
                "_blocks": blocks,
            }
    return out, info


def receive_rate(blocks, t0: float, t1: float, wall0_ns: int):
    """Samples per second of receive time (least squares of the cumulative sample count
    against the log time) over the blocks received between t0 and t1 s after wall0_ns."""
    if len(blocks) < 3:
        return None
    lt = np.array([b[0] for b in blocks], dtype=np.float64)
    cum = np.cumsum([b[2] for b in blocks]).astype(np.float64)
    rel = (lt - wall0_ns) / 1e9
    sel = (rel >= t0) & (rel <= t1)
    if np.count_nonzero(sel) < 3:
        return None
    x, y = rel[sel], cum[sel]
    return float(np.polyfit(x - x[0], y, 1)[0])


# ---------------------------------------------------------------------- RSS
def rss_figures(samples, t_start: float, t_end: float):
    out = {}
    for name in PROCS:
        pts = [
            (t, row[name][0], row[name][1])
            for t, row, _ in samples
            if t_start <= t <= t_end and row.get(name) is not None
        ]
        if len(pts) < 2:
            out[name] = None
            continue
        t = np.array([p[0] for p in pts])
        rss = np.array([p[1] for p in pts]) / MB
        cpu = np.array([p[2] for p in pts])
        slope = float(np.polyfit((t - t[0]) / 60.0, rss, 1)[0])
        out[name] = {
            "start_mb": round(float(rss[0]), 2),
            "end_mb": round(float(rss[-1]), 2),
            "min_mb": round(float(rss.min()), 2),
            "max_mb": round(float(rss.max()), 2),
            "growth_mb": round(float(rss[-1] - rss[0]), 2),
            "slope_mb_per_min": round(slope, 3),
            "samples": len(pts),
            "cpu_percent_of_one_core": round(100 * float((cpu[-1] - cpu[0]) / (t[-1] - t[0])), 1),
        }
    return out


def evaluate(
    fig: dict,
    max_rss_growth_mb: float,
    max_rss_slope: float,
    max_rate_error: float,
    max_log_delay_ms: float = 250.0,
) -> list:
    """``[(check, ok, detail)]``."""
    checks = []

    def add(name, ok, detail):
        checks.append((name, bool(ok), detail))

    add(
        "children ran to the end",
        fig["died"] is None and all(c == 0 for c in fig["exit_codes"].values()),
        f"died: {fig['died']}; exit codes {fig['exit_codes']}",
    )
    final = fig.get("twin_final")
    add(
        "twin final status received",
        final is not None,
        "state stopped with the published counts" if final else "no final status from the twin",
    )
    fv = (final or {}).get("values", {})
    for s, w in fig["bag_waveforms"].items():
        pub = int(fv.get(f"samples_{s}", -1))
        add(
            f"{s}: bag holds every published sample",
            pub == w["samples"] and w["first_k"] == 0,
            f"published {pub}, in the bag {w['samples']} ({w['blocks']} blocks), first k "
            f"{w['first_k']}",
        )
        add(
            f"{s}: t contiguous",
            w["gaps"] == 0
            and w["duplicate_blocks"] == 0
            and w["bad_steps_in_blocks"] == 0
            and w["off_grid_samples"] == 0,
            f"gaps {w['gaps']} ({w['missing_samples']} samples), duplicated blocks "
            f"{w['duplicate_blocks']}, "
            f"bad steps {w['bad_steps_in_blocks']}, off-grid {w['off_grid_samples']}",
        )
        rate = w.get("receive_rate_hz")
        add(
            f"{s}: real time kept",
            rate is not None and abs(rate / fig["fs_hz"] - 1) <= max_rate_error,
            f"{rate:.2f} samples/s received (fs {fig['fs_hz']:g})" if rate else "too few blocks",
        )
    st = (fig.get("stream_final") or {}).get("values", {})
    add(
        "monitor: no gap, nothing missing or dropped",
        st
        and fig.get("monitor_covers_last_block")
        and all(st.get(k) == "0" for k in ("gaps", "missing_samples", "restarts", "dropped")),
        f"gaps {st.get('gaps')}, missing {st.get('missing_samples')}, restarts "
        f"{st.get('restarts')}, "
        f"dropped {st.get('dropped')}, samples {st.get('samples')}, last status covers the last "
        "block: "
        f"{fig.get('monitor_covers_last_block')}",
    )
    rep = fig.get("recorder_report") or {}
    add(
        "recorder: nothing dropped or lost",
        rep
        and rep.get("dropped") == 0
        and rep.get("transport_gaps") == 0
        and rep.get("received") == rep.get("written")
        and not rep.get("failed"),
        f"received {rep.get('received')}, written {rep.get('written')}, dropped "
        f"{rep.get('dropped')}, "
        f"transport gaps {rep.get('transport_gaps')}, failed {rep.get('failed')}",
    )
    late = fig.get("log_minus_stamp_ms") or {}
    worst = max(late.items(), key=lambda kv: kv[1]["p99_ms"], default=None)
    add(
        "recorder: log time - header stamp in time",
        worst is not None and worst[1]["p99_ms"] <= max_log_delay_ms,
        "no message with a header in the measured period"
        if worst is None
        else f"worst p99 {worst[1]['p99_ms']:.1f} ms ({worst[0]}); limit {max_log_delay_ms:g} ms",
    )
    long_run = fig["minutes"] >= 5
    for name in PROCS:
        r = fig["rss"].get(name)
        if r is None:
            add(f"{name}: RSS flat", False, "no RSS samples")
            continue
        ok = r["growth_mb"] <= max_rss_growth_mb and (
            not long_run or r["slope_mb_per_min"] <= max_rss_slope
        )
        lim = f"limits: growth <= {max_rss_growth_mb:g} MB" + (
            f", slope <= {max_rss_slope:g} MB/min" if long_run else ""
        )
        add(
            f"{name}: RSS flat",
            ok,
            f"{r['start_mb']:.1f} -> {r['end_mb']:.1f} MB ({r['growth_mb']:+.1f} MB, "
            f"{r['slope_mb_per_min']:+.2f} MB/min); {lim}",
        )
    return checks


def summary(fig: dict, checks) -> str:
    fv = (fig.get("twin_final") or {}).get("values", {})
    hist = [v for _, v in fig.get("twin_history", []) if v.get("state") == "running"]
    rtf = [float(v["real_time_factor"]) for v in hist[1:]] or [float("nan")]
    lines = [
        f"soak: {fig['minutes']:g} min measured after a {fig['warmup_s']:g} s warm-up; load "
        "average "
        f"{fig.get('load_start', [float('nan')])[0]:.2f} at start, "
        f"{fig.get('load_end', [float('nan')])[0]:.2f} at end"
        f" (mean {np.mean(fig['load_samples']) if fig['load_samples'] else float('nan'):.2f}); "
        f"{os.cpu_count()} CPUs",
        f"twin: {fv.get('blocks')} blocks, overruns {fv.get('overruns')}, max lateness "
        f"{fv.get('max_lateness_s')} s,"
        f" real-time factor per period min {min(rtf):.4f} max {max(rtf):.4f}",
        "sensor          published   in bag      blocks  gaps  dup  receive rate (Hz)",
    ]
    for s, w in fig["bag_waveforms"].items():
        rate = w.get("receive_rate_hz")
        lines.append(
            f"{s:15s} {fv.get(f'samples_{s}', '?'):>10}  {w['samples']:>10}  {w['blocks']:>6}  "
            f"{w['gaps']:>4}  "
            f"{w['duplicate_blocks']:>3}  {rate if rate is None else round(rate, 2)}"
        )
    st = (fig.get("stream_final") or {}).get("values", {})
    rep = fig.get("recorder_report") or {}
    lines.append(
        f"monitor: gaps {st.get('gaps')}, missing {st.get('missing_samples')}, restarts "
        f"{st.get('restarts')}, "
        f"dropped {st.get('dropped')}"
    )
    lines.append(
        f"recorder: received {rep.get('received')}, written {rep.get('written')}, dropped "
        f"{rep.get('dropped')}, "
        f"transport gaps {rep.get('transport_gaps')}; bag "
        f"{fig['bag_info']['size_bytes'] / MB:.1f} MB, "
        f"{fig['bag_info']['message_count']} messages"
    )
    lines.append(
        "log_time - header.stamp (ms)                      n     p50     p99     max"
        "  (log - publish p99)"
    )
    for topic, v in (fig.get("log_minus_stamp_ms") or {}).items():
        lines.append(
            f"{topic:44s} {v['count']:7d} {v['p50_ms']:7.1f} {v['p99_ms']:7.1f} {v['max_ms']:7.1f}"
            f"  {v.get('after_publish_p99_ms', float('nan')):7.1f}"
        )
    lines.append("process   RSS start   end (MB)  growth  slope (MB/min)  CPU (% of a core)")
    for name in PROCS:
        r = fig["rss"].get(name)
        if r:
            lines.append(
                f"{name:9s} {r['start_mb']:9.1f} {r['end_mb']:9.1f} {r['growth_mb']:+7.1f} "
                f"{r['slope_mb_per_min']:+14.3f} {r['cpu_percent_of_one_core']:10.1f}"
            )
    for name, ok, detail in checks:
        lines.append(f"{'PASS' if ok else 'FAIL'}  {name}: {detail}")
    return "\n".join(lines)
