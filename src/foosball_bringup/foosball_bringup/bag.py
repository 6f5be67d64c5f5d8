"""Recorded bags: rosbag2 directories with MCAP storage, read and checked (no rclpy).

  foosball bag info DIR            topics, types, message counts, duration
  foosball bag info DIR --check    also read and decode every message
  foosball bag info DIR --json

A bag is what `ros2 bag record -s mcap` writes and `ros2 bag play` and Foxglove read: a
directory with metadata.yaml and one .mcap file whose schemas embed the message definitions
(the project's own foosball_interfaces types included). A damaged bag (no metadata.yaml, a
truncated or corrupted .mcap) gives a BagError that names the problem.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from foosball_core import topics

MCAP_MAGIC = b'\x89MCAP0\r\n'
BAG_VERSION = 9  # rosbag2 metadata version of ROS 2 Jazzy

# The topics of the design brief by name, with type and the QoS their publishers offer
# (foosball_core.topics, docs/nodes.md). The recorder subscribes to these at once, before any
# publisher is discovered, so that a lockstep game is recorded from its first step.
BRIEF_TOPICS = topics.BRIEF_TOPICS
# Never recorded unless asked for by name.
HIDDEN_TOPICS = ('/rosout', '/parameter_events')


class BagError(Exception):
    """A bag that cannot be read; the message names the bag and the problem."""


# --- message types -------------------------------------------------------------------------


def _local_msg_file(msgtype: str) -> Path | None:
    """share/PKG/msg/NAME.msg of an installed package, as `ros2 bag record` looks it up."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    package, kind, name = msgtype.split('/')
    try:
        path = Path(get_package_share_directory(package)) / kind / f'{name}.msg'
    except PackageNotFoundError:
        return None
    return path if path.is_file() else None


def local_typestore(msgtypes: Iterable[str] = ()):
    """A rosbags typestore of ROS 2 Jazzy's standard types plus the installed
    foosball_interfaces types, and any of `msgtypes` found in an installed package."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        share = Path(get_package_share_directory('foosball_interfaces')) / 'msg'
    except PackageNotFoundError:
        share = Path(__file__).resolve().parents[2] / 'foosball_interfaces' / 'msg'
    types = {}
    for path in sorted(share.glob('*.msg')):
        types.update(get_types_from_msg(path.read_text(), f'foosball_interfaces/msg/{path.stem}'))
    store.register(types)
    for msgtype in msgtypes:
        ensure_type(store, msgtype)
    return store


def ensure_type(store, msgtype: str) -> None:
    """Register msgtype and what it uses from the installed packages' .msg files, or raise
    BagError naming the type that cannot be found."""
    from rosbags.typesys import get_types_from_msg
    from rosbags.typesys.base import TypesysError

    for _ in range(100):
        try:
            store.generate_msgdef(msgtype, ros_version=2)
            return
        except TypesysError as error:
            match = re.search(r"Type '([^']+)' is unknown", str(error))
            if not match:
                raise BagError(f'message type {msgtype}: {error}') from None
            missing = match.group(1)
            path = _local_msg_file(missing) if missing.count('/') == 2 else None
            if path is None:
                raise BagError(f'message type {missing} (used by {msgtype}) is not installed: '
                               'no .msg definition found') from None
            store.register(get_types_from_msg(path.read_text(), missing))
    raise BagError(f'message type {msgtype}: too many nested types')


def message_definition(store, msgtype: str) -> tuple[str, str]:
    """(definition text as ros2 bag embeds it, RIHS01 type hash)."""
    ensure_type(store, msgtype)
    msgdef, _ = store.generate_msgdef(msgtype, ros_version=2)
    return msgdef, store.hash_rihs01(msgtype)


def bag_typestore(connections):
    """A typestore built from the definitions embedded in the bag alone."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    for connection in connections:
        if connection.msgtype in store.fielddefs:
            continue
        try:
            store.register(get_types_from_msg(connection.msgdef.data, connection.msgtype))
        except Exception as error:
            raise BagError(f'the definition of {connection.msgtype} embedded in the bag '
                           f'cannot be parsed: {error}') from None
    return store


# --- reading ---------------------------------------------------------------------------------


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int
    qos: list = field(default_factory=list)  # rosbags Qos of the recorded publishers


