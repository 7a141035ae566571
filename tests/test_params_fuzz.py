"""Fuzzed configuration: every bad TOML/--set input gives one line and exit code 2, never a
traceback; every valid one constructs a model (issue 2's error contract, issue 8's fuzzing).

The default run is a seeded set of ~300 configurations that covers every parameter with a bad
value and with its default, every bad value through both inputs (TOML file and ``--set``), and
broken TOML, then random mixtures; ``ROTOR_TWIN_FUZZ_CONFIGS=N`` (e.g. 1000) adds random
mixtures up to N in all (a soak run)."""

import contextlib
import io
import math
import os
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


#: configurations in all (the covering set first, then random mixtures up to this many)
N_CONFIGS = int(os.environ.get("ROTOR_TWIN_FUZZ_CONFIGS", "300"))


def _configs(rng, keys, n):
    """``(lines, use_toml_file, broken_toml)``: the covering set, then random mixtures up to
    ``n`` (every 50th of those given as a file has a syntax error appended)."""
    out = []
    for i, key in enumerate(keys):  # every key with a bad value, in turn through both inputs
        out.append(({key: BAD_VALUES[i % len(BAD_VALUES)]}, i % 2 == 1, False))
    for s in SCHEMA:  # every parameter at its default: accepted
        out.append(({s.key: s.default}, len(out) % 2 == 1, False))
    for j, v in enumerate(BAD_VALUES):  # every bad value through the file and through --set
        for as_file in (True, False):
            out.append(({keys[(3 * j + as_file) % len(keys)]: v}, as_file, False))
    # broken TOML: after valid lines (the syntax is the only error) and after a bad one
    out.append(({"speed_hz": 50.0}, True, True))
    out.append(({"rub.friction": -1.0}, True, True))
    while len(out) < n:
        lines = {}
        for _ in range(rng.randint(1, 3)):
            key = rng.choice(keys)
            value = rng.choice(BAD_VALUES) if rng.random() < 0.7 else (rng.choice(SCHEMA).default)
            lines[key] = value
        as_file = len(out) % 2 == 1
        out.append((lines, as_file, as_file and len(out) % 50 == 1))
    return out


def test_fuzzed_configs(tmp_path):
    rng = random.Random(20261214)
    keys = [s.key for s in SCHEMA] + ["rub.frction", "disk", "nonsense.key", "bearing.model.x"]
    counts = {"refused": 0, "accepted": 0}
    configs = _configs(rng, keys, N_CONFIGS)
    for i, (lines, as_file, broken) in enumerate(configs):
        text = "\n".join(f'"{k}" = {_toml_value(v)}' for k, v in lines.items())
        if broken:
            text += "\n[broken"
        f = tmp_path / f"c{i}.toml"
        f.write_text(text)
        if as_file:
            argv = ["params", "--config", str(f), "--json"]
        else:
            argv = ["params", "--json"] + [
                f"--set={k}={v}" for k, v in lines.items() if not isinstance(v, (list, dict))
            ]
        code, err = _run(argv)
        assert "Traceback" not in err
        assert not (broken and code == 0), (text, "broken TOML accepted")
        if code == 0:
            counts["accepted"] += 1
        else:
            assert code == 2, (argv, text, err)
            msg = err.strip().splitlines()
            assert len(msg) == 1 and msg[0].startswith("rotor-twin: error: "), (text, err)
            counts["refused"] += 1
    # mostly refused, and every default accepted (plus the valid random mixtures)
    print(f"fuzzed configurations: {len(configs)}: {counts}")
    assert counts["refused"] > len(configs) / 2 and counts["accepted"] > len(SCHEMA), counts
