"""rotor-twin params: print every parameter of a preset (or config) with units."""

HELP = "print every parameter of a preset or config, with units and derived values"


def add_arguments(p):
    from rotor_twin.cli._common import add_param_arguments

    p.add_argument("preset_name", nargs="?", metavar="PRESET", help="preset name (default healthy)")
    add_param_arguments(p)
    p.add_argument("--toml", action="store_true", help="print as TOML (a valid --config file)")
    p.add_argument("--json", action="store_true", help="print as JSON, with the derived values")


def run(args) -> int:
    import json

    from rotor_twin.cli._common import params_from_args
    from rotor_twin.physics.params import SPECS, describe

    if args.preset_name:
        if args.preset or args.config:
            from rotor_twin.errors import InputError

            raise InputError("give the preset either as PRESET or as --preset/--config, not both")
        args.preset = args.preset_name
    params = params_from_args(args)
    if args.toml:
        print(params.to_toml(), end="")
        return 0
    from rotor_twin.physics.rotor import Rotor, step_text

    info = Rotor(params).info()
    if args.json:
        print(json.dumps({"params": params.to_dict(), "derived": info}, indent=2))
        return 0
    if args.preset and not args.config:
        why = _preset_comment(args.preset)
        if why:
            print(f"preset {args.preset}:")
            print("\n".join(f"  {line}" for line in why))
            print()
    for key, value, unit, doc in describe(params):
        shown = (
            f"{value:.6g}"
            if isinstance(value, float)
            else str(value).lower()
            if isinstance(value, bool)
            else str(value)
        )
        live = "" if SPECS[key].live else " (fixed while running)"
        print(f"{key:36s} {shown:>14s} {unit:8s} {doc}{live}")
    print()
    print("derived:")
    print(
        f"  {'Hertz constant k_b':34s} {info['hertz_stiffness_n_per_m1_5']:.6g} N/m^1.5 "
        f"(computed {info['hertz_stiffness_computed_n_per_m1_5']:.6g})"
    )
    print(f"  {'RK4 step':34s} {step_text(info)}")
    sc = info["stator_center_m"]
    print(f"  {'stator centre (x, y)':34s} {sc[0] * 1e6:.4g}, {sc[1] * 1e6:.4g} um")
    for body, (x, y) in info["equilibrium_m"].items():
        print(f"  {'static equilibrium ' + body:34s} {x * 1e6:.4g}, {y * 1e6:.4g} um")
    for k, v in info["fault_frequencies_hz"].items():
        print(
            f"  {k.replace('_hz', '').upper() + ' at speed_hz':34s} {v:.4f} Hz "
            f"({info['fault_orders'][k]:.4f} x)"
        )
    return 0


def _preset_comment(name: str) -> list[str]:
    """The leading ``#`` comment of a preset's TOML file: what it is and why these values."""
    from rotor_twin.physics.params import preset_path

    out = []
    for line in preset_path(name).read_text().splitlines():
        if not line.startswith("#"):
            break
        out.append(line[1:].strip())
    return out
