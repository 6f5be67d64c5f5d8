"""Benchmarks of the project's hot paths, on one core of this machine.

  foosball bench sim             simulator steps per second and real-time factor
  foosball bench agents          decision time p50/p99/max per agent (every one within 8.3 ms?)
  foosball bench forward-model   the planners' forward model against the simulator
  foosball bench tracker         ball tracker time per frame and accuracy against truth, on
                                 the simulator's camera and on independent footage
  foosball bench train           DQN training throughput and the projected 2M-step run time
  foosball bench ros             the lockstep game over ROS vs in-process, steps per second
  foosball bench latency         the real table's path (table_dry_run) in real time: frame to
                                 rod command, /ball to rod targets, p50/p99/max

Benchmarks report; they never fail because a machine is slow. All but `ros` and `latency` run
on one core; those two run the launch files' processes, as launched, on every core. Each
first prints the machine and a reference loop's time just then (foosball_core.machine): a
shared machine's speed drifts, so compare figures only where that time is about the same.
"""

from __future__ import annotations

import argparse
import os
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    targets = parser.add_subparsers(dest='target', metavar='TARGET', required=True)
    sim = targets.add_parser('sim', help='in-process simulator throughput')
    sim.add_argument('--games', type=int, default=3, help='games per scenario (default: 3)')
    sim.add_argument('--seconds', type=float, default=120.0,
                     help='game length in simulated seconds (default: 120)')
    sim.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')
    sim.set_defaults(bench=bench_sim)

    agents = targets.add_parser('agents', help='decision time per agent, one core')
    agents.add_argument('names', nargs='*',
                        default=['sb', 'ib', 'rs', 'ea', 'rhea', 'cs', 'dqn', 'learned', 'guided'],
                        help='agents to time, AGENT or AGENT:key=value,... (default: sb ib '
                             'rs ea rhea cs dqn learned guided; dqn is the learned network of '
                             'models/learned.pt, learned the same checked on the forward '
                             'model, guided Random Search with its proposals; '
                             'dqn:checkpoint=PATH times another checkpoint)')
    agents.add_argument('--opponent', default='ib',
                        help='the agent they play against (default: ib)')
    agents.add_argument('--seconds', type=float, default=30.0,
                        help='simulated seconds per game (default: 30)')
    agents.add_argument('--games', type=int, default=1, help='games per agent (default: 1)')
    agents.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')
    agents.set_defaults(bench=bench_agents)

    model = targets.add_parser('forward-model',
                               help="forward model's agreement with the simulator and speed")
    model.add_argument('--states', type=int, default=300,
                       help='sampled game states (default: 300)')
    model.add_argument('--horizon', type=float, default=0.25,
                       help='seconds rolled forward (default: 0.25)')
    model.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')
    model.set_defaults(bench=bench_forward_model)

    tracker = targets.add_parser('tracker',
                                 help='ball tracker: time per frame, accuracy against truth')
    tracker.add_argument('--seconds', type=float, default=30.0,
                         help='simulated seconds of footage per image size (and ball '
                              'colour) (default: 30)')
    tracker.add_argument('--seed', type=int, default=0, help='game seed (default: 0)')
    tracker.add_argument('--noise', type=float, default=3.0,
                         help='sim footage: camera noise stddev, intensity units (default: 3)')
    tracker.add_argument('--occlusions', type=float, default=1.0,
                         help='sim footage: occlusions per second of footage (default: 1)')
    tracker.add_argument('--footage', nargs='+', default=['both'], metavar='KIND|DIR',
                         help="whose footage: sim (the simulator's camera), independent (the "
                              'generator foosball_evaluation.footage: white and orange ball), '
                              'both (default), or one or more labelled directories of real '
                              'footage (searched recursively: images with YOLO labels, as '
                              'kickertech/foosball-dataset, or a video with a frame,x,y CSV; '
                              'docs/vision.md, "Real footage")')
    tracker.add_argument('--corner-plane', choices=('ball', 'field'), default='ball',
                         help='independent footage: calibrate from the field corners at '
                              'ball-centre height or on the felt (default: ball)')
    tracker.add_argument('--no-lens', dest='lens', action='store_false',
                         help="independent footage: calibrate without the camera's lens (the "
                              "corners' homography alone; default: with the lens, as "
                              'foosball calibrate --camera-info gives it)')
    tracker.add_argument('--table', default=None, help='table YAML (default: config/table.yaml)')
    real = tracker.add_argument_group('labelled footage (--footage DIR)')
    real.add_argument('--mode', choices=('detector', 'tracker'), default='detector',
                      help="detector: every frame on its own, the detector's whole-image "
                           'search (footage that pans and cuts, frames far apart); tracker: '
                           'BallTracker with its filter, frames in order at --fps (needs '
                           '--calibration) (default: detector)')
    real.add_argument('--detector', choices=('colour', 'net'), default=None,
                      help='colour: the HSV band (foosball_vision.detector.BallDetector); net: '
                           'the learned foosball_vision.ball_net (default: what the vision '
                           "config's ball_detector says)")
    real.add_argument('--model', default=None,
                      help="the learned detector's ONNX model file (implies --detector net; "
                           "default: the vision config's, else models/ball_detector.onnx); "
                           'with --footage sim or independent, --detector and --model apply '
                           'to --vision-config (default config/vision.yaml) for every ball '
                           'colour')
    real.add_argument('--vision-config', default=None, metavar='FILE',
                      help='tracker/detector parameters, for every kind of footage '
                           '(default: config/vision.yaml; for the synthetic white ball '
                           'config/vision_white_ball.yaml)')
    real.add_argument('--calibration', default=None, metavar='FILE',
                      help="the footage camera's calibration (foosball calibrate): gives mm "
                           'errors, the rods (near: within 10 mm of one in table x), the ball '
                           'size and the field mask (e.g. config/footage/leonhart_black_green'
                           '.yaml)')
    real.add_argument('--ball-diameter-px', type=float, default=None, metavar='PX',
                      help="without --calibration: the ball's diameter in pixels at 1080 "
                           'lines (scaled with the image height), for the colour detector')
    real.add_argument('--ball-class', type=int, default=0,
                      help="YOLO labels: the ball's class id (default: 0)")
    real.add_argument('--player-class', type=int, default=1,
                      help="YOLO labels: the players' class id (default: 1)")
    real.add_argument('--fps', type=float, default=None,
                      help="--mode tracker: the clip's frame rate; frame N is stamped N / fps")
    real.add_argument('--max-frames', type=int, default=None, metavar='N',
                      help='at most N frames per clip (default: all)')
    real.add_argument('--outcomes', default=None, metavar='CSV',
                      help='also write one row per labelled frame: label and detection '
                           'pixels, found, false, errors, near a rod, time (what was missed, '
                           'and where)')
    tracker.set_defaults(bench=bench_tracker)

    train = targets.add_parser('train', help='DQN training throughput, projected run time')
    train.add_argument('--config', default=None,
                       help='training YAML (default: the DQNConfig defaults: 1 frame, '
                            'layout 4, Table 4.1)')
    train.add_argument('--set', dest='overrides', action='extend', nargs='+', default=[],
                       metavar='KEY=VALUE', help='override config options (as foosball train)')
    train.add_argument('--steps', type=int, default=40000,
                       help='environment steps timed per configuration (default: 40000)')
    train.add_argument('--gradient-steps', type=int, default=20,
                       help='gradient steps timed per configuration (default: 20)')
    train.add_argument('--no-convolution', action='store_true',
                       help='skip the 120-frame convolution variant (slow to measure)')
    train.set_defaults(bench=bench_train)

    ros = targets.add_parser('ros', help='lockstep over ROS (sim_match) vs in-process')
    ros.add_argument('games', nargs='*', default=['sb:ib', 'ea:ib'], metavar='HOME:AWAY',
                     help='games to play, home agent:away agent (default: sb:ib ea:ib)')
    ros.add_argument('--seconds', type=float, default=30.0,
                     help='game length in simulated seconds (default: 30)')
    ros.add_argument('--seed', type=int, default=0, help='game and agent seed (default: 0)')
    ros.add_argument('--record', action='store_true',
                     help='with the recorder, as sim_match runs by default (into a temporary '
                          'bag)')
    ros.add_argument('--viewer', nargs='+', choices=('none', 'idle', 'client'),
                     default=['none'], metavar='MODE',
                     help='viewer_node beside the game: none, idle (no client) or client (one '
                          'Foxglove client watching the scene); several are played one after '
                          'the other (default: none)')
    ros.add_argument('--timeout', type=float, default=600.0,
                     help='seconds a game over ROS may take before it counts as failed '
                          '(default: 600)')
    ros.set_defaults(bench=bench_ros, one_core=False)

    latency = targets.add_parser('latency',
                                 help='table_dry_run in real time: frame to rod command')
    latency.add_argument('agents', nargs='*', default=['ib', 'ea'], metavar='AGENT',
                         help="the robot's agents to measure, one run each (default: ib ea)")
    latency.add_argument('--opponent', default='ib',
                         help='the other side, on the simulator (default: ib)')
    latency.add_argument('--seconds', type=float, default=20.0,
                         help='game seconds per run (default: 20)')
    latency.add_argument('--seed', type=int, default=0, help='game and agent seed (default: 0)')
    latency.add_argument('--team', choices=('home', 'away'), default='away',
                         help="the robot's side (default: away)")
    latency.add_argument('--timeout', type=float, default=300.0,
                         help='seconds a run may take before it counts as failed (default: 300)')
    latency.add_argument('--bridge-param', dest='bridge', action='append', default=[],
                         metavar='KEY=VALUE',
                         help="a bridge_node parameter for the runs, e.g. send_on_targets=false")
    latency.set_defaults(bench=bench_latency, one_core=False)


