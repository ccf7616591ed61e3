"""Reading rosbag2-layout MCAP logs into numpy, fast.

The messages formation analyses are a header stamp, a few strings and then only
doubles, so they are decoded straight from the chunks' CDR bytes (no rclpy, no per-field
Python): the chunk records are walked once and the doubles gathered with numpy.
Other types are left to :func:`deserialize_all`.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from enum import IntFlag
from pathlib import Path

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Header, Metadata, MetadataIndex, Schema, Statistics

from formation_core.dynamics import STATE_SIZE
from formation_log import scan
from formation_log.run_files import RUN_LOG
from formation_log.scan import message_offsets
from formation_ros import layouts

ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
POSE_TYPE = 'geometry_msgs/msg/PoseStamped'
STATES_TYPE = 'formation_interfaces/msg/VehicleStates'
STATES_TOPIC = '/formation/states'

LAYOUTS: dict[str, tuple[int, int]] = {name: (layout.strings, layout.doubles)
                                       for name, layout in layouts.FIXED.items()}
"""Fixed-layout message types: (strings after the stamp, doubles after the strings)."""


class LogError(ValueError):
    """A log that cannot be read, or that holds nothing formation-related."""


def being_written(path: Path) -> bool:
    """Whether a writer still has ``path`` open (:class:`~formation_log.writer.RunLogWriter`
    holds an exclusive ``flock`` on its file until it closes; a killed writer's lock goes
    with it)."""
    import fcntl
    try:
        with open(path, 'rb') as probe:
            try:
                fcntl.flock(probe, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(probe, fcntl.LOCK_UN)
    except OSError:
        return False
    return False


def log_path(path: str | Path) -> Path:
    """The log a user means by ``path``: the file itself, or a run directory's run.mcap
    (or its only .mcap file). LogError when a directory holds none or several."""
    path = Path(path)
    if not path.is_dir():
        return path
    if (path / RUN_LOG).is_file():
        return path / RUN_LOG
    logs = sorted(path.glob('*.mcap'))
    if len(logs) == 1:
        return logs[0]
    found = ', '.join(p.name for p in logs) if logs else 'none'
    raise LogError(f'{path}: a directory without {RUN_LOG}; .mcap files in it: {found}')


@dataclass(frozen=True)
class Series:
    """All messages of one topic: ``stamps (T,)`` [ns] from the header and ``values (T, K)``."""

    type_name: str
    stamps: np.ndarray
    values: np.ndarray
    log_times: np.ndarray
    """(T,) [ns] receive times"""


@dataclass(frozen=True)
class OdometryTrack:
    """All odometry of one vehicle: times ``(T,)`` [ns], positions ``(T, 3)`` [m], ...

    ``quaternions (T, 4)`` (x, y, z, w); ``body_velocity (T, 3)`` [m/s] and
    ``angular_velocity (T, 3)`` [rad/s] in the body frame, as in the message.
    """

    stamps: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray
    body_velocity: np.ndarray
    angular_velocity: np.ndarray


@dataclass(frozen=True)
class LogSummary:
    """What a log holds: ``topics`` maps topic -> (type, message count)."""

    profile: str
    library: str
    topics: dict[str, tuple[str, int]]
    metadata: dict[str, dict[str, str]]
    start: int = 0
    """[ns] log time of the first message (0 in a log without messages)"""
    end: int = 0
    """[ns] log time of the last message"""
    messages: int = 0
    encodings: dict[str, str] = field(default_factory=dict)
    """topic -> message encoding (rosbag2's serialization format, ``cdr``)"""


MAGIC = b'\x89MCAP0\r\n'
_RECORD = struct.Struct('<BQ')                 # opcode, length
_CHUNK_HEAD = struct.Struct('<QQQI')        # start, end, uncompressed size, crc
_FOOTER = struct.Struct('<BQQQI')             # opcode, length, summary start, summary offsets start, crc
_CHUNK_INDEX_HEAD = struct.Struct('<QQQQI')   # start, end, chunk offset, chunk length, map length
_U32 = struct.Struct('<I')
_OP_HEADER, _OP_SCHEMA, _OP_CHANNEL, _OP_CHUNK_INDEX = 0x01, 0x03, 0x04, 0x08
_OP_STATISTICS, _OP_METADATA_INDEX = 0x0B, 0x0D


@dataclass
class _Index:
    """What a log's header and summary say, read without the per-chunk message-index maps
    (a chunk index lists every channel in its chunk: with a thousand topics, parsing those
    maps was most of the time it took to open a log)."""

    profile: str = ''
    library: str = ''
    schemas: dict[int, str] = field(default_factory=dict)
    """schema id -> type name"""
    channels: dict[int, Channel] = field(default_factory=dict)
    statistics: Statistics | None = None
    chunks: list[tuple[int, int]] = field(default_factory=list)
    """(file offset, record length) of each chunk, in file order"""
    metadata: list[tuple[int, int]] = field(default_factory=list)
    """(file offset, record length) of each metadata record"""

    def type_of(self, channel: int) -> str:
        """The message type name of ``channel`` ('' when its schema is unknown)."""
        return self.schemas.get(self.channels[channel].schema_id, '')


def _read_index(path: Path, stream) -> _Index:
    """The :class:`_Index` of an open log; LogError for a file that is not a finished MCAP."""
    size = stream.seek(0, 2)
    stream.seek(0)
    head = stream.read(len(MAGIC))
    stream.seek(max(0, size - len(MAGIC)))
    tail = stream.read(len(MAGIC))
    if head == MAGIC and tail != MAGIC:
        if being_written(path):
            raise LogError(f'{path}: still being written (its writer has it open; the summary is '
                           'written when the run ends): wait for the run to finish')
        raise LogError(f'{path}: unfinished MCAP file (no footer: its writer was killed or ran '
                       f'out of disk); `formation recover {path}` gets back what it holds')
    try:
        if head != MAGIC:
            raise ValueError('no MCAP magic at the start')
        index = _Index()
        stream.seek(len(MAGIC))
        opcode, length = _RECORD.unpack(stream.read(_RECORD.size))
        if opcode == _OP_HEADER:
            header = Header.read(ReadDataStream(io.BytesIO(stream.read(length))))
            index.profile, index.library = header.profile, header.library
        stream.seek(size - len(MAGIC) - _FOOTER.size)
        _, _, summary_start, offsets_start, _ = _FOOTER.unpack(stream.read(_FOOTER.size))
        if summary_start == 0:
            raise LogError(f'{path}: the file has no summary (it was not closed; '
                           f'`formation recover {path}` gets back what it holds)')
        stream.seek(summary_start)
        section = stream.read((offsets_start or size - len(MAGIC) - _FOOTER.size) - summary_start)
        pos = 0
        while pos < len(section):
            opcode, length = _RECORD.unpack_from(section, pos)
            body = section[pos + 9:pos + 9 + length]
            pos += 9 + length
            if opcode == _OP_CHUNK_INDEX:
                _, _, offset, chunk_length, _ = _CHUNK_INDEX_HEAD.unpack_from(body, 0)
                index.chunks.append((offset, chunk_length))
            elif opcode == _OP_SCHEMA:
                schema = Schema.read(ReadDataStream(io.BytesIO(body)))
                index.schemas[schema.id] = schema.name
            elif opcode == _OP_CHANNEL:
                channel = Channel.read(ReadDataStream(io.BytesIO(body)))
                index.channels[channel.id] = channel
            elif opcode == _OP_STATISTICS:
                index.statistics = Statistics.read(ReadDataStream(io.BytesIO(body)))
            elif opcode == _OP_METADATA_INDEX:
                entry = MetadataIndex.read(ReadDataStream(io.BytesIO(body)))
                index.metadata.append((entry.offset, entry.length))
        index.chunks.sort()
        return index
    except LogError:
        raise
    except Exception as exc:  # any failure to parse means: not a readable MCAP file
        raise LogError(f'{path}: not a readable MCAP file ({type(exc).__name__}: {exc})') from None


def _open(path: Path):
    try:
        return open(path, 'rb')
    except OSError as exc:
        raise LogError(f'{path}: cannot be read ({exc.strerror})') from None


def summarize(path: str | Path) -> LogSummary:
    """Profile, topics with types and counts, and metadata records of a log."""
    path = Path(path)
    with _open(path) as stream:
        index = _read_index(path, stream)
        metadata = {}
        for offset, _ in index.metadata:
            stream.seek(offset)
            _, length = _RECORD.unpack(stream.read(_RECORD.size))
            record = Metadata.read(ReadDataStream(io.BytesIO(stream.read(length))))
            metadata[record.name] = dict(record.metadata)
    stats = index.statistics
    counts = stats.channel_message_counts if stats else {}
    topics = {ch.topic: (index.type_of(cid), counts.get(cid, 0)) for cid, ch in index.channels.items()}
    encodings = {ch.topic: ch.message_encoding for ch in index.channels.values()}
    return LogSummary(index.profile, index.library, topics, metadata,
                      stats.message_start_time if stats else 0, stats.message_end_time if stats else 0,
                      stats.message_count if stats else 0, encodings)


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == 'zstd':
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        return lz4.frame.decompress(data)
    if compression == '':
        return data
    raise LogError(f'unknown chunk compression {compression!r}')


def _chunks(stream, index: _Index):
    """The decompressed record bytes of every chunk, in file order."""
    for offset, _ in index.chunks:
        stream.seek(offset)
        _, length = _RECORD.unpack(stream.read(_RECORD.size))
        body = stream.read(length)
        _, _, size, _ = _CHUNK_HEAD.unpack_from(body, 0)
        (name_len,) = _U32.unpack_from(body, _CHUNK_HEAD.size)
        at = _CHUNK_HEAD.size + 4
        compression = body[at:at + name_len].decode()
        at += name_len
        (records_len,) = struct.unpack_from('<Q', body, at)
        at += 8
        yield _decompress(compression, body[at:at + records_len], size)


def _stamps(buffer: np.ndarray, data: np.ndarray) -> np.ndarray:
    """Header stamps [ns] of the messages whose CDR data starts at ``data (M,)``."""
    sec = buffer[data[:, None] + 4 + np.arange(4)].copy().view('<i4')[:, 0].astype(np.int64)
    nsec = buffer[data[:, None] + 8 + np.arange(4)].copy().view('<u4')[:, 0].astype(np.int64)
    return sec * 1_000_000_000 + nsec


@dataclass
class LogContents:
    """What one pass over a log gathered (:func:`read_log`)."""

    series: dict[str, Series]
    states: StateTrack | None
    raw: dict[str, list[tuple[int, bytes]]]
    """topic -> (log time [ns], CDR bytes) of each message, in file order"""
    types: dict[str, str]
    """topic -> message type of every topic in the log"""


class _Slots:
    """Where each channel's messages go in arrays allocated once for the whole log: a
    channel's rows are ``[start[c], start[c] + count[c])``, filled in file order."""

    def __init__(self, counts: np.ndarray, channels: np.ndarray) -> None:
        self.count = np.zeros(len(counts), dtype=np.int64)
        self.count[channels] = counts[channels]
        self.start = np.cumsum(self.count) - self.count
        self.filled = np.zeros(len(counts), dtype=np.int64)
        self.size = int(self.count.sum())

    def place(self, channel: np.ndarray) -> np.ndarray:
        """Destination rows of messages of ``channel (M,)`` (one chunk's, in file order)."""
        order = np.argsort(channel, kind='stable')
        ids, first, runs = np.unique(channel[order], return_index=True, return_counts=True)
        rank = np.empty(len(channel), dtype=np.int64)
        rank[order] = np.arange(len(channel)) - np.repeat(first, runs)
        dest = self.start[channel] + self.filled[channel] + rank
        self.filled[ids] += runs
        if np.any(self.filled[ids] > self.count[ids]):
            raise LogError('more messages than its statistics record says')
        return dest


def _message_counts(stream, index: _Index, strings: np.ndarray) -> np.ndarray:
    """Messages per channel id: the statistics record's, or counted (a log without one)."""
    counts = np.zeros(len(strings), dtype=np.int64)
    if index.statistics is not None:
        for cid, count in index.statistics.channel_message_counts.items():
            if cid < len(counts):
                counts[cid] = count
        return counts
    for records in _chunks(stream, index):
        rows = message_offsets(np.frombuffer(records, dtype=np.uint8), strings)
        counts += np.bincount(rows[:, scan.CHANNEL], minlength=len(counts))[:len(counts)]
    return counts


class _Role(IntFlag):
    """What :func:`read_log` gathers from a channel (a channel may serve several roles)."""

    SERIES = 1
    STATES = 2
    RAW = 4


def _channel_roles(index: _Index, types: dict[str, str], series_types: set[str],
                   series_topics: set[str] | None, stamps_only: set[str], states: bool,
                   raw_topics: set[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per channel id: the CDR strings to skip before the fixed part (-1: not read), its
    roles (_Role bits) and the doubles a series gathers (0 for a stamps-only one)."""
    strings = np.full(max(index.channels, default=0) + 1, -1, dtype=np.int64)
    role = np.zeros(len(strings), dtype=np.int64)
    doubles = np.zeros(len(strings), dtype=np.int64)
    for cid, ch in index.channels.items():
        name = types[ch.topic]
        if name in LAYOUTS and name in series_types and (series_topics is None or ch.topic in series_topics):
            strings[cid], role[cid] = LAYOUTS[name][0], _Role.SERIES
            doubles[cid] = 0 if ch.topic in stamps_only else LAYOUTS[name][1]
        if states and ch.topic == STATES_TOPIC and name == STATES_TYPE:
            strings[cid], role[cid] = max(strings[cid], 0), role[cid] | _Role.STATES
        if ch.topic in raw_topics:
            strings[cid], role[cid] = max(strings[cid], 0), role[cid] | _Role.RAW
    return strings, role, doubles


class _SeriesGather:
    """The fixed-layout series of one pass: one set of arrays per width of the values
    (every channel of one type shares it), each allocated once at its final size."""

    def __init__(self, counts: np.ndarray, series: np.ndarray, doubles: np.ndarray) -> None:
        self.doubles = doubles
        self.groups = {}
        for width in np.unique(doubles[series]):
            members = np.flatnonzero(series & (doubles == width))
            slots = _Slots(counts, members)
            self.groups[int(width)] = (members, slots, np.empty(slots.size, dtype=np.int64),
                                       np.empty((slots.size, int(width))),
                                       np.empty(slots.size, dtype=np.int64))

    def add(self, buffer: np.ndarray, typed: np.ndarray) -> None:
        """The series messages ``typed`` (rows of message_offsets) of one chunk's ``buffer``."""
        if (buffer[typed[:, scan.DATA] + 1] != 1).any():
            raise LogError('big-endian CDR message: not supported by the fast reader')
        width_of = self.doubles[typed[:, scan.CHANNEL]]
        for width, (_, slots, stamps, values, logs) in self.groups.items():
            group = typed[width_of == width]
            if not len(group):
                continue
            dest = slots.place(group[:, scan.CHANNEL])
            stamps[dest] = _stamps(buffer, group[:, scan.DATA])
            values[dest] = (buffer[group[:, scan.DOUBLES, None] + np.arange(8 * width)]
                            .copy().view('<f8').reshape(len(group), width))
            logs[dest] = group[:, scan.LOG_TIME]

    def result(self, index: _Index, types: dict[str, str]) -> dict[str, Series]:
        """Topic -> its series, ordered by header stamp unless it was written so."""
        series = {}
        for members, slots, stamps, values, logs in self.groups.values():
            for member in members.tolist():
                lo, hi = int(slots.start[member]), int(slots.start[member] + slots.filled[member])
                if hi == lo:
                    continue
                arrays = _by_stamp([stamps[lo:hi], values[lo:hi], logs[lo:hi]])  # views: no copy
                topic = index.channels[member].topic
                series[topic] = Series(types[topic], *arrays)
        return series


class _StatesGather:
    """The ground truth (/formation/states) of one pass, allocated at the first message
    (which gives the layout: the agents)."""

    def __init__(self, counts: np.ndarray, channels: np.ndarray) -> None:
        self.slots = _Slots(counts, channels)
        self.arrays: list[np.ndarray] | None = None
        """stamps, states, status, log times; made at the first message"""
        self.agents: tuple[str, ...] = ()
        self.starts: list[int] = []
        """offsets of the state arrays in a message (layouts.states_offsets)"""
        self.status_at = 0

    def add(self, records: bytes, buffer: np.ndarray, found: np.ndarray) -> None:
        """The state messages ``found`` (rows of message_offsets) of one chunk."""
        data = found[:, scan.DATA]
        if self.arrays is None:
            head = memoryview(records)[int(data[0]):]
            self.agents, self.starts, self.status_at = layouts.states_offsets(head)
            n, size = len(self.agents), self.slots.size
            self.arrays = [np.empty(size, dtype=np.int64), np.empty((size, n, STATE_SIZE)),
                           np.empty((size, n), dtype=np.uint8), np.empty(size, dtype=np.int64)]
        t_stamps, t_states, t_status, t_logs = self.arrays
        n = len(self.agents)
        dest = self.slots.place(found[:, scan.CHANNEL])
        t_stamps[dest] = _stamps(buffer, data)
        for at, part in zip(self.starts, layouts.STATE_ARRAYS, strict=True):
            span = part.stop - part.start
            block = buffer[data[:, None] + at + np.arange(8 * n * span)]
            t_states[dest, :, part] = block.copy().view('<f8').reshape(len(found), n, span)
        t_status[dest] = buffer[data[:, None] + self.status_at + np.arange(n)]
        t_logs[dest] = found[:, scan.LOG_TIME]

    def result(self) -> StateTrack | None:
        """The track, ordered by header stamp; None when the log has no states."""
        if self.arrays is None:
            return None
        count = int(self.slots.filled.sum())
        return StateTrack(self.agents, *_by_stamp([a[:count] for a in self.arrays]))


def _by_stamp(arrays: list[np.ndarray]) -> list[np.ndarray]:
    """``arrays`` (stamps first) in stamp order: as they are unless written out of order."""
    if np.any(np.diff(arrays[0]) < 0):
        order = np.argsort(arrays[0], kind='stable')
        return [a[order] for a in arrays]
    return arrays


def read_log(path: str | Path, *, series_types: Iterable[str] = (),
             series_topics: Iterable[str] | None = None, stamps_only: Iterable[str] = (),
             states: bool = False, raw_topics: Iterable[str] = ()) -> LogContents:
    """One pass over a log's chunks (each decompressed once) gathering at the same time:

    * ``series``: the fixed-layout topics of ``series_types`` (narrowed to ``series_topics``
      if given) as numpy, ordered by header stamp; topics listed in ``stamps_only`` get
      their stamps and receive times only (values of shape (T, 0));
    * ``states``: the ground truth ``/formation/states``;
    * ``raw``: the CDR bytes of every message of ``raw_topics`` (for :func:`deserialize_all`).

    Each array is allocated once at its final size (from the log's statistics), so the
    memory a read needs is what it returns plus one chunk.
    """
    path = Path(path)
    raw: dict[str, list[tuple[int, bytes]]] = {}
    with _open(path) as stream:
        index = _read_index(path, stream)
        types = {ch.topic: index.type_of(cid) for cid, ch in index.channels.items()}
        strings, role, doubles = _channel_roles(
            index, types, set(series_types), None if series_topics is None else set(series_topics),
            set(stamps_only), states, set(raw_topics))
        if not (strings >= 0).any():
            return LogContents({}, None, raw, types)
        try:
            counts = _message_counts(stream, index, strings)
            series = _SeriesGather(counts, (role & _Role.SERIES) != 0, doubles)
            truth = _StatesGather(counts, np.flatnonzero((role & _Role.STATES) != 0))
            for records in _chunks(stream, index):
                buffer = np.frombuffer(records, dtype=np.uint8)
                rows = message_offsets(buffer, strings)
                kinds = role[rows[:, scan.CHANNEL]]
                if len(typed := rows[(kinds & _Role.SERIES) != 0]):
                    series.add(buffer, typed)
                if len(found := rows[(kinds & _Role.STATES) != 0]):
                    truth.add(records, buffer, found)
                for channel, at, length, _, log_time in rows[(kinds & _Role.RAW) != 0].tolist():
                    raw.setdefault(index.channels[channel].topic, []).append(
                        (log_time, bytes(records[at:at + length])))
        except LogError:
            raise
        except Exception as exc:  # a damaged chunk or record
            raise LogError(f'{path}: damaged ({type(exc).__name__}: {exc}); '
                           f'try `formation recover {path}`') from None
    return LogContents(series.result(index, types), truth.result(), raw, types)


def read_series(path: str | Path, topics: Iterable[str] | None = None,
                types: Iterable[str] | None = None) -> dict[str, Series]:
    """Fixed-layout topics of a log as numpy, by topic, ordered by header stamp.

    ``topics`` and ``types`` narrow the selection; topics of other types are skipped.
    Chunks are walked directly and the doubles gathered with numpy (no per-field Python).
    """
    return read_log(path, series_types=LAYOUTS if types is None else types, series_topics=topics).series


def read_odometry(path: str | Path) -> dict[str, OdometryTrack]:
    """Every ``nav_msgs/msg/Odometry`` topic of a log, keyed by topic, ordered by stamp."""
    tracks: dict[str, OdometryTrack] = {}
    for topic, series in read_series(path, types=[ODOMETRY_TYPE]).items():
        v = series.values
        tracks[topic] = OdometryTrack(series.stamps, v[:, layouts.ODOMETRY_POSITION],
                                      v[:, layouts.ODOMETRY_ORIENTATION], v[:, layouts.ODOMETRY_LINEAR],
                                      v[:, layouts.ODOMETRY_ANGULAR])
    return tracks


@dataclass(frozen=True)
class StateTrack:
    """The simulator's ground truth of a run (``/formation/states``): ``stamps (T,)`` [ns],
    ``states (T, N, 13)`` (world velocity), ``status (T, N)`` (fleet.Status codes)."""

    agents: tuple[str, ...]
    stamps: np.ndarray
    states: np.ndarray
    status: np.ndarray
    log_times: np.ndarray


def read_states(path: str | Path) -> StateTrack | None:
    """Every ``/formation/states`` message of a log, ordered by stamp (None if it has none).

    The agents are the same in every message of a run, so every message has the same
    layout: each chunk's arrays are gathered with numpy.
    """
    return read_log(path, states=True).states


def decode(contents: LogContents, topics: Iterable[str]) -> dict[str, list]:
    """The raw messages of ``topics`` in ``contents`` decoded with rclpy: topic -> (log
    time [ns], message) in file order."""
    from rclpy.serialization import deserialize_message

    from formation_log.definitions import message_class
    out: dict[str, list] = {}
    for topic in topics:
        if topic in contents.raw:
            cls = message_class(contents.types[topic])
            out[topic] = [(t, deserialize_message(data, cls)) for t, data in contents.raw[topic]]
    return out


def deserialize_all(path: str | Path, topics: Iterable[str]) -> dict[str, list]:
    """Messages of the given topics decoded with rclpy (for types of variable layout)."""
    topics = list(topics)
    return decode(read_log(path, raw_topics=topics), topics)


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """All metadata records of a log, by name (the last one wins)."""
    return summarize(path).metadata
