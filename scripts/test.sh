#!/usr/bin/env bash
# Run the whole test suite (sets up .venv first if needed). Extra arguments go to pytest:
#   scripts/test.sh -m "not ros and not slow"   the fast tier (no DDS, no processes, <= 90 s)
#   scripts/test.sh -m ros                      the tests that start DDS or processes
# (markers: tests/conftest.py). Under load: python scripts/stress.py 2 & scripts/test.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
exec python -m pytest "$@"
