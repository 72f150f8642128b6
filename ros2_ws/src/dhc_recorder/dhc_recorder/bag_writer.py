"""Thread-safe rosbag2 bag writer for already serialized (CDR) messages, without rclpy.

:class:`BagWriter` wraps :class:`dhc_recorder.rosbag2_storage.Rosbag2Writer` (rosbags'
writer of the rosbag2 directory layout: ``metadata.yaml`` + one ``.mcap`` file with the
``ros2`` profile, embedded message definitions, ``offered_qos_profiles`` and
``topic_type_hash`` channel metadata, RIHS01 type hashes, ``ros_distro`` of the real
distribution). Every message is checked against its type before it is stored
(:func:`dhc_recorder.cdr.checked_cdr`): bytes after the message's end are trimmed
(``rclpy.serialize_message`` output can carry 4 such bytes of uninitialized memory,
which rosbags refuses), a message shorter than its declared lengths is rejected,
logged and counted, and recording goes on.

Producers (subscription callbacks) call :meth:`BagWriter.write` from any thread; a
single writer thread owns the rosbags writer. The queue is bounded: when it is full,
new messages are dropped and counted, the producer never blocks. Every
``flush_period_s`` the pending MCAP chunk is written out and the file flushed, so a
recorder that is killed (SIGKILL, power loss) leaves a bag that is readable up to the
last flush (``dhc-replay`` reads such bags and reports where they end).
"""
import dataclasses
import logging
import math
import pathlib
import queue
import threading
import time

from dhc_hardware.errors import HardwareConfigError
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, WriterError

from .cdr import CdrLengthError, checked_cdr
from .rosbag2_storage import Rosbag2Writer
from .typedefs import MessageTypeError, TypeLibrary, normalize_type_name

logger = logging.getLogger(__name__)

#: rmw's "infinite" duration as rosbag2 writes it in offered_qos_profiles.
INFINITE_QOS_TIME = QosTime(2147483647, 4294967295)
_STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
_STOP = object()


