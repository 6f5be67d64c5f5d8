"""The MCAP file of a bag: written crash-safe with CRCs, checked on read, scanned for recovery.

No rclpy. The file is what `ros2 bag record -s mcap` writes, so rosbags, the mcap library,
Foxglove and `ros2 bag` read it:

- profile `ros2`; one Schema per type (`ros2msg`, the full definition) and one Channel per
  topic (`cdr`, metadata `offered_qos_profiles` as YAML and `topic_type_hash` RIHS01);
- messages in uncompressed chunks, each closed once it holds CHUNK_PERIOD_NS of messages (by
  their log time: the recorder's arrival time) or CHUNK_BYTES, and then written to the file
  whole, with its message index, flushed and fsync'ed. The recorder also closes a chunk that
  has been open that long while no message comes. A killed writer loses the open chunk only;
- CRCs: every chunk's (of its records), the data section's (DataEnd) and the summary's
  (Footer);
- a Metadata record `foosball.custom_data` at the start (the bag's custom_data, so that a bag
  rebuilt from a dead writer's file keeps it) and `rosbag2` (`serialized_metadata`, what
  metadata.yaml holds) at the end, as rosbag2 writes it; then the summary (schemas, channels,
  statistics, chunk and metadata indexes, summary offsets);
- split as rosbag2 splits (SplitLimits: max_bag_size, max_bag_duration) into NAME_0.mcap,
  NAME_1.mcap ..., each complete with every schema and channel, all in metadata.yaml;
- a full disk: a chunk is written only once the free space holds it, and a hidden reserve
  file keeps the room for the summary and metadata.yaml, so the file can still be finished
  (DiskFullError after closing, naming the file system).

Reading checks (BagError on any mismatch): `read_index` (every open) the footer, the summary's
CRC, and each chunk's record against its index entry (a bag written with CRCs must have a CRC
on every chunk); `chunk_messages` a chunk's CRC before any of its messages is used;
`verify_data` (`bag info --check`, metrics) the whole data section: every chunk's CRC and
record framing, and the DataEnd CRC. `scan` walks a file that a writer left unfinished,
verifying each chunk, and tells what is readable and what is not (foosball bag recover).
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import struct
import zlib
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

MCAP_MAGIC = b'\x89MCAP0\r\n'
BAG_VERSION = 9  # rosbag2 metadata version of ROS 2 Jazzy
CHUNK_PERIOD_NS = 500_000_000  # a chunk is closed once it spans this much message time
CHUNK_BYTES = 1 << 20  # ... or holds this many bytes
CUSTOM_DATA_RECORD = 'foosball.custom_data'
ROSBAG2_RECORD = 'rosbag2'

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_METADATA = 0x06, 0x07, 0x08, 0x0C
OP_DATA_END = 0x0F
RECORD_NAMES = {0x01: 'header', 0x02: 'footer', 0x03: 'schema', 0x04: 'channel',
                0x05: 'message', 0x06: 'chunk', 0x07: 'message index', 0x08: 'chunk index',
                0x09: 'attachment', 0x0A: 'attachment index', 0x0B: 'statistics',
                0x0C: 'metadata', 0x0D: 'metadata index', 0x0E: 'summary offset',
                0x0F: 'data end'}
FOOTER_SIZE = 1 + 8 + 20  # opcode, length, summary start, summary offset start, summary CRC
DATA_END_SIZE = 1 + 8 + 4


class BagError(Exception):
    """A bag that cannot be read; the message names the bag and the problem."""


def format_size(count: float) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if count < 1024 or unit == 'GiB':
            return f'{count:.1f} {unit}' if unit != 'B' else f'{count} B'
        count /= 1024
    return ''


def format_stamp(ns: int) -> str:
    import datetime

    moment = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.UTC)
    return f'{moment:%Y-%m-%d %H:%M:%S.%f} UTC ({ns / 1e9:.6f})'


# --- writing --------------------------------------------------------------------------------

MESSAGE_RECORD_BYTES = 9 + 2 + 4 + 8 + 8  # a message record's framing (opcode ... publish time)
INDEX_ENTRY_BYTES = 16  # a message index entry (log time, offset) per message
CHUNK_FRAMING_BYTES = 9 + 8 + 8 + 8 + 4 + 4 + 8 + 64  # chunk record header, message indexes
FREE_MARGIN_BYTES = 64 * 1024  # kept free beyond what the next chunk and the reserve need
RESERVE_NAME = '.foosball.reserve'  # in the bag directory while it is written; see SpaceReserve


class DiskFullError(BagError):
    """The bag's file system has no room for the next chunk (or a write failed for want of
    space). `torn` names a file that could not be finished (None: every file was closed)."""

    def __init__(self, directory: Path, torn: str | None = None) -> None:
        self.directory = directory
        self.torn = torn
        self.mount = mount_point(directory)
        super().__init__(f'the file system at {self.mount} is full')


def mount_point(path: Path) -> Path:
    """The mount point of the file system that holds `path` (or its nearest existing
    parent)."""
    path = Path(os.path.abspath(path))
    while not path.exists():
        path = path.parent
    while not os.path.ismount(path):
        path = path.parent
    return path


def free_bytes(path: Path) -> int:
    """Bytes an unprivileged writer may still put on the file system of `path` (or of its
    nearest existing parent)."""
    path = Path(os.path.abspath(path))
    while not path.exists():
        path = path.parent
    stats = os.statvfs(path)
    return stats.f_bavail * stats.f_frsize


def is_disk_full(error: OSError) -> bool:
    return error.errno in (errno.ENOSPC, errno.EDQUOT)


class SpaceReserve:
    """A hidden file in the bag directory holding the bytes that the open .mcap's summary and
    metadata.yaml will need: released just before a file is finished, so a full disk still
    lets the recorder close what it wrote. It grows with the summary (one index entry per
    chunk)."""

    def __init__(self, directory: Path) -> None:
        self.path = directory / RESERVE_NAME
        self.size = 0

    def ensure(self, size: int) -> bool:
        """Grow the reserve to `size` bytes; False if the disk has no room for it."""
        if size <= self.size:
            return True
        try:
            with self.path.open('ab') as stream:
                stream.write(b'\0' * (size - self.size))
                stream.flush()
                os.fsync(stream.fileno())
        except OSError as error:
            if not is_disk_full(error):
                raise
            with contextlib.suppress(OSError):
                self.size = self.path.stat().st_size
            return False
        self.size = size
        return True

    def release(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        self.size = 0


@dataclass
class FileRecord:
    """What one .mcap file of a bag holds (metadata.yaml's `files` entry)."""

    name: str
    counts: dict[int, int] = field(default_factory=dict)  # connection id: messages
    start_ns: int = 0
    end_ns: int = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


class McapStorage:
    """rosbags' storage-writer protocol over the mcap library's writer, with CRCs and chunks
    closed by time (see the module docstring).

    The open chunk's messages are held here until the chunk is written, after a look at the
    free space: a chunk the disk cannot take is not started (DiskFullError), so the mcap writer
    only ever holds what the file holds and the file can still be finished. `discard` counts
    the messages without writing anything (recover, for files that are whole)."""

    def __init__(self, path: Path, compression=None, *, file_name: str | None = None,
                 custom_data: dict[str, str] | None = None,
                 chunk_period_ns: int = CHUNK_PERIOD_NS, fsync: bool = True,
                 reserve: SpaceReserve | None = None, discard: bool = False) -> None:
        import mcap
        from mcap.writer import CompressionType, IndexType, Writer

        del compression  # chunks are not compressed (rosbag2's default for MCAP)
        self.path = path / (file_name or f'{path.name}.mcap')
        self.record = FileRecord(self.path.name)
        self.chunk_period_ns = chunk_period_ns
        self.fsync = fsync and not discard
        self.reserve = None if discard else reserve
        self.torn = False
        self._file = open(os.devnull, 'wb') if discard else self.path.open('xb')  # noqa: SIM115
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES,
                              compression=CompressionType.NONE, index_types=IndexType.ALL,
                              enable_crcs=True, enable_data_crcs=True)
        self.definitions: list[tuple[object, str | None]] = []  # (connection, QoS or None)
        self._schemas: dict[str, int] = {}
        self._channels: dict[int, int] = {}
        self._sequence: dict[int, int] = defaultdict(int)
        self._pending: list[tuple[object, int, bytes]] = []  # the open chunk's messages
        self._pending_bytes = 0
        self._definition_bytes = 0  # schemas and channels, repeated in the summary
        self._chunk_start: int | None = None  # log time of the open chunk's first message
        self.chunks = 0
        self._guard(lambda: (
            self._writer.start(profile='ros2',
                               library=f'foosball_bag (mcap-python {mcap.__version__})'),
            self._writer.add_metadata(CUSTOM_DATA_RECORD, dict(custom_data or {})),
            self._sync()))

    def _guard(self, action) -> None:
        """Run a write; a write refused for want of space leaves this file torn."""
        try:
            action()
        except OSError as error:
            if not is_disk_full(error):
                raise
            self.torn = True
            raise DiskFullError(self.path.parent, self.path.name) from None

    @property
    def size(self) -> int:
        """Bytes of the file, the open chunk included (what max_bag_size is checked against)."""
        return self._file.tell() + self._pending_bytes

    @property
    def pending(self) -> int:
        return len(self._pending)

    def add_msgtype(self, connection) -> None:
        from rosbags.interfaces import MessageDefinitionFormat

        encoding = ('ros2idl' if connection.msgdef.format == MessageDefinitionFormat.IDL
                    else 'ros2msg')
        data = connection.msgdef.data.encode()
        self._schemas[connection.msgtype] = self._writer.register_schema(
            connection.msgtype, encoding, data)
        self._definition_bytes += 2 * (len(data) + len(connection.msgtype) + 64)
        self.definitions.append((connection, None))

    def add_connection(self, connection, offered_qos_profiles: str) -> None:
        metadata = {'offered_qos_profiles': offered_qos_profiles}
        if connection.digest:
            metadata['topic_type_hash'] = connection.digest
        self._channels[connection.id] = self._writer.register_channel(
            connection.topic, connection.ext.serialization_format,
            self._schemas[connection.msgtype], metadata)
        self._definition_bytes += 2 * (len(connection.topic) + len(offered_qos_profiles)
                                       + len(connection.digest or '') + 128)
        self.definitions.append((connection, offered_qos_profiles))

    def write(self, connection, timestamp: int, data) -> None:
        data = bytes(data)
        self._pending.append((connection, timestamp, data))
        self._pending_bytes += len(data) + MESSAGE_RECORD_BYTES + INDEX_ENTRY_BYTES
        if self._chunk_start is None:
            self._chunk_start = timestamp
        if (timestamp - self._chunk_start >= self.chunk_period_ns
                or self._pending_bytes >= CHUNK_BYTES):
            self.flush()

    def flush_due(self, now_ns: int) -> bool:
        """Close the open chunk if it has been open CHUNK_PERIOD_NS (in log time) by now."""
        if self._chunk_start is not None and now_ns - self._chunk_start >= self.chunk_period_ns:
            self.flush()
            return True
        return False

    def summary_bytes(self, chunks: int, files: int = 1) -> int:
        """A generous bound on the summary and the closing metadata (this file's rosbag2
        record, and metadata.yaml beside it) once the file holds `chunks` chunks."""
        channels = max(1, len(self._channels))
        metadata = 2048 + 1024 * channels + 256 * files
        return (self._definition_bytes + chunks * (96 + 16 * channels) + 4096
                + 16 * channels + 3 * metadata)

    def flush(self) -> None:
        """Write the open chunk (whole: records, CRC, message index) and hand everything to the
        disk. DiskFullError, with nothing written, if the disk lacks the room for it and for
        the grown reserve."""
        if self._pending:
            if self.reserve is not None:
                needed = self._pending_bytes + CHUNK_FRAMING_BYTES + FREE_MARGIN_BYTES
                if (not self.reserve.ensure(self.summary_bytes(self.chunks + 1))
                        or free_bytes(self.path.parent) < needed):
                    raise DiskFullError(self.path.parent)
            self._guard(self._write_pending)
        self._chunk_start = None

    def _write_pending(self) -> None:
        record = self.record
        empty = not record.counts
        for connection, timestamp, data in self._pending:
            channel = self._channels[connection.id]
            self._writer.add_message(channel, log_time=timestamp, data=data,
                                     publish_time=timestamp,
                                     sequence=self._sequence[channel] & 0xFFFFFFFF)
            self._sequence[channel] += 1
            if empty:
                record.start_ns = record.end_ns = timestamp
                empty = False
            record.start_ns = min(record.start_ns, timestamp)
            record.end_ns = max(record.end_ns, timestamp)
            record.counts[connection.id] = record.counts.get(connection.id, 0) + 1
        self._sync()
        self.chunks += 1
        self._pending.clear()
        self._pending_bytes = 0

    def _sync(self) -> None:
        self._writer.flush()
        if self.fsync:
            os.fsync(self._file.fileno())

    def drop_pending(self) -> int:
        """Forget the open chunk (the disk has no room for it); how many messages it held."""
        count = len(self._pending)
        self._pending.clear()
        self._pending_bytes = 0
        self._chunk_start = None
        return count

    def close(self, version: int, metadata: str) -> None:
        del version
        self._guard(lambda: self._finish(metadata))

    def _finish(self, metadata: str) -> None:
        self._writer.add_metadata(ROSBAG2_RECORD, {'serialized_metadata': metadata})
        self._writer.finish()
        self._file.flush()
        if self.fsync:
            os.fsync(self._file.fileno())
        self._file.close()

    def abort(self) -> None:
        with contextlib.suppress(OSError):
            self._file.close()


