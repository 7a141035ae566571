"""Process launcher behind ``rotor-twin up``: one child process per node, logs forwarded
with a prefix, clean stop on Ctrl-C / SIGTERM, failure (or restart) when a child dies.

``up``'s children are one explicit list, :data:`CHILDREN` (recorder, twin, monitor,
viewer bridge): each :class:`ChildSpec` says how to build the child's ``rotor-twin`` command
line from the parsed ``up`` arguments and whether it is enabled. The options themselves
(``--record``, ``--view``, ...) are declared by ``rotor_twin.cli.up``; this module only reads
them. :func:`launch_entries` turns the parsed arguments into what :class:`Launcher` starts
(one rig, or ``--fleet N`` rigs in N namespaces).

One rig's children start at once. A fleet starts rig by rig: the next rig's children once
the previous rig's twin streams (its :data:`contract.TWIN_READY_LOG` line, at most
:data:`RIG_START_S`). Started all at once, 16 rigs (32 processes importing and loading
their kernels) kept two cores saturated for ~25 s while the first rigs already streamed,
and monitors lost blocks they could not take in time (issue 18, scripts/bench_fleet.py).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import copy
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from rotor_twin import contract as C
from rotor_twin.ros import safe_environment

__all__ = [
    "ChildSpec",
    "CHILDREN",
    "children",
    "launch_entries",
    "fleet_namespaces",
    "Launcher",
    "Child",
    "STOP_TIMEOUT_S",
    "RIG_START_S",
]

#: every child is stopped within this time after a stop request (SIGINT, then SIGTERM, then SIGKILL)
STOP_TIMEOUT_S = 4.5
#: with ``--fleet``, the next rig starts at the latest this long after the previous one (s)
RIG_START_S = 20.0

#: the parsed ``up`` arguments (an argparse Namespace built by rotor_twin.cli.up)
Args = Any

#: the command a child's argv follows (``python -m rotor_twin SUBCOMMAND ...``)
CHILD_PREFIX: tuple[str, ...] = (sys.executable, "-m", "rotor_twin")

#: lines of a child's output shown on stderr even when its log is not forwarded (``demo``)
NOTICE_PREFIXES = ("rotor-twin: compiling the simulator",)


def _param_args(a: Args) -> list[str]:
    out = []
    if getattr(a, "preset", None):
        out += ["--preset", a.preset]
    if getattr(a, "config", None):
        out += ["--config", a.config]
    for s in getattr(a, "overrides", []) or []:
        out += ["--set", s]
    return out


def _twin_command(a: Args) -> list[str]:
    cmd = ["twin", "--namespace", a.namespace, *_param_args(a)]
    if getattr(a, "block_s", None):
        cmd += ["--block-s", str(a.block_s)]
    if getattr(a, "exact_substeps", False):
        cmd.append("--exact-substeps")
    if getattr(a, "duration", None) is not None:
        cmd += ["--duration", str(a.duration)]  # S s of stream; `up` ends when the twin has
    # the readers `up` starts with the twin: the twin waits for them before its first block,
    # so the recorder's bag and the monitor's stream start at t = 0 however slow discovery is
    readers = int(_record_enabled(a)) + int(_monitor_enabled(a))
    if readers:
        cmd += ["--start-subscribers", str(readers)]
    return cmd


def _monitor_command(a: Args) -> list[str]:
    return ["monitor", "--namespace", a.namespace]


def _monitor_enabled(a: Args) -> bool:
    return not getattr(a, "no_monitor", False)


def _record_dir(a: Args) -> str:
    out = getattr(a, "record", None) or time.strftime("recordings/rotor_twin_%Y_%m_%d-%H_%M_%S")
    rig = getattr(a, "rig", None)
    return out if rig is None else str(Path(out) / rig)


def _record_command(a: Args) -> list[str]:
    return [
        "record",
        "--namespace",
        a.namespace,
        "--out",
        _record_dir(a),
        "--compression",
        getattr(a, "record_compression", None) or "zstd",
    ]


def _record_enabled(a: Args) -> bool:
    return getattr(a, "record", None) is not None


def _record_restart(argv: list[str], n: int) -> list[str]:
    """The recorder restarted by ``up --restart`` (after a crash) writes a new bag directory
    beside the first, ``<DIR>.restart-<n>``: a bag directory is never reopened, so the bag the
    dead recorder left stays as it was (readable up to its last committed chunk)."""
    out = list(argv)
    i = out.index("--out") + 1
    out[i] = f"{out[i]}.restart-{n}"
    return out


def _view_command(a: Args) -> list[str]:
    from rotor_twin.viz.sinks import has_display

    mode = getattr(a, "view", None) or "save"
    if mode == "auto":
        mode = "spawn" if has_display() else "serve"
    cmd = ["view", "--namespace", a.namespace]
    if mode in ("spawn", "serve"):
        cmd.append(f"--{mode}")
    save = getattr(a, "view_save", None)
    if save:
        cmd += ["--save", save]
    elif mode == "save":
        cmd += ["--save", "recordings/viewer.rrd"]
    return cmd


def _view_enabled(a: Args) -> bool:
    return getattr(a, "view", None) is not None or getattr(a, "view_save", None) is not None


def _always(a: Args) -> bool:  # noqa: ARG001 (the signature of ChildSpec.enabled)
    return True


@dataclass(frozen=True)
class ChildSpec:
    """One kind of child process of ``rotor-twin up``.

    name : label (log prefix, log file, error messages)
    command : parsed ``up`` args -> arguments of ``python -m rotor_twin`` (a subcommand)
    enabled : parsed args -> whether to start it
    on_restart : ``(argv, n) -> argv`` for the ``n``-th restart (None: the same arguments)
    stop_last : stopped after the others have exited (the recorder: it records the twin's
        last block and final status)
    ends_run : with ``--duration``: when this child exits with code 0 (every such child,
        with ``--fleet``), the run is over (the twins after ``--duration S`` seconds of
        stream): the others are stopped, ``up`` exits 0
    ros_node : the node name its ``--ros-args`` section is for (``twin:`` / ``monitor:``...)
    ready_log : the start of the log line that says the child's rig streams (the twin's);
        with ``--fleet`` the next rig starts after it (module docstring)
    """

    name: str
    command: Callable[[Args], list[str]]
    enabled: Callable[[Args], bool] = _always
    on_restart: Callable[[list[str], int], list[str]] | None = None
    stop_last: bool = False
    ends_run: bool = False
    ros_node: str = ""
    ready_log: str = ""


#: ``up``'s children, in start order (a rig's are started at once; the recorder is listed
#: first so that it is the first to subscribe).
CHILDREN: tuple[ChildSpec, ...] = (
    ChildSpec(
        "recorder",
        _record_command,
        _record_enabled,
        on_restart=_record_restart,
        stop_last=True,
        ros_node="recorder",
    ),
    ChildSpec(
        "twin", _twin_command, ends_run=True, ros_node=C.TWIN_NODE, ready_log=C.TWIN_READY_LOG
    ),
    ChildSpec("monitor", _monitor_command, _monitor_enabled, ros_node=C.MONITOR_NODE),
    ChildSpec("viewer", _view_command, _view_enabled, ros_node="viewer"),
)


def children() -> tuple[ChildSpec, ...]:
    """The explicit list of ``up``'s children (:data:`CHILDREN`)."""
    return CHILDREN


