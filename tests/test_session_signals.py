"""The test session's children can be stopped with SIGINT, however pytest was started
(tests/conftest.py's pytest_configure: a session that inherited SIGINT ignored, e.g. started
with ``&`` by a script, restores it, so the twin and monitor the tests start stop on SIGINT)."""

from __future__ import annotations

import signal
import subprocess
import sys


def test_sigint_is_not_ignored_in_the_session() -> None:
    assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN


def test_a_child_of_the_session_gets_sigint_at_its_default() -> None:
    r = subprocess.run(
        [sys.executable, "-c", "import signal; print(signal.getsignal(signal.SIGINT))"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    # Python installs its KeyboardInterrupt handler only over an inherited SIG_DFL
    assert r.returncode == 0 and "default_int_handler" in r.stdout, r.stdout + r.stderr