@dataclass(frozen=True)
class SplitLimits:
    """When a bag starts its next file, as rosbag2's max_bagfile_size / max_bagfile_duration:
    before a message that finds the open file at `max_bag_size` bytes or more, or more than
    `max_bag_duration` seconds after its first message; 0: no limit."""

    max_bag_size: int = 0
    max_bag_duration: float = 0.0

    def __post_init__(self) -> None:
        if self.max_bag_size < 0 or self.max_bag_duration < 0:
            raise ValueError('max_bag_size and max_bag_duration must be >= 0 (0: no split)')

    @property
    def splitting(self) -> bool:
        return bool(self.max_bag_size or self.max_bag_duration)


def split_file_name(bag_name: str, index: int) -> str:
    """rosbag2's name of a bag's index-th file: NAME_0.mcap, NAME_1.mcap, ..."""
    return f'{bag_name}_{index}.mcap'


def bag_writer(path: Path, *, file_name: str | None = None,
               file_names: list[str] | None = None, limits: SplitLimits = SplitLimits(),
               chunk_period_ns: int = CHUNK_PERIOD_NS, fsync: bool = True):
    """A rosbags rosbag2 Writer (metadata.yaml, connections, QoS as rosbags writes them) whose
    MCAP storage is McapStorage, split into files as `limits` say. Call set_custom_data before
    open(), as with rosbags.

    Files: `file_names` (recover), else NAME_0.mcap, NAME_1.mcap ... when splitting, else
    `file_name` or NAME.mcap. metadata.yaml is written when the bag is closed and also after
    each split (listing the files closed so far), so that a recorder that dies later leaves
    a readable bag of its closed files."""
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
    from rosbags.rosbag2.metadata import dump_qos_v9

    class BagWriter(Writer):
        def __init__(self) -> None:
            super().__init__(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
            self.limits = limits
            self.files: list[FileRecord] = []  # the files closed (complete)
            self.lost = 0  # messages received that the disk had no room for
            self.discard_next = False  # recover: count the next file's messages, write none
            self.reserve = SpaceReserve(self.path)
            self.closed = False

        def _file_name(self, index: int) -> str:
            if file_names is not None:
                return file_names[index]
            if limits.splitting:
                return split_file_name(self.path.name, index)
            return file_name or f'{self.path.name}.mcap'

        def _new_storage(self, definitions=()) -> McapStorage:
            storage = McapStorage(self.path, file_name=self._file_name(len(self.files)),
                                  custom_data=self.custom_data, chunk_period_ns=chunk_period_ns,
                                  fsync=fsync, reserve=self.reserve,
                                  discard=self.discard_next)
            for connection, qos in definitions:  # rosbag2: every file has every topic
                if qos is None:
                    storage.add_msgtype(connection)
                else:
                    storage.add_connection(connection, qos)
            if not self.discard_next and not self.reserve.ensure(storage.summary_bytes(1)):
                self.storage = storage
                raise DiskFullError(self.path, None)
            return storage

        def open(self) -> None:
            try:
                self.path.mkdir(mode=0o755, parents=True)
            except FileExistsError:
                raise WriterError(f'{self.path} exists already, not overwriting.') from None
            self.storage = self._new_storage()

        def flush_due(self, now_ns: int) -> bool:
            return self.storage.flush_due(now_ns) if self.storage else False

        @property
        def message_count(self) -> int:
            """Messages in the bag's files (written, or in the open file's written chunks)."""
            open_file = [self.storage.record] if self.storage else []
            return sum(f.message_count for f in self.files + open_file)

        def write(self, connection, timestamp: int, data) -> None:
            if not self.storage:
                raise WriterError('Bag was not opened.')
            storage = self.storage
            if storage.record.message_count + storage.pending and (
                    (limits.max_bag_size and storage.size >= limits.max_bag_size)
                    or (limits.max_bag_duration and timestamp - self._file_start(storage)
                        > limits.max_bag_duration * 1e9)):
                try:
                    self.next_file()
                except DiskFullError:
                    self.lost += 1  # this message
                    raise
            self.storage.write(connection, timestamp, data)

        @staticmethod
        def _file_start(storage: McapStorage) -> int:
            if storage.record.message_count:
                return storage.record.start_ns
            return storage._pending[0][1] if storage.pending else 0

        def next_file(self, discard: bool = False) -> None:
            """Close the open file (complete) and go on in the next one."""
            definitions = list(self.storage.definitions)
            self._close_storage()
            self._write_metadata()
            self.discard_next = discard
            self.storage = self._new_storage(definitions)

        def _close_storage(self) -> None:
            """Write the open chunk if the disk takes it, then finish the file with the reserve
            released. DiskFullError after finishing if messages had to be dropped; with `torn`
            set if the file could not be finished."""
            storage, full = self.storage, None
            try:
                storage.flush()
            except DiskFullError as error:
                full = error
                self.lost += storage.drop_pending()
            if storage.torn:
                self.storage = None
                raise full or DiskFullError(self.path, storage.path.name)
            self.reserve.release()
            self.files.append(storage.record)
            try:
                storage.close(self.version, self._metadata_text(inner=True))
            except DiskFullError:
                self.files.pop()
                self.storage = None
                raise
            self.storage = None
            if full is not None:
                raise full

        def close(self) -> None:
            """Finish the open file and write metadata.yaml (also after a full disk, for the
            files that are complete), then raise the DiskFullError if there was one."""
            if self.closed:
                return
            self.closed = True
            try:
                if self.storage is not None:
                    self._close_storage()
            finally:
                self.reserve.release()
                self._write_metadata()

        def abort(self) -> None:
            storage, self.storage = self.storage, None
            if storage is not None:
                storage.abort()
            self.reserve.release()

        def _metadata(self) -> dict:
            counts: dict[int, int] = defaultdict(int)
            for record in self.files:
                for connection_id, count in record.counts.items():
                    counts[connection_id] += count
            written = [f for f in self.files if f.message_count]
            start = min((f.start_ns for f in written), default=0)
            end = max((f.end_ns for f in written), default=0)
            return {
                'version': self.version,
                'storage_identifier': 'mcap',
                'relative_file_paths': [f.name for f in self.files],
                'duration': {'nanoseconds': max(0, end - start)},
                'starting_time': {'nanoseconds_since_epoch': start},
                'message_count': sum(counts.values()),
                'topics_with_message_count': [
                    {'topic_metadata': {
                        'name': c.topic, 'type': c.msgtype,
                        'serialization_format': c.ext.serialization_format,
                        'offered_qos_profiles': dump_qos_v9(c.ext.offered_qos_profiles),
                        'type_description_hash': c.digest},
                     'message_count': counts[c.id]}
                    for c in self.connections],
                'compression_format': '',
                'compression_mode': '',
                'files': [
                    {'path': f.name,
                     'starting_time': {'nanoseconds_since_epoch': f.start_ns},
                     'duration': {'nanoseconds': max(0, f.end_ns - f.start_ns)},
                     'message_count': f.message_count}
                    for f in self.files],
                'custom_data': self.custom_data or None,
                'ros_distro': 'rosbags',
            }

        def _metadata_text(self, inner: bool = False) -> str:
            import yaml

            metadata = self._metadata()
            text = yaml.safe_dump(metadata if inner else {'rosbag2_bagfile_information': metadata},
                                  default_flow_style=False, sort_keys=False)
            return text.strip() if inner else text

        def _write_metadata(self) -> None:
            """metadata.yaml of the files closed so far, replaced atomically."""
            temporary = self.metapath.with_suffix('.yaml.tmp')
            try:
                temporary.write_text(self._metadata_text(), 'utf8')
                if fsync:
                    with temporary.open('rb') as stream:
                        os.fsync(stream.fileno())
                temporary.replace(self.metapath)
            except OSError as error:
                with contextlib.suppress(OSError):
                    temporary.unlink()
                if not is_disk_full(error):
                    raise
                raise DiskFullError(self.path, 'metadata.yaml') from None

    return BagWriter()


# --- records ----------------------------------------------------------------------------------


def _stream(data: bytes):
    from mcap.data_stream import ReadDataStream

    return ReadDataStream(io.BytesIO(data))


def record_name(opcode: int) -> str:
    return RECORD_NAMES.get(opcode, f'record of opcode {opcode:#04x}')


def _records(data: bytes, where: str) -> Iterator[tuple[int, bytes]]:
    """(opcode, body) of each record in `data` (a chunk's records); BagError if one does not
    fit."""
    offset = 0
    while offset < len(data):
        if offset + 9 > len(data):
            raise BagError(f'{where}: a record is cut short at byte {offset}')
        opcode, length = struct.unpack_from('<BQ', data, offset)
        if offset + 9 + length > len(data):
            raise BagError(f'{where}: a {record_name(opcode)} record at byte {offset} '
                           f'overruns its chunk')
        yield opcode, data[offset + 9:offset + 9 + length]
        offset += 9 + length


@dataclass
class ChunkRecords:
    """What one verified chunk holds."""

    schemas: list = field(default_factory=list)  # mcap.records.Schema
    channels: list = field(default_factory=list)  # mcap.records.Channel
    messages: list = field(default_factory=list)  # mcap.records.Message


def parse_chunk(body: bytes, where: str, require_crc: bool = False) -> ChunkRecords:
    """Decompress a chunk record's body, check its CRC, split it into records; BagError naming
    `where` if it is corrupted."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import CRCValidationError, get_chunk_data_stream

    try:
        chunk = Chunk.read(_stream(body))
    except (McapError, struct.error, UnicodeDecodeError):
        raise BagError(f'{where} is corrupted: its header cannot be read') from None
    if chunk.uncompressed_crc == 0 and require_crc:
        raise BagError(f'{where} is corrupted: it has no CRC, although the bag was written '
                       'with CRCs')
    try:
        stream, size = get_chunk_data_stream(chunk, validate_crc=True)
        data = stream.read(size)
    except CRCValidationError as error:
        raise BagError(f'{where} is corrupted: its CRC does not match its data (CRC '
                       f'{error.actual:#010x}, written {error.expected:#010x})') from None
    except Exception as error:  # unknown compression, a broken compressed stream
        raise BagError(f'{where} is corrupted: {type(error).__name__}: {error}') from None
    if len(data) != chunk.uncompressed_size:
        raise BagError(f'{where} is corrupted: {len(data)} bytes, written '
                       f'{chunk.uncompressed_size}')
    records = ChunkRecords()
    try:
        for opcode, record in _records(data, where):
            if opcode == OP_MESSAGE:
                records.messages.append(Message.read(_stream(record), len(record)))
            elif opcode == OP_SCHEMA:
                records.schemas.append(Schema.read(_stream(record)))
            elif opcode == OP_CHANNEL:
                records.channels.append(Channel.read(_stream(record)))
    except (McapError, struct.error, UnicodeDecodeError):
        raise BagError(f'{where} is corrupted: a record in it cannot be read') from None
    return records


# --- the index (summary) -----------------------------------------------------------------------


@dataclass
class ChunkEntry:
    offset: int
    length: int
    start_ns: int
    end_ns: int
    channels: frozenset[int]  # channel ids with messages in the chunk (from the message index)


@dataclass
class McapIndex:
    """What the summary of an MCAP file says; `chunks` None for a file without summary."""

    path: Path
    size: int
    crcs: bool  # written with CRCs: the summary has one
    chunks: list[ChunkEntry] | None
    data_end: int  # offset of the DataEnd record
    data_crc: int  # the DataEnd's CRC of everything before it (0: none)
    channels: dict[int, tuple[str, str]] = field(default_factory=dict)  # id: (topic, type)

    def chunk_where(self, entry: ChunkEntry) -> str:
        number = self.chunks.index(entry) + 1 if self.chunks else 0
        return (f'{self.path.name}: chunk {number} of {len(self.chunks or ())} (offset '
                f'{entry.offset})')


def _read_at(stream, offset: int, size: int) -> bytes:
    stream.seek(offset)
    return stream.read(size)


def read_index(path: Path) -> McapIndex:
    """Check the file's magic, footer, summary CRC and chunk records against the index."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, ChunkIndex, Schema

    size = path.stat().st_size
    with path.open('rb') as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f'{path}: not an MCAP file (it does not start with the MCAP magic '
                           'bytes)')
        hint = ('; `foosball bag recover` rebuilds a readable bag from what was written')
        if size < 2 * len(MCAP_MAGIC) + FOOTER_SIZE + DATA_END_SIZE:
            raise BagError(f'{path}: truncated ({size} bytes: no MCAP footer){hint}')
        if _read_at(stream, size - len(MCAP_MAGIC), len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f'{path}: truncated: the file ends without the MCAP footer '
                           f'({size} bytes; it was cut short while being written or copied)'
                           f'{hint}')
        footer_at = size - len(MCAP_MAGIC) - FOOTER_SIZE
        footer = _read_at(stream, footer_at, FOOTER_SIZE)
        opcode, length, summary_start, _, summary_crc = struct.unpack('<BQQQI', footer)
        if opcode != OP_FOOTER or length != 20:
            raise BagError(f'{path}: damaged: the MCAP footer is invalid')
        if summary_start and not len(MCAP_MAGIC) + DATA_END_SIZE <= summary_start <= footer_at:
            raise BagError(f'{path}: damaged: the footer points outside the file')
        data_end = (summary_start or footer_at) - DATA_END_SIZE
        opcode, length, data_crc = struct.unpack('<BQI', _read_at(stream, data_end,
                                                                   DATA_END_SIZE))
        if opcode != OP_DATA_END or length != 4:
            raise BagError(f'{path}: damaged: no DataEnd record before the summary')
        index = McapIndex(path, size, bool(summary_crc), None, data_end, data_crc)
        if not summary_start:
            return index
        summary = _read_at(stream, summary_start, footer_at - summary_start)
        if summary_crc and zlib.crc32(summary + footer[:-4]) != summary_crc:
            raise BagError(f'{path}: damaged: the summary (the index at the end of the file) '
                           'does not match its CRC')
        chunks = []
        schemas: dict[int, str] = {}
        channels = []
        try:
            for opcode, body in _records(summary, f'{path}: summary'):
                if opcode == OP_CHUNK_INDEX:
                    chunks.append(ChunkIndex.read(_stream(body)))
                elif opcode == OP_SCHEMA:
                    schema = Schema.read(_stream(body))
                    schemas[schema.id] = schema.name
                elif opcode == OP_CHANNEL:
                    channels.append(Channel.read(_stream(body)))
        except (McapError, struct.error, UnicodeDecodeError):
            raise BagError(f'{path}: damaged: a chunk index cannot be read') from None
        entries = []
        for number, chunk in enumerate(chunks, 1):
            where = f'{path.name}: chunk {number} of {len(chunks)} (offset ' \
                    f'{chunk.chunk_start_offset})'
            _check_chunk_header(stream, chunk, where, bool(summary_crc), data_end)
            entries.append(ChunkEntry(chunk.chunk_start_offset, chunk.chunk_length,
                                      chunk.message_start_time, chunk.message_end_time,
                                      frozenset(chunk.message_index_offsets)))
        index.chunks = entries
        index.channels = {c.id: (c.topic, schemas.get(c.schema_id, '')) for c in channels}
        return index


