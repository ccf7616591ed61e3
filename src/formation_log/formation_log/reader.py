"""Reading rosbag2-layout MCAP logs into numpy, fast.

The messages formation analyses are a header stamp, a few strings and then only
doubles, so they are decoded straight from the chunks' CDR bytes (no rclpy, no per-field
Python): the chunk records are walked once and the doubles gathered with numpy.
Other types are left to :func:`deserialize_all`.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import lz4.frame
import numpy as np
import zstandard
from mcap.reader import make_reader

from formation_core.dynamics import STATE_SIZE
from formation_ros import layouts

ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
STATES_TYPE = 'formation_interfaces/msg/VehicleStates'
STATES_TOPIC = '/formation/states'

LAYOUTS: dict[str, tuple[int, int]] = {name: (layout.strings, layout.doubles)
                                       for name, layout in layouts.FIXED.items()}
"""Fixed-layout message types: (strings after the stamp, doubles after the strings)."""


class LogError(ValueError):
    """A log that cannot be read, or that holds nothing formation-related."""


RUN_LOG = 'run.mcap'
"""the log's name in a run directory (``formation fly`` and ``formation simulate`` write it)"""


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


def _open_summary(path: Path, stream):
    size = stream.seek(0, 2)
    stream.seek(0)
    head = stream.read(len(MAGIC))
    stream.seek(max(0, size - len(MAGIC)))
    tail = stream.read(len(MAGIC))
    stream.seek(0)
    if head == MAGIC and tail != MAGIC:
        raise LogError(f'{path}: unfinished MCAP file (no footer: its writer was killed or ran '
                       f'out of disk); `formation recover {path}` gets back what it holds')
    try:
        reader = make_reader(stream)
        header = reader.get_header()
        summary = reader.get_summary()
    except Exception as exc:  # any failure of the reader means: not a readable MCAP file
        raise LogError(f'{path}: not a readable MCAP file ({type(exc).__name__}: {exc})') from None
    if summary is None:
        raise LogError(f'{path}: the file has no summary (it was not closed; '
                       f'`formation recover {path}` gets back what it holds)')
    return reader, header, summary


def summarize(path: str | Path) -> LogSummary:
    """Profile, topics with types and counts, and metadata records of a log."""
    path = Path(path)
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise LogError(f'{path}: cannot be read ({exc.strerror})') from None
    with stream:
        reader, header, summary = _open_summary(path, stream)
        counts = summary.statistics.channel_message_counts if summary.statistics else {}
        topics = {ch.topic: (summary.schemas[ch.schema_id].name if ch.schema_id in summary.schemas
                             else '', counts.get(cid, 0)) for cid, ch in summary.channels.items()}
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        stats = summary.statistics
        encodings = {ch.topic: ch.message_encoding for ch in summary.channels.values()}
    return LogSummary(header.profile, header.library, topics, metadata,
                      stats.message_start_time if stats else 0, stats.message_end_time if stats else 0,
                      stats.message_count if stats else 0, encodings)


_CHUNK_HEAD = struct.Struct('<QQQI')        # start, end, uncompressed size, crc
_RECORD = struct.Struct('<BQ')                 # opcode, length
_MESSAGE = struct.Struct('<HIQQ')              # channel, sequence, log time, publish time
_OP_MESSAGE = 0x05
_U32 = struct.Struct('<I')


def _decompress(compression: str, data: bytes, size: int) -> bytes:
    if compression == 'zstd':
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        return lz4.frame.decompress(data)
    if compression == '':
        return data
    raise LogError(f'unknown chunk compression {compression!r}')


def _chunks(stream, summary):
    """The decompressed record bytes of every chunk, in file order."""
    for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        stream.seek(index.chunk_start_offset)
        opcode, length = _RECORD.unpack(stream.read(_RECORD.size))
        body = stream.read(length)
        _, _, size, _ = _CHUNK_HEAD.unpack_from(body, 0)
        (name_len,) = _U32.unpack_from(body, _CHUNK_HEAD.size)
        at = _CHUNK_HEAD.size + 4
        compression = body[at:at + name_len].decode()
        at += name_len
        (records_len,) = struct.unpack_from('<Q', body, at)
        at += 8
        yield _decompress(compression, body[at:at + records_len], size)


def _scan(records: bytes, wanted: dict[int, tuple[int, int]], found: dict[int, list]) -> None:
    """Offsets of the doubles of each wanted message of one chunk.

    ``wanted`` maps channel id -> (strings, doubles); ``found`` collects per channel
    (data offset, doubles offset, log time) rows. Little-endian CDR only: a big-endian
    message raises LogError (the slow path is not worth having for it).
    """
    end = len(records)
    pos = 0
    unpack_record, unpack_message, unpack_u32 = _RECORD.unpack_from, _MESSAGE.unpack_from, _U32.unpack_from
    while pos < end:
        opcode, length = unpack_record(records, pos)
        body = pos + 9
        if opcode == _OP_MESSAGE:
            channel, _, log_time, _ = unpack_message(records, body)
            layout = wanted.get(channel)
            if layout is not None:
                data = body + 22
                if records[data + 1] != 1:
                    raise LogError('big-endian CDR message: not supported by the fast reader')
                offset = 8
                for _ in range(layout[0]):
                    offset = (offset + 4 + unpack_u32(records, data + 4 + offset)[0] + 3) & ~3
                found[channel].append((data, data + 4 + ((offset + 7) & ~7), log_time))
        pos = body + length


