"""House rules as configuration: ruff and mypy (configured in pyproject.toml) stay clean.

``ruff check rotor_twin scripts tests`` (line length 100; E, F, B, UP, BLE, ARG) and ``mypy``
(``disallow_untyped_defs`` on physics, monitor, bag and contract; the files are listed in
``[tool.mypy]``), each in a subprocess (so these tests count as ``ros``: they start
processes). The mypy run is ``slow`` (10-100 s without a warm cache).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _tool(name: str) -> list[str]:
    """The ``name`` executable beside this interpreter (the venv's), else the one on PATH."""
    exe = Path(sys.executable).with_name(name)
    if exe.exists():
        return [str(exe)]
    found = shutil.which(name)
    assert found, f"{name} is not installed (it is in the test extra: pip install -e '.[test]')"
    return [found]


def _run(cmd: list[str], timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout)


def test_ruff_is_clean() -> None:
    r = _run([*_tool("ruff"), "check", "--no-fix", "rotor_twin", "scripts", "tests"], 300)
    assert r.returncode == 0, r.stdout[-8000:] + r.stderr[-2000:]


def test_ruff_format_is_configured_to_preserve_quotes() -> None:
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["ruff"]
    assert cfg["line-length"] == 100
    assert {"E", "F", "B", "UP", "BLE", "ARG"} <= set(cfg["lint"]["select"])
    assert cfg["format"]["quote-style"] == "preserve"


@pytest.mark.slow
def test_mypy_is_clean() -> None:
    cfg = tomllib.loads((REPO / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["mypy"]
    strict = {m for o in cfg["overrides"] if o.get("disallow_untyped_defs") for m in o["module"]}
    assert strict >= {f"rotor_twin.{p}.*" for p in ("physics", "monitor", "bag", "contract")}
    r = _run([*_tool("mypy")], 900)
    assert r.returncode == 0, r.stdout[-8000:] + r.stderr[-2000:]