def _check_chunk_header(stream, chunk, where: str, crcs: bool, data_end: int) -> None:
    """The chunk record at the index's offset is the one the index describes."""
    if chunk.chunk_start_offset + chunk.chunk_length > data_end:
        raise BagError(f'{where}: damaged: the index points outside the data')
    head = _read_at(stream, chunk.chunk_start_offset, 9 + 28 + 4)
    opcode, length, start, end, size, crc, name_length = struct.unpack('<BQQQQII', head)
    name = stream.read(name_length).decode(errors='replace')
    (compressed,) = struct.unpack('<Q', stream.read(8) or b'\0' * 8)
    if (opcode, length, start, end, size, name, compressed) != (
            OP_CHUNK, chunk.chunk_length - 9, chunk.message_start_time,
            chunk.message_end_time, chunk.uncompressed_size, chunk.compression,
            chunk.compressed_size):
        raise BagError(f'{where} is corrupted: its record does not match the index')
    if crcs and not crc:
        raise BagError(f'{where} is corrupted: it has no CRC, although the bag was written '
                       'with CRCs')


def chunk_messages(stream, index: McapIndex, entry: ChunkEntry) -> list:
    """The messages of one chunk (mcap.records.Message, in file order), its CRC checked."""
    body = _read_at(stream, entry.offset + 9, entry.length - 9)
    return parse_chunk(body, index.chunk_where(entry), require_crc=index.crcs).messages


