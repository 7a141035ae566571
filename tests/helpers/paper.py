"""``scripts/reproduce_paper.py --quick`` once per session, in the background.

The quick study costs ~80 CPU-s (simulations, the printed equations, ~20 figures): run where
tests/test_reproduce.py's fixture needs it, it adds that much wall time to the suite. So when
the session has tests of tests/test_reproduce.py selected, tests/conftest.py starts it in the
background (:func:`start`, at ``nice`` :data:`NICE`, so that the tests' own processes keep the
CPU they need and the study takes what is left) as soon as the numba cache is current -- at
once when it is, or right after the test that compiled it (a study started on a cold cache
would compile the simulator a second time, in its workers). The fixture then waits for it
(:func:`result`), giving it back the normal priority when it can (root, or a ``RLIMIT_NICE``
that allows it). ``ROTOR_TWIN_TEST_PAPER_BACKGROUND=0`` runs it in the fixture instead, when
the fixture asks, as before; so does a pytest-xdist worker (``scripts/test.sh`` runs two): each
worker collects every test but runs only some, so a study started at collection would run in
every worker, and the fixture's worker simply runs it while the other worker goes on.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

__all__ = ["ENV", "NICE", "cache_is_current", "wanted", "start", "started", "result", "stop"]

REPO = Path(__file__).resolve().parents[2]
ENV = "ROTOR_TWIN_TEST_PAPER_BACKGROUND"
NICE = 10


class _Run:
    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="rotor_twin_paper_"))
        self.out = self.dir / "paper"
        self._stdout = open(self.dir / "stdout.txt", "w")  # closed in finish()
        self._stderr = open(self.dir / "stderr.txt", "w")
        self.proc = subprocess.Popen(
            [sys.executable, str(REPO / "scripts" / "reproduce_paper.py"), "--quick"]
            + ["--out", str(self.out)],
            stdout=self._stdout,
            stderr=self._stderr,
            text=True,
            cwd=REPO,
            preexec_fn=lambda: os.nice(NICE),
        )

    def renice(self, value: int = 0) -> None:
        """Back to ``value`` for the study and its workers, where allowed (best effort: a user
        without the right keeps the lower priority, and waits longer)."""
        import psutil

        try:
            procs = [psutil.Process(self.proc.pid)]
            procs += procs[0].children(recursive=True)
        except psutil.NoSuchProcess:
            return
        for p in procs:
            try:
                p.nice(value)
            except (psutil.AccessDenied, psutil.NoSuchProcess, PermissionError):
                pass  # not allowed (or gone): it goes on at NICE

    def finish(self, timeout: float) -> subprocess.CompletedProcess[str]:
        try:
            self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                _kill_tree(self.proc)
                self.proc.wait(10)
            self._stdout.close()
            self._stderr.close()
        return subprocess.CompletedProcess(
            self.proc.args,
            self.proc.returncode,
            (self.dir / "stdout.txt").read_text(),
            (self.dir / "stderr.txt").read_text(),
        )


_RUN: list[_Run] = []  # the study running
_RESULT: list[tuple[subprocess.CompletedProcess[str], Path]] = []  # its outcome, once waited
_DIRS: list[Path] = []  # to remove at the end of the session


def cache_is_current() -> bool:
    """Whether the simulator's numba cache is compiled for the current sources (its warm-up
    stamp matches): then the study's workers only load it."""
    from rotor_twin.physics import _warmup

    stamp = _warmup._read_stamp(_warmup.cache_dir() / _warmup.STAMP_NAME)
    return stamp.get("key") == json.loads(json.dumps(_warmup.cache_key()))


def wanted() -> bool:
    """Whether to start the study in the background (not under pytest-xdist: see above)."""
    return os.environ.get(ENV, "1") != "0" and not os.environ.get("PYTEST_XDIST_WORKER")


def start() -> None:
    """Start the study in the background (once per session)."""
    if not started():
        run = _Run()
        _RUN.append(run)
        _DIRS.append(run.dir)


def started() -> bool:
    return bool(_RUN or _RESULT)


def result(timeout: float = 600.0) -> tuple[subprocess.CompletedProcess[str], Path]:
    """The study's outcome and its output directory (starting it now if it was not)."""
    if not _RESULT:
        start()
        run = _RUN.pop()
        run.renice(0)
        _RESULT.append((run.finish(timeout), run.out))
    return _RESULT[0]


def _kill_tree(proc: subprocess.Popen[str]) -> None:
    import psutil

    try:
        procs = [psutil.Process(proc.pid)]
        procs += procs[0].children(recursive=True)
    except psutil.NoSuchProcess:
        return
    for p in procs:
        try:
            p.kill()
        except psutil.NoSuchProcess:
            pass  # gone already


def stop() -> None:
    """End of session: stop a study still running (and its workers), remove its files."""
    while _RUN:
        run = _RUN.pop()
        if run.proc.poll() is None:
            _kill_tree(run.proc)
        run.finish(10.0)
    while _DIRS:
        shutil.rmtree(_DIRS.pop(), ignore_errors=True)
    _RESULT.clear()
