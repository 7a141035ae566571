"""rotor_twin.validate: one-line errors naming the field, the value and what is allowed."""

from __future__ import annotations

import doctest

import pytest

import rotor_twin.validate as V
from rotor_twin.errors import ParameterError


def test_doctests() -> None:
    assert doctest.testmod(V).failed == 0


@pytest.mark.parametrize(
    "rule, value, expected",
    [
        (V.number(0.0, 10.0, unit="Hz"), "2.5", 2.5),
        (V.number(0.0, 10.0, unit="Hz"), 3, 3.0),
        (V.positive(), 1e-9, 1e-9),
        (V.integer(1, 5), "0x3", 3),
        (V.integer(1, 5), 4.0, 4),
        (V.boolean(), "On", True),
        (V.boolean(), 0, False),
        (V.choice("left", "right"), " Right ", "right"),
        (V.text(), "anything", "anything"),
    ],
)
def test_accepts_and_converts(rule: V.Rule, value: object, expected: object) -> None:
    got = rule.check("k", value)
    assert got == expected and type(got) is type(expected)


@pytest.mark.parametrize(
    "rule, value, message",
    [
        (V.number(0.0, 10.0, unit="Hz"), 11, "k = 11.0: allowed: a finite number in [0, 10] Hz"),
        (V.number(0.0, 1.0, lo_open=True), 0, "k = 0.0: allowed: a finite number in (0, 1]"),
        (V.number(0.0, 1.0, hi_open=True), 1, "k = 1.0: allowed: a finite number in [0, 1)"),
        (V.positive(unit="s"), "nan", "k = nan: allowed: a finite number > 0 s"),
        (V.positive(unit="s"), "x", "k = 'x': allowed: a finite number > 0 s"),
        (V.positive(), True, "k = True: allowed: a finite number > 0"),
        (V.number(hi=2.0), 3, "k = 3.0: allowed: a finite number <= 2"),
        (V.number(), float("inf"), "k = inf: allowed: a finite number"),
        (V.integer(1, lo_open=True), 1, "k = 1: allowed: an integer > 1"),
        (V.integer(0, 9), 2.5, "k = 2.5: allowed: an integer in [0, 9]"),
        (V.integer(0, 9), "2.5", "k = '2.5': allowed: an integer in [0, 9]"),
        (V.boolean(), "maybe", "k = 'maybe': allowed: true or false"),
        (V.boolean(), 2, "k = 2: allowed: true or false"),
        (V.choice("a", "b"), "c", "k = 'c': allowed: 'a', 'b'"),
        (V.choice("a", "b"), 1, "k = 1: allowed: 'a', 'b'"),
        (V.text(), 1, "k = 1: allowed: a string"),
    ],
)
def test_refuses_with_one_line(rule: V.Rule, value: object, message: str) -> None:
    with pytest.raises(ParameterError) as err:
        V.check("k", value, rule)
    assert str(err.value) == message and "\n" not in message
    assert err.value.key == "k" and err.value.allowed == message.split(": ", 1)[1]


def test_cli_argument_type() -> None:
    import argparse

    from rotor_twin.cli._common import SECONDS, arg, number, positive_seconds
    from rotor_twin.errors import InputError

    assert SECONDS("1.5") == 1.5
    with pytest.raises(argparse.ArgumentTypeError, match="^'-1': allowed: a finite number > 0 s$"):
        SECONDS("-1")
    assert arg(V.integer(1))("7") == 7
    with pytest.raises(InputError, match="^--wait = '-2': allowed: a finite number >= 0$"):
        number("--wait", "-2", lo=0.0, lo_open=False)
    assert positive_seconds("--timeout", "3") == 3.0
