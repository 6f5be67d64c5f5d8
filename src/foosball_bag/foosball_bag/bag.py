"""Recorded bags: rosbag2 directories with MCAP storage, read and checked (no rclpy).

  foosball bag info DIR              topics, types, message counts, duration, chunks and CRCs
  foosball bag info DIR --check      also verify every CRC, decode every message, and check
                                     that each game has every step on every topic
  foosball bag info DIR --json
  foosball bag recover DIR           rebuild a bag whose recorder died (also: bag reindex)

A bag is what `ros2 bag record -s mcap` writes and `ros2 bag play` and Foxglove read: a
directory with metadata.yaml and one .mcap file (or, split by size or duration, NAME_0.mcap,
NAME_1.mcap ..., read as one bag) whose schemas embed the message definitions (the project's
own foosball_interfaces types included). A damaged bag (no metadata.yaml, a
truncated .mcap, a chunk or index that does not match its CRC) gives a BagError that names
the problem; a bag whose writer died is made readable again by `foosball bag recover`.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

from foosball_bag.bag_steps import STEP_TOPICS, GameSteps, StepCollector, check_games
from foosball_bag.bag_storage import (  # BAG_VERSION, MCAP_MAGIC: also known from here
    BAG_VERSION,  # noqa: F401
    MCAP_MAGIC,  # noqa: F401
    BagError,
    McapIndex,
    format_size,
    format_stamp,
)
from foosball_core import topics

# The topics of the design brief by name, with type and the QoS their publishers offer
# (foosball_core.topics, docs/nodes.md). The recorder subscribes to these at once, before any
# publisher is discovered, so that a lockstep game is recorded from its first step.
BRIEF_TOPICS = topics.BRIEF_TOPICS
# What the recorder records by default: the brief's topics and /diagnostics (sim_node's lockstep
# timeouts, the nodes' loop rates and overruns: what the per-step check needs to excuse a step),
# and every other topic of the table but /table/view, a decimated copy of /table/state for
# viewers (recording it would make sim_node publish it all game).
RECORDED_TOPICS = MappingProxyType({name: topic for name, topic in topics.TOPICS.items()
                                    if topic is not topics.TABLE_VIEW})
# Never recorded unless asked for by name.
HIDDEN_TOPICS = ('/rosout', '/parameter_events')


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

RECOVER_HINT = '`foosball bag recover {}` rebuilds a readable bag from what was written'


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
    chunks: int | None = None  # chunks in the .mcap index (None: no index)
    crcs: bool = False  # written with CRCs (chunks, data section, summary)
    unlisted: list[str] = field(default_factory=list)  # .mcap files not in metadata.yaml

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
            'chunks': self.chunks, 'crcs': self.crcs, 'unlisted': self.unlisted,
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
                f'recorder was killed before it closed the bag); '
                + RECOVER_HINT.format(path)) if mcaps else ': not a rosbag2 bag directory'
        raise BagError(f'{path}: no metadata.yaml{hint}')
    return path


class Bag:
    """An open bag: `with Bag(dir) as bag: bag.info, bag.messages()`.

    Opening checks each .mcap's footer, its summary's CRC and its chunk records against the
    index; messages() checks each chunk's CRC before any of its messages is yielded; verify()
    and check() read everything."""

    def __init__(self, path: str | Path) -> None:
        self.path = bag_directory(path)
        self._reader = None
        self._indexes: dict[str, McapIndex] = {}
        self._collector: StepCollector | None = None
        self.verified_chunks: int | None = None  # after verify(): chunks whose CRC matched
        self.unlisted: list[str] = []  # .mcap files in the directory that metadata.yaml omits

    def __enter__(self) -> Bag:
        self.open()
        return self

    def __exit__(self, *_exc) -> None:
        self.close()

    def open(self) -> None:
        from rosbags.rosbag2 import Reader, ReaderError

        from foosball_bag.bag_storage import read_index

        metadata = self._metadata()
        info = metadata.get('rosbag2_bagfile_information') or {}
        listed = info.get('relative_file_paths') or []
        self.unlisted = sorted(p.name for p in self.path.glob('*.mcap') if p.name not in listed)
        for name in listed:
            file = self.path / name
            if not file.is_file():
                raise BagError(f'{self.path}: the bag file {name} listed in metadata.yaml is '
                               'missing')
            if file.suffix == '.mcap':
                try:
                    self._indexes[name] = read_index(file)
                except BagError as error:
                    if 'truncated' in str(error) or 'MCAP magic' in str(error):
                        raise
                    raise BagError(f'{error}; ' + RECOVER_HINT.format(self.path)) from None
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
        indexes = list(self._indexes.values())
        chunked = [i for i in indexes if i.chunks is not None]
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
            chunks=sum(len(i.chunks) for i in chunked) if chunked else None,
            crcs=bool(indexes) and all(i.crcs for i in indexes),
            unlisted=list(self.unlisted),
        )

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple]:
        """(connection, timestamp ns, message) in time order, deserialized with the bag's own
        type definitions; BagError naming the topic for a message that does not decode."""
        store = bag_typestore(self.connections)
        for connection, bag_ns, data in self.messages(topics):
            try:
                msg = store.deserialize_cdr(bytes(data), connection.msgtype)
            except Exception as error:
                raise BagError(f'{self.path}: a message on {connection.topic} is '
                               f'corrupted: {error}') from None
            yield connection, bag_ns, msg

    def messages(self, topics: Iterable[str] | None = None,
                 start_ns: int | None = None) -> Iterator[tuple]:
        """(connection, timestamp ns, serialized bytes) in time order, from `start_ns` on if
        given; BagError when the storage turns out damaged while reading (a chunk whose CRC
        does not match is refused before any of its messages is yielded)."""
        from rosbags.rosbag2 import ReaderError

        wanted = None if topics is None else set(topics)
        connections = [c for c in self._reader.connections
                       if wanted is None or c.topic in wanted]
        indexes = list(self._indexes.values())
        listed = self._metadata_info.get('relative_file_paths') or []
        if start_ns is None and indexes and len(indexes) == len(listed) and \
                all(index.chunks is not None for index in indexes):
            yield from self._indexed_messages(indexes, connections)
            return
        try:
            yield from self._reader.messages(connections=connections, start=start_ns)
        except ReaderError as error:
            raise BagError(f'{self.path}: damaged: {error}') from None
        except Exception as error:  # struct errors, bad offsets, decompression, ...
            raise BagError(f'{self.path}: damaged storage: {type(error).__name__}: '
                           f'{error}') from None

    def _indexed_messages(self, indexes: list[McapIndex], connections) -> Iterator[tuple]:
        """The messages of the chunks of every file (a split bag is one bag), each chunk's CRC
        checked when it is read; in log time order (file order, then order in the file, among
        equal times), as rosbags yields them."""
        import heapq
        from contextlib import ExitStack

        from foosball_bag.bag_storage import chunk_messages

        by_key = {(c.topic, c.msgtype): c for c in connections}

        def source(number, stream, index, channels, entry):
            yield (entry.start_ns, number, -1, None, None)  # read the chunk when due
            try:
                messages = chunk_messages(stream, index, entry)
            except BagError as error:
                raise BagError(f'{self.path}: {error}') from None
            picked = sorted(((m.log_time, number, i, channels[m.channel_id], m.data)
                             for i, m in enumerate(messages) if m.channel_id in channels),
                            key=lambda item: (item[0], item[2]))
            yield from picked

        with ExitStack() as files:
            sources = []
            for index in indexes:
                channels = {cid: by_key[key] for cid, key in index.channels.items()
                            if key in by_key}
                if not channels:
                    continue
                stream = files.enter_context(index.path.open('rb'))
                for entry in index.chunks:
                    if not entry.channels or entry.channels & channels.keys():
                        sources.append(source(len(sources), stream, index, channels, entry))
            for log_time, _, order, connection, data in heapq.merge(*sources):
                if order >= 0:
                    yield connection, log_time, data

    def verify(self) -> int:
        """Read every .mcap whole: every chunk's CRC and records, and the data section's CRC
        (DataEnd). Returns the number of chunks checked."""
        from foosball_bag.bag_storage import verify_data

        self.verified_chunks = sum(verify_data(index).chunks
                                   for index in self._indexes.values())
        return self.verified_chunks

    def check(self) -> dict[str, int]:
        """verify(), then read and decode every message; counts per topic, checked against the
        metadata. What the per-step check needs is kept for steps()."""
        self.verify()
        store = bag_typestore(self.connections)
        counts: dict[str, int] = {}
        collector = StepCollector()
        for connection, bag_ns, data in self.messages():
            try:
                msg = store.deserialize_cdr(bytes(data), connection.msgtype)
            except Exception as error:
                raise BagError(f'{self.path}: a message on {connection.topic} is corrupted '
                               f'(it does not decode as {connection.msgtype}: {error})') from None
            if connection.topic in STEP_TOPICS:
                collector.add(connection.topic, bag_ns, msg)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
        for topic in self.info.topics:
            if counts.get(topic.name, 0) != topic.count:
                raise BagError(f'{self.path}: metadata lists {topic.count} messages on '
                               f'{topic.name}, the storage holds {counts.get(topic.name, 0)}')
        self._collector = collector
        return counts

    def steps(self, lockstep: bool | None = None) -> list[GameSteps]:
        """The per-step check of every game in the bag (bag_steps); [] without /game/state.
        `lockstep` None: as the bag's custom_data `mode` says."""
        collector = self._collector
        if collector is None:
            collector = StepCollector()
            for connection, bag_ns, msg in self.decoded(STEP_TOPICS):
                collector.add(connection.topic, bag_ns, msg)
            self._collector = collector
        return check_games(collector, self.info.custom_data, lockstep)