def read_series(path: str | Path, topics: Iterable[str] | None = None,
                types: Iterable[str] | None = None) -> dict[str, Series]:
    """Fixed-layout topics of a log as numpy, by topic, ordered by header stamp.

    ``topics`` and ``types`` narrow the selection; topics of other types are skipped.
    Chunks are walked directly and the doubles gathered with numpy (no per-field Python).
    """
    path = Path(path)
    wanted_types = set(types) if types is not None else set(LAYOUTS)
    topic_filter = set(topics) if topics is not None else None
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise LogError(f'{path}: cannot be read ({exc.strerror})') from None
    out: dict[str, Series] = {}
    with stream:
        _, _, summary = _open_summary(path, stream)
        channel_type = {cid: summary.schemas[ch.schema_id].name
                        for cid, ch in summary.channels.items() if ch.schema_id in summary.schemas}
        wanted = {cid: LAYOUTS[name] for cid, name in channel_type.items()
                  if name in LAYOUTS and name in wanted_types
                  and (topic_filter is None or summary.channels[cid].topic in topic_filter)}
        if not wanted:
            return {}
        parts: dict[int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {c: [] for c in wanted}
        try:
            for records in _chunks(stream, summary):
                found: dict[int, list] = {c: [] for c in wanted}
                _scan(records, wanted, found)
                buffer = np.frombuffer(records, dtype=np.uint8)
                for channel, rows in found.items():
                    if not rows:
                        continue
                    at = np.array(rows, dtype=np.int64)
                    n_doubles = wanted[channel][1]
                    stamp_idx = at[:, 0:1] + 4 + np.arange(8)
                    stamp_bytes = buffer[stamp_idx].copy()
                    sec = stamp_bytes[:, 0:4].view('<i4')[:, 0].astype(np.int64)
                    nsec = stamp_bytes[:, 4:8].view('<u4')[:, 0].astype(np.int64)
                    value_idx = at[:, 1:2] + np.arange(8 * n_doubles)
                    values = buffer[value_idx].copy().view('<f8').reshape(len(rows), n_doubles)
                    parts[channel].append((sec * 1_000_000_000 + nsec, values, at[:, 2]))
        except LogError:
            raise
        except Exception as exc:  # a damaged chunk or record
            raise LogError(f'{path}: damaged ({type(exc).__name__}: {exc}); '
                           f'try `formation recover {path}`') from None
    for channel, chunks in parts.items():
        if not chunks:
            continue
        stamps = np.concatenate([c[0] for c in chunks])
        values = np.concatenate([c[1] for c in chunks])
        logs = np.concatenate([c[2] for c in chunks])
        order = np.argsort(stamps, kind='stable')
        out[summary.channels[channel].topic] = Series(channel_type[channel], stamps[order],
                                                      values[order], logs[order])
    return out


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
    layout: the chunks are walked once and each array gathered with numpy.
    """
    path = Path(path)
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise LogError(f'{path}: cannot be read ({exc.strerror})') from None
    with stream:
        _, _, summary = _open_summary(path, stream)
        channel = next((cid for cid, ch in summary.channels.items() if ch.topic == STATES_TOPIC
                        and summary.schemas[ch.schema_id].name == STATES_TYPE), None)
        if channel is None:
            return None
        agents: tuple[str, ...] | None = None
        parts = []
        try:
            for records in _chunks(stream, summary):
                found: dict[int, list] = {channel: []}
                _scan(records, {channel: (0, 0)}, found)
                if not found[channel]:
                    continue
                rows = np.array(found[channel], dtype=np.int64)
                data = rows[:, 0:1]
                if agents is None:
                    first = int(data[0, 0])
                    agents, starts, status_at = layouts.states_offsets(memoryview(records)[first:])
                buffer = np.frombuffer(records, dtype=np.uint8)
                n = len(agents)
                sec = buffer[data + 4 + np.arange(4)].copy().view('<i4')[:, 0].astype(np.int64)
                nsec = buffer[data + 8 + np.arange(4)].copy().view('<u4')[:, 0].astype(np.int64)
                states = np.empty((len(rows), n, STATE_SIZE))
                for at, columns in zip(starts, layouts.STATE_ARRAYS, strict=True):
                    width = columns.stop - columns.start
                    block = buffer[data + at + np.arange(8 * n * width)].copy().view('<f8')
                    states[:, :, columns] = block.reshape(len(rows), n, width)
                status = buffer[data + status_at + np.arange(n)].copy()
                parts.append((sec * 1_000_000_000 + nsec, states, status, rows[:, 2]))
        except LogError:
            raise
        except Exception as exc:  # a damaged chunk or record
            raise LogError(f'{path}: damaged ({type(exc).__name__}: {exc}); '
                           f'try `formation recover {path}`') from None
    if agents is None:
        return None
    stamps = np.concatenate([p[0] for p in parts])
    order = np.argsort(stamps, kind='stable')
    return StateTrack(agents, stamps[order], np.concatenate([p[1] for p in parts])[order],
                      np.concatenate([p[2] for p in parts])[order],
                      np.concatenate([p[3] for p in parts])[order])


def deserialize_all(path: str | Path, topics: Iterable[str]) -> dict[str, list]:
    """Messages of the given topics decoded with rclpy (for types of variable layout)."""
    from rclpy.serialization import deserialize_message

    from formation_log.definitions import message_class
    path = Path(path)
    wanted = set(topics)
    out: dict[str, list] = {}
    with open(path, 'rb') as stream:
        reader, _, summary = _open_summary(path, stream)
        classes = {cid: message_class(summary.schemas[ch.schema_id].name)
                   for cid, ch in summary.channels.items() if ch.topic in wanted}
        present = [summary.channels[c].topic for c in classes]
        if not present:
            return {}
        for _, channel, message in reader.iter_messages(topics=present):
            out.setdefault(channel.topic, []).append(
                (message.log_time, deserialize_message(message.data, classes[channel.id])))
    return out


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """All metadata records of a log, by name (the last one wins)."""
    return summarize(path).metadata
