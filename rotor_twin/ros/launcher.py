"""Process launcher behind ``rotor-twin up``: one child process per node, logs forwarded
with a prefix, clean stop on Ctrl-C / SIGTERM, failure (or restart) when a child dies.

The children come from a registry, :data:`CHILDREN`: each :class:`ChildSpec` says how to
build the child's ``rotor-twin`` command line from the parsed ``up`` arguments, whether it
is enabled, and which options it adds to ``up``. Adding the recorder or the rerun bridge
is one entry, e.g.::

    register_child(ChildSpec(
        "recorder",
        command=lambda a: ["record", "--namespace", a.namespace, "--out", a.record],
        enabled=lambda a: a.record is not None,
        add_arguments=lambda p: p.add_argument("--record", metavar="DIR", help="also record the topics")))

(``up`` calls ``add_arguments`` of every entry when it builds its parser, so the flag
appears in ``rotor-twin up --help``.) A module listed in :data:`PLUGIN_MODULES` can also
contribute its child without touching this file (``UP_CHILD = ChildSpec(...)``).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Callable

from rotor_twin.ros import safe_environment

__all__ = [
    "ChildSpec",
    "CHILDREN",
    "PLUGIN_MODULES",
    "children",
    "register_child",
    "Launcher",
    "Child",
    "STOP_TIMEOUT_S",
]

#: every child is stopped within this time after a stop request (SIGINT, then SIGTERM, then SIGKILL)
STOP_TIMEOUT_S = 4.5


def _param_args(a) -> list[str]:
    out = []
    if getattr(a, "preset", None):
        out += ["--preset", a.preset]
    if getattr(a, "config", None):
        out += ["--config", a.config]
    for s in getattr(a, "overrides", []) or []:
        out += ["--set", s]
    return out


def _twin_command(a) -> list[str]:
    cmd = ["twin", "--namespace", a.namespace, *_param_args(a)]
    if getattr(a, "block_s", None):
        cmd += ["--block-s", str(a.block_s)]
    if getattr(a, "exact_substeps", False):
        cmd.append("--exact-substeps")
    return cmd


@dataclass
class ChildSpec:
    """One kind of child process of ``rotor-twin up``.

    name : label (log prefix, error messages)
    command : parsed ``up`` args -> arguments of ``python -m rotor_twin`` (a subcommand)
    enabled : parsed args -> whether to start it (default: always)
    add_arguments : adds this child's options to the ``up`` parser (optional)
    on_restart : ``(argv, n) -> argv`` for the ``n``-th restart (optional; default: the same
        arguments).  The recorder uses it to write a restart into a new bag directory.
    stop_last : stopped after the others have exited (the recorder: it records the twin's
        last block and final status)
    """

    name: str
    command: Callable
    enabled: Callable = field(default=lambda a: True)
    add_arguments: Callable | None = None
    on_restart: Callable | None = None
    stop_last: bool = False

    def launch_entry(self, args) -> tuple:
        """``(name, argv, on_restart, stop_last)`` for :class:`Launcher`."""
        return (self.name, self.command(args), self.on_restart, self.stop_last)


CHILDREN: list[ChildSpec] = [
    ChildSpec("twin", _twin_command),
    ChildSpec(
        "monitor",
        lambda a: ["monitor", "--namespace", a.namespace],
        enabled=lambda a: not getattr(a, "no_monitor", False),
        add_arguments=lambda p: p.add_argument(
            "--no-monitor", action="store_true", help="start the twin only"
        ),
    ),
]


def _viewer_child() -> (
    ChildSpec
):  # `up --view`: the rerun bridge (rotor_twin.ros.viewer, no rclpy at import)
    from rotor_twin.ros.viewer import add_up_view_arguments, up_view_command, up_view_enabled

    return ChildSpec(
        "viewer", up_view_command, enabled=up_view_enabled, add_arguments=add_up_view_arguments
    )


CHILDREN.append(_viewer_child())


#: Modules that may contribute a child (imported lazily; a missing or broken module is skipped).
#: A module contributes by defining ``UP_CHILD = ChildSpec(...)``, or (the viewer bridge's
#: convention) ``up_<x>_command``, ``up_<x>_enabled`` and ``add_up_<x>_arguments``.
PLUGIN_MODULES = (
    ("viewer", "rotor_twin.ros.viewer", "view"),
    ("recorder", "rotor_twin.ros.recorder", "record"),
)


def _plugin_children() -> list[ChildSpec]:
    import importlib
    import importlib.util

    out = []
    for name, mod_name, short in PLUGIN_MODULES:
        try:
            if importlib.util.find_spec(mod_name) is None:
                continue
            mod = importlib.import_module(mod_name)
        except Exception:  # a half-written plugin must not break `up`
            continue
        spec = getattr(mod, "UP_CHILD", None)
        if isinstance(spec, ChildSpec):
            out.append(spec)
            continue
        fns = [
            getattr(mod, f"up_{short}_command", None),
            getattr(mod, f"up_{short}_enabled", None),
            getattr(mod, f"add_up_{short}_arguments", None),
        ]
        if all(callable(f) for f in fns):
            again = getattr(mod, f"up_{short}_restart", None)
            out.append(
                ChildSpec(
                    name,
                    fns[0],
                    fns[1],
                    fns[2],
                    again if callable(again) else None,
                    bool(getattr(mod, f"up_{short}_stop_last", False)),
                )
            )
    return out


def children() -> list[ChildSpec]:
    """The registry: :data:`CHILDREN` plus the plugins' children (by name, registry first),
    the recorder first of all so that it is subscribed before the twin's first block."""
    have = {c.name for c in CHILDREN}
    kids = list(CHILDREN) + [c for c in _plugin_children() if c.name not in have]
    return sorted(kids, key=lambda c: c.name != "recorder")


