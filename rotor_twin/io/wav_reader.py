"""WAV files (PCM 8/16/24/32-bit or float): one channel per WAV channel.

Integer samples are scaled to full scale = 1.0; the physical unit is unknown unless the
caller gives one (``--unit``), so severity is not zoned by default.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rotor_twin.errors import InputError
from rotor_twin.io.recording import Recording

__all__ = ["read_wav"]


def read_wav(path: Path, fs: float | None = None) -> Recording:  # noqa: ARG001
    # ``fs`` (the user's) is applied by read_recording after the reader (registry protocol)
    import warnings

    import scipy.io.wavfile as wavfile

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", wavfile.WavFileWarning)  # unknown chunks are skipped
            rate, data = wavfile.read(str(path))
    except (ValueError, OSError, EOFError) as err:
        raise InputError(f"{path}: not a readable WAV file ({err})") from None
    a = np.asarray(data)
    if a.dtype.kind in "iu":
        info = np.iinfo(a.dtype)
        if a.dtype.kind == "u":
            a = (a.astype(np.float64) - (info.max + 1) / 2) / ((info.max + 1) / 2)
        else:
            a = a.astype(np.float64) / float(-info.min)
    else:
        a = a.astype(np.float64)
    if a.ndim == 1:
        a = a[:, None]
    chans = {f"ch{i}": a[:, i].copy() for i in range(a.shape[1])}
    return Recording(
        path=str(path),
        format="wav",
        fs=float(rate),
        channels=chans,
        roles={k: "bearing" for k in chans},
        meta={"wav_dtype": str(np.asarray(data).dtype)},
    )