@dataclass
class DataCheck:
    chunks: int
    data_crc: bool  # the DataEnd CRC was there and matched


def verify_data(index: McapIndex) -> DataCheck:
    """Read the whole data section: every chunk's CRC and records, then the DataEnd CRC."""
    chunks = 0
    with index.path.open('rb') as stream:
        crc = zlib.crc32(stream.read(len(MCAP_MAGIC)))
        offset = len(MCAP_MAGIC)
        while offset < index.data_end:
            head = stream.read(9)
            if len(head) < 9:
                raise BagError(f'{index.path}: damaged: the data section is cut short')
            opcode, length = struct.unpack('<BQ', head)
            if offset + 9 + length > index.data_end:
                raise BagError(f'{index.path}: damaged: a {record_name(opcode)} record at '
                               f'offset {offset} overruns the data section')
            body = stream.read(length)
            crc = zlib.crc32(body, zlib.crc32(head, crc))
            if opcode == OP_CHUNK:
                chunks += 1
                parse_chunk(body, f'{index.path.name}: the chunk at offset {offset}',
                            require_crc=index.crcs)
            offset += 9 + length
    if index.data_crc and crc != index.data_crc:
        raise BagError(f'{index.path}: damaged: the data section does not match its CRC '
                       '(DataEnd): bytes outside the chunks are corrupted')
    if index.chunks is not None and chunks != len(index.chunks):
        raise BagError(f'{index.path}: damaged: {chunks} chunks in the data section, '
                       f'{len(index.chunks)} in the index')
    return DataCheck(chunks, bool(index.data_crc))


