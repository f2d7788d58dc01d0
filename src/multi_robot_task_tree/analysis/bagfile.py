"""Open a ROS 1 bag with ``rosbags``, and still read one that was cut short.

A bag closed properly has an index at its end, and ``rosbags.rosbag1.Reader`` reads it. A recorder that
was killed leaves ``X.bag.active``: the bag header says "not indexed" and the last chunk's header still
holds the placeholder sizes (0) that ``rosbag record`` writes when it opens a chunk. A file copied or
cut mid-way loses its index and part of its last chunk. For those we walk the records from the start
(bag format 2.0: chunks hold connection and message records), keep every complete message, and say how
far the file went. No ROS and no ``rosbag reindex`` are needed for any of it.

Messages come out raw (topic, type, time, bytes); :meth:`BagFile.deserialize` turns them into
``rosbags`` message objects using the type definitions the bag carries, or ours where it has none.
"""

from __future__ import annotations

import bz2
import struct
from collections.abc import Callable, Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from rosbags.rosbag1 import Reader, ReaderError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.base import TypesysError
from rosbags.typesys.msg import normalize_msgtype
from rosbags.typesys.store import Typestore

from multi_robot_task_tree.analysis import msgtypes
from multi_robot_task_tree.errors import InputError

MAGIC = b"#ROSBAG V2.0\n"

# Record opcodes of the bag format 2.0.
OP_MSGDATA, OP_BAGHEADER, OP_IDXDATA, OP_CHUNK, OP_CHUNK_INFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7

_U32 = struct.Struct("<I")


@dataclass(frozen=True)
class BagConnection:
    """One recorded connection: a topic with its type and the definition it was recorded with."""

    id: int
    topic: str
    msgtype: str  # normalized, "geometry_msgs/msg/PoseStamped"
    msgdef: str
    md5sum: str


@dataclass(frozen=True)
class RawMessage:
    topic: str
    msgtype: str
    time_ns: int  # record time of the bag
    data: bytes


@dataclass
class TopicSummary:
    msgtype: str
    count: int = 0


@dataclass
class BagFile:
    """A bag's connections and raw messages, read fully at open (our bags are megabytes, not gigabytes)."""

    path: Path
    connections: dict[int, BagConnection]
    messages: list[RawMessage]
    indexed: bool  # read through the index (a properly closed bag)
    warnings: list[str] = field(default_factory=list)
    _store: Typestore | None = None

    @property
    def truncated(self) -> bool:
        return not self.indexed

    def topics(self) -> dict[str, TopicSummary]:
        summary = {c.topic: TopicSummary(c.msgtype) for c in self.connections.values()}
        for m in self.messages:
            summary.setdefault(m.topic, TopicSummary(m.msgtype)).count += 1
        return dict(sorted(summary.items()))

    def describe_topics(self) -> str:
        topics = self.topics()
        if not topics:
            return "no topics at all"
        return ", ".join(f"{name} ({t.msgtype}, {t.count} messages)" for name, t in topics.items())

    def iter_topic(self, topic: str) -> Iterator[RawMessage]:
        return (m for m in self.messages if m.topic == topic)

    def deserialize(self, message: RawMessage) -> object:
        """A ``rosbags`` message object (attribute access like rospy's) for one raw message."""
        if self._store is None:
            self._store = _typestore_for(self.connections.values(), self.warnings)
        return self._store.deserialize_ros1(message.data, message.msgtype)