def run(args: argparse.Namespace) -> int:
    from foosball_core.machine import machine_line

    if getattr(args, 'one_core', True):
        pin_to_one_core()
    print(machine_line(), flush=True)
    return args.bench(args)


def pin_to_one_core() -> None:
    """Benchmarks measure one core, as the 8.3 ms budget is stated for one."""
    if hasattr(os, 'sched_setaffinity'):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def bench_sim(args: argparse.Namespace) -> int:
    from foosball_core.table import load_table
    from foosball_sim.benchmark import benchmark_sim

    table = load_table(args.table)
    print(f'simulator: {args.games} games x {args.seconds:g} s per scenario, one core, '
          f'{table.physics.rate} steps per simulated second')
    print(f'{"scenario":<24}{"steps/s":>12}{"real-time factor":>20}')
    for result in benchmark_sim(table, args.games, args.seconds):
        print(f'{result.scenario:<24}{result.steps_per_second:>12,.0f}'
              f'{result.real_time_factor(table.physics.rate):>19,.0f}x')
    return 0


def bench_agents(args: argparse.Namespace) -> int:
    from foosball_core.table import load_table
    from foosball_evaluation.agent_benchmark import FRAME_BUDGET_MS, benchmark_agent
    from foosball_evaluation.game import Entrant

    table = load_table(args.table)
    entrants = [Entrant.parse(name) for name in args.names]
    width = max(8, *(len(entrant.label) + 1 for entrant in entrants))
    print(f'decision time per agent (default hyperparameters unless given), vs '
          f'{args.opponent}, {args.games} x {args.seconds:g} s, one core; budget: the max '
          f'within the {FRAME_BUDGET_MS:.1f} ms frame')
    print(f'{"agent":<{width}}{"decisions":>10}{"p50 ms":>10}{"p99 ms":>10}{"max ms":>10}'
          f'  budget')
    for entrant in entrants:
        result = benchmark_agent(entrant.agent, table, args.seconds, args.games,
                                 opponent=args.opponent, params=entrant.params)
        verdict = 'ok' if result.within_budget else 'OVER'
        print(f'{entrant.label:<{width}}{result.decisions:>10}{result.p50_ms:>10.3f}'
              f'{result.p99_ms:>10.3f}{result.max_ms:>10.3f}  {verdict}')
    return 0


