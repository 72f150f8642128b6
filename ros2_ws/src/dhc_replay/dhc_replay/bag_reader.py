"""Damage-tolerant sequential reader of rosbag2 bags (MCAP and SQLite3), without rclpy.

A bag whose recorder was killed has no ``metadata.yaml`` and an ``.mcap`` file without
summary or footer; a copied or corrupted bag may be cut anywhere or contain garbage.
:class:`BagReader` therefore does not trust the summary section: it walks the data
section record by record (the MCAP framing: opcode byte, uint64 length, payload) and
inside every chunk, yields each message as it is found, and stops a file at the first
framing error (a record that runs past the end of the file, an unknown opcode, a
chunk that cannot be decompressed). Every problem is recorded as a :class:`Damage`
(file, byte offset, messages read from that file before it, what was wrong); nothing is
raised for damage. Messages are decoded with a rosbags typestore built from the
message definitions embedded in the bag itself, so no ROS installation is needed (a bag
without definitions falls back to rosbags' Jazzy types and the installed
``dhc_interfaces`` ``.msg`` files).

Every form rosbag2 writes is read: MCAP with or without chunk compression (zstd, lz4),
SQLite3 (``.db3``, rosbag2's other storage plugin), and the bag-level compression of
``metadata.yaml``: ``compression_mode: file`` (each storage file zstd-compressed as a
whole, ``.mcap.zstd`` / ``.db3.zstd``) and ``compression_mode: message`` (each message's
CDR zstd-compressed).
"""
import dataclasses
import io
import logging
import os
import pathlib
import sqlite3
import struct
import tempfile

import yaml
from dhc_hardware.errors import HardwareError
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema
from rosbags.typesys import Stores, TypesysError, get_typestore, get_types_from_idl, get_types_from_msg

logger = logging.getLogger(__name__)

MCAP_MAGIC = b"\x89MCAP0\r\n"
_KNOWN_OPCODES = {int(o) for o in Opcode}
_RECORD_HEAD = struct.Struct("<BQ")


class BagFormatError(HardwareError, ValueError):
    """A bag cannot be read at all (no such bag, no storage file) or a message cannot be decoded."""


#: Storage plugins read (``storage_identifier`` of ``metadata.yaml``) and their file suffixes.
STORAGE_SUFFIXES = {"mcap": ".mcap", "sqlite3": ".db3"}
#: ``compression_mode`` values of ``metadata.yaml`` (rosbag2: "", "FILE" or "MESSAGE").
COMPRESSION_MODES = ("", "none", "file", "message")


def _storage_of(path):
    """``(storage, compressed)`` of a storage file name (``x.mcap``, ``x.db3.zstd``), or (None, False)."""
    name = path.name.lower()
    compressed = name.endswith(".zstd")
    if compressed:
        name = name[: -len(".zstd")]
    for storage, suffix in STORAGE_SUFFIXES.items():
        if name.endswith(suffix):
            return storage, compressed
    return None, False


@dataclasses.dataclass(frozen=True)
class BagMessage:
    """One serialized message as stored in the bag."""

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes
    file: str
    offset: int                # byte offset of the record (of its chunk, for chunked messages)


@dataclasses.dataclass(frozen=True)
class Damage:
    """Where and how a bag is damaged.

    Attributes
    ----------
    file : str
    offset : int
        Byte offset in ``file`` where the damage starts (-1: not a byte position).
    messages_read : int
        Messages read from ``file`` before the damage.
    kind : str
        ``truncated``, ``bad_magic``, ``bad_record``, ``bad_chunk``, ``bad_message``,
        ``no_footer``, ``metadata``, ``missing_messages`` or ``bad_database`` (SQLite3).
    detail : str
    """

    file: str
    offset: int
    messages_read: int
    kind: str
    detail: str

    def __str__(self):
        where = f"{self.file}" + (f" at byte {self.offset}" if self.offset >= 0 else "")
        return f"{self.kind}: {where} after {self.messages_read} messages: {self.detail}"

    def as_dict(self):
        return dataclasses.asdict(self)