def open_bag(path: str | Path, skip_types: Collection[str] = (), only_types: Collection[str] | None = None) -> BagFile:
    """Read a bag; a damaged or unfinished one is read as far as it goes, with a warning.

    ``skip_types`` (e.g. ``sensor_msgs/msg/Image``): messages of these types are left out, and with
    ``only_types`` all others are (the connections are kept): a bag with camera images is analysed
    without holding the images in memory, and its images are read without the rest.
    Raises :class:`InputError` for a missing file, an empty file or one that is not a ROS 1 bag.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(str(path), "", "no such file")
    if path.is_dir():
        raise InputError(str(path), "", "is a directory, not a ROS 1 bag file")
    with path.open("rb") as f:
        head = f.read(len(MAGIC))
    if not head:
        raise InputError(str(path), "", "empty file, not a ROS 1 bag")
    if head != MAGIC:
        if head.startswith(b"#ROSBAG V"):
            raise InputError(str(path), "", f"unsupported bag version {head.strip().decode(errors='replace')!r}")
        raise InputError(str(path), "", "not a ROS 1 bag (the file does not start with '#ROSBAG V2.0')")
    only = None if only_types is None else frozenset(only_types)

    def keep(msgtype: str) -> bool:
        return msgtype not in skip_types and (only is None or msgtype in only)

    try:
        return _read_indexed(path, keep)
    except (ReaderError, AssertionError, struct.error, ValueError, KeyError, OSError, EOFError) as err:
        reason = err.args[0] if err.args else type(err).__name__
        bag = _read_sequential(path)
        bag.messages = [m for m in bag.messages if keep(m.msgtype)]
        bag.warnings.insert(
            0,
            f"{path}: bag has no usable index ({reason}); read its records from the start instead "
            f"(a recording cut short?): {len(bag.messages)} messages recovered",
        )
        return bag


def _read_indexed(path: Path, keep: Callable[[str], bool] = lambda msgtype: True) -> BagFile:
    reader = Reader(path)
    reader.open()
    try:
        conns = {
            c.id: BagConnection(c.id, c.topic, c.msgtype, c.msgdef.data, c.digest) for c in reader.connections
        }
        wanted = [c for c in reader.connections if keep(c.msgtype)]
        messages = [
            RawMessage(c.topic, c.msgtype, t, bytes(data)) for c, t, data in reader.messages(connections=wanted)
        ] if wanted else []
    finally:
        reader.close()
    return BagFile(path, conns, messages, indexed=True)


# --- sequential scan of an unindexed or cut bag ----------------------------------------------------


class _Truncated(Exception):
    """The data ended inside a record."""


def _parse_header(buf: bytes | memoryview, pos: int, end: int) -> tuple[dict[str, bytes], int]:
    """Read one record header at ``pos``; returns its fields and the position after it."""
    if pos + 4 > end:
        raise _Truncated
    (length,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + length > end:
        raise _Truncated
    fields: dict[str, bytes] = {}
    stop = pos + length
    while pos < stop:
        if pos + 4 > stop:
            raise ValueError("record header field length runs past the header")
        (flen,) = _U32.unpack_from(buf, pos)
        pos += 4
        entry = bytes(buf[pos : pos + flen])
        pos += flen
        if pos > stop or b"=" not in entry:
            raise ValueError("malformed record header field")
        name, value = entry.split(b"=", 1)
        fields[name.decode(errors="replace")] = value
    return fields, stop


def _parse_record(buf: bytes | memoryview, pos: int, end: int) -> tuple[dict[str, bytes], int, int, int]:
    """One record: fields, data start, data length (as written), position after the record."""
    fields, pos = _parse_header(buf, pos, end)
    if pos + 4 > end:
        raise _Truncated
    (dlen,) = _U32.unpack_from(buf, pos)
    pos += 4
    return fields, pos, dlen, pos + dlen


def _op(fields: dict[str, bytes]) -> int:
    op = fields.get("op")
    if not op:
        raise ValueError("record without an op field")
    return op[0]


def _connection(fields: dict[str, bytes], data: bytes | memoryview) -> BagConnection:
    conn = _U32.unpack(fields["conn"])[0]
    topic = fields["topic"].decode()
    info, _ = _parse_header(_U32.pack(len(data)) + bytes(data), 0, len(data) + 4)
    return BagConnection(
        conn,
        topic,
        normalize_msgtype(info["type"].decode()),
        info.get("message_definition", b"").decode(),
        info.get("md5sum", b"").decode(),
    )


def _time_ns(raw: bytes) -> int:
    sec, nsec = struct.unpack("<II", raw)
    return sec * 10**9 + nsec


def _scan_records(
    buf: bytes | memoryview, pos: int, end: int, bag: BagFile, where: str
) -> tuple[int, bool]:
    """Walk connection/message records in ``buf[pos:end]``; returns (last good position, cut short)."""
    while pos < end:
        try:
            fields, dstart, dlen, after = _parse_record(buf, pos, end)
        except _Truncated:
            return pos, True
        if after > end:
            return pos, True
        op = _op(fields)
        data = buf[dstart:after]
        if op == OP_CONNECTION:
            c = _connection(fields, data)
            bag.connections.setdefault(c.id, c)
        elif op == OP_MSGDATA:
            conn = _U32.unpack(fields["conn"])[0]
            c = bag.connections.get(conn)
            if c is None:
                bag.warnings.append(f"{bag.path}: {where}: message for unknown connection {conn} skipped")
            else:
                bag.messages.append(RawMessage(c.topic, c.msgtype, _time_ns(fields["time"]), bytes(data)))
        pos = after
    return pos, False


def _decompress_partial(compression: str, data: bytes) -> bytes:
    """As much of a (possibly cut) compressed chunk as can be decompressed."""
    if compression == "bz2":
        return bz2.BZ2Decompressor().decompress(data)
    if compression == "lz4":
        from lz4.frame import LZ4FrameDecompressor

        return LZ4FrameDecompressor().decompress(data)
    raise ValueError(f"chunk compression {compression!r} is not supported")


def _read_sequential(path: Path) -> BagFile:
    bag = BagFile(path, {}, [], indexed=False)
    cut_at = _SequentialScan(memoryview(path.read_bytes()), bag).run()
    if cut_at:
        bag.warnings.append(f"{path}: bag is incomplete: {cut_at}; analysed up to there")
    bag.messages.sort(key=lambda m: m.time_ns)
    return bag


class _SequentialScan:
    """A bag read record by record from its start, without its index (a recording never closed, or cut
    short): every message up to the first record that does not read, and why the reading stopped there."""

    def __init__(self, buf: memoryview, bag: BagFile):
        self.buf, self.bag, self.end = buf, bag, len(buf)
        self.pos = len(MAGIC)  # the record being read

    def run(self) -> str | None:
        """Read to the end; the reason the file stops short, or None if it does not."""
        try:
            fields, _, _, self.pos = _parse_record(self.buf, self.pos, self.end)
            if _op(fields) != OP_BAGHEADER:
                raise ValueError("the first record is not the bag header")
            while self.pos < self.end:
                cut_at = self._record()
                if cut_at:
                    return cut_at
        except _Truncated:
            return f"the file ends inside a record at byte {self.pos} (file size {self.end})"
        except (ValueError, KeyError, struct.error, OSError, EOFError, LookupError) as err:
            return f"unreadable data at byte {self.pos}: {err}"
        return None

    def _record(self) -> str | None:
        """The record at ``pos``: None, and ``pos`` past it; or the reason the file stops there."""
        record_at, end = self.pos, self.end
        try:
            fields, dstart, dlen, after = _parse_record(self.buf, record_at, end)
        except _Truncated:
            return f"the file ends inside a record header at byte {record_at} of {end}"
        op = _op(fields)
        if op == OP_CHUNK:
            cut_at = self._chunk(fields, record_at, dstart, dlen, after)
            if cut_at:
                return cut_at
        elif op == OP_CONNECTION:
            c = _connection(fields, self.buf[dstart:after])
            self.bag.connections.setdefault(c.id, c)
        elif op == OP_MSGDATA:
            _scan_records(self.buf, record_at, min(after, end), self.bag, f"record at byte {record_at}")
        if after > end:
            return f"the file ends inside a record at byte {record_at} (file size {end})"
        self.pos = after
        return None

    def _chunk(self, fields: dict[str, bytes], record_at: int, dstart: int, dlen: int, after: int) -> str | None:
        """The messages of a chunk (as much of it as there is); why the file stops in it, if it does."""
        end = self.end
        compression = fields.get("compression", b"none").decode()
        size = _U32.unpack(fields["size"])[0] if "size" in fields else 0
        open_chunk = dlen == 0 and size == 0 and dstart < end
        stop = end if open_chunk or after > end else after
        where = f"chunk at byte {record_at}"
        if compression == "none":
            _, short = _scan_records(self.buf, dstart, stop, self.bag, where)
        else:
            inner = _decompress_partial(compression, bytes(self.buf[dstart:stop]))
            _, short = _scan_records(inner, 0, len(inner), self.bag, where)
        if open_chunk:
            return f"the last chunk (byte {record_at}) was never closed by the recorder"
        if after > end or short:
            return f"the file ends inside the chunk at byte {record_at} (file size {end})"
        return None


# --- types --------------------------------------------------------------------------------------


def _typestore_for(connections, warnings: list[str]) -> Typestore:
    """A typestore for these connections: their own definitions first, ours for the rest."""
    ours = msgtypes.typestore()
    typs: dict = {}
    for c in connections:
        if not c.msgdef:
            continue
        try:
            typs.update(get_types_from_msg(c.msgdef, c.msgtype))
        except Exception as err:  # noqa: BLE001 - any definition rosbags cannot parse: use ours
            warnings.append(f"type {c.msgtype} of {c.topic}: recorded definition unreadable ({err}); using ours")
    store = get_typestore(Stores.EMPTY) if typs else ours
    if typs:
        try:
            store.register(typs)
        except TypesysError as err:
            warnings.append(f"recorded message definitions conflict ({err}); using our definitions")
            return ours
        missing = {c.msgtype for c in connections} - set(store.types)
        for name in missing & set(ours.types):
            store.register({name: ours.fielddefs[name]})
    for c in connections:
        if c.md5sum and c.msgtype in store.types:
            have = store.generate_msgdef(c.msgtype)[1]
            if have != c.md5sum:
                warnings.append(f"{c.topic}: md5sum {c.md5sum} of the bag differs from {have} of the definition")
    return store