def bench_forward_model(args: argparse.Namespace) -> int:
    import numpy as np

    from foosball_agents.forward_model import ForwardModel
    from foosball_core.table import load_table
    from foosball_evaluation.agent_benchmark import time_call
    from foosball_evaluation.fidelity import position_errors, random_targets, sample_states

    table = load_table(args.table)
    errors_mm = position_errors(table, args.states, args.horizon) * 1000.0
    print(f'forward model vs simulator: {args.states} states, {args.horizon:g} s ahead, '
          f'random EA targets, opponent static')
    print(f'ball position error: median {np.median(errors_mm):.2f} mm, '
          f'p90 {np.percentile(errors_mm, 90):.2f} mm, p99 {np.percentile(errors_mm, 99):.2f} mm, '
          f'max {errors_mm.max():.1f} mm')
    for bound in (1, 5, 10, 20, 50):
        print(f'  within {bound:>2} mm: {np.mean(errors_mm <= bound):6.1%}')
    model = ForwardModel(table)
    observation = sample_states(table, 1)[0]
    steps = round(args.horizon * table.physics.rate)
    for count in (1, 20, 40, 56):
        targets = random_targets(table, np.random.default_rng(0), count)[:, None, :]
        seconds = time_call(lambda t=targets: model.rollout(observation, t, steps), 50)
        print(f'rollout of {count:>2} candidates x {steps} steps: {seconds * 1e6:8.1f} us')
    return 0


