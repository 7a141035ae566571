"""rotor-twin presets: list the built-in scenarios."""

HELP = "list the built-in presets"


def add_arguments(p):
    pass


def run(_args: object) -> int:
    from rotor_twin.physics.params import PRESETS

    width = max(map(len, PRESETS))
    for name, doc in PRESETS.items():
        print(f"{name:{width}s}  {doc}")
    return 0
