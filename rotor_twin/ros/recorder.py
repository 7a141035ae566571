"""The recorder node: raw subscriptions -> a rosbag2 bag directory (MCAP), crash-safe.

* Subscribes with ``raw=True``: the serialized CDR bytes are written as received, never
  re-encoded.  Log time = the DDS receive time (``received_timestamp``, kept non-decreasing),
  publish time = the publisher's source time stamp.
* Which topics: the contract's topics of the namespace (waveforms, imu, joint_states,
  envelope spectra), ``/diagnostics`` and ``/parameter_events`` are subscribed at once (their
  types are known), so a recorder started before the twin records from its first block;
  every other topic under the namespace is added when discovered.  ``topics=[...]`` records
  exactly those (types from the contract or from discovery); ``all_topics`` records every
  visible topic.
* QoS: like ``ros2 bag record``: reliable unless a publisher is best effort, transient-local
  if all publishers are (keep-last 1000).  The publishers' offered QoS and the RIHS01 type
  hash (from discovery) go into the bag.
* A taker thread takes every waiting message from every recorded subscription each 10 ms
  (the executor only runs the timers and the parameter clients).
* A writer thread puts messages in receive-time order (50 ms reorder window), commits a
  chunk every ``flush_period_s`` (0.5 s) and rewrites metadata.yaml, so SIGKILL loses
  well under a second; SIGINT / SIGTERM close the bag with its summary.
* Nothing is lost silently: per topic, messages received, written, dropped (queue over
  ``max_queue_bytes``), and lost in transport (gaps in the publisher's sequence numbers,
  when the topic has a single publisher) are counted, published on /diagnostics
  (``<ns>/recorder: bag``) every second, stored in metadata.yaml ``custom_data`` and printed
  at the end.  A disk error stops the recording cleanly (what was committed stays readable)
  and the command exits 1.
* The twin's and the monitor's parameters (``<ns>/twin``, ``<ns>/monitor``) are fetched once
  and stored as JSON in ``custom_data`` (``rotor_twin.twin_params`` / ``.monitor_params``),
  so ``rotor-twin diagnose BAG`` knows the bearing geometry.
"""

from __future__ import annotations

import heapq
import json
import queue
import re
import threading
import time

from rclpy.exceptions import InvalidHandle

from rotor_twin.bag import qos as bag_qos
from rotor_twin.bag.writer import BagWriter
from rotor_twin import contract as C
from rotor_twin.ros.recorder_intake import (
    ALWAYS_TYPES,
    HIDDEN,
    Intake,
    TakerGroup as _TakerGroup,
    TopicState as _TopicState,
    default_topics,
    msg_class,
    resolve_topic,
)

__all__ = ["Recorder", "default_topics", "resolve_topic", "msg_class", "RECORDER_NODE"]

RECORDER_NODE = "recorder"
SUB_DEPTH = 1000
#: messages are written in receive-time order once they are this old (ns)
REORDER_WINDOW_NS = 50_000_000
_STOP = object()


