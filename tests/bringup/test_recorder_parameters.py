"""recorder_node's parameters: custom_data items are KEY=VALUE (foosball_core.config's one
parser), stored in metadata.yaml as rosbag2 stores them; a malformed item is one error line and
exit code 1 before any bag is made."""

from __future__ import annotations

import signal

import pytest
import yaml
from conftest import spin_until
from test_launch_ros import Output

pytestmark = pytest.mark.ros


def test_custom_data_is_stored_as_key_value_pairs(test_node, ros_node, tmp_path):
    bag = tmp_path / 'match'
    recorder = Output(ros_node('foosball_bag', 'recorder_node', output=str(bag),
                               topics=['/ball'],
                               custom_data=['home_agent = sb', 'note=a=b', 'empty=']))
    spin_until(test_node, lambda: recorder.has('recording to'), timeout=60,
               processes=(recorder.process,))
    recorder.process.send_signal(signal.SIGINT)
    assert recorder.finish(timeout=30) == 0, recorder.text
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['custom_data'] == {'home_agent': 'sb', 'note': 'a=b', 'empty': ''}


@pytest.mark.parametrize('item', ['oops', '=sb'])
def test_a_custom_data_item_without_a_key_is_refused_in_one_line(ros_node, tmp_path, item):
    bag = tmp_path / 'match'
    recorder = Output(ros_node('foosball_bag', 'recorder_node', output=str(bag),
                               topics=['/ball'], custom_data=['home_agent=sb', item]))
    assert recorder.finish(timeout=60) == 1, recorder.text
    assert 'Traceback' not in recorder.text, recorder.text
    errors = [line for line in recorder.text.splitlines() if 'error:' in line]
    assert errors == [f"[recorder_node] error: cannot record: parameter custom_data: {item!r} "
                      'is not KEY=VALUE'], recorder.text
    assert not bag.exists()