def register_child(spec: ChildSpec) -> None:
    """Add (or replace, by name) a child kind."""
    for i, c in enumerate(CHILDREN):
        if c.name == spec.name:
            CHILDREN[i] = spec
            return
    CHILDREN.append(spec)


def _pdeathsig():  # children die with the launcher, even if it is killed
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:
        pass


class Child:
    """A running child: the process, a thread forwarding its output with a prefix."""

    def __init__(
        self,
        name: str,
        argv: list[str],
        env: dict,
        out,
        log_dir: Path | None,
        on_restart=None,
        stop_last: bool = False,
    ):
        self.name, self.argv, self.env, self.out, self.log_dir = name, list(argv), env, out, log_dir
        self.first_argv = list(argv)
        self.on_restart = on_restart
        self.stop_last = bool(stop_last)
        self.proc: subprocess.Popen | None = None
        self.restarts = 0
        self.restart_times: list[float] = []
        self._thread = None
        self._log = None

    def start(self):
        cmd = [sys.executable, "-m", "rotor_twin", *self.argv]
        self.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=self.env,
            start_new_session=True,
            preexec_fn=_pdeathsig if sys.platform.startswith("linux") else None,
        )
        if self.log_dir is not None and self._log is None:
            self._log = open(self.log_dir / f"{self.name}.log", "a", buffering=1)
        self._thread = threading.Thread(
            target=self._forward, args=(self.proc,), daemon=True, name=f"log-{self.name}"
        )
        self._thread.start()

    def _forward(self, proc):
        prefix = f"[{self.name}] "
        for raw in iter(proc.stdout.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip("\n")
            if self.out is not None:
                try:
                    self.out.write(prefix + line + "\n")
                    self.out.flush()
                except (ValueError, OSError):
                    pass
            if self._log is not None:
                try:
                    self._log.write(line + "\n")
                except ValueError:
                    pass
        proc.stdout.close()

    @property
    def pid(self):
        return None if self.proc is None else self.proc.pid

    def poll(self):
        return None if self.proc is None else self.proc.poll()

    def signal(self, sig):
        if self.proc is not None and self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:
                pass

    def join_output(self, timeout=1.0):
        if self._thread is not None:
            self._thread.join(timeout)
        if self._log is not None:
            self._log.close()
            self._log = None


class Launcher:
    """Start children, watch them, stop them.

    Parameters
    ----------
    children : list of (name, argv[, on_restart[, stop_last]]) (see :class:`ChildSpec`)
    restart : bool
        Restart a child that dies (at most 5 times a minute) instead of stopping everything.
    out : text stream for the prefixed logs (default sys.stdout; None = silent)
    log_dir : directory for one raw ``<name>.log`` per child (optional)
    env : environment of the children (default: os.environ + safe defaults)
    """

    def __init__(self, children, restart: bool = False, out=sys.stdout, log_dir=None, env=None):
        env = dict(os.environ if env is None else env)
        safe_environment(env)
        env["PYTHONUNBUFFERED"] = "1"
        env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
        root = str(Path(__file__).resolve().parents[2])
        if root not in env.get("PYTHONPATH", "").split(os.pathsep):
            env["PYTHONPATH"] = root + (
                os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else ""
            )
        self.log_dir = Path(log_dir) if log_dir else None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
        self.out = out
        self.children = [Child(k[0], k[1], env, out, self.log_dir, *k[2:4]) for k in children]
        self.restart = restart
        self.failed: tuple | None = None  # (name, returncode) of a child that died
        self._stop = threading.Event()

    def say(self, msg: str):
        if self.out is not None:
            self.out.write(f"[up] {msg}\n")
            self.out.flush()

    def start(self):
        for c in self.children:
            c.start()
            self.say(f"started {c.name} (pid {c.pid}): rotor-twin {' '.join(c.argv)}")
        return self

    def request_stop(self, *_):
        self._stop.set()

    def check(self) -> bool:
        """Look at the children once: restart the dead ones (``restart``) or record the
        failure. Returns False once a child died for good (see ``failed``)."""
        if self.failed:
            return False
        for c in self.children:
            rc = c.poll()
            if rc is None:
                continue
            now = time.monotonic()
            c.restart_times = [t for t in c.restart_times if now - t < 60.0]
            if self.restart and len(c.restart_times) < 5:
                c.join_output(0.5)
                c.restarts += 1
                c.restart_times.append(now)
                self.say(
                    f"{c.name} (pid {c.pid}) exited with code {rc}; restarting it (restart {c.restarts})"
                )
                if c.on_restart is not None:
                    c.argv = list(c.on_restart(list(c.first_argv), c.restarts))
                c.start()
                self.say(f"restarted {c.name} (pid {c.pid}): rotor-twin {' '.join(c.argv)}")
                continue
            why = " (restarted 5 times within a minute: giving up)" if self.restart else ""
            self.say(
                f"error: child {c.name!r} (pid {c.pid}) exited with code {rc}{why}; stopping the others"
            )
            self.failed = (c.name, rc)
            return False
        return True

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()

    def watch(self, duration_s: float | None = None, stop: Callable | None = None) -> int:
        """Block until ``duration_s`` passed, a stop was requested, or a child died (without
        restart). Returns 0, or 1 if a child died."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while not self._stop.is_set():
            if end is not None and time.monotonic() >= end:
                break
            if stop is not None and stop():
                break
            if not self.check():
                return 1
            self._stop.wait(0.1)
        return 0

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> None:
        """SIGINT every child — the ``stop_last`` ones (the recorder) once the others have
        exited, or at 40 % of ``timeout`` — then SIGTERM at 60 % of ``timeout``, SIGKILL at
        ``timeout``."""
        t0 = time.monotonic()
        alive = [c for c in self.children if c.poll() is None]
        first = [c for c in alive if not c.stop_last]
        last = [c for c in alive if c.stop_last]
        for c in first:
            c.signal(signal.SIGINT)
        stage = 0
        while any(c.poll() is None for c in alive):
            el = time.monotonic() - t0
            if last and (all(c.poll() is not None for c in first) or el > 0.4 * timeout):
                for c in last:
                    c.signal(signal.SIGINT)
                last = []
            if stage == 0 and el > 0.6 * timeout:
                for c in alive:
                    c.signal(signal.SIGTERM)
                stage = 1
            elif stage == 1 and el > timeout:
                for c in alive:
                    c.signal(signal.SIGKILL)
                stage = 2
            elif stage == 2 and el > timeout + 2:
                break
            time.sleep(0.05)
        for c in self.children:
            c.join_output(1.0)
            if c in alive:
                rc = c.poll()
                how = (
                    {0: "stopped", 1: "SIGTERM", 2: "SIGKILL"}[stage]
                    if rc is not None
                    else "still running"
                )
                self.say(f"{c.name} exited with code {rc}" + (f" (after {how})" if stage else ""))
