"""Reader registry: file suffix -> reader function.

A reader is ``reader(path: pathlib.Path, fs: float | None) -> Recording`` and raises
:class:`rotor_twin.errors.InputError` for files it cannot use. Add a format (e.g. ROS 2 bags)
with::

    from rotor_twin.io import register_reader
    register_reader("bag", (".mcap", ".db3"), read_bag)

or, for directories (a rosbag2 folder), ``register_reader("bag", (), read_bag,
accepts=lambda p: (p / "metadata.yaml").is_file())``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable

from rotor_twin.errors import InputError, ParameterError
from rotor_twin.io.recording import check_fs

__all__ = ["register_reader", "readers", "read_recording", "Reader"]


@dataclass(frozen=True)
class Reader:
    name: str
    suffixes: tuple
    func: Callable
    accepts: Callable | None = None


_READERS: dict[str, Reader] = {}


def register_reader(
    name: str, suffixes, func: Callable, accepts: Callable | None = None, replace: bool = False
) -> None:
    """Register ``func`` for files ending in any of ``suffixes`` (case-insensitive).

    ``accepts(path) -> bool`` optionally claims paths by content (checked before suffixes).
    """
    if not isinstance(name, str) or not name:
        raise ParameterError("reader.name", name, "a non-empty string")
    if name in _READERS and not replace:
        raise ParameterError("reader.name", name, f"a name not yet registered ({sorted(_READERS)})")
    sfx = tuple(s.lower() if s.startswith(".") else "." + s.lower() for s in suffixes)
    _READERS[name] = Reader(name, sfx, func, accepts)


def readers() -> dict:
    """``{name: suffixes}`` of the registered readers."""
    return {r.name: r.suffixes for r in _READERS.values()}


def _supported():
    return ", ".join(
        f"{r.name} ({' '.join(r.suffixes) or 'by content'})" for r in _READERS.values()
    )


def read_recording(path, fs=None, format: str | None = None, variable: str | None = None):
    """Read a recording with the reader registered for its suffix (or ``format``).

    Parameters
    ----------
    path : str or Path
    fs : float, optional
        Sample rate (Hz); overrides / supplies the file's.
    format : str, optional
        Reader name, to bypass suffix detection.
    variable : str, optional
        The signal inside the file (``.mat``: a variable or struct field path such as
        ``bearing.gs``); only readers that take a ``variable`` keyword accept it.

    Raises
    ------
    InputError
        Missing file, unknown format, unreadable content.
    ParameterError
        ``fs <= 0`` and the like.
    """
    if fs is not None:
        fs = check_fs(fs)
    p = Path(path)
    if not p.exists():
        raise InputError(f"path = {str(path)!r}: no such file")
    if format is not None:
        if format not in _READERS:
            raise ParameterError("format", format, f"one of {sorted(_READERS)}")
        reader = _READERS[format]
    else:
        reader = None
        for r in _READERS.values():
            if r.accepts is not None:
                try:
                    ok = bool(r.accepts(p))
                except OSError:
                    ok = False
                if ok:
                    reader = r
                    break
        if reader is None:
            sfx = p.suffix.lower()
            for r in _READERS.values():
                if sfx in r.suffixes:
                    reader = r
                    break
        if reader is None:
            raise InputError(
                f"path = {str(path)!r}: unknown file type {p.suffix or '(none)'!r}; "
                f"supported: {_supported()}"
            )
    if p.is_dir() and reader.accepts is None:
        raise InputError(f"path = {str(path)!r}: is a directory, expected a file")
    if variable is None:
        rec = reader.func(p, fs)
    else:
        import inspect

        if "variable" not in inspect.signature(reader.func).parameters:
            raise ParameterError(
                "variable", variable, f"only for .mat files (this is a {reader.name} file)"
            )
        rec = reader.func(p, fs, variable=variable)
    if fs is not None:
        rec.fs = fs
    return rec
