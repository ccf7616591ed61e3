"""Reading rosbag2-layout MCAP logs into numpy, fast.

The messages formation analyses are a header stamp, a few strings and then only
doubles, so they are decoded straight from the CDR bytes (no rclpy) at several hundred
thousand messages per second; other types are left to :func:`deserialize_all`.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np
from mcap.reader import make_reader

ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'

LAYOUTS: dict[str, tuple[int, int]] = {
    # type: (strings after the stamp, doubles after the strings)
    'nav_msgs/msg/Odometry': (2, 7 + 36 + 6),
    'geometry_msgs/msg/WrenchStamped': (1, 6),
    'geometry_msgs/msg/PoseStamped': (1, 7),
    'formation_interfaces/msg/ConsensusState': (2, 7),
    'formation_interfaces/msg/CentroidInput': (1, 6),
}
"""Fixed-layout message types and how to find their doubles."""


class LogError(ValueError):
    """A log that cannot be read, or that holds nothing formation-related."""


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


def _parser(n_strings: int, n_doubles: int):
    doubles_le, doubles_be = struct.Struct('<%dd' % n_doubles), struct.Struct('>%dd' % n_doubles)
    stamp_le, stamp_be = struct.Struct('<iI'), struct.Struct('>iI')
    u32_le, u32_be = struct.Struct('<I'), struct.Struct('>I')

    def parse(data: bytes) -> tuple[int, tuple[float, ...]]:
        little = data[1] == 1
        stamp, u32, doubles = (stamp_le, u32_le, doubles_le) if little else (stamp_be, u32_be, doubles_be)
        # alignment is relative to the end of the 4-byte encapsulation header
        sec, nsec = stamp.unpack_from(data, 4)
        offset = 8
        for _ in range(n_strings):
            (length,) = u32.unpack_from(data, 4 + offset)
            offset = (offset + 4 + length + 3) & ~3
        offset = (offset + 7) & ~7
        return sec * 1_000_000_000 + nsec, doubles.unpack_from(data, 4 + offset)

    return parse


_PARSERS = {name: _parser(*layout) for name, layout in LAYOUTS.items()}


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
    return LogSummary(header.profile, header.library, topics, metadata)


def read_series(path: str | Path, topics: Iterable[str] | None = None,
                types: Iterable[str] | None = None) -> dict[str, Series]:
    """Fixed-layout topics of a log as numpy, by topic, ordered by header stamp.

    ``topics`` and ``types`` narrow the selection; topics of other types are skipped.
    """
    path = Path(path)
    wanted_types = set(types) if types is not None else set(LAYOUTS)
    rows: dict[str, list] = {}
    logs: dict[str, list[int]] = {}
    try:
        stream = open(path, 'rb')
    except OSError as exc:
        raise LogError(f'{path}: cannot be read ({exc.strerror})') from None
    with stream:
        reader, _, summary = _open_summary(path, stream)
        channel_type = {cid: summary.schemas[ch.schema_id].name
                        for cid, ch in summary.channels.items() if ch.schema_id in summary.schemas}
        selected = {cid for cid, name in channel_type.items()
                    if name in _PARSERS and name in wanted_types
                    and (topics is None or summary.channels[cid].topic in set(topics))}
        if not selected:
            return {}
        names = sorted({summary.channels[c].topic for c in selected})
        try:
            for _, channel, message in reader.iter_messages(topics=names, log_time_order=False):
                if channel.id in selected:
                    rows.setdefault(channel.topic, []).append(
                        _PARSERS[channel_type[channel.id]](message.data))
                    logs.setdefault(channel.topic, []).append(message.log_time)
        except LogError:
            raise
        except Exception as exc:  # corrupt chunk or record
            raise LogError(f'{path}: damaged ({type(exc).__name__}: {exc}); '
                           f'try `formation recover {path}`') from None
    out: dict[str, Series] = {}
    for topic, items in rows.items():
        stamps = np.fromiter((r[0] for r in items), dtype=np.int64, count=len(items))
        values = np.array([r[1] for r in items], dtype=float)
        log_times = np.asarray(logs[topic], dtype=np.int64)
        order = np.argsort(stamps, kind='stable')
        out[topic] = Series(channel_type[next(c for c in selected
                                              if summary.channels[c].topic == topic)],
                            stamps[order], values[order], log_times[order])
    return out


def read_odometry(path: str | Path) -> dict[str, OdometryTrack]:
    """Every ``nav_msgs/msg/Odometry`` topic of a log, keyed by topic, ordered by stamp."""
    tracks: dict[str, OdometryTrack] = {}
    for topic, series in read_series(path, types=[ODOMETRY_TYPE]).items():
        v = series.values
        tracks[topic] = OdometryTrack(series.stamps, v[:, 0:3], v[:, 3:7], v[:, 43:46], v[:, 46:49])
    return tracks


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
