"""The markers of tests/conftest.py in an inner pytest session (pytester, in this process):
``ros`` found in a test's code, ``slow`` from the list, both explicit, and the guard that
fails a test not marked ``ros`` that starts a process anyway."""

from __future__ import annotations

import pytest

INI = """
[pytest]
addopts = --strict-markers -p no:cacheprovider
markers =
    ros: starts DDS or processes
    slow: more than 10 s
"""

TESTS = '''
import importlib
import sys

import pytest


def _fake_start():  # the audit event of a process start, without starting one
    sys.audit("subprocess.Popen", "true", ["true"], None, None)


def helper():
    import subprocess

    return subprocess


def test_uses_subprocess_through_a_helper():
    assert helper()


def test_pure():
    assert 1 + 1 == 2


def test_hidden_start():
    _fake_start()


@pytest.fixture
def starts():
    _fake_start()


def test_fixture_starts(starts):
    pass


@pytest.mark.ros
@pytest.mark.slow
def test_both_explicit():
    _fake_start()


def test_uses_the_cli_fixture(cli):
    assert callable(cli)
'''


@pytest.fixture
def inner(pytester: pytest.Pytester, guard_paused: None) -> pytest.Pytester:
    del guard_paused  # (a fixture for its effect)
    pytester.makeini(INI)
    pytester.makeconftest("from tests.conftest import *  # noqa: F403\n")
    pytester.makepyfile(test_inner=TESTS)
    return pytester


def test_ros_is_found_in_the_code_and_explicit_markers_work(inner: pytest.Pytester) -> None:
    r = inner.runpytest("--collect-only", "-q", "-m", "ros")
    got = {ln.split("::")[1] for ln in r.outlines if "::" in ln}
    assert got == {
        "test_uses_subprocess_through_a_helper",
        "test_both_explicit",
        "test_uses_the_cli_fixture",
    }, r.outlines
    r = inner.runpytest("-q", "-m", "ros and slow")
    r.assert_outcomes(passed=1, deselected=5)


def test_the_guard_fails_a_test_that_starts_a_process_unmarked(inner: pytest.Pytester) -> None:
    r = inner.runpytest("-q", "-m", "not ros")
    r.assert_outcomes(passed=1, failed=1, errors=1, deselected=3)
    text = r.stdout.str()
    assert "test_hidden_start starts a process (true) but is not marked `ros`" in text
    assert "test_fixture_starts starts a process (true)" in text


def test_slow_comes_from_the_list() -> None:
    from tests.conftest import SLOW

    assert "tests/test_sweep.py::test_sweep_on_a_dask_cluster_gives_the_local_results" in SLOW
    assert all(k.startswith("tests/test_") and "::test_" in k for k in SLOW)


def test_xdist_hands_out_the_heaviest_files_first() -> None:
    """Under pytest-xdist (scripts/test.sh) the files go out heaviest first; the list names
    existing files only, and the sort keeps each file's tests together and in order."""
    from tests.conftest import FILE_SECONDS, REPO, heaviest_files_first

    assert all((REPO / f).is_file() for f in FILE_SECONDS), FILE_SECONDS
    items = [("a", 1), ("b", 1), ("a", 2), ("c", 1), ("c", 2), ("d", 1)]
    items = sorted(items, key=lambda it: it[0])  # collection order: a file's tests together
    heaviest_files_first(items, {"c": 5.0, "b": 2.0}, key=lambda it: it[0])
    assert items == [("c", 1), ("c", 2), ("b", 1), ("a", 1), ("a", 2), ("d", 1)]
