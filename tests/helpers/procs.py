"""The CLI in a subprocess: run to completion, or started in the background and stopped."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
from collections.abc import Mapping
from pathlib import Path

__all__ = ["REPO", "cli_command", "run_cli", "Background"]

REPO = Path(__file__).resolve().parents[2]


def cli_command(*args: object) -> list[str]:
    """``[python, -m, rotor_twin, *args]`` (with this interpreter: the worktree's rotor_twin)."""
    return [sys.executable, "-m", "rotor_twin", *map(str, args)]


def run_cli(
    *args: object, env: Mapping[str, str], timeout: float = 120.0, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """``rotor-twin ARGS`` to completion; stdout and stderr captured as text."""
    return subprocess.run(
        cli_command(*args),
        capture_output=True,
        text=True,
        env=dict(env),
        timeout=timeout,
        cwd=cwd,
    )


class Background:
    """``rotor-twin ARGS`` running in the background; its output lines (stdout and stderr
    merged) collect in :attr:`lines` as they come. :meth:`stop` ends it (SIGTERM, then SIGKILL
    after ``grace_s``) and returns its exit code; also a context manager."""

    def __init__(self, *args: object, env: Mapping[str, str], cwd: Path | None = None) -> None:
        self.proc = subprocess.Popen(
            cli_command(*args),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=dict(env),
            text=True,
            cwd=cwd,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)

    def tail(self, n: int = 30) -> str:
        """The last ``n`` output lines (for assertion messages)."""
        return "".join(self.lines[-n:])

    def stop(self, sig: int = signal.SIGTERM, grace_s: float = 10.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(grace_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        self._reader.join(5.0)
        return int(self.proc.returncode)

    def __enter__(self) -> Background:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
