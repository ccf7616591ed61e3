"""``ros2 run formation_log recorder``: records topics to one rosbag2-layout MCAP file.

Parameters (see :data:`formation_ros.params.RECORDER`): ``output``, ``topics`` (an
allow-list of names, or ``[all]``), ``compression``, ``chunk_size``, ``metadata_file``
(JSON object stored as the ``formation`` metadata record), ``discovery_period``.

Topics are found by polling the graph; each is subscribed raw (the CDR bytes go to
the file undecoded) with a QoS that every publisher can serve: reliable and transient
local only when all publishers offer it, so a late subscription still gets the
publishers' history. ``log_time`` is the receive time on the node's clock: wall time,
as rosbag2 records by default (simulation time under ``use_sim_time``); the messages'
header stamps carry simulation time. The file is finalized on every exit path but SIGKILL;
see ``formation recover`` for that one. It stops recording on its own, finalizing the
file, when the disk would no longer hold the rest of a chunk and the summary
(:func:`disk_reserve`), or when a write fails: exit code 4, and `formation fly` stops the
flight.
"""

from __future__ import annotations

import json
import shutil
import time
from functools import partial
from pathlib import Path

from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future

from formation_log.definitions import full_definition, message_class
from formation_log.writer import BackgroundWriter, RunLogWriter
from formation_ros import params as P
from formation_ros import qos
from formation_ros.exit_codes import DISK_FULL, OK, SAMPLES_LOST
from formation_ros.spin import run


def adapted_qos(offered: list[QoSProfile]) -> QoSProfile:
    """The strongest subscription QoS every offering publisher is compatible with, keeping
    every sample it receives (formation_ros.qos.adapted)."""
    return qos.adapted([q.reliability == ReliabilityPolicy.RELIABLE for q in offered],
                       [q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered])


