#!/usr/bin/env bash
# The main job: sets up .venv on first use, then runs the rotor_twin demo.
# Extra arguments go to `rotor-twin demo`.
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
if rotor-twin --help 2>/dev/null | grep -qE '^\s+demo\s'; then
  exec rotor-twin demo "$@"
fi
# (before the ROS nodes land) an offline compound-fault simulation with a summary
out=recordings/demo
mkdir -p "$out"
rotor-twin simulate --preset rub_inner --duration 5 --out "$out/rub_inner.npz"
if rotor-twin --help 2>/dev/null | grep -qE '^\s+plot\s'; then
  rotor-twin plot "$out/rub_inner.npz" --out "$out/figures" && echo "figures in $out/figures"
fi
