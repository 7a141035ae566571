"""Shared test fixtures, and the `ros` / `slow` markers, assigned here in one place.

Markers (registered in pyproject.toml, ``--strict-markers``):

* ``ros``: the test starts DDS (an rclpy context) or processes (the CLI in a subprocess,
  ``rotor-twin up``...). Given automatically to every test whose code -- the test function,
  its fixtures and the module's functions and classes it uses, followed through calls -- names
  one of :data:`STARTS` (``subprocess``, ``rclpy.init``, ``Probe``, the ``cli`` fixture...).
  A test outside that rule that still starts a process fails with a message saying so (see
  :func:`pytest_runtest_call`), so the fast tier never starts one unnoticed.
* ``slow``: more than 10 s on a 2-core machine: the tests in :data:`SLOW` (measured with
  ``--durations=0``; keep the list current when a test gets faster or slower).

Both can also be put on a test explicitly (``@pytest.mark.ros``, ``@pytest.mark.slow``).
``scripts/test.sh -m "not ros and not slow"`` is the fast tier (README).
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from tests.helpers.up import shared_up  # noqa: F401  (a fixture: registered by the import)

pytest_plugins = ["tests.helpers.timing"]  # ROTOR_TWIN_TEST_TIMES=FILE.json: per-test CPU time

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
CWRU = SHARED / "data" / "cwru"
TESTS = Path(__file__).resolve().parent


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture
def cli_env() -> dict[str, str]:
    """Environment for running `python -m rotor_twin` in a subprocess."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    return env


@pytest.fixture
def cli(cli_env: dict[str, str]) -> Callable[..., subprocess.CompletedProcess[str]]:
    """Run the CLI in a subprocess; returns CompletedProcess (text)."""

    def _run(*args: object, timeout: float = 300, **kw: Any) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "rotor_twin", *map(str, args)],
            capture_output=True,
            text=True,
            env=cli_env,
            timeout=timeout,
            **kw,
        )

    return _run


# ----------------------------------------------------------------------------- markers
#: Names whose use means "starts a process or DDS": modules, functions, classes, fixtures.
STARTS = frozenset(
    {
        "subprocess",
        "Popen",
        "rclpy.init",
        "rclpy.create_node",
        "init_context",
        "Probe",
        "Spinner",
        "ros_session",
        "run_node",
        "cli",  # the fixture above
        "shared_up",  # tests/helpers/up.py
    }
)

#: Tests over 10 s (measured; ``file::name`` covers all parametrizations, ``file::name[id]``
#: one). Measured 2026-12-17 with ``--durations=0`` (load average in the commit message).
SLOW: frozenset[str] = frozenset()


def _dotted(node: ast.AST) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        base = _dotted(node.value)
        return f"{base}.{node.attr}" if base else None
    return None


@cache
def _module_defs(path: Path) -> tuple[dict[str, frozenset[str]], dict[str, tuple[Path, str]]]:
    """Per top-level function / class of a test module: the names its code uses (plain
    names, attributes, dotted chains, its parameters); and ``{name: (module, name)}`` for
    what the module imports from other test modules (to follow those too)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    defs: dict[str, frozenset[str]] = {}
    imported: dict[str, tuple[Path, str]] = {}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            used: set[str] = set()
            for sub in ast.walk(node):
                d = _dotted(sub)
                if d:
                    used.add(d)
                    used.update(d.split("."))
                if isinstance(sub, ast.arg):
                    used.add(sub.arg)
                if isinstance(sub, (ast.Import, ast.ImportFrom)):
                    used.update(a.asname or a.name for a in sub.names)
                    if isinstance(sub, ast.ImportFrom) and sub.module:
                        used.add(sub.module)
            defs[node.name] = frozenset(used)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            mod = node.module.split(".")
            if mod[0] == "tests":
                mod = mod[1:]
            target = TESTS.joinpath(*mod).with_suffix(".py")
            if target.is_file():
                for a in node.names:
                    imported[a.asname or a.name] = (target, a.name)
    return defs, imported


def starts_processes(path: Path, names: set[str]) -> str | None:
    """The first name of :data:`STARTS` that code using ``names`` in module ``path`` reaches
    (through the module's functions and classes, and those it imports from test modules)."""
    seen: set[tuple[Path, str]] = set()
    todo = [(path, n) for n in names]
    while todo:
        mod, name = todo.pop()
        if name in STARTS:
            return name
        if (mod, name) in seen:
            continue
        seen.add((mod, name))
        defs, imported = _module_defs(mod)
        if name in defs:
            todo += [(mod, n) for n in defs[name]]
        elif name in imported:
            todo.append(imported[name])
    return None


def _slow(item: pytest.Item) -> bool:
    rel = Path(str(item.path)).resolve().relative_to(REPO).as_posix()
    name = getattr(item, "originalname", item.name)
    return f"{rel}::{item.name}" in SLOW or f"{rel}::{name}" in SLOW


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if not isinstance(item, pytest.Function):
            continue
        path = Path(str(item.path)).resolve()
        if item.get_closest_marker("ros") is None:
            fn = getattr(item, "originalname", item.name)
            if starts_processes(path, {fn, *item.fixturenames}):
                item.add_marker(pytest.mark.ros)
        if item.get_closest_marker("slow") is None and _slow(item):
            item.add_marker(pytest.mark.slow)


# ----------------------------------------------------------------------------- the guard
_started: list[str] | None = None


def _audit(event: str, args: tuple[Any, ...]) -> None:
    if _started is not None and event == "subprocess.Popen":
        _started.append(" ".join(map(str, args[1] if len(args) > 1 else args))[:200])


sys.addaudithook(_audit)


def _check(item: pytest.Item, started: list[str] | None) -> None:
    if started:
        pytest.fail(
            f"{item.nodeid} starts a process ({started[0]}) but is not marked `ros`: mark it "
            "@pytest.mark.ros, or name what starts it in STARTS in tests/conftest.py",
            pytrace=False,
        )


def _watch(item: pytest.Item) -> None:
    global _started
    _started = [] if item.get_closest_marker("ros") is None else None


def _unwatch() -> list[str] | None:
    global _started
    started, _started = _started, None
    return started


@pytest.hookimpl(wrapper=True)
def pytest_runtest_setup(item: pytest.Item) -> Iterator[None]:
    """A test not marked ``ros`` fails if its setup or its call starts a process."""
    _watch(item)
    try:
        res = yield
    finally:
        started = _unwatch()
    _check(item, started)
    return res


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Iterator[None]:
    _watch(item)
    try:
        res = yield
    finally:
        started = _unwatch()
    _check(item, started)
    return res
