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
import signal
import subprocess
import sys
import warnings
from collections.abc import Callable, Iterator
from functools import cache
from pathlib import Path
from typing import Any

import pytest

from tests.helpers import paper
from tests.helpers.up import shared_up, stop_shared_up  # noqa: F401  (shared_up: a fixture)

# timing: ROTOR_TWIN_TEST_TIMES=FILE.json gives per-test CPU time; pytester: tests/test_markers.py
pytest_plugins = ["tests.helpers.timing", "pytester"]

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
CWRU = SHARED / "data" / "cwru"
TESTS = Path(__file__).resolve().parent


# ----------------------------------------------------------------------------- signals
def pytest_configure() -> None:
    """Children of the session get SIGINT at its default, whatever the session inherited.

    A pytest started in the background by a shell without job control (``scripts/test.sh &``
    in a script, some CI runners) inherits SIGINT *ignored*, and so would every process the
    tests start; the twin and the monitor keep an inherited SIG_IGN (the Unix convention for
    background jobs: see rotor_twin.ros.runtime.init_context), so a test's SIGINT would not
    stop them (tests/test_replay.py's live fixture saw its monitor run on 60 s after SIGINT
    in such a run). A Python handler here is reset to SIG_DFL in each child at exec."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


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
        "LocalCluster",  # dask.distributed: scheduler and worker processes
        "Sinks.open",  # rotor_twin.viz.sinks: serve=True starts the rerun server process
    }
)

#: Tests over 10 s on a 2-core machine (``file::name`` covers all parametrizations,
#: ``file::name[id]`` one). Measured 2026-12-17 (load average 1.5 -> 22, so: CPU time of the
#: non-ROS tests with ROTOR_TWIN_TEST_TIMES, see tests/helpers/timing.py; for the ROS ones
#: their real-time length (streams of 10 s and more) or >= 20 s wall at load 10-17).
SLOW = frozenset(
    {
        # not ros: CPU time >= 10 s
        "tests/test_sweep.py::test_sweep_on_a_dask_cluster_gives_the_local_results",  # + cluster
        # ros: real-time runs of 10 s or more, or >= 20 s wall at load 10-17
        "tests/test_reproduce.py::test_every_claim_has_a_row_with_numbers_and_a_verdict",
        "tests/test_reproduce.py::test_report_details_table3_resolution_and_figures",
        "tests/test_reproduce.py::test_table3_lines_are_on_the_kinematic_frequencies",
        "tests/test_ros_kill.py::test_kill_each_child_in_turn_with_restart",
        "tests/test_ros_kill.py::test_kill_without_restart_names_the_child_stops_the_others_and_keeps_the_bag",
        "tests/test_ros_kill.py::test_a_clean_stop_records_the_twins_last_block_and_final_status",
        "tests/test_stalled_subscriber.py::test_stalled_subscribers_do_not_slow_the_twin_or_stop_the_recorder",
        "tests/test_ros_fuzz_live.py::test_fuzzed_live_updates",
        "tests/test_record.py::test_record_live_twin_10s",
        "tests/test_ros_launcher.py::test_demo_smoke",
        "tests/test_ros_launcher.py::test_sigterm_stops_all_within_5_s_and_restart_revives_a_dead_child",
        "tests/test_ros_launcher.py::test_a_dying_child_makes_up_fail_and_name_it",
        "tests/test_ros_launcher.py::test_node_processes_exit_cleanly_on_sigterm_and_sigint",
        "tests/test_ros_namespaces.py::test_two_twins_in_two_namespaces",
        "tests/test_ros_up.py::test_waveforms_full_rate_no_gap_fields_by_name",  # 11.5 s of stream
        "tests/test_ros_up.py::test_a_second_up_in_the_same_namespace_is_refused",
        "tests/test_replay.py::test_replay_timing_and_bytes",
        "tests/test_replay.py::test_replay_into_monitor_gives_the_live_alarms",  # 8 s live bag
        "tests/test_replay.py::test_diagnose_bag_matches_the_live_alarms",
        "tests/test_viz_live.py::test_live_bridge_rrd",  # the module's live session
        "tests/test_viz_live.py::test_offline_bag_gives_the_same_entities",
    }
)


#: Seconds per test file (setup + calls + teardown, one pytest-xdist worker of two, quiet
#: 2-core machine, ``--durations=0``, 2026-12-17): the files over 10 s. Under xdist the files
#: are handed out heaviest first (:func:`heaviest_files_first`), so that a long file does not
#: start last while the other worker has nothing left. Unlisted files count 0.
FILE_SECONDS = {
    "tests/test_replay.py": 87.1,
    "tests/test_reproduce.py": 53.9,
    "tests/test_record.py": 48.1,
    "tests/test_stalled_subscriber.py": 43.8,
    "tests/test_ros_up_args.py": 29.0,
    "tests/test_ros_launcher.py": 28.9,
    "tests/test_twin_stream.py": 40.0,
    "tests/test_ros_up.py": 25.6,
    "tests/test_ros_kill.py": 25.4,
    "tests/test_ros_args.py": 19.7,
    "tests/test_ros_twin.py": 18.6,
    "tests/test_sweep.py": 18.4,
    "tests/test_diagnose_cli.py": 17.9,
    "tests/test_physics_warmup.py": 14.9,
    "tests/test_ros_fuzz_live.py": 13.8,
    "tests/test_viz_live.py": 13.7,
    "tests/test_cli_simulate.py": 12.1,
    "tests/test_paper_regime.py": 12.0,
}


def heaviest_files_first(
    items: list[Any], seconds: dict[str, float], key: Callable[[Any], str]
) -> None:
    """Sort ``items`` in place by the seconds of their file (``key(item)``, a path relative
    to the repository), heaviest first; stable, so a file's tests keep their order and the
    unlisted files their collection order (longest-processing-time-first scheduling)."""
    items.sort(key=lambda it: -seconds.get(key(it), 0.0))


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


def _slow_keys(item: pytest.Item) -> tuple[str, str]:
    path = Path(str(item.path)).resolve()
    rel = path.relative_to(REPO).as_posix() if path.is_relative_to(REPO) else path.as_posix()
    return f"{rel}::{item.name}", f"{rel}::{getattr(item, 'originalname', item.name)}"


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    seen: set[str] = set()
    files: set[str] = set()
    for item in items:
        if not isinstance(item, pytest.Function):
            continue
        path = Path(str(item.path)).resolve()
        if item.get_closest_marker("ros") is None:
            fn = getattr(item, "originalname", item.name)
            if starts_processes(path, {fn, *item.fixturenames}):
                item.add_marker(pytest.mark.ros)
        keys = _slow_keys(item)
        seen.update(keys)
        files.add(keys[0].split("::")[0])
        if item.get_closest_marker("slow") is None and SLOW.intersection(keys):
            item.add_marker(pytest.mark.slow)
    if os.environ.get("PYTEST_XDIST_WORKER"):  # every worker sorts alike (xdist checks)
        heaviest_files_first(items, FILE_SECONDS, lambda it: _slow_keys(it)[0].split("::")[0])
    stale = sorted(k for k in SLOW - seen if k.split("::")[0] in files)
    if stale and len(files) > 1:  # (a run of one file may select single tests by node id)
        warnings.warn(
            pytest.PytestWarning(f"tests/conftest.py SLOW names tests that do not exist: {stale}"),
            stacklevel=1,
        )


# ----------------------------------------------------------------------------- the paper study
_paper_pending = False


def pytest_collection_finish(session: pytest.Session) -> None:
    """With tests of tests/test_reproduce.py selected, start its study in the background as
    soon as the numba cache is current (tests/helpers/paper.py): now, or after the test that
    compiles it (:func:`pytest_runtest_teardown`)."""
    global _paper_pending
    if not paper.wanted():
        return
    _paper_pending = any(Path(str(it.path)).name == "test_reproduce.py" for it in session.items)
    if _paper_pending and paper.cache_is_current():
        paper.start()


def pytest_sessionfinish() -> None:
    paper.stop()


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item: pytest.Item, nextitem: pytest.Item | None) -> None:
    """Start the paper study once the numba cache is current (see above); stop the session's
    ``shared_up`` after the last test that uses it (tests/helpers/up.py): it would otherwise
    run on, taking CPU from every test after it, until the session ends."""
    if _paper_pending and not paper.started() and paper.cache_is_current():
        paper.start()
    if "shared_up" not in getattr(item, "fixturenames", ()):
        return
    if os.environ.get("PYTEST_XDIST_WORKER"):  # a worker runs only some of session.items:
        later = [nextitem] if nextitem is not None else []  # the next one it runs is known
    else:
        items = item.session.items
        later = items[items.index(item) + 1 :] if nextitem is not None else []
    if not any("shared_up" in getattr(it, "fixturenames", ()) for it in later):
        stop_shared_up()


# ----------------------------------------------------------------------------- the guard
_started: list[str] | None = None
_paused = False


def _audit(event: str, args: tuple[Any, ...]) -> None:
    if _started is not None and not _paused and event == "subprocess.Popen":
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


@pytest.fixture
def guard_paused() -> Iterator[None]:
    """The guard looks away while the test runs: for tests/test_markers.py, whose inner pytest
    session (in this process) has its own guard, the one under test."""
    global _paused
    _paused = True
    try:
        yield
    finally:
        _paused = False
