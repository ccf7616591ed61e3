"""``formation recover``: get back what a killed writer left in an unfinished MCAP file.

An MCAP file cut off before ``finish()`` (the recorder was SIGKILLed, the disk filled)
has no summary or footer, and standard readers refuse it. Its complete chunks are
still there: this reads the records in order until the first incomplete one and writes
them to a new, finalized file in the same rosbag2 layout. By default the recovered file
takes the unfinished one's name (a run directory's ``run.mcap``, where ``analyze`` and
``ros2 bag info`` look) and the original is kept beside it as ``run.mcap.unfinished``;
nothing is deleted. A file that is not MCAP, holds no complete record, or is still being
written gives no output file; a complete file needs no recovery (:class:`AlreadyComplete`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO, cast

from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from formation_log.reader import MAGIC, LogError, being_written, log_path, summarize
from formation_log.run_files import UNFINISHED_SUFFIX
from formation_log.writer import RunLogWriter


class AlreadyComplete(ValueError):
    """The file was finalized: every reader reads it as it is."""

    def __init__(self, path: Path, messages: int) -> None:
        self.path, self.messages = path, messages
        super().__init__(f'{path} is complete ({messages} messages): nothing to recover')


@dataclass(frozen=True)
class Recovery:
    source: Path
    output: Path
    messages: int
    topics: int
    bytes_read: int
    """bytes of the source up to the end of the last complete record"""
    bytes_total: int
    last_log_time_ns: int | None
    stopped_because: str
    original: Path
    """where the unfinished file is now (moved aside when the recovered one took its name)"""

    @property
    def bytes_lost(self) -> int:
        """Bytes of the damaged file after the last whole chunk, not recovered."""
        return self.bytes_total - self.bytes_read


class _CountingFile:
    def __init__(self, path: Path) -> None:
        self._file = open(path, 'rb')
        self.position = 0

    def read(self, size: int = -1) -> bytes:
        data = self._file.read(size)
        self.position += len(data)
        return data

    def close(self) -> None:
        self._file.close()


PROGRESS_EVERY = 1 << 20
"""[bytes] read between two calls of recover's ``progress``"""


def recover(source: str | Path, output: str | Path | None = None,
            progress: Callable[[int, int], Any] | None = None) -> Recovery:
    """Copy every complete record of ``source`` (a file or a run directory) into ``output``
    (default: ``source``'s own name, the original kept as ``<name>.unfinished``). ValueError,
    and no output, when there is nothing to recover or ``source`` is still being written;
    :class:`AlreadyComplete` for a finalized file. ``progress(bytes read,
    bytes in all)`` is called as the file is read (every PROGRESS_EVERY bytes, and at the end)."""
    source = log_path(source)
    output, kept = _places(source, output)
    _check_recoverable(source, output, kept)
    total = source.stat().st_size
    target = output.with_name(output.name + '.recovering') if output == source else output
    writer = RunLogWriter(target, file_name=output.name, sidecar=False)
    try:
        copied = _copy_records(source, writer, total, progress)
    finally:
        writer.close()
    if copied.messages == 0:
        target.unlink(missing_ok=True)
        raise ValueError(f'{source}: no complete message in it ({copied.reason}); nothing written')
    if target != output:  # the original steps aside, then the recovered file takes its name
        source.rename(kept)
        target.rename(output)
    writer.write_bag_metadata()
    return Recovery(source, output, copied.messages, copied.topics, copied.last_good, total,
                    copied.last_time, copied.reason, kept)


def _places(source: Path, output: str | Path | None) -> tuple[Path, Path]:
    """Where the recovered file goes and where the original is kept (ValueError when the
    recovered file would overwrite a source it was not asked to replace)."""
    in_place = output is None
    if output is None:
        output = (source.with_name(source.name[:-len(UNFINISHED_SUFFIX)])
                  if source.name.endswith(UNFINISHED_SUFFIX) else source)
    output = Path(output)
    kept = source.with_name(source.name + UNFINISHED_SUFFIX) if output == source else source
    if output.resolve() == source.resolve() and not in_place:
        raise ValueError('the recovered file must not overwrite its source')
    return output, kept


def _check_recoverable(source: Path, output: Path, kept: Path) -> None:
    """``source`` is an MCAP file that was never finalized, nobody writes it, and neither
    the output nor the kept original would overwrite a file (ValueError, AlreadyComplete)."""
    with open(source, 'rb') as head:
        start = head.read(len(MAGIC))
    if start != MAGIC:
        raise ValueError(f'{source}: not an MCAP file (it starts with {start[:8]!r}, not the MCAP '
                         'magic); nothing written')
    try:
        summary = summarize(source)
    except LogError:
        pass  # unfinished or damaged: recover it
    else:
        raise AlreadyComplete(source, sum(count for _, count in summary.topics.values()))
    if kept != source and kept.exists():
        raise ValueError(f'{kept} exists already (an earlier recovery\'s original?): move it, or '
                         'give --out')
    if output != source and output.exists():
        raise ValueError(f'{output} exists already: give --out another file')
    if being_written(source):
        raise ValueError(f'{source}: still being written (its writer has it open): nothing to '
                         'recover until the run ends')


@dataclass
class _Copied:
    """What :func:`_copy_records` got out of an unfinished file."""

    messages: int = 0
    topics: int = 0
    last_good: int = 0
    """bytes up to the end of the last complete record"""
    last_time: int | None = None
    """the latest log time [ns] copied"""
    reason: str = 'end of file'
    """why the copy stopped"""


def _copy_records(source: Path, writer: RunLogWriter, total: int,
                  progress: Callable[[int, int], Any] | None) -> _Copied:
    """Every complete schema, channel, message and metadata record of ``source`` into
    ``writer``, until the end of the file or the first cut-off or damaged record."""
    stream = _CountingFile(source)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    registered: set[int] = set()
    out = _Copied()
    reported = 0
    try:
        records = StreamReader(cast(BinaryIO, stream)).records
        while True:
            try:
                record = next(records)
            except StopIteration:
                break
            except Exception as exc:  # a cut-off or damaged record: stop here
                out.reason = f'{type(exc).__name__} at byte {out.last_good}: {exc}'
                break
            # the records of a chunk come out only once the whole chunk was read
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message) and record.channel_id in channels:
                channel = channels[record.channel_id]
                if record.channel_id not in registered:
                    schema = schemas.get(channel.schema_id)
                    writer.add_raw_topic(channel.topic, schema.name if schema else '',
                                         schema.data if schema else b'', channel.metadata)
                    registered.add(record.channel_id)
                writer.write(channel.topic, record.data, record.log_time, record.publish_time)
                out.messages += 1
                out.last_time = max(record.log_time, out.last_time or record.log_time)
            elif isinstance(record, Metadata) and record.name != 'rosbag2':
                writer.add_metadata(record.name, dict(record.metadata))
            out.last_good = stream.position
            if progress is not None and out.last_good - reported >= PROGRESS_EVERY:
                reported = out.last_good
                progress(out.last_good, total)
        if progress is not None:
            progress(out.last_good, total)
    finally:
        stream.close()
    out.topics = len(registered)
    return out
