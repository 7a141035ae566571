"""What the benchmark scripts share: CPU hogs to measure under load, and the JSON they write.

Imported by the scripts of this folder (``from _bench import ...``: a script's folder is on
``sys.path`` when it runs); not part of the package, and not for tests.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any


def start_cpu_hogs(n: int) -> list[subprocess.Popen]:
    """``n`` CPU-bound processes (``while True: pass``), to measure under load."""
    return [
        subprocess.Popen([sys.executable, "-c", "while True: pass"], stdin=subprocess.DEVNULL)
        for _ in range(n)
    ]


def stop_cpu_hogs(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.kill()
    for p in procs:
        p.wait(10)


def hog_run_doc(
    benchmark: str, cpu_hogs: int, load0: float, results: list, **extra: Any
) -> dict[str, Any]:
    """The JSON document of a run with ``cpu_hogs`` CPU hogs: what was measured, the CPU
    count, the load average at the start (``load0``) and now, and the results."""
    return {
        "benchmark": benchmark,
        **extra,
        "cpu_count": os.cpu_count(),
        "cpu_hogs": cpu_hogs,
        "load_avg_1min_at_start": load0,
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "results": results,
    }


def write_json(path: str | Path, doc: Any, indent: int = 1) -> None:
    """Write ``doc`` as JSON to ``path`` (its folder created) and say so."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(doc, indent=indent))
    print(f"wrote {path}")