@dataclass
class BagInfo:
    path: Path
    storage: str
    version: int
    files: list[tuple[str, int]]  # (name, bytes)
    start_ns: int
    end_ns: int
    message_count: int
    topics: list[TopicInfo]
    custom_data: dict[str, str]

    @property
    def duration(self) -> float:
        return max(0, self.end_ns - self.start_ns) * 1e-9

    def as_dict(self) -> dict:
        return {
            'path': str(self.path), 'storage': self.storage, 'version': self.version,
            'files': [{'path': n, 'bytes': b} for n, b in self.files],
            'start_ns': self.start_ns, 'end_ns': self.end_ns, 'duration': self.duration,
            'message_count': self.message_count,
            'topics': [{'name': t.name, 'type': t.msgtype, 'count': t.count}
                       for t in self.topics],
            'custom_data': self.custom_data,
        }


def bag_directory(path: str | Path) -> Path:
    """The bag directory for a path to it or to a file inside it."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag (the path does not exist)')
    if path.is_file():
        path = path.parent
    if not (path / 'metadata.yaml').is_file():
        mcaps = sorted(path.glob('*.mcap'))
        hint = (f'; {mcaps[0].name} is there: the recording did not end cleanly (the '
                'recorder was killed before it closed the bag)') if mcaps else \
            ': not a rosbag2 bag directory'
        raise BagError(f'{path}: no metadata.yaml{hint}')
    return path


def _check_mcap_file(path: Path) -> None:
    """Header and footer magic: a file cut short (a recorder killed while writing, a copy
    interrupted) has no footer."""
    size = path.stat().st_size
    with path.open('rb') as stream:
        head = stream.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise BagError(f'{path}: not an MCAP file (it does not start with the MCAP magic '
                           'bytes)')
        if size < 2 * len(MCAP_MAGIC) + 20:
            raise BagError(f'{path}: truncated ({size} bytes: no MCAP footer)')
        stream.seek(size - len(MCAP_MAGIC))
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f'{path}: truncated: the file ends without the MCAP footer '
                           f'({size} bytes; it was cut short while being written or copied)')


class Bag:
    """An open bag: `with Bag(dir) as bag: bag.info, bag.messages()`."""

    def __init__(self, path: str | Path) -> None:
        self.path = bag_directory(path)
        self._reader = None

    def __enter__(self) -> Bag:
        self.open()
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def open(self) -> None:
        from rosbags.rosbag2 import Reader, ReaderError

        metadata = self._metadata()
        info = metadata.get('rosbag2_bagfile_information') or {}
        for name in info.get('relative_file_paths') or []:
            file = self.path / name
            if not file.is_file():
                raise BagError(f'{self.path}: the bag file {name} listed in metadata.yaml is '
                               'missing')
            if file.suffix == '.mcap':
                _check_mcap_file(file)
        try:
            reader = Reader(self.path)
            reader.open()
        except ReaderError as error:
            raise BagError(f'{self.path}: cannot be read: {error}') from None
        except Exception as error:  # a damaged index or summary: bad offsets, sizes, text
            raise BagError(f'{self.path}: damaged: {type(error).__name__}: {error}') from None
        self._reader = reader
        self._metadata_info = info

    def _metadata(self) -> dict:
        import yaml

        try:
            metadata = yaml.safe_load((self.path / 'metadata.yaml').read_text())
        except (OSError, yaml.YAMLError) as error:
            raise BagError(f'{self.path}/metadata.yaml cannot be read: {error}') from None
        if not isinstance(metadata, dict) or 'rosbag2_bagfile_information' not in metadata:
            raise BagError(f'{self.path}/metadata.yaml is not rosbag2 metadata')
        return metadata

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    @property
    def connections(self):
        return self._reader.connections

    @property
    def info(self) -> BagInfo:
        reader = self._reader
        counts: dict[str, int] = {}
        types: dict[str, str] = {}
        qos: dict[str, list] = {}
        for connection in reader.connections:
            counts[connection.topic] = counts.get(connection.topic, 0) + connection.msgcount
            types[connection.topic] = connection.msgtype
            qos.setdefault(connection.topic, []).extend(
                getattr(connection.ext, 'offered_qos_profiles', []) or [])
        files = [(name, (self.path / name).stat().st_size)
                 for name in self._metadata_info.get('relative_file_paths') or []]
        return BagInfo(
            path=self.path,
            storage=str(self._metadata_info.get('storage_identifier', '')),
            version=int(self._metadata_info.get('version', 0)),
            files=files,
            start_ns=reader.start_time if reader.message_count else 0,
            end_ns=reader.end_time if reader.message_count else 0,
            message_count=reader.message_count,
            topics=[TopicInfo(t, types[t], counts[t], qos[t]) for t in sorted(types)],
            custom_data={str(k): str(v) for k, v in
                         (self._metadata_info.get('custom_data') or {}).items()},
        )

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[tuple]:
        """(connection, timestamp ns, serialized bytes) in time order; BagError when the
        storage turns out damaged while reading."""
        from rosbags.rosbag2 import ReaderError

        wanted = None if topics is None else set(topics)
        connections = [c for c in self._reader.connections
                       if wanted is None or c.topic in wanted]
        try:
            yield from self._reader.messages(connections=connections)
        except ReaderError as error:
            raise BagError(f'{self.path}: damaged: {error}') from None
        except Exception as error:  # struct errors, bad offsets, decompression, ...
            raise BagError(f'{self.path}: damaged storage: {type(error).__name__}: '
                           f'{error}') from None

    def check(self) -> dict[str, int]:
        """Read and decode every message; counts per topic, checked against the metadata."""
        store = bag_typestore(self.connections)
        counts: dict[str, int] = {}
        for connection, _, data in self.messages():
            try:
                store.deserialize_cdr(bytes(data), connection.msgtype)
            except Exception as error:
                raise BagError(f'{self.path}: a message on {connection.topic} is corrupted '
                               f'(it does not decode as {connection.msgtype}: {error})') from None
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
        for topic in self.info.topics:
            if counts.get(topic.name, 0) != topic.count:
                raise BagError(f'{self.path}: metadata lists {topic.count} messages on '
                               f'{topic.name}, the storage holds {counts.get(topic.name, 0)}')
        return counts


def format_info(info: BagInfo) -> str:
    lines = [
        f'Files:             {", ".join(f"{n} ({_size(b)})" for n, b in info.files)}',
        f'Storage id:        {info.storage} (rosbag2 version {info.version})',
        f'Duration:          {info.duration:.3f} s',
        f'Start:             {_stamp(info.start_ns)}',
        f'End:               {_stamp(info.end_ns)}',
        f'Messages:          {info.message_count}',
    ]
    if info.custom_data:
        lines.append('Custom data:       ' + ', '.join(f'{k}={v}' for k, v in
                                                      sorted(info.custom_data.items())))
    width = max((len(t.name) for t in info.topics), default=0)
    type_width = max((len(t.msgtype) for t in info.topics), default=0)
    lines.append(f'Topics ({len(info.topics)}):')
    for topic in info.topics:
        lines.append(f'  {topic.name:<{width}}  {topic.msgtype:<{type_width}}  '
                     f'{topic.count:>8} msgs')
    return '\n'.join(lines)


def _size(count: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if count < 1024 or unit == 'GiB':
            return f'{count:.1f} {unit}' if unit != 'B' else f'{count} B'
        count /= 1024
    return ''


def _stamp(ns: int) -> str:
    import datetime

    moment = datetime.datetime.fromtimestamp(ns / 1e9, tz=datetime.UTC)
    return f'{moment:%Y-%m-%d %H:%M:%S.%f} UTC ({ns / 1e9:.6f})'


# --- CLI ---------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    verbs = parser.add_subparsers(dest='verb', metavar='VERB', required=True)
    info = verbs.add_parser('info', help='topics, types, counts and duration of a bag')
    info.add_argument('bag', metavar='DIR', help='bag directory')
    info.add_argument('--check', action='store_true',
                      help='read and decode every message (finds corrupted data)')
    info.add_argument('--json', action='store_true', help='print JSON')


def run(args: argparse.Namespace) -> int:
    try:
        with Bag(args.bag) as bag:
            info = bag.info
            if args.check:
                bag.check()
    except BagError as error:
        print(f'foosball bag: {error}', file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(info.as_dict(), indent=2))
    else:
        print(format_info(info))
        if args.check:
            print(f'Check:             all {info.message_count} messages decode')
    return 0