SYNTHETIC_FOOTAGE = ('sim', 'independent', 'both')


def bench_tracker(args: argparse.Namespace) -> int:
    from foosball_core.table import load_table

    footage = list(args.footage)
    if any(kind in SYNTHETIC_FOOTAGE for kind in footage):
        if len(footage) > 1:
            print(f'foosball bench tracker: --footage takes one of {", ".join(SYNTHETIC_FOOTAGE)}'
                  ' alone, or labelled directories', file=sys.stderr)
            return 2
        from foosball_evaluation.tracker_benchmark import print_report
        from foosball_vision.tracking import load_vision_config

        config = load_vision_config(args.vision_config) if args.vision_config else None
        if args.detector is not None or args.model is not None:  # for every ball colour
            config = (config or load_vision_config()).with_detector(args.detector, args.model)
        try:
            print_report(load_table(args.table), args.seconds, args.seed, args.noise,
                         args.occlusions, footage[0], args.corner_plane, args.lens, config)
        except FileNotFoundError as error:  # the net's model file is missing
            print(f'foosball bench tracker: {error}', file=sys.stderr)
            return 2
        return 0
    from foosball_bringup.footage_bench import report

    return report(args, load_table(args.table))


def bench_train(args: argparse.Namespace) -> int:
    from foosball_core.config import apply_overrides, load_config
    from foosball_learning.dqn import DQNConfig
    from foosball_learning.dqn_benchmark import measure, report, variants

    mapping = (load_config(args.config, args.overrides) if args.config
               else apply_overrides({}, args.overrides))
    config = DQNConfig.from_mapping(mapping)
    print(f'DQN training throughput, one core; batch {config.batch_size}, '
          f'{config.num_envs} tables, {config.games_per_session} games and '
          f'{config.train_steps_per_session} gradient steps per session')
    results = []
    for label, variant in variants(config, convolution=not args.no_convolution):
        slow = variant.network.convolution
        results.append(measure(variant, label,
                               collect_steps=max(variant.num_envs * 2, args.steps // 20)
                               if slow else args.steps,
                               gradient_steps=max(2, args.gradient_steps // 10) if slow
                               else args.gradient_steps,
                               single_steps=200 if slow else 2000))
        print(f'  measured: {label}', flush=True)
    print(report(results))
    return 0


def bench_ros(args: argparse.Namespace) -> int:
    from foosball_bringup.ros_bench import parse_pair, report

    try:
        pairs = [parse_pair(game) for game in args.games]
    except ValueError as error:
        print(f'foosball bench ros: {error}', file=sys.stderr)
        return 2
    return report(pairs, args.seed, args.seconds, args.record, args.timeout,
                  viewers=tuple(args.viewer))


def bench_latency(args: argparse.Namespace) -> int:
    from foosball_bringup.latency_bench import parse_overrides, report

    try:
        bridge = parse_overrides(args.bridge)
    except ValueError as error:
        print(f'foosball bench latency: {error}', file=sys.stderr)
        return 2
    return report(args.agents, args.opponent, args.seconds, args.seed, args.team, args.timeout,
                  bridge)