def _decompress(chunk):
    if chunk.compression == "":
        return chunk.data
    if chunk.compression == "zstd":
        import zstandard
        return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    if chunk.compression == "lz4":
        import lz4.frame
        return lz4.frame.decompress(chunk.data)
    raise ValueError(f"unsupported chunk compression {chunk.compression!r}")


class BagReader:
    """Read the messages of a rosbag2 bag, sequentially and tolerating damage.

    Parameters
    ----------
    path : path-like
        Bag directory (with or without ``metadata.yaml``) or a single storage file
        (``.mcap``, ``.db3``, optionally ``.zstd``-compressed).

    Attributes
    ----------
    files : list of pathlib.Path
        The storage files, in bag order.
    storage : str
        ``mcap`` or ``sqlite3``.
    compression_mode : str
        ``""`` (none, or MCAP chunk compression), ``file`` or ``message``.
    metadata : dict or None
        ``rosbag2_bagfile_information`` of ``metadata.yaml`` (None if missing/unreadable).
    damage : list of Damage
        Problems found so far (filled while iterating :meth:`messages`).
    messages_read : int
        Messages yielded so far.

    Raises
    ------
    BagFormatError
        If ``path`` does not exist, holds no storage file, or names a storage plugin or
        compression this reader does not know (the message names it).
    """

    def __init__(self, path):
        self.path = pathlib.Path(path)
        self.damage = []
        self.messages_read = 0
        self.metadata = None
        self.storage = "mcap"
        self.compression_mode = ""
        self.schemas = {}          # msgtype -> (encoding, definition text)
        self._typestore = get_typestore(Stores.EMPTY)
        self._registered = set()
        if self.path.is_file():
            storage, compressed = _storage_of(self.path)
            if storage is None:
                raise BagFormatError(f"bag {self.path}: not a rosbag2 storage file (expected "
                                     f"{', '.join(STORAGE_SUFFIXES.values())}, optionally .zstd)")
            self.storage, self.compression_mode = storage, ("file" if compressed else "")
            self.files = [self.path]
            return
        if not self.path.is_dir():
            raise BagFormatError(f"bag {self.path}: no such file or directory")
        meta_path = self.path / "metadata.yaml"
        files = []
        if meta_path.is_file():
            try:
                doc = yaml.safe_load(meta_path.read_text())
                self.metadata = doc["rosbag2_bagfile_information"]
                files = [self.path / pathlib.PurePath(f).name
                         for f in self.metadata.get("relative_file_paths", []) or []]
            except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError) as exc:
                self.metadata = None
                self.damage.append(Damage(str(meta_path), -1, 0, "metadata", f"unreadable: {exc}"))
        else:
            self.damage.append(Damage(str(meta_path), -1, 0, "metadata",
                                      "missing (the recorder did not close the bag)"))
        if self.metadata is not None:
            storage = str(self.metadata.get("storage_identifier") or "mcap")
            if storage not in STORAGE_SUFFIXES:
                raise BagFormatError(f"bag {self.path}: storage plugin {storage!r} is not supported "
                                     f"(supported: {', '.join(STORAGE_SUFFIXES)})")
            mode = str(self.metadata.get("compression_mode") or "").lower()
            fmt = str(self.metadata.get("compression_format") or "").lower()
            if mode not in COMPRESSION_MODES:
                raise BagFormatError(f"bag {self.path}: compression_mode {mode!r} is not supported "
                                     f"(supported: file, message)")
            mode = "" if mode == "none" else mode
            if mode and fmt != "zstd":
                raise BagFormatError(f"bag {self.path}: compression_format {fmt!r} is not supported (only zstd)")
            self.storage, self.compression_mode = storage, mode
        if not files or not all(f.is_file() for f in files):
            if files:
                self.damage.append(Damage(str(meta_path), -1, 0, "metadata",
                                          f"lists missing files {[str(f) for f in files if not f.is_file()]}"))
            found = {}
            for f in sorted(self.path.iterdir()):
                storage, compressed = _storage_of(f)
                if storage is not None and f.is_file():
                    found.setdefault((storage, compressed), []).append(f)
            key = next((k for k in found if k[0] == self.storage), None) if self.metadata else None
            if key is None and found:
                key = sorted(found)[0]
                if len(found) > 1:
                    self.damage.append(Damage(str(self.path), -1, 0, "metadata",
                                              f"storage files of several kinds {sorted(found)}; reading {key}"))
            files = found.get(key, [])
            if key is not None:
                self.storage = key[0]
                if key[1]:
                    self.compression_mode = "file"
                elif self.compression_mode == "file":
                    self.compression_mode = ""
        if not files:
            raise BagFormatError(f"bag {self.path}: no storage file (.mcap or .db3, optionally .zstd)")
        self.files = files

    # ------------------------------------------------------------------ reading
    def messages(self, topics=None):
        """Every readable message, in file order.

        Parameters
        ----------
        topics : collection of str, optional
            Only these topics (default: all).

        Yields
        ------
        BagMessage
        """
        wanted = None if topics is None else set(topics)
        counts = {}
        for path in self.files:
            for msg in self._read_file(path, wanted):
                counts[msg.topic] = counts.get(msg.topic, 0) + 1
                self.messages_read += 1
                yield msg
        self._check_counts(counts, wanted)

    def _check_counts(self, counts, wanted):
        if not self.metadata:
            return
        for entry in self.metadata.get("topics_with_message_count", []) or []:
            try:
                topic = entry["topic_metadata"]["name"]
                expected = int(entry["message_count"])
            except (KeyError, TypeError, ValueError):
                continue
            if wanted is not None and topic not in wanted:
                continue
            got = counts.get(topic, 0)
            if got < expected:
                self.damage.append(Damage(str(self.path / "metadata.yaml"), -1, self.messages_read,
                                          "missing_messages",
                                          f"{topic}: {got} of {expected} recorded messages readable"))

    def _read_file(self, path, wanted):
        try:
            fh = open(path, "rb")
        except OSError as exc:
            self.damage.append(Damage(str(path), -1, 0, "bad_record", f"cannot open: {exc}"))
            return
        with fh:
            if self.compression_mode == "file" or path.name.lower().endswith(".zstd"):
                plain = self._decompress_file(path, fh)
                if plain is None:
                    return
                fh = plain
            with fh:
                if self.storage == "sqlite3":
                    yield from self._read_sqlite(path, fh, wanted)
                else:
                    yield from self._read_mcap(path, fh, wanted)

    def _decompress_file(self, path, fh):
        """A temporary file with the zstd-decompressed content of ``fh`` (None on damage)."""
        import zstandard
        out = tempfile.TemporaryFile(prefix="dhc-replay-")
        try:
            zstandard.ZstdDecompressor().copy_stream(fh, out)
        except zstandard.ZstdError as exc:
            self.damage.append(Damage(str(path), -1, 0, "truncated" if out.tell() else "bad_magic",
                                      f"zstd file compression: cannot decompress beyond byte {out.tell()} "
                                      f"of the content ({exc}); reading what was decompressed"))
            if not out.tell():
                out.close()
                return None
        out.seek(0)
        return out

    def _read_sqlite(self, path, fh, wanted):
        """Messages of a rosbag2 SQLite3 file, in timestamp order (as ``ros2 bag play``)."""
        if isinstance(getattr(fh, "name", None), str) and os.path.samefile(fh.name, path):
            db_path, tmp = path, None
        else:                                   # decompressed copy: sqlite needs a named file
            tmp = tempfile.NamedTemporaryFile(prefix="dhc-replay-", suffix=".db3")
            fh.seek(0)
            import shutil
            shutil.copyfileobj(fh, tmp)
            tmp.flush()
            db_path = tmp.name
        count = 0
        try:
            con = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
            try:
                tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
                if not {"topics", "messages"} <= tables:
                    raise sqlite3.DatabaseError(f"no topics/messages tables (tables: {sorted(tables)})")
                if "message_definitions" in tables:
                    for typ, enc, text in con.execute(
                            "SELECT topic_type, encoding, encoded_message_definition FROM message_definitions"):
                        if text and typ not in self.schemas:
                            self.schemas[typ] = (enc, text)
                topics = {int(i): (name, typ) for i, name, typ in con.execute("SELECT id, name, type FROM topics")}
                for row_id, topic_id, stamp, data in con.execute(
                        "SELECT id, topic_id, timestamp, data FROM messages ORDER BY timestamp, id"):
                    topic = topics.get(int(topic_id))
                    if topic is None:
                        self.damage.append(Damage(str(path), -1, count, "bad_message",
                                                  f"message {row_id} on unknown topic id {topic_id}"))
                        continue
                    if wanted is not None and topic[0] not in wanted:
                        continue
                    count += 1
                    yield BagMessage(topic[0], topic[1], int(stamp), self._payload(bytes(data)), str(path),
                                     int(row_id))
            finally:
                con.close()
        except sqlite3.DatabaseError as exc:
            self.damage.append(Damage(str(path), -1, count, "bad_database",
                                      f"SQLite3 storage unreadable after {count} messages: {exc}"))
        finally:
            if tmp is not None:
                tmp.close()

    def _payload(self, data):
        """The CDR of a stored message (zstd-decompressed for ``compression_mode: message``)."""
        if self.compression_mode != "message":
            return data
        import zstandard
        try:
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=1 << 31)
        except zstandard.ZstdError:
            return data                         # decode() reports it as not CDR

    def _read_mcap(self, path, fh, wanted):
        state = {"schemas": {}, "channels": {}, "count": 0}
        size = os.fstat(fh.fileno()).st_size
        magic = fh.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            self.damage.append(Damage(str(path), 0, 0, "bad_magic", f"not an MCAP file (starts {magic!r})"))
            return
        offset = len(MCAP_MAGIC)
        while True:
            head = fh.read(_RECORD_HEAD.size)
            if not head:
                self.damage.append(Damage(str(path), offset, state["count"], "no_footer",
                                          "file ends without data-end record and footer"))
                return
            if len(head) < _RECORD_HEAD.size:
                self.damage.append(Damage(str(path), offset, state["count"], "truncated",
                                          f"record header cut at end of file (size {size})"))
                return
            opcode, length = _RECORD_HEAD.unpack(head)
            if opcode not in _KNOWN_OPCODES and opcode < 0x80:
                self.damage.append(Damage(str(path), offset, state["count"], "bad_record",
                                          f"unknown opcode 0x{opcode:02x}"))
                return
            end = offset + _RECORD_HEAD.size + length
            if end > size:
                self.damage.append(Damage(str(path), offset, state["count"], "truncated",
                                          f"{_opname(opcode)} record of {length} bytes runs past the end "
                                          f"of the file (size {size})"))
                return
            payload = fh.read(length)
            if opcode == Opcode.DATA_END or opcode == Opcode.FOOTER:
                # The data section is complete; the summary is not needed, but a file
                # that does not end with the closing magic has been cut.
                fh.seek(max(size - len(MCAP_MAGIC), 0))
                if size < end + len(MCAP_MAGIC) or fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                    self.damage.append(Damage(str(path), end, state["count"], "truncated",
                                              f"summary section cut (file of {size} bytes does not end "
                                              f"with the MCAP magic); every message was read"))
                return
            if opcode == Opcode.CHUNK:
                try:
                    chunk = Chunk.read(ReadDataStream(io.BytesIO(payload)))
                    data = _decompress(chunk)
                except Exception as exc:  # any garbage in the chunk header
                    self.damage.append(Damage(str(path), offset, state["count"], "bad_chunk",
                                              f"cannot decode chunk: {exc!r}"))
                else:
                    yield from self._read_records(path, offset, data, state, wanted, in_chunk=True)
            else:
                yield from self._read_records(path, offset, head + payload, state, wanted, in_chunk=False)
            offset = end

    def _read_records(self, path, file_offset, data, state, wanted, in_chunk):
        """Records of ``data`` (a chunk's content, or one top-level record)."""
        pos, n = 0, len(data)
        while pos < n:
            if n - pos < _RECORD_HEAD.size:
                self._chunk_damage(path, file_offset, pos, state, "record header cut inside the chunk")
                return
            opcode, length = _RECORD_HEAD.unpack_from(data, pos)
            start, end = pos + _RECORD_HEAD.size, pos + _RECORD_HEAD.size + length
            if end > n or (opcode not in _KNOWN_OPCODES and opcode < 0x80):
                self._chunk_damage(path, file_offset, pos, state,
                                   f"bad record (opcode 0x{opcode:02x}, length {length}) inside the chunk")
                return
            payload = data[start:end]
            try:
                if opcode == Opcode.SCHEMA:
                    rec = Schema.read(ReadDataStream(io.BytesIO(payload)))
                    state["schemas"][rec.id] = rec
                elif opcode == Opcode.CHANNEL:
                    rec = Channel.read(ReadDataStream(io.BytesIO(payload)))
                    state["channels"][rec.id] = rec
                elif opcode == Opcode.MESSAGE:
                    rec = Message.read(ReadDataStream(io.BytesIO(payload)), length)
                    msg = self._message(path, file_offset, rec, state)
                    if msg is not None and (wanted is None or msg.topic in wanted):
                        state["count"] += 1
                        yield msg
            except Exception as exc:  # garbage inside a record: struct / unicode errors, EOF
                if in_chunk:
                    self._chunk_damage(path, file_offset, pos, state, f"cannot parse record: {exc!r}")
                else:
                    self.damage.append(Damage(str(path), file_offset, state["count"], "bad_record",
                                              f"cannot parse {_opname(opcode)} record: {exc!r}"))
                return
            pos = end

    def _chunk_damage(self, path, file_offset, pos, state, detail):
        self.damage.append(Damage(str(path), file_offset, state["count"], "bad_chunk",
                                  f"{detail} (at byte {pos} of the chunk's records)"))

    def _message(self, path, offset, rec, state):
        channel = state["channels"].get(rec.channel_id)
        if channel is None:
            self.damage.append(Damage(str(path), offset, state["count"], "bad_message",
                                      f"message on unknown channel {rec.channel_id}"))
            return None
        schema = state["schemas"].get(channel.schema_id)
        msgtype = schema.name if schema is not None else ""
        if schema is not None and msgtype not in self.schemas:
            self.schemas[msgtype] = (schema.encoding, schema.data.decode("utf-8", "replace"))
        return BagMessage(channel.topic, msgtype, int(rec.log_time), self._payload(bytes(rec.data)), str(path),
                          offset)

    # ------------------------------------------------------------------ decoding
    def decode(self, msg):
        """The message as a rosbags object (fields as attributes, arrays as numpy).

        Raises
        ------
        BagFormatError
            Unknown type (no definition in the bag) or bytes that are not valid CDR.
        """
        self._register(msg.msgtype)
        data = msg.data
        if len(data) < 4 or data[:2] not in (b"\x00\x00", b"\x00\x01"):
            raise BagFormatError(f"{msg.file} at byte {msg.offset}: {msg.topic} [{msg.msgtype}]: not a CDR "
                                 f"encapsulation header")
        try:
            msgdef = self._typestore.get_msgdef(msg.msgtype)
        except Exception as exc:  # a definition that names types it does not define (damaged schema)
            raise BagFormatError(f"bag {self.path}: definition of {msg.msgtype} is incomplete: {exc!r}") from None
        func = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        try:
            # Trailing bytes after the message are tolerated (rclpy's serialize_message
            # returns its over-allocated buffer; rosbag2 readers ignore them too).
            value, pos = func(data[4:], 0, msgdef.cls, self._typestore)
        except Exception as exc:  # struct / index / unicode / value errors on bad CDR
            raise BagFormatError(f"{msg.file} at byte {msg.offset}: {msg.topic} [{msg.msgtype}] is not "
                                 f"valid CDR: {exc!r}") from None
        if pos + 4 > len(data):
            raise BagFormatError(f"{msg.file} at byte {msg.offset}: {msg.topic} [{msg.msgtype}]: message "
                                 f"runs past its {len(data)} bytes")
        return value

    def _register(self, msgtype):
        if msgtype in self._registered:
            return
        if msgtype not in self.schemas:
            text = fallback_definition(msgtype)
            if text is None:
                raise BagFormatError(f"bag {self.path}: no message definition of {msgtype!r} in the bag, "
                                     f"and it is neither a ROS 2 Jazzy type nor a dhc_interfaces type")
            self.schemas[msgtype] = ("ros2msg", text)
        encoding, text = self.schemas[msgtype]
        try:
            types = get_types_from_idl(text) if encoding == "ros2idl" else get_types_from_msg(text, msgtype)
            new = {k: v for k, v in types.items() if k not in self._typestore.fielddefs}
            self._typestore.register(new)
        except (TypesysError, KeyError, ValueError, TypeError, SyntaxError) as exc:
            raise BagFormatError(f"bag {self.path}: definition of {msgtype} cannot be parsed: {exc!r}") from None
        self._registered.add(msgtype)

    def topic_types(self):
        """``{topic: msgtype}`` from ``metadata.yaml`` (empty without it)."""
        out = {}
        for entry in (self.metadata or {}).get("topics_with_message_count", []) or []:
            try:
                out[entry["topic_metadata"]["name"]] = entry["topic_metadata"]["type"]
            except (KeyError, TypeError):
                continue
        return out


