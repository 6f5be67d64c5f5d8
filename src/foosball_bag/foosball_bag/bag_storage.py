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
  statistics, chunk and metadata indexes, summary offsets).

Reading checks (BagError on any mismatch): `read_index` (every open) the footer, the summary's
CRC, and each chunk's record against its index entry (a bag written with CRCs must have a CRC
on every chunk); `chunk_messages` a chunk's CRC before any of its messages is used;
`verify_data` (`bag info --check`, metrics) the whole data section: every chunk's CRC and
record framing, and the DataEnd CRC. `scan` walks a file that a writer left unfinished,
verifying each chunk, and tells what is readable and what is not (foosball bag recover).
"""

from __future__ import annotations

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


class McapStorage:
    """rosbags' storage-writer protocol over the mcap library's writer, with CRCs and chunks
    closed by time (see the module docstring)."""

    def __init__(self, path: Path, compression=None, *, file_name: str | None = None,
                 custom_data: dict[str, str] | None = None,
                 chunk_period_ns: int = CHUNK_PERIOD_NS, fsync: bool = True) -> None:
        import mcap
        from mcap.writer import CompressionType, IndexType, Writer

        del compression  # chunks are not compressed (rosbag2's default for MCAP)
        self.path = path / (file_name or f'{path.name}.mcap')
        self.chunk_period_ns = chunk_period_ns
        self.fsync = fsync
        self._file = self.path.open('xb')
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES,
                              compression=CompressionType.NONE, index_types=IndexType.ALL,
                              enable_crcs=True, enable_data_crcs=True)
        self._writer.start(profile='ros2',
                           library=f'foosball_bringup (mcap-python {mcap.__version__})')
        self._writer.add_metadata(CUSTOM_DATA_RECORD, dict(custom_data or {}))
        self._schemas: dict[str, int] = {}
        self._channels: dict[int, int] = {}
        self._sequence: dict[int, int] = defaultdict(int)
        self._chunk_start: int | None = None  # log time of the open chunk's first message
        self.flush()

    def add_msgtype(self, connection) -> None:
        from rosbags.interfaces import MessageDefinitionFormat

        encoding = ('ros2idl' if connection.msgdef.format == MessageDefinitionFormat.IDL
                    else 'ros2msg')
        self._schemas[connection.msgtype] = self._writer.register_schema(
            connection.msgtype, encoding, connection.msgdef.data.encode())

    def add_connection(self, connection, offered_qos_profiles: str) -> None:
        metadata = {'offered_qos_profiles': offered_qos_profiles}
        if connection.digest:
            metadata['topic_type_hash'] = connection.digest
        self._channels[connection.id] = self._writer.register_channel(
            connection.topic, connection.ext.serialization_format,
            self._schemas[connection.msgtype], metadata)

    def write(self, connection, timestamp: int, data) -> None:
        channel = self._channels[connection.id]
        self._writer.add_message(channel, log_time=timestamp, data=bytes(data),
                                 publish_time=timestamp,
                                 sequence=self._sequence[channel] & 0xFFFFFFFF)
        self._sequence[channel] += 1
        if self._chunk_start is None:
            self._chunk_start = timestamp
        elif timestamp - self._chunk_start >= self.chunk_period_ns:
            self.flush()

    def flush_due(self, now_ns: int) -> bool:
        """Close the open chunk if it has been open CHUNK_PERIOD_NS (in log time) by now."""
        if self._chunk_start is not None and now_ns - self._chunk_start >= self.chunk_period_ns:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk (it is written whole: records, CRC, message index) and hand
        everything to the disk."""
        self._writer.flush()
        if self.fsync:
            os.fsync(self._file.fileno())
        self._chunk_start = None

    def close(self, version: int, metadata: str) -> None:
        del version
        self._writer.add_metadata(ROSBAG2_RECORD, {'serialized_metadata': metadata})
        self._writer.finish()
        self._file.flush()
        if self.fsync:
            os.fsync(self._file.fileno())
        self._file.close()

    def abort(self) -> None:
        self._file.close()


def bag_writer(path: Path, *, file_name: str | None = None,
               chunk_period_ns: int = CHUNK_PERIOD_NS, fsync: bool = True):
    """A rosbags rosbag2 Writer (metadata.yaml, connections, QoS as rosbags writes them) whose
    MCAP storage is McapStorage. Call set_custom_data before open(), as with rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

    class BagWriter(Writer):
        def open(self) -> None:
            try:
                self.path.mkdir(mode=0o755, parents=True)
            except FileExistsError:
                raise WriterError(f'{self.path} exists already, not overwriting.') from None
            self.storage = McapStorage(self.path, file_name=file_name,
                                       custom_data=self.custom_data,
                                       chunk_period_ns=chunk_period_ns, fsync=fsync)

        def flush_due(self, now_ns: int) -> bool:
            return self.storage.flush_due(now_ns) if self.storage else False

    return BagWriter(path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)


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