class RecorderNode(Node):
    """The recorder; see the module docstring."""

    def __init__(self) -> None:
        super().__init__('recorder')
        p = P.declare(self, P.RECORDER)
        if p['compression'] not in ('zstd', 'lz4', 'none'):
            raise ValueError(f'parameter compression: must be zstd, lz4 or none '
                             f'(got {p["compression"]!r})')
        self.output = Path(p['output'])
        self.record_all = 'all' in p['topics']
        self.allow = {t for t in p['topics'] if t and t != 'all'}
        self.compression = p['compression']
        self.chunk_size = p['chunk_size']
        self.metadata_file = p['metadata_file']
        self.writer: BackgroundWriter | None = None
        self.lost: dict[str, int] = {}
        """topic -> samples DDS reports lost for our subscription (never received)"""
        self.sim_time = bool(self.get_parameter('use_sim_time').value)
        self.received = 0
        self.recorded: dict[str, object] = {}
        self.unknown_types: set[str] = set()
        self.reserve = disk_reserve(self.chunk_size)
        self.done = Future()
        """completed (with an exit code) when the recorder must stop on its own: disk full"""
        self.discovery = self.create_timer(p['discovery_period'], self.discover,
                                           clock=Clock(clock_type=ClockType.STEADY_TIME))

    def open(self) -> None:
        """Open the output (file I/O is kept out of the constructor)."""
        self.output.parent.mkdir(parents=True, exist_ok=True)
        log = RunLogWriter(self.output, self.compression, self.chunk_size)
        if self.metadata_file:
            data = json.loads(Path(self.metadata_file).read_text(encoding='utf-8'))
            log.add_metadata('formation', {str(k): str(v) for k, v in data.items()})
        self.writer = BackgroundWriter(log)
        self.get_logger().info(f'recording to {self.output}')
        self.discover()

    def wanted(self, topic: str) -> bool:
        """Whether ``topic`` is recorded (listed, or every topic is)."""
        return topic in self.allow or self.record_all

    def discover(self) -> None:
        """Discovery timer: stop on a nearly full disk, else subscribe to every new wanted topic."""
        if self.writer is None:
            return
        free = shutil.disk_usage(self.output.parent).free
        if free < self.reserve:
            self.stop(f'only {free / 2 ** 20:.2f} MiB left on the disk of {self.output} (keeps '
                      f'{self.reserve / 2 ** 20:.2f} MiB to finalize the file)')
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self.recorded or not self.wanted(topic) or not types:
                continue
            offered = [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
            if not offered:
                continue  # only subscribers so far: wait for a publisher's QoS
            type_name = types[0]
            try:
                cls = message_class(type_name)
                full_definition(type_name)  # a type without definition is refused here
                self.writer.add_topic(topic, type_name, offered)
            except (ImportError, AttributeError, LookupError) as exc:
                if type_name not in self.unknown_types:
                    self.unknown_types.add(type_name)
                    self.get_logger().warning(f'not recording {topic}: type {type_name} is not '
                                              f'installed here ({exc})')
                continue
            self.recorded[topic] = qos.subscription(
                self, cls, topic, partial(self.on_message, topic), adapted_qos(offered), raw=True,
                event_callbacks=SubscriptionEventCallbacks(message_lost=partial(self.on_lost, topic)))
            self.get_logger().info(f'recording {topic} [{type_name}]')

    def on_lost(self, topic: str, status) -> None:
        """DDS says samples of ``topic`` will never reach us (their publisher dropped them)."""
        self.lost[topic] = int(status.total_count)
        self.get_logger().error(f'{topic}: {status.total_count_change} samples lost '
                                f'({status.total_count} in all)')

    def on_message(self, topic: str, data: bytes) -> None:
        """A serialized message of ``topic``: queued for the file with its receive time."""
        self.received += 1
        if self.writer is None:
            return
        try:
            self.writer.write(topic, data, self.receive_time())
        except OSError as exc:
            self.stop(f'writing {self.output} failed: {exc.strerror or exc}')

    def stop(self, why: str) -> None:
        """Stop recording: finalize what was recorded (if the disk allows) and end the
        process with DISK_FULL, which makes `formation fly` stop the flight."""
        self.get_logger().error(f'recording stopped: {why}')
        self._finalize()
        if not self.done.done():
            self.done.set_result(DISK_FULL)

    def _finalize(self) -> None:
        writer, self.writer = self.writer, None
        if writer is None:
            return
        if self.lost:
            writer.add_metadata('formation_recording', {
                'lost_samples': json.dumps(self.lost), 'lost_total': str(sum(self.lost.values()))})
        try:
            writer.close()
            self.get_logger().info(f'closed {self.output}: {writer.writer.message_count} messages')
        except OSError as exc:
            self.get_logger().error(f'{self.output} could not be finalized ({exc.strerror or exc}): '
                                    '`formation recover` gets back its complete chunks')

    def receive_time(self) -> int:
        """[ns] log time of a message received now: wall time (rclpy's clock costs ~10 % of
        the recorder's time per message), simulation time under use_sim_time."""
        return self.get_clock().now().nanoseconds if self.sim_time else time.time_ns()

    def activity(self) -> int:
        """Messages handled so far (the run loop drains until this stops changing)."""
        return self.received

    def close(self) -> int:
        """Finalize the file (called once, at the end of the process); SAMPLES_LOST if any
        sample never reached the recorder (every loss is named in the log and the file)."""
        self._finalize()
        for topic, count in sorted(self.lost.items()):
            self.get_logger().error(f'lost {count} samples of {topic}')
        return SAMPLES_LOST if self.lost else OK


def disk_reserve(chunk_size: int) -> int:
    """Free bytes the recorder keeps to finalize its file: a few chunks and the summary."""
    return 4 * chunk_size + (1 << 20)


def make_recorder() -> RecorderNode:
    """A RecorderNode with its log file open."""
    node = RecorderNode()
    node.open()
    return node


def main(args: list[str] | None = None) -> int:
    """Console script ``recorder``: record until stopped; non-zero when a message was lost."""
    return run(make_recorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
