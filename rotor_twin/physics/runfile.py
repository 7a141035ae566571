"""A finished simulation (:class:`Run`) and its ``.npz`` file format (docs/architecture.md)."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any
from collections.abc import Iterator, Mapping

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.physics.params import Params


class Run(Mapping[str, np.ndarray]):
    """Samples of a simulation: ``run["disk_x"]``, ``run.fs``, ``run.params``, ``run.info``."""

    def __init__(
        self, fs: float, data: Mapping[str, np.ndarray], params: Params, info: Mapping[str, Any]
    ):
        self.fs = float(fs)
        self.data = dict(data)
        self.params = params
        self.info = dict(info)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.data)

    def __len__(self) -> int:
        return len(self.data)

    @property
    def duration_s(self) -> float:
        return len(self.data["t"]) / self.fs

    def save(self, path: str | os.PathLike) -> Path:
        """Write the run as an uncompressed ``.npz`` (atomically: a temp file, then rename)."""
        path = Path(path)
        if path.suffix != ".npz":
            raise InputError(f"--out {str(path)!r}: the run file must end in .npz")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(path.name + ".part")
            with open(tmp, "wb") as fh:
                np.savez(
                    fh,
                    fs=np.float64(self.fs),
                    params_json=np.str_(self.params.to_json()),
                    info_json=np.str_(json.dumps(self.info)),
                    **self.data,  # type: ignore[arg-type]  # numpy's stub: as if flags
                )
            os.replace(tmp, path)
        except OSError as err:
            raise InputError(f"--out {str(path)!r}: cannot write ({err.strerror or err})") from None
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> Run:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                fs = float(z["fs"])
                params = Params.from_json(str(z["params_json"]))
                info = json.loads(str(z["info_json"])) if "info_json" in z else {}
                data = {k: z[k] for k in z.files if k not in ("fs", "params_json", "info_json")}
        except FileNotFoundError:
            raise InputError(f"{str(path)!r}: no such file") from None
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
            raise InputError(
                f"{str(path)!r}: not a rotor_twin run file ({err.__class__.__name__}: {err})"
            ) from None
        return cls(fs, data, params, info)
