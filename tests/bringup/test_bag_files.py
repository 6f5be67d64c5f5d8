"""Bag files: written with CRCs in chunks of 0.5 s and read back by rosbags' reader, the mcap
library's reader and the project's; damaged bags: every tool names the problem and exits
non-zero, never with a traceback; `foosball bag recover` rebuilds what a dead writer left (the
bags are written here, no ROS processes)."""

from __future__ import annotations

import shutil
import struct

import pytest
from bringup_support import run_foosball, write_bag

from foosball_bag.bag import Bag, BagError, format_info, local_typestore
from foosball_bag.bag_storage import CHUNK_PERIOD_NS, read_index

STEP_NS = 8_333_333


@pytest.fixture
def good_bag(tmp_path):
    store = local_typestore()
    ball = store.types['foosball_interfaces/msg/BallState']
    game = store.types['foosball_interfaces/msg/GameState']
    header = store.types['std_msgs/msg/Header']
    time = store.types['builtin_interfaces/msg/Time']
    messages = []
    for i in range(400):
        stamp = time(sec=i // 120, nanosec=(i % 120) * 8_333_333)
        messages.append(('/ball', 'foosball_interfaces/msg/BallState', ball(
            header=header(stamp=stamp, frame_id='table'), x=0.001 * i, y=0.34, vx=1.0, vy=0.0,
            visible=True, position_stddev=0.0), 10**18 + i * 8_333_333))
        messages.append(('/game/state', 'foosball_interfaces/msg/GameState', game(
            header=header(stamp=stamp, frame_id='table'), step=i, elapsed=i / 120,
            home_score=0, away_score=0, phase=1, time_limit=120.0, goal_limit=10),
            10**18 + i * 8_333_333 + 1000))
    path = tmp_path / 'good'
    write_bag(path, messages, {'home_agent': 'sb'})
    return path


def damaged_copy(good_bag, tmp_path, name: str):
    path = tmp_path / name
    shutil.copytree(good_bag, path)
    return path, path / 'good.mcap'


def assert_refused(path, words: str, *commands) -> None:
    for command in commands or (('bag', 'info'), ('replay',), ('metrics',)):
        result = run_foosball(*command, str(path))
        assert result.returncode == 1, (command, result.stdout, result.stderr)
        assert words in result.stderr, (command, result.stderr)
        assert 'Traceback' not in result.stderr + result.stdout, result.stderr


def test_a_good_bag_is_described(good_bag):
    with Bag(good_bag) as bag:
        info = bag.info
        assert bag.check() == {'/ball': 400, '/game/state': 400}
    assert info.storage == 'mcap' and info.message_count == 800
    assert info.custom_data == {'home_agent': 'sb'}
    assert info.duration == pytest.approx(399 * 8_333_333e-9 + 1e-6)
    assert info.crcs and info.chunks == 7  # 3.3 s in chunks of 0.5 s
    text = format_info(info)
    assert 'foosball_interfaces/msg/BallState' in text and '400 msgs' in text
    assert '7 chunks, CRCs on chunks, data and summary' in text
    result = run_foosball('bag', 'info', str(good_bag), '--check')
    assert result.returncode == 0, result.stderr
    assert '/game/state' in result.stdout and 'all 800 messages decode' in result.stdout
    assert 'CRCs of 7 chunks, the data section and the summary match' in result.stdout
    assert 'Steps:             game 1 (steps 0-399): every step on /game/state, /ball' \
        in result.stdout


def written(good_bag) -> list[tuple[str, int, bytes]]:
    with Bag(good_bag) as bag:
        return [(c.topic, t, bytes(d)) for c, t, d in bag.messages()]


def test_the_bag_is_chunked_by_time_with_crcs_and_read_by_rosbags_and_mcap(good_bag):
    from mcap.reader import make_reader
    from mcap.records import Chunk, DataEnd, Footer
    from mcap.stream_reader import StreamReader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader

    mcap = good_bag / 'good.mcap'
    records = list(StreamReader(str(mcap), emit_chunks=True, validate_crcs=True).records)
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) == 7 and all(c.uncompressed_crc for c in chunks)
    for chunk in chunks[:-1]:  # closed once they span 0.5 s: one message interval more
        span = chunk.message_end_time - chunk.message_start_time
        assert CHUNK_PERIOD_NS <= span < CHUNK_PERIOD_NS + STEP_NS
    (data_end,) = [r for r in records if isinstance(r, DataEnd)]
    (footer,) = [r for r in records if isinstance(r, Footer)]
    assert data_end.data_section_crc and footer.summary_crc

    ours = written(good_bag)
    with Reader(good_bag) as reader:  # rosbags
        theirs = [(c.topic, t, bytes(d)) for c, t, d in reader.messages()]
    assert theirs == ours and len(ours) == 800
    with mcap.open('rb') as stream:  # the mcap library, decoding with its ROS 2 decoder
        reader = make_reader(stream, decoder_factories=[DecoderFactory()], validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {'ros2msg'}
        assert {c.topic: c.metadata['topic_type_hash'][:7] for c in summary.channels.values()} \
            == {'/ball': 'RIHS01_', '/game/state': 'RIHS01_'}
        assert all('offered_qos_profiles' in c.metadata for c in summary.channels.values())
        decoded = [(ch.topic, m.log_time, d) for _, ch, m, d in reader.iter_decoded_messages()]
        metadata = {r.name: r.metadata for r in reader.iter_metadata()}
    assert metadata['foosball.custom_data'] == {'home_agent': 'sb'}  # written first
    assert 'message_count: 800' in metadata['rosbag2']['serialized_metadata']  # as rosbag2
    assert [(t, n) for t, n, _ in decoded] == [(t, n) for t, n, _ in ours]
    assert [d.step for t, _, d in decoded if t == '/game/state'] == list(range(400))


@pytest.mark.slow
def test_a_truncated_bag_is_refused(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'truncated')
    size = mcap.stat().st_size
    with mcap.open('r+b') as stream:
        stream.truncate(size * 2 // 3)
    with pytest.raises(BagError, match='truncated'):
        Bag(path).open()
    assert_refused(path, 'truncated')


def test_a_bag_without_metadata_is_refused(good_bag, tmp_path):
    path, _ = damaged_copy(good_bag, tmp_path, 'no_metadata')
    (path / 'metadata.yaml').unlink()
    assert_refused(path, 'no metadata.yaml; good.mcap is there: the recording did not end '
                         'cleanly')


@pytest.mark.slow
def test_garbage_is_refused(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'garbage')
    mcap.write_bytes(b'this is not a bag' * 100)
    assert_refused(path, 'not an MCAP file')
    (path / 'metadata.yaml').write_text('- just\n- a list\n')
    assert_refused(path, 'metadata.yaml is not rosbag2 metadata')
    assert_refused(tmp_path / 'missing', 'no such bag')


def chunk_offsets(path) -> list[tuple[int, int]]:
    """(offset, length) of each chunk record, from the index."""
    return [(c.offset, c.length) for c in read_index(path).chunks]


@pytest.mark.slow
def test_a_corrupted_byte_inside_a_chunk_is_detected_on_read(good_bag, tmp_path):
    from mcap.reader import make_reader
    from mcap.stream_reader import CRCValidationError
    from rosbags.rosbag2 import Reader, ReaderError

    expected = written(good_bag)
    path, mcap = damaged_copy(good_bag, tmp_path, 'flipped')
    offset, length = chunk_offsets(mcap)[2]
    data = bytearray(mcap.read_bytes())
    data[offset + length // 2] ^= 0x01  # one bit of a message in the third chunk
    mcap.write_bytes(bytes(data))

    got = []
    with Bag(path) as bag, pytest.raises(BagError, match=r'chunk 3 of 7 .* is corrupted: its '
                                                          r'CRC does not match'):
        for connection, stamp, raw in bag.messages():
            got.append((connection.topic, stamp, bytes(raw)))
    third = read_index(mcap).chunks[2].start_ns
    assert got == [m for m in expected if m[1] < third]  # chunks 1 and 2, nothing of 3
    assert_refused(path, 'is corrupted: its CRC does not match', ('bag', 'info', '--check'),
                   ('replay', '--check'), ('metrics',), ('replay', '--rate', '100'))
    assert run_foosball('bag', 'info', str(path)).returncode == 0  # the index alone is fine
    # The other readers see it too.
    with Reader(path) as reader, pytest.raises(ReaderError, match='checksum'):
        list(reader.messages())
    with mcap.open('rb') as stream, pytest.raises(CRCValidationError):
        list(make_reader(stream, validate_crcs=True).iter_messages())


@pytest.mark.slow
def test_a_corrupted_byte_outside_the_chunks_fails_the_data_crc(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'index_record')
    offset, length = chunk_offsets(mcap)[1]
    data = bytearray(mcap.read_bytes())
    data[offset + length + 20] ^= 0x01  # the message index after the second chunk
    mcap.write_bytes(bytes(data))
    with Bag(path) as bag:
        assert len(list(bag.messages())) == 800  # what the chunks hold is intact ...
    # ... but the file is not: the checks that read it whole say so.
    assert_refused(path, 'the data section does not match its CRC', ('bag', 'info', '--check'),
                   ('metrics',), ('replay', '--check'))


@pytest.mark.slow
def test_corrupted_data_is_refused(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'corrupted')
    size = mcap.stat().st_size
    with mcap.open('r+b') as stream:  # scribble over the middle of the data chunk
        stream.seek(size // 3)
        stream.write(b'\xff' * 64)
    assert_refused(path, 'corrupted', ('bag', 'info', '--check'), ('replay', '--check'),
                   ('metrics',))


@pytest.mark.slow
def test_a_damaged_index_is_refused(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'index')
    size = mcap.stat().st_size
    with mcap.open('r+b') as stream:  # scribble over the summary section before the footer
        stream.seek(size - 200)
        stream.write(b'\xff' * 64)
    assert_refused(path, 'damaged')
    data = bytearray((good_bag / 'good.mcap').read_bytes())
    data[-120] ^= 0x01  # one bit of the summary
    mcap.write_bytes(bytes(data))
    assert_refused(path, 'the summary (the index at the end of the file) does not match its '
                         'CRC')


# --- foosball bag recover ---------------------------------------------------------------------


def died_while_writing(good_bag, tmp_path, name: str, chunk: int, written_bytes: int):
    """The bag as a writer killed while it wrote chunk `chunk` (0-based) leaves it: the file
    ends `written_bytes` into that chunk, no summary, no footer, no metadata.yaml."""
    path, mcap = damaged_copy(good_bag, tmp_path, name)
    offset, _ = chunk_offsets(mcap)[chunk]
    (path / 'metadata.yaml').unlink()
    with mcap.open('r+b') as stream:
        stream.truncate(offset + written_bytes)
    return path, mcap


@pytest.mark.slow
def test_recover_rebuilds_a_bag_whose_writer_died(good_bag, tmp_path):
    from mcap.reader import make_reader
    from rosbags.rosbag2 import Reader

    chunks = read_index(good_bag / 'good.mcap').chunks
    expected = [m for m in written(good_bag) if m[1] < chunks[5].start_ns]  # chunks 1-5
    path, mcap = died_while_writing(good_bag, tmp_path, 'dead', chunk=5, written_bytes=1000)
    original = mcap.read_bytes()
    assert_refused(path, 'no metadata.yaml; good.mcap is there: the recording did not end '
                         'cleanly (the recorder was killed before it closed the bag); '
                         '`foosball bag recover')

    result = run_foosball('bag', 'recover', str(path))
    assert result.returncode == 0, result.stdout + result.stderr
    out = result.stdout
    assert 'Source:            good.mcap (' in out and 'unfinished: no summary or footer' in out
    half = len(expected) // 2
    assert len(expected) == 5 * 122  # 61 steps per chunk (0.5 s and one step)
    assert f'Kept:              {len(expected)} messages in 5 chunks' in out
    assert f'/ball        foosball_interfaces/msg/BallState       {half} msgs' in out
    assert f'/game/state  foosball_interfaces/msg/GameState       {half} msgs' in out
    assert f'Dropped:           the last chunk at offset {chunks[5].offset}, torn: 1000 of ' \
           f'its {chunks[5].length} bytes were written; it held messages of 0.500 s (log time ' \
           f'{chunks[5].start_ns * 1e-9:.6f} to {chunks[5].end_ns * 1e-9:.6f}, at least ' in out
    assert 'Files:             good.mcap.damaged: the original, kept' in out
    assert 'Custom data:       home_agent=sb' in out  # from the record written at the start
    assert (path / 'good.mcap.damaged').read_bytes() == original

    with Bag(path) as bag:
        assert bag.info.custom_data == {'home_agent': 'sb'} and bag.info.crcs
        assert bag.check() == {'/ball': half, '/game/state': half}
        assert bag.info.chunks == 5
    assert written(path) == expected  # every message of the whole chunks, as written
    with Reader(path) as reader:
        assert [(c.topic, t, bytes(d)) for c, t, d in reader.messages()] == expected
    with mcap.open('rb') as stream:
        assert [(c.topic, m.log_time, m.data) for _, c, m in
                make_reader(stream, validate_crcs=True).iter_messages()] == expected
    check = run_foosball('bag', 'info', str(path), '--check')
    assert check.returncode == 0, check.stderr
    assert f'game 1 (steps 0-{half - 1}): every step' in check.stdout
    data = run_foosball('bag', 'recover', str(path), '--json')  # again: nothing to do
    assert data.returncode == 0 and '"changed": false' in data.stdout


def test_recover_drops_a_chunk_that_fails_its_crc_and_keeps_the_rest(good_bag, tmp_path):
    path, mcap = died_while_writing(good_bag, tmp_path, 'flipped', chunk=6, written_bytes=5)
    offset, length = chunk_offsets(good_bag / 'good.mcap')[1]
    data = bytearray(mcap.read_bytes())
    data[offset + length // 2] ^= 0x01
    mcap.write_bytes(bytes(data))
    result = run_foosball('bag', 'recover', str(path))
    assert result.returncode == 0, result.stderr
    assert f'Dropped:           the chunk at offset {offset} (122 messages): its CRC does ' \
           'not match its data' in result.stdout
    assert 'the last 5 bytes at offset' in result.stdout  # the record header cut short
    with Bag(path) as bag:
        assert bag.check() == {'/ball': 5 * 61, '/game/state': 5 * 61}  # chunks 1, 3-6


def test_recover_of_a_whole_file_writes_only_metadata(good_bag, tmp_path):
    path, mcap = damaged_copy(good_bag, tmp_path, 'whole')
    original = mcap.read_bytes()
    (path / 'metadata.yaml').unlink()
    result = run_foosball('bag', 'reindex', str(path))  # ros2 bag's name for it
    assert result.returncode == 0, result.stderr
    assert 'whole (summary, footer and CRCs good)' in result.stdout
    assert 'Dropped:           nothing' in result.stdout
    assert mcap.read_bytes() == original and not (path / 'good.mcap.damaged').exists()
    with Bag(path) as bag:
        assert bag.check() == {'/ball': 400, '/game/state': 400}
        assert bag.info.custom_data == {'home_agent': 'sb'}


def test_recover_refuses_what_holds_nothing(good_bag, tmp_path):
    path, mcap = died_while_writing(good_bag, tmp_path, 'empty', chunk=0, written_bytes=30)
    result = run_foosball('bag', 'recover', str(path))
    assert result.returncode == 1 and 'nothing to recover: no complete chunk' in result.stderr
    mcap.write_bytes(b'')
    result = run_foosball('bag', 'recover', str(path))
    assert result.returncode == 1 and 'nothing to recover: it is empty (0 bytes)' in \
        result.stderr
    assert 'Traceback' not in result.stderr
    assert mcap.exists() and not (path / 'metadata.yaml').exists()  # left as it was
    assert run_foosball('bag', 'recover', str(tmp_path / 'nope')).returncode == 1
    assert struct.calcsize('<BQ') == 9