# --- scanning a file that a writer left unfinished ---------------------------------------------


@dataclass
class Scan:
    """What a tolerant walk through an MCAP file found."""

    path: Path
    size: int
    profile: str = ''
    schemas: dict = field(default_factory=dict)  # id -> mcap Schema
    channels: dict = field(default_factory=dict)  # id -> mcap Channel
    metadata: dict = field(default_factory=dict)  # name -> {key: value}
    chunks: list[int] = field(default_factory=list)  # offsets of the verified chunks
    loose: list[int] = field(default_factory=list)  # offsets of messages outside chunks
    messages: int = 0
    unverified: int = 0  # chunks kept without a CRC to check
    dropped: list[str] = field(default_factory=list)  # what could not be kept, in words
    dropped_messages: int = 0  # messages known lost (chunks whose CRC failed)
    data_end: bool = False  # the DataEnd record was reached: the data section is whole
    data_crc_ok: bool | None = None  # its CRC (None: none written)
    summary_ok: bool = False  # footer and summary there, summary CRC good (or none)

    @property
    def intact(self) -> bool:
        return (self.data_end and self.summary_ok and not self.dropped
                and self.data_crc_ok is not False)


def scan(path: Path) -> Scan:
    """Walk the file record by record, keeping what verifies: chunks whose CRC matches,
    schemas, channels and metadata records. It stops at the first record that is cut short or
    unreadable (a torn end)."""
    from mcap.records import Message, Metadata

    size = path.stat().st_size
    result = Scan(path, size)
    with path.open('rb') as stream:
        magic = stream.read(len(MCAP_MAGIC))
        if magic != MCAP_MAGIC:
            what = 'it is empty' if size == 0 else 'it does not start with the MCAP magic'
            raise BagError(f'{path}: nothing to recover: {what} ({size} bytes)')
        crc = zlib.crc32(magic)
        offset = len(MCAP_MAGIC)
        while offset < size:
            head = stream.read(9)
            if len(head) < 9:
                result.dropped.append(f'the last {size - offset} bytes at offset {offset}: a '
                                      'record cut short')
                break
            opcode, length = struct.unpack('<BQ', head)
            if opcode not in RECORD_NAMES:
                result.dropped.append(f'{size - offset} bytes from offset {offset} to the end: '
                                      f'not MCAP records (opcode {opcode:#04x})')
                break
            if offset + 9 + length > size:
                detail = _torn_chunk(stream.read()) if opcode == OP_CHUNK else ''
                result.dropped.append(
                    f'the last {record_name(opcode)} at offset {offset}, torn: '
                    f'{size - offset} of its {9 + length} bytes were written{detail}')
                break
            body = stream.read(length)
            if opcode == OP_DATA_END:
                (written,) = struct.unpack('<I', body[:4].ljust(4, b'\0'))
                result.data_end = True
                result.data_crc_ok = None if not written else written == crc
                if result.data_crc_ok is False:
                    result.dropped.append('nothing, but the data section does not match its '
                                          'CRC (DataEnd): bytes outside the chunks are '
                                          'corrupted')
                _check_summary(stream, result, offset + 9 + length)
                break
            crc = zlib.crc32(body, zlib.crc32(head, crc))
            where = f'the chunk at offset {offset}'
            try:
                if opcode == OP_HEADER:
                    result.profile = _stream(body).read_prefixed_string()
                elif opcode in (OP_SCHEMA, OP_CHANNEL):
                    _keep_definition(result, opcode, body)
                elif opcode == OP_MESSAGE:
                    Message.read(_stream(body), length)
                    result.loose.append(offset)
                    result.messages += 1
                elif opcode == OP_METADATA:
                    record = Metadata.read(_stream(body))
                    result.metadata[record.name] = dict(record.metadata)
                elif opcode == OP_CHUNK:
                    _scan_chunk(result, body, offset, where)
                elif opcode == OP_FOOTER:
                    break
            except BagError:
                raise
            except Exception:  # a record that does not parse: garbage from here on
                result.dropped.append(f'a {record_name(opcode)} record at offset {offset} '
                                      f'that cannot be read, and the {size - offset - 9 - length}'
                                      ' bytes after it')
                break
            offset += 9 + length
    return result


