"""Record topics into a rosbag2 bag (MCAP storage), as `ros2 bag record -s mcap` would.

  foosball record                        the brief's topics and /diagnostics, into
                                         rosbag2_<date>-<time>
  foosball record -o bags/match1         into bags/match1
  foosball record /ball /game/state      only these topics
  foosball record -a                     every topic that appears
  foosball record --duration 10          stop by itself after 10 s
  foosball record -b 100000000 -d 600    a new file every 100 MB or 10 min (NAME_0.mcap, ...)

Ctrl-C or SIGTERM ends the recording and closes the bag (metadata.yaml written); nothing
received is lost. A recorder that is killed loses at most its last 0.25 s (chunks are closed and
written every 0.25 s); `foosball bag recover DIR` makes such a bag readable again. A full disk
stops the recording with one error line and exit code 1, the bag closed and readable. Check the
result with `foosball bag info DIR --check`.
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('topics', nargs='*', metavar='TOPIC',
                        help="topics to record (default: the design brief's topics and "
                             "/diagnostics)")
    parser.add_argument('-o', '--output', default='', metavar='DIR',
                        help='bag directory to create (default: rosbag2_YYYY_MM_DD-HH_MM_SS)')
    parser.add_argument('-a', '--all', action='store_true',
                        help='also record every other topic that appears')
    parser.add_argument('--custom-data', action='append', default=[], metavar='KEY=VALUE',
                        help="store KEY=VALUE in the bag's metadata (repeatable)")
    parser.add_argument('--duration', type=float, default=None, metavar='SECONDS',
                        help='stop after this many seconds (default: until Ctrl-C)')
    parser.add_argument('-b', '--max-bag-size', type=int, default=0, metavar='BYTES',
                        help='start a new file (NAME_0.mcap, NAME_1.mcap, ...) once the open '
                             'one holds this many bytes (default: 0, no split)')
    parser.add_argument('-d', '--max-bag-duration', type=float, default=0.0, metavar='SECONDS',
                        help='start a new file once the open one spans more than this many '
                             'seconds (default: 0, no split)')


def run(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from foosball_bag.bag import BagError
    from foosball_bag.recorder_node import RecorderNode, StopRequest, ignore_signals, record

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    node = None
    try:
        node = RecorderNode(parameter_overrides=[
            Parameter('output', value=args.output),
            Parameter('topics', value=list(args.topics) or ''),
            Parameter('all_topics', value=args.all),
            Parameter('custom_data', value=list(args.custom_data) or ''),
            Parameter('max_bag_size', value=args.max_bag_size),
            Parameter('max_bag_duration', value=args.max_bag_duration),
        ])
        record(node, stop, args.duration)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, BagError) as error:
        print(f'foosball record: {error}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            ignore_signals()
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 1 if node is not None and node.disk_full else 0
