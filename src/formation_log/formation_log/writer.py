"""One MCAP writer in rosbag2's layout, for the in-process engine and the recorder node.

What makes ``ros2 bag``, Foxglove, the ``mcap`` library and ``rosbags`` read it:
profile ``ros2``; schemas named ``pkg/msg/Type`` with encoding ``ros2msg`` and the full
definition text; channels with encoding ``cdr`` and metadata ``offered_qos_profiles``
(YAML) and ``topic_type_hash``; ``log_time`` = receive time, ``publish_time`` = send
time; a ``rosbag2`` metadata record with ``serialized_metadata`` written at close;
zstd or lz4 chunks. Chunks are written to disk as soon as they fill, so a killed
process loses at most the open chunk (see :mod:`formation_log.recover`).
"""

from __future__ import annotations

import fcntl
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO, cast

import yaml
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message

from formation_log.definitions import full_definition, type_hash

LIBRARY = 'formation 0.1.0'
_COMPRESSION = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}


def _duration(value: Any) -> dict[str, int]:
    ns = value.nanoseconds if hasattr(value, 'nanoseconds') else 0
    return dict(_INFINITE) if ns == 0 else {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def qos_yaml(profiles: Sequence[QoSProfile]) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML of publisher QoS profiles."""
    entries = [{
        'history': int(p.history.value),
        'depth': int(p.depth),
        'reliability': int(p.reliability.value),
        'durability': int(p.durability.value),
        'deadline': _duration(p.deadline),
        'lifespan': _duration(p.lifespan),
        'liveliness': int(p.liveliness.value),
        'liveliness_lease_duration': _duration(p.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(p.avoid_ros_namespace_conventions),
    } for p in profiles]
    return yaml.safe_dump(entries, sort_keys=False).rstrip('\n') if entries else ''


class _FlushingFile:
    """Binary file whose every write reaches the OS at once (chunks survive a SIGKILL),
    held under an exclusive ``flock`` while open, so a reader can tell a log being written
    from one whose writer was killed (``reader.being_written``)."""

    def __init__(self, path: Path) -> None:
        self._file = open(path, 'wb', buffering=0)
        fcntl.flock(self._file, fcntl.LOCK_EX | fcntl.LOCK_NB)

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            written = self._file.write(view)
            view = view[written:]
        return len(data)

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._file.flush()

    def close(self) -> None:
        self._file.close()


class RunLogWriter:
    """Writes one rosbag2-layout MCAP file; use as a context manager or call :meth:`close`."""

    def __init__(self, path: str | Path, compression: str = 'zstd', chunk_size: int = 262144,
                 ros_distro: str = 'jazzy', file_name: str | None = None, sidecar: bool = True) -> None:
        """``file_name``: the name the log will have in its bag (default ``path``'s, for a
        file renamed once written); ``sidecar``: write rosbag2's metadata.yaml beside it at
        close (else :meth:`write_bag_metadata` does, once the file is in place)."""
        self.path = Path(path)
        self.file_name = file_name or self.path.name
        self._sidecar = sidecar
        self._file = _FlushingFile(self.path)
        self._writer = Writer(cast(BinaryIO, self._file), chunk_size=chunk_size,
                              compression=_COMPRESSION[compression])
        self._writer.start(profile='ros2', library=LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._topics: dict[str, dict[str, Any]] = {}
        self._sequence: dict[str, int] = {}
        self._first_ns: int | None = None
        self._last_ns: int | None = None
        self._ros_distro = ros_distro
        self.closed = False

    @property
    def message_count(self) -> int:
        """Messages written so far, every topic."""
        return sum(t['message_count'] for t in self._topics.values())

    def topic_count(self, topic: str) -> int:
        """Messages written so far on ``topic`` (0 if it has no channel)."""
        return self._topics[topic]['message_count'] if topic in self._topics else 0

    def has_topic(self, topic: str) -> bool:
        """Whether a channel for ``topic`` exists."""
        return topic in self._channels

    def add_topic(self, topic: str, type_name: str,
                  qos_profiles: Sequence[QoSProfile] = ()) -> int:
        """Register a channel for ``topic`` of ``pkg/msg/Type``; returns its id."""
        if topic in self._channels:
            return self._channels[topic]
        return self.add_raw_topic(topic, type_name, full_definition(type_name).encode('utf-8'),
                                  {'offered_qos_profiles': qos_yaml(qos_profiles),
                                   'topic_type_hash': type_hash(type_name)})

    def add_raw_topic(self, topic: str, schema_name: str, schema_data: bytes,
                      metadata: dict[str, str]) -> int:
        """Register a channel with a given schema text and channel metadata (recovery)."""
        if topic in self._channels:
            return self._channels[topic]
        if schema_name not in self._schemas:
            self._schemas[schema_name] = self._writer.register_schema(
                name=schema_name, encoding=SchemaEncoding.ROS2, data=schema_data)
        channel = self._writer.register_channel(topic=topic, message_encoding=MessageEncoding.CDR,
                                                schema_id=self._schemas[schema_name],
                                                metadata=dict(metadata))
        self._channels[topic] = channel
        self._sequence[topic] = 0
        self._topics[topic] = {'topic_metadata': {
            'name': topic, 'type': schema_name, 'serialization_format': 'cdr',
            'offered_qos_profiles': metadata.get('offered_qos_profiles', ''),
            'type_description_hash': metadata.get('topic_type_hash', '')},
            'message_count': 0}
        return channel

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append serialized CDR ``data`` on a registered topic."""
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        self._writer.add_message(channel_id=self._channels[topic], log_time=log_time_ns,
                                 data=data, publish_time=publish,
                                 sequence=self._sequence[topic])
        self._sequence[topic] += 1
        self._topics[topic]['message_count'] += 1
        if self._first_ns is None or log_time_ns < self._first_ns:
            self._first_ns = log_time_ns
        if self._last_ns is None or log_time_ns > self._last_ns:
            self._last_ns = log_time_ns

    def write_message(self, topic: str, msg: Any, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
        """Serialize a ROS message and append it."""
        self.write(topic, serialize_message(msg), log_time_ns, publish_time_ns)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record ``name`` of string pairs (read by formation analyze and bag info)."""
        self._writer.add_metadata(name=name, data=data)

    def add_attachment(self, name: str, data: bytes, media_type: str, time_ns: int = 0) -> None:
        """Attach a file (bytes of ``media_type``) to the log, e.g. the scenario."""
        self._writer.add_attachment(create_time=time_ns, log_time=time_ns, name=name,
                                    media_type=media_type, data=data)

    def rosbag2_metadata(self) -> str:
        """rosbag2's ``serialized_metadata`` (metadata.yaml, version 8) of what was written."""
        start = self._first_ns if self._first_ns is not None else 0
        duration = (self._last_ns - start) if self._last_ns is not None else 0
        info = {
            'version': 8,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self.message_count,
            'topics_with_message_count': list(self._topics.values()),
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.file_name],
            'files': [{'path': self.file_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self.message_count}],
            'custom_data': None,
            'ros_distro': self._ros_distro,
        }
        return yaml.safe_dump(info, sort_keys=False)

    def close(self) -> None:
        """Write the rosbag2 record, the summary and the footer; idempotent."""
        if self.closed:
            return
        self.closed = True
        meta = self.rosbag2_metadata()
        self._writer.add_metadata(name='rosbag2', data={'serialized_metadata': meta})
        self._writer.finish()
        self._file.close()
        self._meta = meta
        if self._sidecar:
            self.write_bag_metadata()

    def write_bag_metadata(self) -> None:
        """rosbag2's metadata.yaml beside the log (after :meth:`close`)."""
        (self.path.parent / 'metadata.yaml').write_text(
            yaml.safe_dump({'rosbag2_bagfile_information': yaml.safe_load(self._meta)}, sort_keys=False),
            encoding='utf-8')

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class BackgroundWriter:
    """A RunLogWriter fed through a queue and written from a thread of its own.

    The recorder's executor thread only queues what it receives: chunk compression and disk
    writes (zstd and file writes release the GIL) never keep it from draining its readers.
    Every operation goes through the one queue, so the file sees them in order. A write
    that fails (the disk) is kept and raised by the next call or by :meth:`close`, so
    nothing fails silently.
    """

    _STOP = object()

    def __init__(self, writer: RunLogWriter) -> None:
        import queue
        import threading
        self.writer = writer
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self.error: OSError | None = None
        self._thread = threading.Thread(target=self._drain, name='mcap-writer', daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while True:
            item = self._queue.get()
            if item is self._STOP:
                return
            if self.error is None:
                method, args = item
                try:
                    method(*args)
                except OSError as exc:
                    self.error = exc

    def _put(self, method, *args) -> None:
        if self.error is not None:
            raise self.error
        self._queue.put((method, args))

    def add_topic(self, topic: str, type_name: str, qos_profiles: Sequence[QoSProfile] = ()) -> None:
        """Queue :meth:`RunLogWriter.add_topic`."""
        self._put(self.writer.add_topic, topic, type_name, tuple(qos_profiles))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Queue :meth:`RunLogWriter.add_metadata`."""
        self._put(self.writer.add_metadata, name, dict(data))

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Queue :meth:`RunLogWriter.write` of one message received at ``log_time_ns`` [ns]."""
        self._put(self.writer.write, topic, data, log_time_ns)

    def close(self) -> None:
        """Write everything queued, then finalize the file."""
        self._queue.put(self._STOP)
        self._thread.join()
        if self.error is not None:
            raise self.error
        self.writer.close()
