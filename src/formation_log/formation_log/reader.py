"""Reading rosbag2-layout MCAP logs into numpy."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.reader import make_reader

ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'


class LogError(ValueError):
    """A log that cannot be read, or that holds nothing formation-related."""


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


def _align(offset: int, size: int) -> int:
    return (offset + size - 1) // size * size


def _odometry_fields(data: bytes) -> tuple[int, tuple[float, ...]]:
    """Stamp [ns] and the 13 pose/twist doubles of a CDR Odometry, without rclpy.

    Layout (CDR little/big endian, 4-byte header): stamp (int32 sec, uint32 nsec),
    frame_id string, child_frame_id string, pose (7 doubles + 36 covariance), twist
    (6 doubles + 36 covariance). Alignment is relative to the end of the 4-byte header.
    """
    endian = '<' if data[1] == 1 else '>'
    body = memoryview(data)[4:]
    sec, nsec = struct.unpack_from(endian + 'iI', body, 0)
    offset = 8
    for _ in range(2):
        (length,) = struct.unpack_from(endian + 'I', body, offset)
        offset += 4 + length
        offset = _align(offset, 4)
    offset = _align(offset, 8)
    pose = struct.unpack_from(endian + '7d', body, offset)
    offset += (7 + 36) * 8
    twist = struct.unpack_from(endian + '6d', body, offset)
    return sec * 1_000_000_000 + nsec, pose + twist


def read_odometry(path: str | Path) -> dict[str, OdometryTrack]:
    """Every ``nav_msgs/msg/Odometry`` topic of a log, keyed by topic, ordered by stamp."""
    path = Path(path)
    rows: dict[str, list[tuple[int, tuple[float, ...]]]] = {}
    try:
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            summary = reader.get_summary()
            if summary is None:
                raise LogError(f'{path}: no summary section (a cut-off file: try formation recover)')
            wanted = [cid for cid, ch in summary.channels.items()
                      if summary.schemas[ch.schema_id].name == ODOMETRY_TYPE]
            for _, channel, message in reader.iter_messages(topics=None if not wanted else
                                                            [summary.channels[c].topic for c in wanted]):
                if channel.id in wanted:
                    rows.setdefault(channel.topic, []).append(_odometry_fields(message.data))
    except LogError:
        raise
    except Exception as exc:  # any reader failure means the file is not a readable MCAP
        raise LogError(f'{path}: not a readable MCAP file ({type(exc).__name__}: {exc})') from None
    tracks: dict[str, OdometryTrack] = {}
    for topic, items in rows.items():
        items.sort(key=lambda r: r[0])
        stamps = np.array([r[0] for r in items], dtype=np.int64)
        values = np.array([r[1] for r in items], dtype=float)
        tracks[topic] = OdometryTrack(stamps, values[:, 0:3], values[:, 3:7],
                                      values[:, 7:10], values[:, 10:13])
    return tracks


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """All metadata records of a log, by name (the last one wins)."""
    out: dict[str, dict[str, str]] = {}
    with open(path, 'rb') as stream:
        for record in make_reader(stream).iter_metadata():
            out[record.name] = dict(record.metadata)
    return out
