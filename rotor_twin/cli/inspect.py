"""rotor-twin inspect: what a bag holds (like ``ros2 bag info``)."""

from __future__ import annotations

HELP = (
    "show a bag's topics, types, message counts, duration, start/end, size "
    "and compression (like ros2 bag info)"
)


def add_arguments(p):
    p.add_argument(
        "bag", metavar="BAG", help="bag directory (metadata.yaml + .mcap files) or one .mcap file"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--repair",
        action="store_true",
        help="give files left by a killed recorder their summary and rewrite "
        "metadata.yaml (in place)",
    )


def run(args) -> int:
    import json

    from rotor_twin.bag import BagReader, format_info, repair

    if args.repair:
        changed = repair(args.bag)
        if not args.json:
            print(f"repaired: {', '.join(changed) if changed else 'nothing to do'}")
    with BagReader(args.bag) as bag:
        info = bag.info()
    if args.json:
        print(json.dumps(info))
    else:
        print(format_info(info))
    return 0
