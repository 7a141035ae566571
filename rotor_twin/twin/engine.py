"""The twin's real-time engine, without ROS: steps the simulator block by block on an
absolute schedule, applies accepted parameter changes between two blocks, resets, counts.

The block ending at sample ``k`` is due at ``anchor + (k - k_anchor) / fs`` on the engine's
monotonic clock, so there is no drift; a block ready after its deadline is handed over at
once and counted as an overrun (the schedule then catches up: nothing is dropped).  A
runaway hands over the valid part of the block, then the engine waits for :meth:`reset`.

:meth:`run` computes :data:`LOOKAHEAD_BLOCKS` block(s) ahead of the one it waits to hand
over, so a block is computed two block periods before its deadline, not one: a stepping
thread that gets no CPU (or no GIL) for a whole block period on a loaded machine does not
make the block late (eight rigs on two cores, scripts/bench_fleet.py). The price: a
parameter change takes effect at the block after the one already computed, one block (50
ms by default) later; a reset drops the computed block not yet handed over.

Threads: :meth:`run` (the stepping thread) calls :meth:`step` and hands each block to
``emit`` at its deadline; :meth:`submit` and :meth:`reset` are called from other threads
(the node's parameter and reset callbacks).  Everything the engine says goes through the
``log(level, message)`` callback (``level`` one of ``"info"``, ``"warning"``, ``"error"``).

The clock and the wait are injectable (``clock()`` -> seconds, ``wait(event, seconds)``;
``stamp_ns()`` -> the stamp of the anchor), so the schedule is unit-tested with a fake clock
and a fake stepper in milliseconds (tests/test_twin_engine.py).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rotor_twin.errors import ParameterError, RunawayError
from rotor_twin.physics.params import Params
from rotor_twin.twin.params import node_values, validate_changes

__all__ = ["Block", "TwinEngine", "build_rotor"]

Log = Callable[[str, str], None]


def build_rotor(params: Params, rub_ready: bool = True) -> Any:
    """A Rotor for ``params``; with ``rub_ready`` and automatic substeps, the time step is
    chosen as if rub were enabled (rub can be switched on live)."""
    from rotor_twin.physics.rotor import Rotor

    return Rotor(params, rub_ready=rub_ready)


@dataclass
class Block:
    """One block of samples ``k0 .. k0 + n - 1`` (``data``: the Stepper's channels)."""

    k0: int
    data: dict
    stamp_ns: int  # stamp of sample k0
    fs: float
    reset: bool  # first block after a (re)start: resamplers restart
    due: float  # engine clock time of the block's end (its deadline)
    gravity_m_per_s2: float = 0.0

    @property
    def n(self) -> int:
        return int(self.data["t"].shape[0])


#: blocks :meth:`TwinEngine.run` computes ahead of the one waiting for its deadline
LOOKAHEAD_BLOCKS = 1


def _wait(event: threading.Event, seconds: float) -> bool:
    return event.wait(seconds)


def _no_log(_level: str, _message: str) -> None:
    return None


class TwinEngine:
    """Real-time stepping of one twin.

    Parameters
    ----------
    params : Params
        Model parameters at start.
    node_params : dict, optional
        Values for the node parameters of contract.TWIN_PARAMS (checked, ParameterError).
    namespace : str
        Stored as the ``namespace`` node value.
    build : callable, optional
        ``build(params, rub_ready) -> rotor`` (a physics Rotor: ``.stepper()``,
        ``.substeps_for(params)``, ``.substeps``); default :func:`build_rotor`.
    clock, wait, stamp_ns, log : callables, optional
        Monotonic clock (s), ``wait(event, s)``, ROS time of now (ns), log callback.
    duration_s : float, optional
        Hand over this much simulated time in all (``round(duration_s * fs)`` samples, the
        last block shortened), then :attr:`finished`; default: until :meth:`stop`.
    lookahead : int
        Blocks :meth:`run` computes ahead (default :data:`LOOKAHEAD_BLOCKS`; 0: compute each
        block after handing over the one before).
    """

    def __init__(
        self,
        params: Params,
        node_params: dict | None = None,
        namespace: str = "/rotor_twin",
        build: Callable[[Params, bool], Any] = build_rotor,
        clock: Callable[[], float] = time.monotonic,
        wait: Callable[[threading.Event, float], bool] = _wait,
        stamp_ns: Callable[[], int] = time.time_ns,
        log: Log = _no_log,
        duration_s: float | None = None,
        lookahead: int = LOOKAHEAD_BLOCKS,
    ):
        self._end = None if duration_s is None else round(duration_s * params["sim.fs_hz"])
        self._computed = 0  # samples computed since start (resets included)
        self._emitted = 0  # samples handed over by run() (resets included)
        self._lookahead = max(0, int(lookahead))
        self._node_vals = node_values(node_params, params["sim.fs_hz"], namespace)
        self._build, self._clock, self._wait, self._stamp_ns = build, clock, wait, stamp_ns
        self._log = log
        self._model = params  # accepted model parameters (pending ones included: _model_next)
        self._model_next = params
        self._pending_model: dict = {}
        self._pending_node: dict = {}
        self._lock = threading.Lock()
        self._rotor = build(params, self._node_vals["rub_ready_substeps"])
        self._stepper = self._rotor.stepper()
        self.state = "starting"
        self.runaway_cause = ""
        self.last_change = ""
        self.last_refusal = ""
        self._stats = {"blocks": 0, "overruns": 0, "max_lateness_s": 0.0, "resets": 0}
        self._period = self._new_period(clock())
        self._first = True
        self._anchor = (0.0, 0, 0)  # (clock, stamp ns, k)
        self._t_next = 0.0
        self._speed_hz = float(params["speed_hz"])
        self._stop = threading.Event()
        self._reset_req = threading.Event()
        self._reset_done = threading.Condition(self._lock)
        self._reset_count = 0
        self._reset_error: str | None = None
        self._announce = False  # a runaway (or failed reset) not yet reported by run()

    # ------------------------------------------------------------------ state
    @property
    def model(self) -> Params:
        """The accepted model parameters (the last accepted change may still be pending)."""
        return self._model

    @property
    def node_values(self) -> dict:
        return dict(self._node_vals)

    @property
    def block_s(self) -> float:
        return float(self._node_vals["block_s"])

    @property
    def stepper(self) -> Any:
        return self._stepper

    @property
    def rotor(self) -> Any:
        return self._rotor

    @property
    def substeps(self) -> int:
        return int(self._stepper.substeps)

    @property
    def stats(self) -> dict:
        """Counters: blocks handed over, overruns, max_lateness_s, resets."""
        with self._lock:
            return dict(self._stats)

    @property
    def sim_time_s(self) -> float:
        """Simulated time of the next sample."""
        return self._t_next

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    @property
    def finished(self) -> bool:
        """``duration_s`` of stream handed over by :meth:`run`."""
        return self._end is not None and self._emitted >= self._end

    @property
    def samples_handed(self) -> int:
        return self._emitted

    # ------------------------------------------------------------------ changes
    def submit(self, changes: dict) -> tuple[dict, dict]:
        """Validate ``{name: value}`` and queue it for the next block boundary; returns
        ``(model_changes, node_changes)``. Raises ParameterError (nothing queued)."""
        with self._lock:
            model = self._model_next if self._pending_model else self._model
            node = {**self._node_vals, **self._pending_node}
            try:
                new, mc, nc = validate_changes(model, node, changes)
                if mc:
                    self._rotor.substeps_for(new)  # a live change the time step cannot follow
            except ParameterError as err:
                self.last_refusal = str(err)
                raise
            self._pending_model.update(mc)
            self._pending_node.update(nc)
            self._model_next = new
        desc = ", ".join(f"{k}={v}" for k, v in {**mc, **nc}.items()) or "no change"
        self.last_change = desc
        return mc, nc

    def _apply_pending(self) -> None:
        with self._lock:
            mc, nc = self._pending_model, self._pending_node
            self._pending_model, self._pending_node = {}, {}
            if mc:
                self._model = self._model_next
        if mc:
            try:  # (rub switched on live engages inside the clearance: Stepper.update)
                self._stepper.update(dict(mc))
            except ParameterError as err:  # should not happen: validated already
                self._log("error", f"could not apply {mc}: {err}")
        if nc:
            self._node_vals.update(nc)

    # ------------------------------------------------------------------ reset
    def reset(self, timeout_s: float = 5.0) -> tuple[bool, str]:
        """Ask the stepping thread to rebuild the model at its equilibrium (t = 0) before
        the next block; waits for it. Returns ``(success, message)``."""
        with self._lock:
            before, t_before = self._reset_count, self._t_next
            self._reset_req.set()
            ok = self._reset_done.wait_for(
                lambda: self._reset_count > before or self._stop.is_set(), timeout=timeout_s
            )
            failed = self._reset_error
        success = bool(ok and not self._stop.is_set() and not failed)
        if failed:
            return False, f"reset failed: {failed}"
        if success:
            return True, f"reset to the static equilibrium at t = 0 (was t = {t_before:.3f} s)"
        return False, f"reset did not complete within {timeout_s:g} s"

    def _do_reset(self) -> bool:
        try:
            rotor, err = self._build(self._model, self._node_vals["rub_ready_substeps"]), None
        except (ParameterError, RunawayError, ValueError, ArithmeticError) as e:
            rotor, err = None, e  # e.g. the current parameters need too small a time step
        with self._lock:
            if rotor is not None:
                self._rotor, self._stepper = rotor, rotor.stepper()
                self._stats["resets"] += 1
                self.state, self.runaway_cause, self._reset_error = "running", "", None
            else:
                self._reset_error = str(err)
                self.state, self.runaway_cause = "runaway", f"reset failed: {err}"
                self._announce = True
            self._reset_count += 1
            self._reset_done.notify_all()
        return rotor is not None

    # ------------------------------------------------------------------ stepping
    def _new_period(self, now: float) -> dict:
        return {"sim_s": 0.0, "wall0": now, "compute_s": 0.0, "overruns": 0}

    def step(self) -> Block | None:
        """Apply what is pending (reset, changes), then compute one block and account its
        lateness; returns the block (deadline in ``Block.due``), or None when there is
        nothing to hand over (runaway, waiting for a reset; reset failed)."""
        if self._reset_req.is_set():
            self._reset_req.clear()
            self._apply_pending()
            if not self._do_reset():
                return None
            self._first = True
        if self.state == "runaway" or (self._end is not None and self._computed >= self._end):
            return None
        self._apply_pending()
        st = self._stepper
        fs = float(st.params["sim.fs_hz"])
        first = self._first
        if first:  # (re)anchor the schedule at the current time
            now = self._clock()
            self._anchor = (now, int(self._stamp_ns()), int(st.k))
            with self._lock:
                self.state = "running"
                self._period = self._new_period(now)
        a_clock, a_ns, k_anchor = self._anchor
        n = max(1, round(self._node_vals["block_s"] * fs))
        if self._end is not None:
            n = min(n, self._end - self._computed)
        k0 = int(st.k)
        c0 = time.perf_counter()
        failed = None
        before = st.rub_engaged_at
        try:
            data = st.advance(n)
        except RunawayError as err:
            data, failed = err.block, err
        compute = time.perf_counter() - c0
        if st.rub_engaged_at is not None and st.rub_engaged_at != before:
            at = st.rub_engaged_at
            self._log("info", f"rub engaged at t = {at:.6f} s (disk inside the clearance)")
        m = int(data["t"].shape[0])
        due = a_clock + (k0 + m - k_anchor) / fs
        late = self._clock() - due
        with self._lock:
            self._period["compute_s"] += compute
            self._period["sim_s"] += m / fs
            if late > 0:
                self._stats["overruns"] += 1
                self._period["overruns"] += 1
                self._stats["max_lateness_s"] = max(self._stats["max_lateness_s"], late)
        self._first = False
        self._computed += m
        self._t_next = float(st.t)
        if m:
            self._speed_hz = float(data["speed_hz"][-1])
        if failed is not None:
            with self._lock:
                self.state, self.runaway_cause = "runaway", str(failed)
                self._announce = True
        if not m:
            return None
        stamp = a_ns + round((k0 - k_anchor) * 1e9 / fs)
        grav = float(st.params["gravity_m_per_s2"])
        return Block(k0, data, stamp, fs, first, due, grav)

    def run(self, emit: Callable[[Block], None], on_runaway: Callable[[], None]) -> None:
        """The stepping thread: blocks to ``emit`` at their deadlines until :meth:`stop`.
        ``on_runaway()`` is called once each time the stream stops (a runaway's last valid
        block is emitted first; a failed reset; an internal error). Keeps ``lookahead``
        computed blocks in hand beside the one waiting for its deadline (module doc)."""
        ahead: deque[Block] = deque()
        while not self._stop.is_set() and not self.finished:
            try:
                while len(ahead) <= self._lookahead and (
                    self.state != "runaway" or self._reset_req.is_set()
                ):
                    b = self.step()
                    if b is None:
                        break
                    if b.reset:  # a (re)start: what was computed before is not handed over
                        ahead.clear()
                    ahead.append(b)
                if ahead:
                    wait = ahead[0].due - self._clock()
                    if wait > 0 and self._wait(self._stop, wait):
                        break
                    b = ahead.popleft()
                    emit(b)
                    with self._lock:
                        self._emitted += b.n
                if ahead:
                    continue  # a runaway's valid part (or more) still to hand over
                if self._announce:
                    self._announce = False
                    on_runaway()
                if self.state == "runaway":
                    self._wait(self._reset_req, 0.5)
            except Exception as err:  # noqa: BLE001 - never die silently: report, wait for a reset
                ahead.clear()
                self._log("error", f"stepper failed: {err!r}")
                with self._lock:
                    self.state, self.runaway_cause = "runaway", f"internal error: {err!r}"
                on_runaway()
                self._wait(self._reset_req, 0.5)

    def published(self) -> None:
        """Count one block as published (the node calls this once it has sent a block)."""
        with self._lock:
            self._stats["blocks"] += 1

    def stop(self) -> None:
        self._stop.set()
        self._reset_req.set()
        with self._lock:
            self._reset_done.notify_all()

    def mark_stopped(self) -> None:
        with self._lock:
            self.state = "stopped"

    # ------------------------------------------------------------------ diagnostics
    def diagnostics_values(self) -> dict:
        """The twin's diagnostic values since the last call (real-time factor, compute load
        and overruns of the period; totals), as strings (DiagnosticStatus values)."""
        now = self._clock()
        with self._lock:
            per = self._period
            wall = max(now - per["wall0"], 1e-9)
            rtf, load, ov_last = per["sim_s"] / wall, per["compute_s"] / wall, per["overruns"]
            self._period = self._new_period(now)
            st = dict(self._stats)
            state, cause = self.state, self.runaway_cause
        p = self._model
        ss = self._stepper.step_stats()
        faults = [
            k
            for k, on in (
                ("inner_defect", p["inner_defect.enabled"]),
                ("outer_defect", p["outer_defect.enabled"]),
                ("rub", p["rub.enabled"]),
            )
            if on
        ]
        return {
            "state": state,
            "real_time_factor": f"{rtf:.4f}",
            "overruns": str(st["overruns"]),
            "overruns_last_period": str(ov_last),
            "max_lateness_s": f"{st['max_lateness_s']:.4f}",
            "compute_load": f"{load:.4f}",
            "blocks": str(st["blocks"]),
            "sim_time_s": f"{self._t_next:.4f}",
            "speed_hz": f"{self._speed_hz:.4f}",
            "fs_hz": f"{p['sim.fs_hz']:g}",
            "block_s": f"{self._node_vals['block_s']:g}",
            "substeps": str(self._stepper.substeps),
            "substeps_free": str(self._stepper.substeps_free),
            "contact_step_fraction": f"{ss['contact_step_fraction']:.4f}",
            "faults": ", ".join(faults) or "none",
            "resets": str(st["resets"]),
            "last_change": self.last_change,
            "last_refusal": self.last_refusal,
            "runaway_cause": cause,
        }
