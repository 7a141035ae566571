"""Readers for recordings: CWRU-layout MATLAB files, CSV, WAV and the simulator's ``.npz``.

>>> from rotor_twin.io import read_recording
>>> rec = read_recording("12k_Drive_End_IR007_0_105.mat")     # doctest: +SKIP
>>> rec.fs, rec.rpm, rec.units["DE"]                          # doctest: +SKIP
(12000.0, 1797.0, 'g')

New formats (e.g. ROS 2 bags) plug in with :func:`register_reader`; see
:mod:`rotor_twin.io.registry`. Units: channels carry their unit (``"g"`` for CWRU,
``"m/s^2"`` for the simulator, None when unknown); :data:`G0` = 9.80665 m/s^2 per g.
"""

from rotor_twin.io.csv_reader import read_csv
from rotor_twin.io.mat_reader import read_mat
from rotor_twin.io.npz_reader import read_npz
from rotor_twin.io.recording import G0, Recording, check_fs
from rotor_twin.io.registry import read_recording, readers, register_reader
from rotor_twin.io.wav_reader import read_wav

register_reader("mat", (".mat",), read_mat, replace=True)
register_reader("csv", (".csv", ".txt"), read_csv, replace=True)
register_reader("wav", (".wav",), read_wav, replace=True)
register_reader("npz", (".npz",), read_npz, replace=True)


def _read_bag(path, fs=None):
    from rotor_twin.io.bag import read_bag

    return read_bag(path, fs)


def _is_bag(path):
    try:
        from rotor_twin.io.bag import is_bag
    except ImportError:  # pragma: no cover - the bag module is optional
        return False
    return is_bag(path)


# ROS 2 bags (rosbag2 directories or .mcap files) recorded from the twin: rotor_twin.io.bag
register_reader("bag", (".mcap",), _read_bag, accepts=_is_bag, replace=True)

__all__ = [
    "Recording",
    "read_recording",
    "register_reader",
    "readers",
    "G0",
    "check_fs",
    "read_mat",
    "read_csv",
    "read_wav",
    "read_npz",
]