def _scan_chunk(result: Scan, body: bytes, offset: int, where: str) -> None:
    try:
        records = parse_chunk(body, where)
    except BagError as error:
        count = _count_messages(body)
        result.dropped_messages += count
        result.dropped.append(f'{where} ({count or "its"} messages): '
                              + str(error).split(' is corrupted: ', 1)[-1])
        return
    for schema in records.schemas:
        result.schemas.setdefault(schema.id, schema)
    for channel in records.channels:
        result.channels.setdefault(channel.id, channel)
    result.chunks.append(offset)
    result.messages += len(records.messages)
    if struct.unpack_from('<I', body, 24)[0] == 0:
        result.unverified += 1


def _torn_chunk(partial: bytes) -> str:
    """What a torn chunk held, as far as its first bytes tell: its time span (and, if it is
    uncompressed, the message records that were written whole; unverifiable, so dropped)."""
    if len(partial) < 16:
        return ''
    start, end = struct.unpack_from('<QQ', partial, 0)
    text = (f'; it held messages of {max(0, end - start) * 1e-9:.3f} s (log time '
            f'{start * 1e-9:.6f} to {end * 1e-9:.6f}')
    count = _count_messages(partial)
    return text + (f', at least {count} of them' if count else '') + ')'


def _count_messages(body: bytes) -> int:
    """Messages in a chunk that failed its check, counted from its records as far as they go
    (uncompressed chunks; 0 when nothing can be told)."""
    count = 0
    try:
        (name_length,) = struct.unpack_from('<I', body, 28)
        start = 32 + name_length + 8
        if body[32:32 + name_length]:
            return 0
        offset = start
        while offset + 9 <= len(body):
            opcode, length = struct.unpack_from('<BQ', body, offset)
            offset += 9 + length
            count += opcode == OP_MESSAGE and offset <= len(body)
    except struct.error:
        pass
    return count


