"""Generate the tables of ``msgs_docs/`` from the contract (and the parameter schema).

The docs are hand-written Markdown with generated blocks between markers::

    <!-- BEGIN GENERATED: topics -->
    ...
    <!-- END GENERATED: topics -->

``python -m rotor_twin.contract.docs`` rewrites the blocks in place; ``--check`` exits 1 if a
committed block differs from what the contract generates (the test suite runs the check).
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from rotor_twin import contract as C

__all__ = ["BLOCKS", "render", "update_text", "check", "write", "DOCS_DIR"]

DOCS_DIR = Path(__file__).resolve().parents[2] / "msgs_docs"
_BEGIN = "<!-- BEGIN GENERATED: {} -->"
_END = "<!-- END GENERATED: {} -->"


def _row(*cells: object) -> str:
    return "| " + " | ".join(str(c).replace("|", "\\|").replace("\n", " ") for c in cells) + " |"


def _table(header: Sequence[object], rows: Iterable[Sequence[object]]) -> str:
    out = [_row(*header), _row(*["---"] * len(header))]
    out += [_row(*r) for r in rows]
    return "\n".join(out)


def _fmt_default(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, str):
        return f"'{v}'"
    return str(v)


_KIND = {float: "double", int: "integer", bool: "bool", str: "string"}


def _qos(t: C.Topic) -> C.Qos:
    if t.qos is None:
        raise ValueError(f"topic {t.key}: no QoS in the contract")
    return t.qos


def _topics() -> str:
    rows = []
    for t in C.TOPICS:
        name = t.pattern.replace("{ns}", "<ns>").replace("{sensor}", "<sensor>")
        sensors = ("<sensor> in " + ", ".join(t.sensors)) if t.sensors else ""
        rows.append(
            (
                f"`{name}`",
                f"`{t.msg_type}`",
                t.publisher,
                sensors,
                t.rate,
                _qos(t).describe(),
                t.frame or "-",
            )
        )
    return _table(
        ("topic", "type", "publisher", "sensors", "rate", "QoS (publisher)", "frame_id"), rows
    )


def _fields_table(fields: Sequence[C.Field]) -> str:
    rows: list[tuple[object, ...]] = []
    off = 0
    for f in fields:
        rows.append(
            (f"`{f.name}`", f"{f.datatype.upper()} ({f.pointfield_datatype})", off, f.unit, f.doc)
        )
        off += f.size
    return (
        _table(("field", "datatype (PointField)", "offset", "unit", "meaning"), rows)
        + f"\n\npoint_step = {off} bytes"
    )


def _waveform() -> str:
    parts = [
        "**Bearings** (`bearing_left`, `bearing_right`):",
        "",
        _fields_table(C.waveform_fields("bearing_left")),
        "",
        "**Disk** (`disk`):",
        "",
        _fields_table(C.waveform_fields("disk")),
    ]
    return "\n".join(parts)


def _spectrum() -> str:
    return _fields_table(C.spectrum_fields())


def _topic_docs() -> str:
    out = []
    for t in C.TOPICS:
        name = t.pattern.replace("{ns}", "<ns>").replace("{sensor}", "<sensor>")
        q = _qos(t)
        out.append(f"- `{name}` (`{t.msg_type}`): {t.doc} QoS: {q.describe()} ({q.note}).")
    return "\n".join(out)


def _diagnostics() -> str:
    names = _table(
        ("status name", "hardware_id", "levels"),
        [
            (
                f"`<ns>/{C.TWIN_NODE}: simulator`",
                f"`<ns>/{C.TWIN_NODE}` (the node's name)",
                "OK running (or stopped: the final status) / WARN overruns in the last period "
                "/ ERROR runaway",
            ),
            *[
                (f"`<ns>/{C.MONITOR_NODE}: {s}/{f}`", f"`<ns>/{s}`", "OK / WARN / ERROR")
                for s in C.SENSORS
                for f in C.FAULTS_OF[s]
            ],
            (
                f"`<ns>/{C.MONITOR_NODE}: stream`",
                "`<ns>`",
                "OK / WARN (gap in the last 10 s) / STALE (no waveform for 2 s)",
            ),
        ],
    )
    parts = [
        names,
        "",
        "Values of the twin status:",
        "",
        _table(("key", "meaning"), C.TWIN_DIAG_VALUES),
        "",
        "Values of each monitor fault status:",
        "",
        _table(("key", "meaning"), C.MONITOR_DIAG_VALUES),
        "",
        "Values of the monitor stream status:",
        "",
        _table(("key", "meaning"), C.STREAM_DIAG_VALUES),
    ]
    return "\n".join(parts)


def _services() -> str:
    return _table(
        ("service", "type", "meaning"),
        [(f"`{s.pattern.replace('{ns}', '<ns>')}`", f"`{s.srv_type}`", s.doc) for s in C.SERVICES],
    )


def _node_params(params: Iterable[C.NodeParam]) -> str:
    return _table(
        ("parameter", "type", "default", "unit", "live", "allowed", "meaning"),
        [
            (
                f"`{p.key}`",
                _KIND[p.kind],
                _fmt_default(p.default),
                p.unit or "-",
                "yes" if p.live else "no",
                p.allowed().removeprefix("allowed: "),
                p.doc,
            )
            for p in params
        ],
    )


def _model_params() -> str:
    from rotor_twin.physics.params import SCHEMA

    return _table(
        ("parameter", "type", "default", "unit", "live", "allowed", "meaning"),
        [
            (
                f"`{s.key}`",
                _KIND[s.kind],
                _fmt_default(s.default),
                s.unit or "-",
                "yes" if s.live else (f"no ({s.why_not_live})" if s.why_not_live else "no"),
                s.allowed().removeprefix("allowed: "),
                s.doc,
            )
            for s in SCHEMA
        ],
    )


def _version() -> str:
    return (
        f"Contract version {C.CONTRACT_VERSION} (`rotor_twin/contract/`), "
        f"default namespace `{C.DEFAULT_NAMESPACE}`."
    )


#: generated block name -> (file, renderer)
BLOCKS: dict[str, tuple[str, Callable[[], str]]] = {
    "version": ("topics.md", _version),
    "topics": ("topics.md", _topics),
    "topic_docs": ("topics.md", _topic_docs),
    "waveform_fields": ("topics.md", _waveform),
    "spectrum_fields": ("topics.md", _spectrum),
    "diagnostics": ("topics.md", _diagnostics),
    "services": ("parameters.md", _services),
    "twin_params": ("parameters.md", lambda: _node_params(C.TWIN_PARAMS)),
    "model_params": ("parameters.md", _model_params),
    "monitor_params": ("parameters.md", lambda: _node_params(C.MONITOR_PARAMS)),
}


def render(name: str) -> str:
    return BLOCKS[name][1]()


def _constant(s: str) -> Callable[[re.Match[str]], str]:
    """A ``re.sub`` replacement that inserts ``s`` as is (no group references)."""
    return lambda _m: s


def update_text(text: str, names: Iterable[str]) -> str:
    """``text`` with every generated block in ``names`` replaced by its rendering."""
    for name in names:
        b, e = _BEGIN.format(name), _END.format(name)
        pat = re.compile(re.escape(b) + r".*?" + re.escape(e), re.S)
        if not pat.search(text):
            raise KeyError(f"marker {b} ... {e} not found")
        text = pat.sub(_constant(f"{b}\n{render(name)}\n{e}"), text)
    return text


def _by_file() -> dict[str, list[str]]:
    files: dict[str, list[str]] = {}
    for name, (fname, _) in BLOCKS.items():
        files.setdefault(fname, []).append(name)
    return files


def check(docs_dir: Path = DOCS_DIR) -> list[str]:
    """Names of the files whose generated blocks are out of date (empty = all good)."""
    bad = []
    for fname, names in _by_file().items():
        path = docs_dir / fname
        text = path.read_text() if path.exists() else ""
        try:
            if update_text(text, names) != text:
                bad.append(fname)
        except KeyError:
            bad.append(fname)
    return bad


def write(docs_dir: Path = DOCS_DIR) -> list[str]:
    changed = []
    for fname, names in _by_file().items():
        path = docs_dir / fname
        text = path.read_text()
        new = update_text(text, names)
        if new != text:
            path.write_text(new)
            changed.append(fname)
    return changed


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if "--check" in argv:
        bad = check()
        for f in bad:
            print(
                f"msgs_docs/{f}: generated tables out of date; "
                "run `python -m rotor_twin.contract.docs`",
                file=sys.stderr,
            )
        return 1 if bad else 0
    for f in write():
        print(f"updated msgs_docs/{f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