def format_info(info: BagInfo) -> str:
    if info.chunks is None:
        storage = 'no index'
    else:
        plural = '' if info.chunks == 1 else 's'
        storage = f'{info.chunks} chunk{plural}, ' + (
            'CRCs on chunks, data and summary' if info.crcs
            else 'no CRCs (corruption is not detectable)')
    lines = [
        f'Files:             {", ".join(f"{n} ({format_size(b)})" for n, b in info.files)}',
        f'Storage id:        {info.storage} (rosbag2 version {info.version})',
        f'Storage:           {storage}',
        f'Duration:          {info.duration:.3f} s',
        f'Start:             {format_stamp(info.start_ns)}',
        f'End:               {format_stamp(info.end_ns)}',
        f'Messages:          {info.message_count}',
    ]
    if info.unlisted:
        lines.append(f'Not in the bag:    {", ".join(info.unlisted)} (not in metadata.yaml: the '
                     'recording did not end cleanly; '
                     + RECOVER_HINT.format(info.path) + ')')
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


# --- CLI ---------------------------------------------------------------------------------------


def add_lockstep_arguments(parser: argparse.ArgumentParser, when: str = '') -> None:
    """--lockstep / --no-lockstep: whether every team's answer to every step is required
    (`args.lockstep` None: as the bag's custom_data says). `when` prefixes the help."""
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument('--lockstep', dest='lockstep', action='store_true', default=None,
                      help=f"{when}require every team's answer to every step (default: when "
                           "the bag's custom_data says mode=lockstep)")
    mode.add_argument('--no-lockstep', dest='lockstep', action='store_false',
                      help=f'{when}do not check the answers')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    verbs = parser.add_subparsers(dest='verb', metavar='VERB', required=True)
    info = verbs.add_parser('info', help='topics, types, counts and duration of a bag')
    info.add_argument('bag', metavar='DIR', help='bag directory')
    info.add_argument('--check', action='store_true',
                      help='verify every CRC, decode every message, and check that every '
                           'game has every step on every topic (exit 1 if not)')
    add_lockstep_arguments(info, 'with --check: ')
    info.add_argument('--json', action='store_true', help='print JSON')
    recover = verbs.add_parser(
        'recover', aliases=['reindex'],
        help='rebuild the .mcap and metadata.yaml of a bag whose recorder died',
        description='Rebuild a readable bag (an .mcap with summary and CRCs, and '
                    'metadata.yaml) from what a writer that died left: every chunk whose CRC '
                    'matches is kept, a torn or corrupted one is dropped and reported. The '
                    'original file is kept as <name>.mcap.damaged.')
    recover.add_argument('bag', metavar='DIR', help='bag directory (or its .mcap file)')
    recover.add_argument('--json', action='store_true', help='print the report as JSON')