def _check_summary(stream, result: Scan, summary_start: int) -> None:
    """After DataEnd: is the summary there, with a good CRC? Its schemas and channels are
    taken where the data section lost theirs."""

    footer_at = result.size - len(MCAP_MAGIC) - FOOTER_SIZE
    if footer_at < summary_start:
        return
    summary = _read_at(stream, summary_start, footer_at - summary_start)
    footer = stream.read(FOOTER_SIZE)
    if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC or len(footer) != FOOTER_SIZE:
        return
    opcode, _, _, _, summary_crc = struct.unpack('<BQQQI', footer)
    if opcode != OP_FOOTER or (summary_crc and zlib.crc32(summary + footer[:-4]) != summary_crc):
        return
    try:
        for opcode, body in _records(summary, 'summary'):
            if opcode in (OP_SCHEMA, OP_CHANNEL):
                _keep_definition(result, opcode, body)
    except Exception:
        return
    result.summary_ok = True


def scanned_messages(scan_result: Scan) -> Iterator:
    """The messages of the verified chunks and loose messages, in file order (mcap Message)."""
    from mcap.records import Message

    with scan_result.path.open('rb') as stream:
        places = sorted([(o, True) for o in scan_result.chunks]
                        + [(o, False) for o in scan_result.loose])
        for offset, is_chunk in places:
            _, length = struct.unpack('<BQ', _read_at(stream, offset, 9))
            body = stream.read(length)
            if is_chunk:
                yield from parse_chunk(body, f'the chunk at offset {offset}').messages
            else:
                yield Message.read(_stream(body), length)


def _keep_definition(result, opcode: int, body: bytes) -> None:
    """A Schema or Channel record into a scan's result; the first of an id wins."""
    from mcap.records import Channel, Schema

    if opcode == OP_SCHEMA:
        schema = Schema.read(_stream(body))
        result.schemas.setdefault(schema.id, schema)
    else:
        channel = Channel.read(_stream(body))
        result.channels.setdefault(channel.id, channel)