def qos_time(nanoseconds):
    """:class:`rosbags.interfaces.QosTime` of a duration in ns (None, <0 or >= 2**63-1: infinite)."""
    if nanoseconds is None or nanoseconds < 0 or nanoseconds >= 2**63 - 1:
        return INFINITE_QOS_TIME
    return QosTime(int(nanoseconds // 1_000_000_000), int(nanoseconds % 1_000_000_000))


def make_qos(history="keep_last", depth=10, reliability="reliable", durability="volatile",
             deadline_ns=None, lifespan_ns=None, liveliness="automatic", lease_ns=None,
             avoid_ros_namespace_conventions=False):
    """A rosbags QoS record from names (``"reliable"``, ``"transient_local"``...) and ns.

    Unknown names map to ``UNKNOWN`` (what rmw reports for a publisher's unset policy).
    """
    def enum(cls, value):
        if isinstance(value, cls):
            return value
        if isinstance(value, int):
            try:
                return cls(value)
            except ValueError:
                return cls.UNKNOWN
        return cls.__members__.get(str(value).upper(), cls.UNKNOWN)

    return Qos(enum(QosHistory, history), int(depth), enum(QosReliability, reliability),
               enum(QosDurability, durability), qos_time(deadline_ns), qos_time(lifespan_ns),
               enum(QosLiveliness, liveliness), qos_time(lease_ns), bool(avoid_ros_namespace_conventions))


@dataclasses.dataclass
class TopicStats:
    """Per-topic bookkeeping of a :class:`BagWriter`."""

    msgtype: str
    type_hash: str
    written: int = 0
    dropped: int = 0
    #: messages refused by the CDR check (not CDR, or shorter than their declared lengths)
    rejected: int = 0
    #: messages stored without the bytes they carried after their end
    trimmed: int = 0
    #: the messages are checked against the installed definition (its hash is the topic's)
    checked: bool = True


class BagWriter:
    """Write serialized messages of many topics into one rosbag2 bag directory.

    Parameters
    ----------
    path : path-like
        Bag directory to create; must not exist.
    types : TypeLibrary, optional
        Source of message definitions and type hashes (default: a new one).
    storage : {"mcap", "sqlite3"}
        rosbag2 storage plugin.
    max_queue : int
        Messages waiting for the writer thread before new ones are dropped (>= 1).
    flush_period_s : float
        Write the pending chunk out and flush the file at least this often, s
        (``0`` or ``inf``: only when rosbags' 1 MiB chunk is full and at close).

    Raises
    ------
    dhc_hardware.errors.HardwareConfigError
        Bad storage / queue size / path (:class:`MessageTypeError` for types).
    """

    def __init__(self, path, types=None, storage="mcap", max_queue=5000, flush_period_s=1.0):
        if storage not in _STORAGES:
            raise HardwareConfigError(f"storage: {storage!r} is not one of {sorted(_STORAGES)}")
        if not (isinstance(max_queue, int) and max_queue >= 1):
            raise HardwareConfigError(f"max_queue: must be an integer >= 1, got {max_queue!r}")
        flush = float(flush_period_s)
        if math.isnan(flush) or flush < 0:
            raise HardwareConfigError(f"flush_period_s: must be >= 0, got {flush_period_s!r}")
        self.path = pathlib.Path(path)
        if self.path.exists():
            raise HardwareConfigError(f"output_dir: {self.path} exists already (bags are never overwritten)")
        self.types = types if types is not None else TypeLibrary()
        self.storage = storage
        self.flush_period_s = flush if 0 < flush < math.inf else None
        self.topics = {}
        self._connections = {}
        self._queue = queue.Queue(maxsize=max_queue)
        self._lock = threading.Lock()
        self._writer = Rosbag2Writer(self.path, version=Rosbag2Writer.VERSION_LATEST,
                                     storage_plugin=_STORAGES[storage])
        self._thread = None
        self._closed = False
        self._error = None
        self.dropped_unknown = 0

    # ------------------------------------------------------------------ lifecycle
    def open(self):
        """Create the bag directory and start the writer thread; returns self.

        The storage is opened in the writer thread, which owns it (sqlite3 requires it).
        """
        started = threading.Event()
        outcome = {}

        def run():
            try:
                self._writer.open()
            except (WriterError, OSError) as exc:
                outcome["error"] = exc
                started.set()
                return
            started.set()
            self._run()

        self._thread = threading.Thread(target=run, name="bag-writer", daemon=True)
        self._thread.start()
        started.wait()
        if "error" in outcome:
            self._closed = True
            raise HardwareConfigError(f"output_dir: {outcome['error']}")
        return self

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()
        return False

    @property
    def is_open(self):
        return self._thread is not None and not self._closed

    def close(self, timeout_s=30.0):
        """Write what is queued, close the storage and write ``metadata.yaml``.

        Returns
        -------
        dict
            ``{topic: TopicStats}`` (idempotent; later calls return the same).
        """
        with self._lock:
            if self._closed or self._thread is None:
                self._closed = True
                return dict(self.topics)
            self._closed = True
        self._queue.put(_STOP)
        self._thread.join(timeout_s)
        if self._thread.is_alive():
            logger.error("bag writer thread did not finish within %.0f s; metadata.yaml may be missing",
                         timeout_s)
        return dict(self.topics)

    # ------------------------------------------------------------------ producers
    def add_topic(self, topic, msgtype, offered_qos=(), type_hash=None):
        """Declare a topic before its first message (idempotent for the same type).

        Parameters
        ----------
        topic : str
        msgtype : str
            ``pkg/msg/Name``.
        offered_qos : sequence of rosbags.interfaces.Qos
            The publishers' QoS profiles (``offered_qos_profiles`` in the bag).
        type_hash : str, optional
            ``RIHS01_...`` as the publishers report it; default: computed from the
            installed definition. A mismatch is logged (the publishers' value is kept).

        Returns
        -------
        TopicStats

        Raises
        ------
        MessageTypeError
            Unknown type, or the topic was declared with another type.
        """
        msgtype = normalize_type_name(msgtype)
        with self._lock:
            if topic in self.topics:
                if self.topics[topic].msgtype != msgtype:
                    raise MessageTypeError(f"topic {topic}: already recorded as {self.topics[topic].msgtype}, "
                                           f"not {msgtype}")
                return self.topics[topic]
            if self._closed or self._thread is None:
                raise MessageTypeError(f"topic {topic}: the bag is not open")
            msgdef, computed = self.types.definition(msgtype)
            digest = computed
            if type_hash and type_hash != computed and type_hash.startswith("RIHS01_"):
                logger.warning("topic %s: publisher type hash %s differs from the installed definition's %s; "
                               "its messages are stored unchecked", topic, type_hash, computed)
                digest = type_hash
            stats = TopicStats(msgtype, digest, checked=digest == computed)
            self.topics[topic] = stats
        # Connections are created by the writer thread, in order with the messages.
        self._queue.put(("topic", topic, msgtype, msgdef, digest, tuple(offered_qos)))
        return stats

    def write(self, topic, data, log_time_ns=None):
        """Queue one serialized message; never blocks.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        data : bytes
            The message, CDR-serialized (as received with ``raw=True``).
        log_time_ns : int, optional
            Receive time, ns since the epoch (default: now).

        Returns
        -------
        bool
            False if the message was dropped (queue full, unknown topic, bag closed).
            The CDR check runs in the writer thread: a message it rejects is logged
            and counted in ``TopicStats.rejected`` (see :func:`dhc_recorder.cdr.checked_cdr`).
        """
        stats = self.topics.get(topic)
        if stats is None:
            self.dropped_unknown += 1
            return False
        if self._closed:
            stats.dropped += 1
            return False
        try:
            self._queue.put_nowait(("msg", topic, bytes(data),
                                    time.time_ns() if log_time_ns is None else int(log_time_ns)))
        except queue.Full:
            with self._lock:
                stats.dropped += 1
            return False
        return True

    def flush(self):
        """Ask the writer thread to write out the pending chunk now (after what is queued)."""
        if not self._closed and self._thread is not None:
            self._queue.put(("flush",))

    @property
    def queued(self):
        """Messages waiting for the writer thread."""
        return self._queue.qsize()

    # ------------------------------------------------------------------ writer thread
    def _run(self):
        last_flush = time.monotonic()
        try:
            while True:
                timeout = None if self.flush_period_s is None else \
                    max(0.0, last_flush + self.flush_period_s - time.monotonic())
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if item is not None:
                    self._handle(item)
                if self.flush_period_s is not None and time.monotonic() - last_flush >= self.flush_period_s:
                    self._flush()
                    last_flush = time.monotonic()
        except Exception as exc:  # keep the process alive; the bag is closed below
            self._error = exc
            logger.exception("bag writer failed; closing the bag")
        finally:
            self._drain_after_stop()
            try:
                self._writer.close()
            except Exception:
                logger.exception("closing the bag failed")

    def _drain_after_stop(self):
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return
            if item is not _STOP and self._error is None:
                try:
                    self._handle(item)
                except Exception as exc:
                    self._error = exc
                    logger.exception("bag writer failed while draining")

    def _handle(self, item):
        if item[0] == "flush":
            self._flush()
            return
        if item[0] == "topic":
            _, topic, msgtype, msgdef, digest, qos = item
            self._connections[topic] = self._writer.add_connection(
                topic, msgtype, msgdef=msgdef, rihs01=digest, offered_qos_profiles=list(qos))
            return
        _, topic, data, stamp = item
        stats = self.topics[topic]
        if stats.checked:
            try:
                data, extra = checked_cdr(self.types.typestore, stats.msgtype, data)
            except CdrLengthError as exc:
                stats.rejected += 1
                if stats.rejected == 1 or stats.rejected % 1000 == 0:
                    logger.warning("topic %s: message rejected (%d so far): %s", topic, stats.rejected, exc)
                return
            if extra:
                stats.trimmed += 1
        self._writer.write(self._connections[topic], stamp, data)
        stats.written += 1

    def _flush(self):
        """Close the pending MCAP chunk (if it holds messages) and flush the file."""
        storage = getattr(self._writer, "storage", None)
        chunk = getattr(storage, "chunk", None)
        if chunk is not None and getattr(chunk, "msgs", None) and hasattr(storage, "close_chunk"):
            storage.close_chunk()
        bio = getattr(storage, "bio", None)
        if bio is not None:
            bio.flush()

