"""Shared test fixtures: repository paths and a subprocess environment for the CLI."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
CWRU = SHARED / "data" / "cwru"


@pytest.fixture
def cli_env():
    """Environment for running `python -m rotor_twin` in a subprocess."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture
def cli(cli_env):
    """Run the CLI in a subprocess; returns CompletedProcess (text)."""
    import subprocess

    def _run(*args, timeout=300, **kw):
        return subprocess.run(
            [sys.executable, "-m", "rotor_twin", *map(str, args)],
            capture_output=True,
            text=True,
            env=cli_env,
            timeout=timeout,
            **kw,
        )

    return _run
