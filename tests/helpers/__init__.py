"""Helpers shared by the tests (not loaded from ``scripts/``).

* :mod:`tests.helpers.procs`: the CLI in a subprocess (run to completion, or started with its
  output collected and stopped cleanly).
* :mod:`tests.helpers.signals`: synthetic vibration signals (bearing impulse trains, a healthy
  machine) for the monitor and diagnose tests.
* :mod:`tests.helpers.up`: the session-scoped ``shared_up`` fixture, one ``rotor-twin up``
  (twin + monitor) for every ROS test that only reads from it.
* :mod:`tests.helpers.paper`: ``scripts/reproduce_paper.py --quick`` once per session, in the
  background (started by tests/conftest.py), for tests/test_reproduce.py.

ROS-side helpers that benchmarks use too (isolated domains, ``Probe``, ``Spinner``,
``wait_for``) are in :mod:`rotor_twin.ros.testing`.
"""