def fleet_namespaces(n: int, prefix: str | None = None) -> list[str]:
    """The namespaces of ``up --fleet n``: ``/fleet1`` .. ``/fleetN``, or ``<prefix>1`` ..
    ``<prefix>N`` with ``--namespace PREFIX`` (``/plant/rig`` -> ``/plant/rig1``, ...)."""
    base = "/fleet" if prefix is None else C.normalize_namespace(prefix)
    return [C.normalize_namespace(f"{base}{k}") for k in range(1, int(n) + 1)]


def launch_entries(
    args: Args, extra: Callable[[ChildSpec, Args], list[str]] | None = None
) -> list[tuple]:
    """``[(name, argv, on_restart, stop_last, ends_run, rig, ready_log)]`` of the enabled
    children for the parsed ``up`` arguments. With ``args.fleet = N`` (> 0): every child once
    per namespace of :func:`fleet_namespaces`, named ``twin1``, ``monitor1``, ... (``rig``
    "1", "2", ...; "" for one rig). ``extra(spec, rig_args)`` returns arguments appended to a
    child's command line (``--ros-args ...``)."""
    fleet = int(getattr(args, "fleet", None) or 0)
    if fleet > 0:
        rigs = []
        for k, ns in enumerate(fleet_namespaces(fleet, getattr(args, "fleet_prefix", None)), 1):
            rig = copy.copy(args)  # the parsed arguments with this rig's namespace
            rig.namespace, rig.rig = ns, ns.strip("/")
            rigs.append((str(k), rig))
    else:
        rigs = [("", args)]
    out = []
    for suffix, a in rigs:
        for c in CHILDREN:
            if c.enabled(a):
                argv = list(c.command(a)) + (list(extra(c, a)) if extra is not None else [])
                ends = c.ends_run and getattr(a, "duration", None) is not None
                out.append(
                    (c.name + suffix, argv, c.on_restart, c.stop_last, ends, suffix, c.ready_log)
                )
    return out


