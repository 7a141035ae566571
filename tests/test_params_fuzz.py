"""Fuzzed configuration: every bad TOML/--set input gives one line and exit code 2, never a
traceback; every valid one constructs a model (issue 2's error contract, issue 8's fuzzing)."""

import contextlib
import io
import math
import random


from rotor_twin.cli import main
from rotor_twin.physics.params import SCHEMA

BAD_VALUES = [
    math.nan,
    math.inf,
    -math.inf,
    -1.0,
    0.0,
    1e300,
    -1e300,
    "abc",
    "",
    "1e",
    True,
    [1, 2],
    {"a": 1},
    "nan",
    "inf",
    "-0",
    3,
    "left",
    "right",
    "  7 ",
    2**70,
]


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return (
            "nan"
            if math.isnan(v)
            else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
        )
    if isinstance(v, int):
        return str(v)
    if isinstance(v, list):
        return "[1, 2]"
    if isinstance(v, dict):
        return "{ a = 1 }"
    return '"' + v + '"'


def _run(argv):
    err = io.StringIO()
    out = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(out):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse
            code = e.code
    return code, err.getvalue()


def test_one_thousand_fuzzed_configs(tmp_path):
    rng = random.Random(20261214)
    keys = [s.key for s in SCHEMA] + ["rub.frction", "disk", "nonsense.key", "bearing.model.x"]
    counts = {"refused": 0, "accepted": 0}
    for i in range(1000):
        lines = {}
        for _ in range(rng.randint(1, 3)):
            key = rng.choice(keys)
            value = rng.choice(BAD_VALUES) if rng.random() < 0.7 else (rng.choice(SCHEMA).default)
            lines[key] = value
        text = "\n".join(f'"{k}" = {_toml_value(v)}' for k, v in lines.items())
        if i % 50 == 0:
            text += "\n[broken"
        f = tmp_path / f"c{i}.toml"
        f.write_text(text)
        if i % 2:
            argv = ["params", "--config", str(f), "--json"]
        else:
            argv = ["params", "--json"] + [
                f"--set={k}={v}" for k, v in lines.items() if not isinstance(v, (list, dict))
            ]
        code, err = _run(argv)
        assert "Traceback" not in err
        if code == 0:
            counts["accepted"] += 1
        else:
            assert code == 2, (argv, text, err)
            msg = err.strip().splitlines()
            assert len(msg) == 1 and msg[0].startswith("rotor-twin: error: "), (text, err)
            counts["refused"] += 1
    assert counts["refused"] > 500 and counts["accepted"] > 20, counts
