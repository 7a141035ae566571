"""rotor_twin: a digital twin of a single-disk, double-bearing Jeffcott rotor with
Hertzian ball bearings, local race defects and rotor-stator rub-impact.

Quick start::

    from rotor_twin import Rotor, load_preset
    run = Rotor(load_preset("rub_inner")).simulate(1.0)   # 1 s at 25.6 kHz
"""

__version__ = "0.1.0"

__all__ = ["Rotor", "load_preset", "Params", "__version__"]


def __getattr__(name):  # lazy: importing rotor_twin must not compile numba kernels
    if name == "Rotor":
        from rotor_twin.physics.rotor import Rotor

        return Rotor
    if name in ("load_preset", "Params"):
        from rotor_twin.physics import params

        return getattr(params, name)
    raise AttributeError(name)