def _pdeathsig() -> None:  # children die with the launcher, even if it is killed
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not glibc: the children outlive a SIGKILLed launcher
        pass


class Child:
    """A running child: the process, a thread forwarding its output with a prefix."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        env: dict[str, str],
        out: TextIO | None,
        log_dir: Path | None,
        on_restart: Callable[[list[str], int], list[str]] | None = None,
        stop_last: bool = False,
        ends_run: bool = False,
        rig: str = "",
        ready_log: str = "",
    ) -> None:
        self.name, self.argv, self.env, self.out, self.log_dir = name, list(argv), env, out, log_dir
        self.rig, self.ready_log = rig, ready_log
        #: set when the child printed a line containing ``ready_log`` (its rig streams)
        self.ready = threading.Event()
        self.ready_at: float | None = None  # monotonic time of that line
        self.first_argv = list(argv)
        self.on_restart = on_restart
        self.stop_last = bool(stop_last)
        self.ends_run = bool(ends_run)
        self.done = False  # an ends_run child that completed its run
        self.proc: subprocess.Popen | None = None
        self.restarts = 0
        self.restart_times: list[float] = []
        self.t_start: float | None = None  # monotonic time of the (last) start
        self._thread: threading.Thread | None = None
        self._log: TextIO | None = None
        #: the last ``rotor-twin: error: ...`` line of its output (a refused value)
        self.error_line: str | None = None

    def start(self) -> None:
        cmd = [*CHILD_PREFIX, *self.argv]
        self.t_start = time.monotonic()
        self.ready.clear()
        self.ready_at = None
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

    def _forward(self, proc: subprocess.Popen) -> None:
        prefix = f"[{self.name}] "
        assert proc.stdout is not None
        for raw in iter(proc.stdout.readline, b""):
            line = raw.decode("utf-8", "replace").rstrip("\n")
            if line.startswith("rotor-twin: error: "):
                self.error_line = line[len("rotor-twin: error: ") :]
            if self.ready_log and self.ready_log in line and not self.ready.is_set():
                self.ready_at = time.monotonic()
                self.ready.set()
            if self.out is None and line.startswith(NOTICE_PREFIXES):
                print(line, file=sys.stderr, flush=True)  # said even when the logs are not
            if self.out is not None:
                try:
                    self.out.write(prefix + line + "\n")
                    self.out.flush()
                except (ValueError, OSError):  # the console went away: keep the log file
                    pass
            if self._log is not None:
                try:
                    self._log.write(line + "\n")
                except ValueError:  # closed by join_output during a stop
                    pass
        proc.stdout.close()

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    def poll(self) -> int | None:
        return None if self.proc is None else self.proc.poll()

    def signal(self, sig: int) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                self.proc.send_signal(sig)
            except ProcessLookupError:  # exited meanwhile
                pass

    def join_output(self, timeout: float = 1.0) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
        if self._log is not None:
            self._log.close()
            self._log = None


class Launcher:
    """Start children, watch them, stop them.

    Parameters
    ----------
    children : list of (name, argv[, on_restart[, stop_last[, ends_run]]]) (see
        :class:`ChildSpec`, :func:`launch_entries`)
    restart : bool
        Restart a child that dies (at most 5 times a minute) instead of stopping everything.
    out : text stream for the prefixed logs (default sys.stdout; None = silent)
    log_dir : directory for one raw ``<name>.log`` per child (optional)
    env : environment of the children (default: os.environ + safe defaults)
    """

    def __init__(
        self,
        children: Sequence[tuple],
        restart: bool = False,
        out: TextIO | None = sys.stdout,
        log_dir: str | Path | None = None,
        env: dict[str, str] | None = None,
    ) -> None:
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
        self.children = [Child(k[0], k[1], env, out, self.log_dir, *k[2:7]) for k in children]
        self.restart = restart
        self.failed: tuple[str, int] | None = None  # (name, returncode) of a child that died
        self.finished: str | None = None  # name of the ends_run child that completed the run
        self._stop = threading.Event()

    def say(self, msg: str) -> None:
        if self.out is not None:
            self.out.write(f"[up] {msg}\n")
            self.out.flush()

    def start(self, rig_start_s: float = RIG_START_S) -> Launcher:
        """Start the children: one rig's at once; a fleet's rig by rig, each rig once the one
        before streams (its ``ready_log`` line), at most ``rig_start_s`` after it, at once if
        that child exits or a stop is requested (module docstring)."""
        rig: str | None = None
        ready: list[Child] = []  # the children whose line the next rig waits for
        for c in self.children:
            if c.rig != rig and rig is not None and ready:
                self._await_ready(ready, rig_start_s)
                ready = []
            if self._stop.is_set() or self.failed or self.finished:
                break  # Ctrl-C while the fleet starts, or a rig failed: start no more rigs
            rig = c.rig
            c.start()
            self.say(f"started {c.name} (pid {c.pid}): rotor-twin {' '.join(c.argv)}")
            if c.rig and c.ready_log:
                ready.append(c)
        return self

    def _await_ready(self, kids: list[Child], timeout_s: float) -> None:
        """Wait until ``kids`` said they stream (or exited), at most ``timeout_s``; meanwhile
        the started children are watched as :meth:`watch` does (:meth:`check`: restarts,
        or the failure that ends the start)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not self._stop.is_set():
            if not self.check():
                return
            if all(c.ready.is_set() or c.poll() is not None for c in kids):
                return
            time.sleep(0.02)

    def error_of(self, name: str) -> str | None:
        """The one-line error the child ``name`` printed (``rotor-twin: error: ...``), if any."""
        for c in self.children:
            if c.name == name:
                c.join_output(1.0)
                return c.error_line
        return None

    def request_stop(self, *_: Any) -> None:
        self._stop.set()

    def check(self) -> bool:
        """Look at the children once: restart the dead ones (``restart``) or record the
        failure. Returns False once a child died for good (see ``failed``) or an
        ``ends_run`` child completed the run (see ``finished``)."""
        if self.failed or self.finished:
            return False
        for c in self.children:
            rc = c.poll()
            if rc is None:
                continue
            if c.ends_run and (rc == 0 or c.done):
                if not c.done:
                    c.done = True
                    self.say(f"{c.name} completed its run (exit code 0)")
                if all(k.done for k in self.children if k.ends_run):
                    self.say("the run is complete; stopping the others")
                    self.finished = c.name
                    return False
                continue
            now = time.monotonic()
            c.restart_times = [t for t in c.restart_times if now - t < 60.0]
            if self.restart and len(c.restart_times) < 5:
                c.join_output(0.5)
                c.restarts += 1
                c.restart_times.append(now)
                self.say(
                    f"{c.name} (pid {c.pid}) exited with code {rc}; restarting it "
                    f"(restart {c.restarts})"
                )
                if c.on_restart is not None:
                    c.argv = list(c.on_restart(list(c.first_argv), c.restarts))
                c.start()
                self.say(f"restarted {c.name} (pid {c.pid}): rotor-twin {' '.join(c.argv)}")
                continue
            why = " (restarted 5 times within a minute: giving up)" if self.restart else ""
            self.say(
                f"error: child {c.name!r} (pid {c.pid}) exited with code {rc}{why}; "
                "stopping the others"
            )
            self.failed = (c.name, rc)
            return False
        return True

    @property
    def stop_requested(self) -> bool:
        return self._stop.is_set()

    def watch(self, duration_s: float | None = None, stop: Callable[[], bool] | None = None) -> int:
        """Block until ``duration_s`` (wall) passed, a stop was requested, an ``ends_run``
        child completed, or a child died (without restart). Returns 0, or 1 if a child died."""
        end = None if duration_s is None else time.monotonic() + duration_s
        while not self._stop.is_set():
            if end is not None and time.monotonic() >= end:
                break
            if stop is not None and stop():
                break
            if not self.check():
                return 1 if self.failed else 0
            self._stop.wait(0.1)
        return 0

    def stop(self, timeout: float = STOP_TIMEOUT_S) -> None:
        """SIGINT every child -- the ``stop_last`` ones (the recorder) once the others have
        exited, or at 40 % of ``timeout`` -- then SIGTERM at 60 % of ``timeout``, SIGKILL at
        ``timeout``."""
        t0 = time.monotonic()
        alive = [c for c in self.children if c.proc is not None and c.poll() is None]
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