def run(args: argparse.Namespace) -> int:
    if args.verb in ('recover', 'reindex'):
        from foosball_bag.bag_recover import run_recover

        return run_recover(args)
    steps: list[GameSteps] = []
    try:
        with Bag(args.bag) as bag:
            info = bag.info
            if args.check:
                bag.check()
                chunks = bag.verified_chunks
                steps = bag.steps(args.lockstep)
    except BagError as error:
        print(f'foosball bag: {error}', file=sys.stderr)
        return 1
    incomplete = [game for game in steps if not game.ok]
    if args.json:
        data = info.as_dict()
        if args.check:
            data['check'] = {'chunks_verified': chunks, 'decoded': info.message_count,
                             'games': [game.as_dict() for game in steps]}
        print(json.dumps(data, indent=2))
    else:
        print(format_info(info))
        if args.check:
            crcs = (f'CRCs of {chunks} chunks, the data section and the summary match'
                    if info.crcs else 'no CRCs to check')
            print(f'Check:             all {info.message_count} messages decode; {crcs}')
            if not steps:
                print('Steps:             no /game/state: no per-step check')
            for game in steps:
                print(f'Steps:             {game.summary()}')
    for game in incomplete:
        print(f'foosball bag: {info.path}: {game.summary()}', file=sys.stderr)
    return 1 if incomplete else 0
