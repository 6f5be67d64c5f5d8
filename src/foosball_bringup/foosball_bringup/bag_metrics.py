"""The thesis' metrics (section 2.2.4) of the matches recorded in a bag, from the bag alone.

  foosball metrics DIR                      a table per game recorded in the bag
  foosball metrics DIR --json
  foosball metrics DIR --allow-incomplete   exit 0 even if a game lacks steps

Each game is first checked step by step (foosball_bag.bag_steps): every state topic
(/game/state, /ball or /ball/truth, /rods/state, /clock) has every step from 0 to the last
recorded, and in lockstep (the bag's custom_data mode=lockstep, or --lockstep) every team
answered every step. A game that fails is printed with what it lacks, and the exit code is 1
(the metrics of a game with holes are not the game's), unless --allow-incomplete.

Each game is rebuilt as a foosball_sim.match.MatchRecord: score, time and goal limits and
duration from /game/state, goal times from its score increments, the ball trace (position
after each step) from /ball/truth when it was recorded (the camera pipeline's truth), else
/ball, matched to the game states by stamp. A game reset (/game/reset) starts a new game.
Then foosball_evaluation.metrics.team_metrics gives each team's view.

Two timings per team, from its RodTargets (the first recorded answer to each step):
- `decision`: the agent's own decision time, RodTargets.decision_time (the seconds its policy
  took; 0 when it held the rods without deciding), as the in-process record measures it;
- `response`: from the answered state to the answer's recording: the bag time of the team's
  RodTargets for step k minus the first bag time of step k's stamp on the state topics
  (/clock, which sim_node publishes first, /table/state, the ball, /rods/state, /game/state),
  or the answer's own when the recorder took it first (in lockstep agent_node stamps an answer
  with its state's stamp; --json counts these as answers_before_state). Decision time plus
  transport and the recorder's taking; never negative, as the state was out before its answer.
  Step 0 is left out, as its answer waits for the agents to start.
Agent names and the seed come from the bag's custom_data (home_agent, away_agent, seed) when
the recorder was given them, as the sim_match launch does.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass

from foosball_core.messages import stamp_ns

GAME_TOPIC = '/game/state'
BALL_TOPICS = ('/ball/truth', '/ball')
TABLE_STATE_TOPIC = '/table/state'  # sim_node's whole step in one message, the one agents read
STATE_TOPICS = (GAME_TOPIC, '/rods/state', *BALL_TOPICS)  # with a header stamped as the step
PHASE_STALL_RESET = 3
PHASE_FINISHED = 4


@dataclass
class _State:
    step: int
    elapsed: float
    score: tuple[int, int]
    phase: int
    time_limit: float
    goal_limit: int
    stamp_ns: int
    bag_ns: int


@dataclass
class RecordedGame:
    """A game rebuilt from a bag, with what the bag could not tell."""

    record: object  # foosball_sim.match.MatchRecord
    first_step: int
    last_step: int
    finished: bool
    missing_states: int  # steps between first and last without a recorded state
    missing_ball: int  # recorded steps without a ball message
    ball_topic: str
    steps: object = None  # foosball_bag.bag_steps.GameSteps: the per-step check

    @property
    def complete(self) -> bool:
        """Every step from 0 on every state topic (and, in lockstep, every answer)."""
        return self.first_step == 0 and not self.missing_states and not self.missing_ball \
            and (self.steps is None or self.steps.ok)


def recorded_games(path, lockstep: bool | None = None) -> list[RecordedGame]:
    """Every game recorded in the bag at `path`, each with its per-step check (bag_steps;
    `lockstep` None: as the bag's custom_data mode says); BagError when it holds none, or
    when the bag is damaged (its CRCs are verified first)."""
    from foosball_bag.bag import Bag, BagError
    from foosball_bag.bag_steps import STEP_TOPICS, TARGET_TOPICS, StepCollector, check_games

    with Bag(path) as bag:
        info = bag.info
        counts = {t.name: t.count for t in info.topics}
        if not counts.get(GAME_TOPIC):
            raise BagError(f'{bag.path}: no {GAME_TOPIC} messages: the metrics need the game '
                           f'state (topics: {", ".join(sorted(counts)) or "none"})')
        ball_topic = next((t for t in BALL_TOPICS if counts.get(t)), None)
        if ball_topic is None:
            raise BagError(f'{bag.path}: no /ball or /ball/truth messages: the metrics need '
                           'the ball')
        bag.verify()
        collector = StepCollector()
        balls: dict[int, tuple[float, float]] = {}
        stamp_seen: dict[int, int] = {}  # state stamp: first bag time of any message with it
        decisions: dict[tuple[str, int, int], float] = {}  # (team, step, bag ns): seconds
        for connection, bag_ns, msg in bag.decoded((*STEP_TOPICS, TABLE_STATE_TOPIC)):
            topic = connection.topic
            collector.add(topic, bag_ns, msg)
            if topic in TARGET_TOPICS:
                decisions.setdefault((TARGET_TOPICS[topic], int(msg.step), bag_ns),
                                     float(msg.decision_time))
                continue
            stamp = _state_stamp(topic, msg)
            if stamp is not None:
                stamp_seen.setdefault(stamp, bag_ns)
            if topic == ball_topic:
                balls.setdefault(stamp_ns(msg.header.stamp), (float(msg.x), float(msg.y)))
        custom = info.custom_data
    checks = check_games(collector, custom, lockstep)
    return [_rebuild(game, check, balls, stamp_seen, decisions, custom, ball_topic)
            for game, check in zip(collector.games, checks, strict=True)]


def _state_stamp(topic: str, msg) -> int | None:
    """The stamp of a message of a step's state (sim_node's time of the step), else None."""
    if topic == '/clock':
        return stamp_ns(msg.clock)
    if topic == TABLE_STATE_TOPIC:
        return stamp_ns(msg.game.header.stamp)
    if topic in STATE_TOPICS:
        return stamp_ns(msg.header.stamp)
    return None


def _rebuild(game, check, balls: dict, stamp_seen: dict, decisions: dict, custom: dict,
             ball_topic: str) -> RecordedGame:
    import numpy as np

    from foosball_core.types import MatchRecord

    states = sorted((_State(s.step, float(s.msg.elapsed),
                            (int(s.msg.home_score), int(s.msg.away_score)), int(s.msg.phase),
                            float(s.msg.time_limit), int(s.msg.goal_limit), s.stamp_ns, s.bag_ns)
                     for s in game.states), key=lambda s: s.step)
    first, final = states[0], states[-1]
    goal_times: tuple[list[float], list[float]] = ([], [])
    previous = first.score
    trace = []
    missing_ball = 0
    stall_resets = 0
    for state in states:
        for team in (0, 1):
            goal_times[team].extend([state.elapsed] * max(0, state.score[team] - previous[team]))
        previous = state.score
        stall_resets += state.phase == PHASE_STALL_RESET
        if state.step >= 1:
            ball = balls.get(state.stamp_ns)
            if ball is None:
                missing_ball += 1
            else:
                trace.append(ball)
    answers = game.answers  # team: {step: bag ns of its first answer}
    both = sorted(k for k in answers['home'] if k in answers['away'])
    decision = np.array([[decisions[(team, k, answers[team][k])] for k in both]
                         for team in ('home', 'away')]).reshape(2, -1)
    response, before_state = _response_times(game, states, stamp_seen)
    seed = custom.get('seed', '')
    record = MatchRecord(
        seed=int(seed) if seed.lstrip('-').isdigit() else -1,
        time_limit=final.time_limit,
        goal_limit=final.goal_limit,
        score=final.score,
        goal_times=goal_times,
        ball_trace=np.array(trace, dtype=np.float32).reshape(-1, 2),
        decision_times=decision,
        duration=final.elapsed,
        names=(custom.get('home_agent', 'home'), custom.get('away_agent', 'away')),
        stall_resets=int(stall_resets),
        extras={'decision_times': "RodTargets.decision_time of the team's first answer to "
                                  'each step',
                'response_times': response, 'answers_before_state': before_state,
                'response_times_source': "bag time of the team's RodTargets for step k (k > 0) "
                                         "minus the first bag time of step k's stamp"},
    )
    return RecordedGame(record, first.step, final.step, final.phase == PHASE_FINISHED,
                        missing_states=final.step - first.step + 1 - len(states),
                        missing_ball=missing_ball, ball_topic=ball_topic, steps=check)


def _response_times(game, states: list[_State], stamp_seen: dict) -> tuple:
    """(2, n) seconds from each answered state (its stamp's first bag time) to the team's
    answer, over the steps after 0 both teams answered; and per team how many answers the
    recorder took before any message of their state (counted from the answer: 0 s)."""
    import numpy as np

    stamp_of = {s.step: s.stamp_ns for s in states}
    home, away = game.answers['home'], game.answers['away']
    # Step 0 is left out: its answer waits for the agents to start.
    steps = sorted(k for k in stamp_of if k > 0 and k in home and k in away)
    response = np.zeros((2, len(steps)))
    before_state = [0, 0]
    for team, answered in enumerate((home, away)):
        for i, k in enumerate(steps):
            state_ns = stamp_seen.get(stamp_of[k], answered[k])
            if state_ns > answered[k]:
                before_state[team] += 1
            response[team, i] = max(0, answered[k] - state_ns) * 1e-9
    return response, before_state


def _percentiles_ms(seconds) -> dict:
    """p50, p99 and max of a series of seconds, in ms; None for an empty one."""
    import numpy as np

    if not len(seconds):
        return {'p50_ms': None, 'p99_ms': None, 'max_ms': None}
    ms = np.asarray(seconds) * 1000.0
    return {'p50_ms': float(np.percentile(ms, 50)), 'p99_ms': float(np.percentile(ms, 99)),
            'max_ms': float(ms.max())}


def game_metrics(game: RecordedGame, field_length: float) -> dict:
    """Both teams' metrics of a recorded game, as JSON-ready data."""
    from foosball_core.table import Team
    from foosball_evaluation.metrics import team_metrics

    record = game.record
    teams = {}
    for team in Team:
        values = team_metrics(record, team, field_length).as_dict()
        teams[team.label] = {k: (None if isinstance(v, float) and math.isnan(v) else v)
                             for k, v in values.items()}
        teams[team.label].update({f'response_{k}': v for k, v in
                                  _percentiles_ms(record.extras['response_times'][team]).items()})
        teams[team.label]['answers_before_state'] = record.extras['answers_before_state'][team]
    return {
        'names': {'home': record.names[0], 'away': record.names[1]},
        'seed': record.seed if record.seed >= 0 else None,
        'score': list(record.score),
        'time_limit': record.time_limit,
        'goal_limit': record.goal_limit,
        'duration': record.duration,
        'steps': game.last_step,
        'first_step': game.first_step,
        'finished': game.finished,
        'complete': game.complete,
        'missing_states': game.missing_states,
        'missing_ball': game.missing_ball,
        'step_check': game.steps.as_dict() if game.steps is not None else None,
        'ball_topic': game.ball_topic,
        'stall_resets': record.stall_resets,
        'goal_times': {'home': record.goal_times[0], 'away': record.goal_times[1]},
        'decision_times_source': record.extras['decision_times'],
        'response_times_source': record.extras['response_times_source'],
        'teams': teams,
    }


ROWS = (
    ('result', 'result', '{}'),
    ('goals for', 'goals_for', '{}'),
    ('goals against', 'goals_against', '{}'),
    ('average goal speed', 'average_goal_speed', '{:.3f}'),
    ('dominance', 'dominance', '{:.3f}'),
    ('duration s', 'duration', '{:.2f}'),
    ('decision p50 ms', 'decision_p50_ms', '{:.3f}'),
    ('decision p99 ms', 'decision_p99_ms', '{:.3f}'),
    ('decision max ms', 'decision_max_ms', '{:.3f}'),
    ('response p50 ms', 'response_p50_ms', '{:.3f}'),
    ('response p99 ms', 'response_p99_ms', '{:.3f}'),
    ('response max ms', 'response_max_ms', '{:.3f}'),
)


def format_game(index: int, metrics: dict) -> str:
    names = metrics['names']
    home, away = metrics['score']
    state = 'finished' if metrics['finished'] else 'not finished'
    notes = []
    if metrics['first_step'] > 0:
        notes.append(f'recording starts at step {metrics["first_step"]}')
    if metrics['missing_states']:
        notes.append(f'{metrics["missing_states"]} game states missing')
    if metrics['missing_ball']:
        notes.append(f'{metrics["missing_ball"]} ball positions missing')
    check = metrics.get('step_check') or {}
    for topic, steps in (check.get('missing') or {}).items():
        if topic != '/game/state' or not metrics['missing_states']:
            notes.append(f'{topic} lacks {check["missing_counts"][topic]}: {_head(steps)}')
    if not notes and check and not check['answers_checked']:
        complete = f' [complete; {check["notes"][-1]}]'
    else:
        complete = ' [complete]'
    lines = [f'game {index}: {names["home"]} (home) {home}:{away} {names["away"]} (away), '
             f'{metrics["duration"]:.2f} s, {metrics["steps"]} steps, {state}'
             + (f', seed {metrics["seed"]}' if metrics['seed'] is not None else '')
             + (f' [{"; ".join(notes)}]' if notes else complete)]
    columns = [f'home: {names["home"]}', f'away: {names["away"]}']
    width = max(len(c) for c in columns) + 2
    lines.append(f'  {"metric":<20}' + ''.join(f'{c:>{width}}' for c in columns))
    for label, key, fmt in ROWS:
        cells = []
        for team in ('home', 'away'):
            value = metrics['teams'][team][key]
            cells.append('n/a' if value is None else fmt.format(value))
        lines.append(f'  {label:<20}' + ''.join(f'{c:>{width}}' for c in cells))
    return '\n'.join(lines)


def _head(steps: str) -> str:
    """The first ranges of a full list of missing steps."""
    parts = steps.split(', ')
    return ', '.join(parts[:3]) + (', ...' if len(parts) > 3 else '')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from foosball_bag.bag import add_lockstep_arguments

    parser.add_argument('bag', metavar='DIR', help='bag directory')
    parser.add_argument('--json', action='store_true', help='print JSON (a list of games)')
    parser.add_argument('--table', default=None,
                        help='table YAML for the field length (default: config/table.yaml)')
    parser.add_argument('--allow-incomplete', action='store_true',
                        help='exit 0 even when a game lacks steps (the gaps are still shown)')
    add_lockstep_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from foosball_bag.bag import BagError
    from foosball_core.table import load_table

    try:
        games = recorded_games(args.bag, args.lockstep)
    except BagError as error:
        print(f'foosball metrics: {error}', file=sys.stderr)
        return 1
    length = load_table(args.table).field.length
    results = [game_metrics(game, length) for game in games]
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print('\n\n'.join(format_game(i + 1, m) for i, m in enumerate(results)))
    incomplete = [game for game in games if not game.complete]
    for game in incomplete:
        what = game.steps.summary() if game.steps is not None else 'incomplete'
        print(f'foosball metrics: {args.bag}: {what}', file=sys.stderr)
    return 1 if incomplete and not args.allow_incomplete else 0
