#!/usr/bin/env bash
# Run the whole test suite (sets up .venv first if needed). Extra arguments go to pytest:
#   scripts/test.sh -m "not ros and not slow"   the fast tier (no DDS, no processes, <= 90 s)
#   scripts/test.sh -m ros                      the tests that start DDS or processes
#   scripts/test.sh -n 0                        in one process (no pytest-xdist workers)
# (markers: tests/conftest.py). Two pytest-xdist workers by default (ROTOR_TWIN_TEST_WORKERS),
# a test file per worker at a time (--dist loadfile: a module's fixtures stay in one worker);
# each worker has its own ROS domain ids (rotor_twin.ros.testing.domain_id_for).
# Under load: python scripts/stress.py 2 & scripts/test.sh
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
exec python -m pytest -n "${ROTOR_TWIN_TEST_WORKERS:-2}" --dist loadfile "$@"