class Recorder(Intake):
    """Record topics into ``bag`` (a :class:`BagWriter`) from an rclpy context.

    Call :meth:`start`, spin ``self.node`` (any executor), then :meth:`stop`, which closes
    the bag and returns the report dict.  :attr:`failed` is set (an OSError) if the disk
    refused a write; :attr:`stop_requested` becomes True then.
    """

    def __init__(
        self,
        bag: BagWriter,
        context=None,
        namespace: str = C.DEFAULT_NAMESPACE,
        topics=None,
        all_topics: bool = False,
        exclude=None,
        flush_period_s: float = 0.5,
        discovery_period_s: float = 0.5,
        max_queue_bytes: int = 512 << 20,
        publish_status: bool = True,
        fetch_params: bool = True,
        node_name: str = RECORDER_NODE,
    ):
        from rclpy.node import Node

        self.bag = bag
        self.flush_period_s = float(flush_period_s)
        self.max_queue_bytes = int(max_queue_bytes)
        self.node = Node(
            node_name,
            namespace=C.normalize_namespace(namespace),
            context=context,
            start_parameter_services=False,
            enable_rosout=False,
        )
        # the namespace and name after the context's remapping (-r __ns:= / __node:=)
        self.ns = C.normalize_namespace(self.node.get_namespace())
        self.all_topics = bool(all_topics)
        self.explicit = (
            None if topics is None else [self._resolve(resolve_topic(t, self.ns)) for t in topics]
        )
        self.exclude = re.compile(exclude) if exclude else None
        self._log = self.node.get_logger()
        self.topics: dict[str, _TopicState] = {}
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._queued_bytes = 0
        self._qlock = threading.Lock()
        self.failed: BaseException | None = None
        self.stop_requested = False
        self._accepting = True
        self._writer = threading.Thread(target=self._writer_loop, name="bag-writer", daemon=True)
        # the recorded subscriptions are drained by this thread, not by the executor
        self._group = _TakerGroup()
        self._take_lock = threading.RLock()
        self._taker_stop = threading.Event()
        self._taker = threading.Thread(target=self._taker_loop, name="bag-taker", daemon=True)
        self._t_start = None
        self._unknown_types: set = set()
        self._last_report = None
        self.status_name = f"{self.ns}/{self.node.get_name()}: bag"
        #: the status's hardware_id: the node's full name (``<ns>/recorder``), stable across
        #: runs (the bag's path is a value of the status, never its id)
        self.hardware_id = self.node.get_fully_qualified_name()
        self._status_pub = None
        if publish_status:
            from diagnostic_msgs.msg import DiagnosticArray

            self._status_pub = self.node.create_publisher(
                DiagnosticArray, C.DIAGNOSTICS_TOPIC, C.DIAGNOSTICS_QOS.profile()
            )
        self._param_clients = {}
        if fetch_params:
            from rcl_interfaces.srv import GetParameters, ListParameters

            for who in (C.TWIN_NODE, C.MONITOR_NODE):
                self._param_clients[who] = {
                    "list": self.node.create_client(
                        ListParameters, f"{self.ns}/{who}/list_parameters"
                    ),
                    "get": self.node.create_client(
                        GetParameters, f"{self.ns}/{who}/get_parameters"
                    ),
                    "state": "waiting",
                }
        self._discovery_timer = self.node.create_timer(discovery_period_s, self._discover)
        self._status_timer = (
            self.node.create_timer(1.0, self._publish_status) if publish_status else None
        )

    # ------------------------------------------------------------------ selection
    def _resolve(self, name: str) -> str:
        """``name`` after the context's remapping rules (``--ros-args -r FROM:=TO``): the
        topic subscribed, and the name it is recorded under."""
        return self.node.resolve_topic_name(name)

    def _wanted(self, name: str) -> bool:
        if self.exclude is not None and self.exclude.search(name):
            return False
        if self.explicit is not None:
            return name in self.explicit
        if HIDDEN.search(name):
            return False
        if self.all_topics:
            return True
        return name.startswith(self.ns + "/") or name in ALWAYS_TYPES

    def start(self) -> Recorder:
        self._t_start = time.monotonic()
        self._writer.start()
        self._taker.start()
        known = default_topics(self.ns)
        for name, tname in known.items():
            name = self._resolve(name)
            if self._wanted(name):
                self._subscribe(name, tname, None)
        self._discover()
        return self

    # ------------------------------------------------------------------ subscriptions
    def _qos_for(self, infos):
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        rel, dur = ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE
        if infos:
            if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
                rel = ReliabilityPolicy.BEST_EFFORT
            if all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
                dur = DurabilityPolicy.TRANSIENT_LOCAL
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=SUB_DEPTH, reliability=rel, durability=dur
        ), (int(rel), int(dur))

    def _subscribe(self, name, tname, infos):
        try:
            cls = msg_class(tname)
        except (ImportError, AttributeError, ValueError):
            if tname not in self._unknown_types:
                self._unknown_types.add(tname)
                self._log.warning(f"cannot record {name}: message type {tname} is not installed")
            return
        profile, key = self._qos_for(infos)
        st = self.topics.get(name)
        if st is None:
            st = _TopicState(name, tname)
            self.topics[name] = st
        elif st.sub is not None:
            with self._take_lock:  # not while the taker thread drains it
                self.node.destroy_subscription(st.sub)
                st.sub = None
        st.qos_key = key
        if infos and st.offered is None:
            self._set_offered(st, infos)
        # the callback is never run (the group refuses it): the taker thread drains st.sub
        st.sub = self.node.create_subscription(
            cls,
            name,
            lambda data, info, st=st: self._on_message(st, data, info),
            profile,
            callback_group=self._group,
            raw=True,
        )

    def _discover(self):
        try:
            self._discover_once()
        except Exception as err:  # noqa: BLE001 - e.g. the context is shutting down
            self._log.debug(f"discovery pass failed: {err!r}")

    def _discover_once(self):
        try:
            names_types = self.node.get_topic_names_and_types()
        except (InvalidHandle, RuntimeError) as err:  # the context is shutting down
            self._log.debug(f"no topic list: {err!r}")
            return
        for name, types in names_types:
            if not types or not self._wanted(name):
                continue
            st = self.topics.get(name)
            infos = self.node.get_publishers_info_by_topic(name)
            if st is None:
                if not infos:
                    continue  # wait for a publisher (gives the offered QoS)
                self._subscribe(name, types[0], infos)
                self._log.info(f"recording {name} [{types[0]}]")
                continue
            if infos:
                st.single_publisher = len(infos) == 1
                _, key = self._qos_for(infos)
                # a best-effort publisher cannot reach a reliable subscription: adapt
                if key[0] != st.qos_key[0]:
                    self._log.info(
                        f"{name}: publishers offer {bag_qos.RELIABILITY.get(key[0])}; resubscribing"
                    )
                    self._subscribe(name, st.type, infos)
        self._fetch_params()

    def _fetch_params(self):
        from rcl_interfaces.srv import GetParameters, ListParameters

        for who, c in self._param_clients.items():
            if (
                c["state"] == "waiting"
                and c["list"].service_is_ready()
                and c["get"].service_is_ready()
            ):
                c["state"] = "listing"
                fut = c["list"].call_async(ListParameters.Request())

                def listed(f, who=who, c=c):
                    try:
                        names = list(f.result().result.names)
                    except Exception as err:  # noqa: BLE001 - any failure of the call: retry later
                        self._log.debug(f"{who}: list_parameters failed ({err!r}); will retry")
                        c["state"] = "waiting"
                        return
                    c["names"] = names
                    c["state"] = "getting"
                    g = c["get"].call_async(GetParameters.Request(names=names))
                    g.add_done_callback(lambda gf, who=who, c=c: self._got_params(who, c, gf))

                fut.add_done_callback(listed)

    def _got_params(self, who, c, fut):
        from rclpy.parameter import parameter_value_to_python

        try:
            values = fut.result().values
            params = {
                n: parameter_value_to_python(v) for n, v in zip(c["names"], values, strict=True)
            }
        except Exception as err:  # noqa: BLE001 - any failure of the call: retry later
            self._log.debug(f"{who}: get_parameters failed ({err!r}); will retry")
            c["state"] = "waiting"
            return
        c["state"] = "done"
        self.bag.set_custom(
            **{f"rotor_twin.{who}_params": json.dumps(params, sort_keys=True, default=str)}
        )

    @staticmethod
    def _set_offered(st, infos):
        """Offered QoS profiles and type hash of the topic's publishers (from discovery)."""
        st.offered = [bag_qos.from_rclpy(i.qos_profile) for i in infos]
        st.single_publisher = len(infos) <= 1
        for i in infos:
            h = str(i.topic_type_hash)
            if h.startswith("RIHS01_") and set(h[7:]) != {"0"}:
                st.type_hash = h
                break

    # ------------------------------------------------------------------ receiving (taker thread)
    def _accept(self, st: _TopicState, data: bytes, info: dict, npub: int) -> None:
        st.received += 1
        if not self._accepting:
            st.dropped += 1
            return
        recv = info.get("received_timestamp") or time.time_ns()
        src = info.get("source_timestamp") or recv
        seq = info.get("publication_sequence_number")
        if seq is not None:
            # sequence numbers are per publisher (rclpy gives no publisher id): count gaps only
            # while the topic has exactly one matched publisher
            if npub != st.npub:
                st.npub = npub
                st.last_seq = None
            if npub == 1:
                if st.last_seq is not None and seq > st.last_seq + 1:
                    st.gaps += seq - st.last_seq - 1
                st.last_seq = seq
        if st.offered is None:
            try:
                infos = self.node.get_publishers_info_by_topic(st.name)
            except (InvalidHandle, RuntimeError) as err:  # context shutting down
                self._log.debug(f"{st.name}: no publisher info ({err!r})")
                infos = []
            self._set_offered(st, infos)
        n = len(data)
        with self._qlock:
            if self._queued_bytes + n > self.max_queue_bytes:
                st.dropped += 1
                return
            self._queued_bytes += n
        self._queue.put((st, recv, src, data, seq or 0))

    # ------------------------------------------------------------------ writing (writer thread)
    def _register(self, st):
        st.bag_topic = self.bag.add_topic(st.name, st.type, st.offered or [], st.type_hash or None)

    def _writer_loop(self):
        """Write queued messages in receive-time order (a short reorder window: the executor
        serves topics in its own order, not in arrival order) and commit every flush period."""
        bag = self.bag
        next_flush = time.monotonic() + self.flush_period_s
        heap = []
        tie = 0
        stop = False
        window = REORDER_WINDOW_NS
        while True:
            timeout = max(0.0, min(0.02, next_flush - time.monotonic()))
            try:
                item = self._queue.get(timeout=timeout)
            except queue.Empty:
                item = None
            n = 0
            while item is not None:
                if item is _STOP:
                    stop = True
                    break
                heapq.heappush(heap, (item[1], tie, item))
                tie += 1
                n += 1
                if n >= 5000:
                    break
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    item = None
            horizon = None if stop else time.time_ns() - window
            while heap and (horizon is None or heap[0][0] <= horizon):
                st, recv, src, data, seq = heapq.heappop(heap)[2]
                with self._qlock:
                    self._queued_bytes -= len(data)
                if self.failed is None:
                    try:
                        if st.bag_topic is None:
                            self._register(st)
                        bag.write(st.bag_topic, recv, src, data, seq)
                        st.written_pending += 1
                    except OSError as err:
                        self._fail(err)
            now = time.monotonic()
            if now >= next_flush or stop:
                next_flush = now + self.flush_period_s
                if self.failed is None:
                    try:
                        bag.set_custom(**self._custom_stats())
                        bag.flush()
                    except OSError as err:
                        self._fail(err)
            if stop:
                return

    def _fail(self, err):
        if self.failed is None:
            self.failed = err
            self._accepting = False
            self.stop_requested = True
            self._log.error(
                f"recording stopped: cannot write to {self.bag.path}: {err.strerror or err}"
            )

    # ------------------------------------------------------------------ reporting
    def counts(self) -> dict:
        """Totals: received, written (committed to disk), dropped, transport_gaps, queued."""
        received = sum(t.received for t in self.topics.values())
        dropped = sum(t.dropped for t in self.topics.values())
        gaps = sum(t.gaps for t in self.topics.values())
        return {
            "received": received,
            "written": self.bag.written,
            "dropped": dropped,
            "transport_gaps": gaps,
            "pending": received - dropped - self.bag.written,
        }

    def _custom_stats(self) -> dict:
        c = self.counts()
        return {
            "rotor_twin.received": c["received"],
            "rotor_twin.written": c["written"],
            "rotor_twin.dropped": c["dropped"],
            "rotor_twin.transport_gaps": c["transport_gaps"],
            "rotor_twin.status": "failed: "
            + str(getattr(self.failed, "strerror", None) or self.failed)
            if self.failed
            else ("closed" if self.bag.closed else "recording"),
        }

    def _publish_status(self):
        try:
            self._publish_status_once()
        except Exception as err:  # noqa: BLE001 - a status glitch (e.g. a count read mid-update) is not fatal
            self._log.debug(f"status not published: {err!r}")

    def _publish_status_once(self):
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        if self._status_pub is None:
            return
        c = self.counts()
        el = max(1e-9, time.monotonic() - (self._t_start or time.monotonic()))
        size = self.bag.bytes_written
        st = DiagnosticStatus(name=self.status_name, hardware_id=self.hardware_id)
        if self.failed is not None:
            st.level, st.message = DiagnosticStatus.ERROR, f"stopped: {self.failed}"
        elif c["dropped"] or c["transport_gaps"]:
            st.level = DiagnosticStatus.WARN
            st.message = (
                f"recording; {c['dropped']} dropped, {c['transport_gaps']} lost in transport"
            )
        else:
            st.level, st.message = DiagnosticStatus.OK, "recording"
        vals = {
            "bag": str(self.bag.path),
            "topics": str(len(self.topics)),
            "received": str(c["received"]),
            "written": str(c["written"]),
            "dropped": str(c["dropped"]),
            "transport_gaps": str(c["transport_gaps"]),
            "bytes": str(size),
            "mb_per_s": f"{size / el / 1e6:.3f}",
            "files": str(len(self.bag.files)),
        }
        st.values = [KeyValue(key=k, value=v) for k, v in vals.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        try:
            self._status_pub.publish(arr)
        except (InvalidHandle, RuntimeError) as err:  # the context is shutting down
            self._log.debug(f"status not published: {err!r}")

    def report(self) -> dict:
        c = self.counts()
        per = {}
        for name, st in sorted(self.topics.items()):
            t = self.bag.topic(name)
            per[name] = {
                "type": st.type,
                "received": st.received,
                "dropped": st.dropped,
                "transport_gaps": st.gaps,
                "written": st.written_pending if self.failed is None else None,
                "recorded": t is not None,
            }
        missing = [
            t for t in (self.explicit or []) if not (t in self.topics and self.topics[t].received)
        ]
        return {
            "bag": str(self.bag.path),
            "files": self.bag.files,
            "bytes": self.bag.bytes_written,
            "never_received": missing,
            "duration_s": round(time.monotonic() - (self._t_start or time.monotonic()), 3),
            "failed": None if self.failed is None else str(self.failed),
            **c,
            "topics": per,
            "reordered": self.bag.reordered,
        }

    # ------------------------------------------------------------------ stopping
    def stop(self, timeout_s: float = 30.0) -> dict:
        """Stop receiving, write what is queued, close the bag; returns :meth:`report`."""
        self._taker_stop.set()
        if self._taker.is_alive():
            self._taker.join(timeout_s)
        if self._accepting:
            try:  # what arrived since the taker's last pass
                self._drain_all()
            except (InvalidHandle, RuntimeError) as err:  # the context is already gone
                self._log.debug(f"last messages not taken: {err!r}")
        self._accepting = False
        for st in self.topics.values():
            if st.sub is not None:
                try:
                    with self._take_lock:
                        self.node.destroy_subscription(st.sub)
                except (InvalidHandle, RuntimeError) as err:  # already gone with the context
                    self._log.debug(f"{st.name}: subscription not destroyed: {err!r}")
                st.sub = None
        self._queue.put(_STOP)
        if self._writer.is_alive():
            self._writer.join(timeout_s)
        if self.failed is None:
            try:
                self.bag.set_custom(**self._custom_stats())
                self.bag.close()
                self.bag.set_custom(**self._custom_stats())
                self.bag.write_metadata()
            except OSError as err:
                self._fail(err)
        if self.failed is not None:
            self.bag.set_custom(**self._custom_stats())
            self.bag.abort()
        return self.report()

    def destroy(self) -> None:
        try:
            self.node.destroy_node()
        except (InvalidHandle, RuntimeError) as err:  # already gone with the context
            self._log.debug(f"node not destroyed: {err!r}")