_FALLBACK = []


def _fallback_typestore():
    """rosbags' Jazzy typestore plus the installed dhc_interfaces messages (built once)."""
    if _FALLBACK:
        return _FALLBACK[0]
    store = get_typestore(Stores.ROS2_JAZZY)
    import importlib.util
    spec = importlib.util.find_spec("dhc_interfaces")
    dirs = []
    if spec is not None and spec.submodule_search_locations:
        pkg = pathlib.Path(list(spec.submodule_search_locations)[0]).resolve()
        # install/<pkg>/lib/pythonX/site-packages/dhc_interfaces -> install/<pkg>/share/dhc_interfaces/msg
        for parent in pkg.parents:
            cand = parent / "share" / "dhc_interfaces" / "msg"
            if cand.is_dir():
                dirs.append(cand)
                break
    for env in (os.environ.get("AMENT_PREFIX_PATH") or "").split(os.pathsep):
        if env and (pathlib.Path(env) / "share" / "dhc_interfaces" / "msg").is_dir():
            dirs.append(pathlib.Path(env) / "share" / "dhc_interfaces" / "msg")
    for d in dirs[:1]:
        types = {}
        for f in sorted(d.glob("*.msg")):
            try:
                types.update(get_types_from_msg(f.read_text(), f"dhc_interfaces/msg/{f.stem}"))
            except (TypesysError, ValueError, SyntaxError):
                logger.warning("cannot parse %s", f)
        try:
            store.register({k: v for k, v in types.items() if k not in store.fielddefs})
        except (TypesysError, ValueError, TypeError) as exc:
            logger.warning("dhc_interfaces definitions from %s not registered: %s", d, exc)
    _FALLBACK.append(store)
    return store


def fallback_definition(msgtype):
    """ros2msg definition text (with its dependencies) of a Jazzy or dhc_interfaces type, or None."""
    store = _fallback_typestore()
    if msgtype not in store.fielddefs:
        return None
    text, _ = store.generate_msgdef(msgtype, ros_version=2)
    return text


def _opname(opcode):
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"opcode 0x{opcode:02x}"
