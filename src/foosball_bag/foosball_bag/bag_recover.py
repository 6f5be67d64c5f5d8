"""foosball bag recover DIR (alias: reindex): a readable bag from what a dead writer left.

A recorder killed with SIGKILL (or a power loss) leaves an .mcap without summary or footer,
perhaps a torn last chunk, and no metadata.yaml. The tools refuse such a bag. recover walks the
file record by record (bag_storage.scan): every chunk whose CRC matches is kept, with the
schemas, channels and custom data written before it; the walk stops at a record cut short
(the torn end) and drops a chunk that does not match its CRC. Then it writes a new .mcap with
the same messages, chunks, summary and CRCs, and metadata.yaml, as the recorder would have
on closing, and reports per topic what it kept and what it dropped.

A split bag (NAME_0.mcap, NAME_1.mcap ...) is recovered as one: every .mcap of the directory
in file order, the whole ones kept as they are, each unfinished one rebuilt, all listed in the
new metadata.yaml.

Files: the original is kept, renamed <name>.mcap.damaged, and the rebuilt file takes its name.
A file that is whole (only metadata.yaml is missing) is left as it is; metadata.yaml is
written for it. A bag that is already whole and has metadata.yaml is not touched.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import re
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

from foosball_bag.bag_storage import (
    CUSTOM_DATA_RECORD,
    RESERVE_NAME,
    ROSBAG2_RECORD,
    BagError,
    Scan,
    format_stamp,
)


@dataclass
class Recovery:
    """What recover did to a bag."""

    path: Path  # the bag directory
    source: str  # the .mcap file's name
    size: int
    state: str  # what the source file was, in words
    topics: dict[str, tuple[str, int]] = field(default_factory=dict)  # topic: (type, count)
    messages: int = 0
    chunks: int = 0
    start_ns: int = 0
    end_ns: int = 0
    dropped: list[str] = field(default_factory=list)
    dropped_messages: int = 0
    files: list[str] = field(default_factory=list)  # what was written or renamed, in words
    custom_data: dict[str, str] = field(default_factory=dict)
    changed: bool = True

    def as_dict(self) -> dict:
        return {'path': str(self.path), 'source': self.source, 'bytes': self.size,
                'state': self.state, 'messages': self.messages, 'chunks': self.chunks,
                'start_ns': self.start_ns, 'end_ns': self.end_ns,
                'duration': max(0, self.end_ns - self.start_ns) * 1e-9,
                'topics': {t: {'type': ty, 'count': n} for t, (ty, n) in self.topics.items()},
                'dropped': self.dropped, 'dropped_messages': self.dropped_messages,
                'files': self.files, 'custom_data': self.custom_data, 'changed': self.changed}


def _file_order(path: Path) -> tuple[str, int, str]:
    """NAME_0.mcap, NAME_1.mcap, ..., NAME_10.mcap in split order; other names by name."""
    match = re.fullmatch(r'(.*)_(\d+)\.mcap', path.name)
    return (match.group(1), int(match.group(2)), '') if match else (path.name, -1, path.name)


def find_mcaps(path: Path) -> tuple[Path, list[Path]]:
    """(bag directory, its .mcap files in order) for a directory (every .mcap in it: those
    metadata.yaml lists and any a dead recorder left unlisted) or a path to one file."""
    if not path.exists():
        raise BagError(f'{path}: no such bag (the path does not exist)')
    if path.is_file():
        return path.parent, [path]
    candidates = sorted(path.glob('*.mcap'), key=_file_order)
    if not candidates:
        damaged = sorted(path.glob('*.mcap.damaged'))
        extra = (f' ({damaged[0].name} is there: recovered already?)' if damaged else '')
        raise BagError(f'{path}: no .mcap file to recover{extra}')
    return path, candidates


def _state(result: Scan) -> str:
    if result.intact:
        return 'whole (summary, footer and CRCs good)'
    if not result.data_end:
        return 'unfinished: no summary or footer (the writer died while writing)'
    if not result.summary_ok:
        return 'its summary or footer is damaged'
    return 'damaged'


def _connections(writer, result: Scan, known: dict[tuple, object],
                 report: Recovery) -> dict[int, object]:
    """The writer's connection of each channel of one file (its topic, type, definition and
    QoS), added at its first file."""
    from rosbags.rosbag2.metadata import parse_qos
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    connections = {}
    for channel_id in sorted(result.channels):
        channel = result.channels[channel_id]
        schema = result.schemas.get(channel.schema_id)
        if schema is None:
            report.dropped.append(f'channel {channel.topic}: its schema was lost')
            continue
        msgtype, msgdef = schema.name, schema.data.decode()
        key = (channel.topic, msgtype, channel.metadata.get('offered_qos_profiles', ''))
        if key in known:
            connections[channel_id] = known[key]
            continue
        digest = channel.metadata.get('topic_type_hash', '')
        if not digest:
            try:
                if msgtype not in store.fielddefs:
                    store.register(get_types_from_msg(msgdef, msgtype))
                digest = store.hash_rihs01(msgtype)
            except Exception as error:
                raise BagError(f'the definition of {msgtype} in the file cannot be parsed: '
                               f'{error}') from None
        try:
            qos = parse_qos(channel.metadata.get('offered_qos_profiles', ''))
        except Exception:
            qos = []
        connections[channel_id] = known[key] = writer.add_connection(
            channel.topic, msgtype, msgdef=msgdef, rihs01=digest,
            serialization_format=channel.message_encoding or 'cdr', offered_qos_profiles=qos)
    return connections


def _custom_data(result: Scan) -> dict[str, str]:
    import yaml

    data = dict(result.metadata.get(CUSTOM_DATA_RECORD, {}))
    serialized = result.metadata.get(ROSBAG2_RECORD, {}).get('serialized_metadata')
    if serialized:
        with contextlib.suppress(yaml.YAMLError, AttributeError):
            data.update((yaml.safe_load(serialized) or {}).get('custom_data') or {})
    return {str(k): str(v) for k, v in data.items()}


def _unused(path: Path) -> Path:
    candidate, number = path, 1
    while candidate.exists():
        candidate = path.with_name(f'{path.name}.{number}')
        number += 1
    return candidate


def recover(path: str | Path) -> Recovery:
    """Rebuild the bag at `path` (see the module docstring); BagError if nothing can be."""
    from foosball_bag.bag_storage import bag_writer, scan, scanned_messages

    directory, mcaps = find_mcaps(Path(path))
    metadata = directory / 'metadata.yaml'
    results = [scan(mcap) for mcap in mcaps]
    several = len(mcaps) > 1

    def named(result, text: str) -> str:
        return f'{result.path.name}: {text}' if several else text

    dropped = [named(r, item) for r in results for item in r.dropped]
    states = [named(r, _state(r)) for r in results]
    report = Recovery(directory, ', '.join(m.name for m in mcaps),
                      sum(r.size for r in results), '; '.join(states), dropped=dropped,
                      dropped_messages=sum(r.dropped_messages for r in results))
    intact = all(r.intact for r in results)
    if intact and metadata.is_file() and _lists(metadata, mcaps):
        report.changed = False
        report.files.append('none changed: every .mcap is whole and metadata.yaml lists them')
    if not any(r.messages for r in results):
        raise BagError(f'{directory}: nothing to recover: no complete chunk in '
                       f'{report.source} ({report.size} bytes'
                       + (f'; {"; ".join(dropped)}' if dropped else '') + ')')
    work = directory / '.recovering'
    if work.exists():
        shutil.rmtree(work)
    writer = bag_writer(work / 'bag', file_names=[m.name for m in mcaps], fsync=True)
    for result in results:
        report.custom_data.update(_custom_data(result))
    for key, value in report.custom_data.items():
        writer.set_custom_data(key, value)
    try:
        writer.discard_next = results[0].intact  # a whole file stays as it is: count only
        writer.open()
        connections: dict[tuple, object] = {}
        unknown = 0
        for number, result in enumerate(results):
            if number:
                writer.next_file(discard=result.intact)
            channels = _connections(writer, result, connections, report)
            for message in scanned_messages(result):
                connection = channels.get(message.channel_id)
                if connection is None:
                    unknown += 1
                    continue
                writer.write(connection, message.log_time, message.data)
        if unknown:
            report.dropped.append(f'{unknown} messages of channels whose definition was lost')
            report.dropped_messages += unknown
        writer.close()
        counts: dict[int, int] = {}
        for record in writer.files:
            for connection_id, count in record.counts.items():
                counts[connection_id] = counts.get(connection_id, 0) + count
        written = [f for f in writer.files if f.message_count]
        report.chunks = sum(len(r.chunks) for r in results)
        for connection in writer.connections:
            report.topics[connection.topic] = (connection.msgtype, counts.get(connection.id, 0))
        report.messages = sum(counts.values())
        if written:
            report.start_ns = min(f.start_ns for f in written)
            report.end_ns = max(f.end_ns for f in written)
        if report.changed:
            _install(directory, work / 'bag', results, report)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    with contextlib.suppress(FileNotFoundError):
        (directory / RESERVE_NAME).unlink()  # left by a recorder that died
    return report


def _lists(metadata: Path, mcaps: list[Path]) -> bool:
    """metadata.yaml lists exactly these files."""
    import yaml

    try:
        info = yaml.safe_load(metadata.read_text())['rosbag2_bagfile_information']
        return list(info.get('relative_file_paths') or []) == [m.name for m in mcaps]
    except (OSError, yaml.YAMLError, TypeError, KeyError):
        return False


def _install(directory: Path, built: Path, results: list[Scan], report: Recovery) -> None:
    """Put the rebuilt files in place, each original kept as .damaged."""
    metadata = directory / 'metadata.yaml'
    for result in results:
        if result.intact:
            continue
        mcap = result.path
        kept = _unused(mcap.with_name(mcap.name + '.damaged'))
        os.replace(mcap, kept)
        os.replace(built / mcap.name, mcap)
        report.files.append(f'{kept.name}: the original, kept')
        report.files.append(f'{mcap.name}: rebuilt (summary, index, CRCs)')
    if metadata.is_file():
        old = _unused(directory / 'metadata.yaml.damaged')
        os.replace(metadata, old)
        report.files.append(f'{old.name}: the metadata.yaml that was there')
    os.replace(built / 'metadata.yaml', metadata)
    report.files.append('metadata.yaml: written')


def format_recovery(report: Recovery) -> str:
    lines = [f'Recovered:         {report.path}',
             f'Source:            {report.source} ({report.size} bytes): {report.state}',
             f'Kept:              {report.messages} messages in {report.chunks} chunks, '
             f'{max(0, report.end_ns - report.start_ns) * 1e-9:.3f} s']
    if report.messages:
        lines.append(f'  from             {format_stamp(report.start_ns)}')
        lines.append(f'  to               {format_stamp(report.end_ns)}')
    width = max((len(t) for t in report.topics), default=0)
    type_width = max((len(ty) for ty, _ in report.topics.values()), default=0)
    for topic, (msgtype, count) in sorted(report.topics.items()):
        lines.append(f'  {topic:<{width}}  {msgtype:<{type_width}}  {count:>8} msgs')
    if report.dropped:
        for item in report.dropped:
            lines.append(f'Dropped:           {item}')
    else:
        lines.append('Dropped:           nothing')
    for item in report.files:
        lines.append(f'Files:             {item}')
    if report.custom_data:
        lines.append('Custom data:       ' + ', '.join(f'{k}={v}' for k, v in
                                                      sorted(report.custom_data.items())))
    return '\n'.join(lines)


def run_recover(args: argparse.Namespace) -> int:
    try:
        report = recover(args.bag)
    except BagError as error:
        print(f'foosball bag recover: {error}', file=sys.stderr)
        return 1
    except OSError as error:
        print(f'foosball bag recover: {args.bag}: {error}', file=sys.stderr)
        return 1
    print(json.dumps(report.as_dict(), indent=2) if args.json else format_recovery(report))
    return 0
