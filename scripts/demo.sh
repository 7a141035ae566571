#!/usr/bin/env bash
# The main job: sets up .venv on first use, then runs `rotor-twin demo` (the twin and the
# monitor on ROS 2 for 30 s: healthy, an inner-race defect at 10 s, rub at 20 s, with the
# alarm timeline printed as it happens). Extra arguments go to `rotor-twin demo`.
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
exec rotor-twin demo "$@"
